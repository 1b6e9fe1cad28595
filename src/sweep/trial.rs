//! One trial: the nominal rig config with the trial's sample set in
//! `[sim.full_knee]`, the problem's DKB run through the daemon's own
//! `prepare` and loop on the lockstep clock, on the implant geometry built
//! once per sweep ([`SharedKnee`]), and its outputs.
//!
//! Unrecorded (the default), the loop's records go to an in-process queue
//! this thread drains while the loop runs, building the same 100 Hz series
//! `kneerig sim dkb` reads back from its recording (the tracker's
//! kinematics computed as the recorder derives them). With `--record` the
//! run is recorded to MCAP as `sim dkb` records it and read back from the
//! file.

use super::SweepError;
use super::outputs::{AngleOutputs, outputs_at};
use super::problem::{Problem, set_key};
use crate::backend::RigEvent;
use crate::config::{ClockMode, LoadedConfig};
use crate::control::sequencer::RunState;
use crate::kinematics::{CondyleParams, grood_suntay, isometry, lowest_points};
use crate::recording::record::Record;
use crate::recording::recorder::RecordSink;
use crate::run::{self, RunOverrides, RunSummary};
use crate::study::execute::completed;
use crate::study::series::{Sample, read_series};
use crate::study::setup;
use firmware_protocol::{JointCoords, RigidBody, TrackerFrame};
use serde::{Deserialize, Serialize};
use sim_backend::knee::full::{FullKneeParams, KneeGeometry};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Records the in-process queue holds: about 20 ms of a lockstep run
/// (the loop waits when it is full, so nothing is lost).
const QUEUE_CAPACITY: usize = 1 << 15;

/// The nominal knee's implant geometry, built once per sweep; each trial's
/// geometry shares its distance fields (`KneeGeometry::for_params`).
#[derive(Debug, Clone)]
pub struct SharedKnee {
    /// The parameters it was built from.
    pub params: FullKneeParams,
    /// The geometry.
    pub geo: Arc<KneeGeometry>,
}

impl SharedKnee {
    /// Build the geometry of `nominal`'s full knee.
    pub fn build(nominal: &LoadedConfig) -> Result<Self, SweepError> {
        let params = nominal.config.sim.full_knee.clone();
        let geo = KneeGeometry::parametric(&params).map_err(|e| SweepError::Problem {
            path: nominal.path.clone(),
            reason: format!("sim.full_knee: the implant geometry could not be built: {e}"),
        })?;
        Ok(SharedKnee {
            params,
            geo: Arc::new(geo),
        })
    }
}

/// How a trial's run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRun {
    /// Run state at the end (`done` when complete).
    pub state: String,
    /// Supervisor state at the end.
    pub supervisor_state: String,
    /// Quadriceps tracking RMSE over `running` (N).
    pub quad_rmse_n: f64,
    /// Rig time (s).
    pub rig_time_s: f64,
    /// Faults the supervisor detected (their causes).
    pub faults: Vec<String>,
    /// A backend error, if one ended the run.
    pub error: Option<String>,
}

/// One trial's result, as stored in `trials/NNNNN.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Row of the design (0-based).
    pub index: usize,
    /// The inputs, in the problem's column order.
    pub inputs: Vec<f64>,
    /// `ok` or `failed`.
    pub status: String,
    /// Why it failed.
    pub reason: Option<String>,
    /// The knee model kept its equilibrium at every step (no lost-equilibrium
    /// fault) and the run reached its end.
    pub converged: bool,
    /// The run, if it started.
    pub run: Option<TrialRun>,
    /// Outputs per angle and direction (empty when failed).
    pub outputs: Vec<AngleOutputs>,
    /// The recording (`--record`).
    pub recording: Option<PathBuf>,
    /// Wall time of the trial (s; not part of any analysis).
    pub wall_time_s: f64,
}

impl TrialResult {
    /// Whether it enters the statistics.
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }

    fn failed(index: usize, inputs: &[f64], reason: String) -> Self {
        TrialResult {
            index,
            inputs: inputs.to_vec(),
            status: "failed".into(),
            reason: Some(reason),
            converged: false,
            run: None,
            outputs: Vec::new(),
            recording: None,
            wall_time_s: 0.0,
        }
    }
}

/// The loop's records turned into the study's 100 Hz series.
struct Collector {
    condyles: CondyleParams,
    latest: [Option<TrackerFrame>; 3],
    cur: Sample,
    series: Vec<Sample>,
    path_mm: Vec<f64>,
}

fn coords(c: JointCoords) -> [f64; 6] {
    [c.flexion_deg, c.varus_deg, c.internal_deg, c.ml_mm, c.ap_mm, c.si_mm].map(f64::from)
}

impl Collector {
    fn new(condyles: CondyleParams) -> Self {
        Collector {
            condyles,
            latest: [None; 3],
            cur: Sample {
                tf_compression_n: f64::NAN,
                ..Sample::default()
            },
            series: Vec::new(),
            path_mm: Vec::new(),
        }
    }

    fn drain(&mut self, q: &mut rtrb::Consumer<Record>) {
        while let Ok(r) = q.pop() {
            self.take(r);
        }
    }

    fn take(&mut self, r: Record) {
        let cur = &mut self.cur;
        match r {
            Record::Control(c) => {
                cur.running = c.state == RunState::Running;
                cur.phase = c.phase;
                cur.setpoint_n = c.setpoint_n;
            }
            Record::Rig(RigEvent::Quad(q), _) => cur.quad_n = f64::from(q.force_n),
            Record::Rig(RigEvent::Pf(p), _) => cur.pf_n = [p.ml_n, p.ap_n, p.si_n].map(f64::from),
            Record::Rig(RigEvent::Vivo(v), _) => cur.flexion_deg = f64::from(v.kinematics.flexion_deg),
            Record::Rig(RigEvent::Tracker(f), _) => {
                self.latest[f.body.index()] = Some(f);
                let frames = self.latest;
                if frames
                    .iter()
                    .all(|b| b.is_some_and(|b| b.frame == f.frame && b.visible))
                {
                    let pose = |b: RigidBody| frames[b.index()].map(|x| isometry(&x.pose)).unwrap_or_default();
                    let (femur, tibia, patella) =
                        (pose(RigidBody::Femur), pose(RigidBody::Tibia), pose(RigidBody::Patella));
                    cur.tf_kin = coords(grood_suntay(&femur, &tibia));
                    cur.pf_kin = coords(grood_suntay(&femur, &patella));
                    cur.lowest_mm = lowest_points(&femur, &tibia, &self.condyles);
                }
            }
            Record::Truth(t) => {
                cur.t_us = t.t_us;
                cur.patellar_tendon_n = t.patellar_tendon_n;
                cur.wrap_force_n = t.wrap_force_n;
                cur.tf_compression_n = t.tf_compression_n.unwrap_or(f64::NAN);
                self.series.push(*cur);
                self.path_mm.push(t.quad_path_mm);
            }
            _ => {}
        }
    }
}

/// The strap path of every `/sim/truth` message of a recording, in order.
fn read_paths(path: &Path) -> Result<Vec<f64>, String> {
    #[derive(Deserialize)]
    struct T {
        quad_path_mm: f64,
    }
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut decoder = crate::recording::decode::Decoder::new();
    crate::recording::samples::for_each_sample(
        &bytes,
        |t| t == "/sim/truth",
        false,
        |c, _, data| {
            out.push(decoder.decode::<T>(c, data).map_err(|e| e.to_string())?.quad_path_mm);
            Ok(())
        },
        |e| e,
    )?;
    Ok(out)
}

/// Where and how a sweep's trials run.
#[derive(Debug, Clone)]
pub struct TrialEnv {
    /// The nominal rig config (patella set, lockstep).
    pub nominal: LoadedConfig,
    /// The implant geometry, built once.
    pub knee: SharedKnee,
    /// Folder of the trials' recordings (`--record`) or scratch files.
    pub data_dir: PathBuf,
    /// Record each trial to MCAP.
    pub record: bool,
    /// Raised by SIGINT/SIGTERM: the running trials stop, actuator first.
    pub stop: Arc<AtomicBool>,
}

/// The config of trial `index` with `inputs`.
pub fn trial_config(problem: &Problem, env: &TrialEnv, index: usize, inputs: &[f64]) -> Result<LoadedConfig, String> {
    let mut cfg = env.nominal.clone();
    let mut knee = cfg.config.sim.full_knee.clone();
    cfg.text
        .push_str(&format!("\n# kneerig sweep {}: trial {index}\n", problem.name));
    for (p, v) in problem.parameters.iter().zip(inputs) {
        knee = set_key(&knee, &p.key, *v)?;
        cfg.text.push_str(&format!("# sim.full_knee.{} = {v:?}\n", p.key));
    }
    cfg.config.sim.full_knee = knee;
    cfg.config.loop_.clock = ClockMode::Lockstep;
    cfg.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}

fn run_info(s: &RunSummary) -> TrialRun {
    TrialRun {
        state: s.state.into(),
        supervisor_state: s.supervisor_state.into(),
        quad_rmse_n: s.quad_rmse_n,
        rig_time_s: s.rig_time_s,
        faults: s
            .faults
            .iter()
            .map(|f| f.cause.unwrap_or(f.kind.as_str()).to_string())
            .collect(),
        error: s.error.clone(),
    }
}

/// Run trial `index` of `problem` with `inputs`. Never fails: what goes
/// wrong is the result's `reason`.
pub fn run_trial(problem: &Problem, env: &TrialEnv, index: usize, inputs: &[f64]) -> TrialResult {
    let t0 = std::time::Instant::now();
    let mut r = match run_inner(problem, env, index, inputs) {
        Ok(r) => r,
        Err(reason) => TrialResult::failed(index, inputs, reason),
    };
    r.wall_time_s = t0.elapsed().as_secs_f64();
    r
}

fn run_inner(problem: &Problem, env: &TrialEnv, index: usize, inputs: &[f64]) -> Result<TrialResult, String> {
    let cfg = trial_config(problem, env, index, inputs)?;
    let knee = &cfg.config.sim.full_knee;
    let geo = env
        .knee
        .geo
        .for_params(&env.knee.params, knee)
        .map_err(|e| format!("the trial's geometry: {e}"))?;
    let profile = setup::dkb_profile(
        problem.max_flexion_deg,
        problem.cycles,
        problem.frequency_hz,
        problem.patella,
    );
    let dir = env.data_dir.join(format!("trial-{index:05}"));
    std::fs::create_dir_all(&dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    let overrides = RunOverrides {
        clock: Some(ClockMode::Lockstep),
        data_dir: Some(dir.clone()),
        knee_geometry: Some(Arc::new(geo)),
        ..RunOverrides::default()
    };
    let mut p = run::prepare(&cfg, &profile, &overrides).map_err(|e| format!("setting up the run: {e}"))?;
    let mut collector = Collector::new(cfg.config.condyles());
    let (summary, series, paths) = if env.record {
        let s = run::run_to_end(p, env.stop.clone()).map_err(|e| e.to_string())?;
        let path = s.recording.clone().ok_or("the run has no recording")?;
        let series = read_series(&path).map_err(|e| e.to_string())?;
        let paths = read_paths(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        (s, series, paths)
    } else {
        let (producer, mut consumer) = rtrb::RingBuffer::new(QUEUE_CAPACITY);
        p.sink = RecordSink::to_queue(producer, true);
        let s = run::run_to_end_with(p, env.stop.clone(), &mut |_| collector.drain(&mut consumer))
            .map_err(|e| e.to_string())?;
        collector.drain(&mut consumer);
        // The recorder's empty file, and its folder.
        let _ = std::fs::remove_dir_all(&dir);
        (
            s,
            std::mem::take(&mut collector.series),
            std::mem::take(&mut collector.path_mm),
        )
    };
    let run = run_info(&summary);
    let recording = summary.recording.clone().filter(|_| env.record);
    if !completed(&summary) {
        let mut reason = format!("run ended {} (supervisor {})", run.state, run.supervisor_state);
        if !run.faults.is_empty() {
            reason.push_str(&format!(", faults: {}", run.faults.join(", ")));
        }
        if let Some(e) = &run.error {
            reason.push_str(&format!(", error: {e}"));
        }
        return Ok(TrialResult {
            run: Some(run),
            recording,
            ..TrialResult::failed(index, inputs, reason)
        });
    }
    let outputs = outputs_at(
        &series,
        &paths,
        problem.max_flexion_deg,
        &problem.all_angles_deg,
        &problem.directions,
    );
    if outputs.iter().all(|o| o.values.is_empty()) {
        return Ok(TrialResult {
            run: Some(run),
            recording,
            ..TrialResult::failed(index, inputs, "no phase-locked sample at any output angle".into())
        });
    }
    Ok(TrialResult {
        index,
        inputs: inputs.to_vec(),
        status: "ok".into(),
        reason: None,
        converged: true,
        run: Some(run),
        outputs,
        recording,
        wall_time_s: 0.0,
    })
}

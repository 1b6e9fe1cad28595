//! One run, from a loaded config to its summary: [`prepare`] builds the
//! backend, resolves the gains, sets up the supervisor, the force estimator
//! and the recorder; the real-time loop ([`runner`]) runs the profile and
//! publishes its [`status`]; [`summarize`] reads what happened. A lockstep
//! run goes to its end here ([`run_lockstep`]); the served process
//! ([`crate::server`]) starts its runs through the same steps. Nothing here
//! knows of HTTP. SIGINT and SIGTERM stop the loop, which disables the
//! actuator first; the recording is finished whatever happened to the loop.

pub mod runner;
pub mod status;

use crate::backend::RigBackend;
use crate::backend::sim::SimBackend;
use crate::config::{BackendKind, ClockMode, ConfigError, ControlMode, LoadedConfig};
use crate::control::phase::PhaseTracker;
use crate::control::sequencer::Sequencer;
use crate::profile::LoadedProfile;
use crate::recording::recorder::{
    self, RecordSink, Recorder, RecorderError, RecorderOptions, RecordingSummary, RunMetadata,
};
use crate::rt::RtRequest;
use crate::run::status::{LoopStatus, StaticStatus};
use crate::tune::file::{ResolvedGains, resolve_gains};
use runner::{LoopCommand, LoopIo, LoopReport, LoopSetup, ScriptedCommand};
use serde::Serialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// Bad config or profile.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The recorder failed.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
    /// The simulated rig rejected its parameters.
    #[error("{file}: {source}")]
    SimParams {
        /// The config file whose `[sim]` table was read.
        file: PathBuf,
        /// Names the `sim.*` key and its value.
        source: sim_backend::ParamError,
    },
    /// The run cannot be done as asked.
    #[error("{0}")]
    Unsupported(String),
    /// The hardware could not be brought up.
    #[error("{file}: hardware bring-up failed")]
    Hardware {
        /// The config file whose `[hardware]` section was used.
        file: PathBuf,
        /// The bring-up step or link that failed.
        source: crate::hardware::HardwareError,
    },
    /// An I/O failure (listener, signals, threads).
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: std::io::Error,
    },
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> DaemonError {
    let what = what.into();
    move |source| DaemonError::Io { what, source }
}

/// Overrides from the command line; `None` (or empty) keeps the config's
/// value.
#[derive(Debug, Clone, Default)]
pub struct RunOverrides {
    /// `--clock`, over `[loop] clock`.
    pub clock: Option<ClockMode>,
    /// `--http`, over `[http] addr` (the served process only).
    pub http: Option<SocketAddr>,
    /// `--data-dir`, over `[recording] dir`.
    pub data_dir: Option<PathBuf>,
    /// `--seed`, over `[rig] seed` (the simulated rig's noise).
    pub seed: Option<u64>,
    /// Faults to inject into the simulated rig (`--inject`), on top of the
    /// config's `[[sim.faults]]`.
    pub inject: Vec<sim_backend::FaultSpec>,
    /// Lockstep runs: fault resets tried at these rig times (s).
    pub reset_at_s: Vec<f64>,
    /// Lockstep runs: quadriceps tares at these rig times (s).
    pub tare_at_s: Vec<f64>,
    /// Lockstep runs: stop requests at these rig times (s).
    pub stop_at_s: Vec<f64>,
    /// Lockstep runs: e-stops at these rig times (s).
    pub estop_at_s: Vec<f64>,
    /// SCHED_FIFO priority of the loop thread, overriding `loop.priority`.
    pub priority: Option<i32>,
    /// CPU of the loop thread, overriding `loop.cpu`.
    pub cpu: Option<usize>,
    /// The simulated full knee's geometry, prebuilt for this config's
    /// `sim.full_knee` (`KneeGeometry::for_params`) and shared between runs
    /// (`kneerig sweep`); `None` builds it per run.
    pub knee_geometry: Option<std::sync::Arc<sim_backend::knee::full::KneeGeometry>>,
    /// `--shadow`: run the shadow model this run, whatever `shadow.enabled`
    /// says.
    pub shadow: bool,
}

/// One fault of a run, as the summary lists it: an injected fault matched
/// with the first detection at or after its start, or a detection nothing
/// injected.
#[derive(Debug, Clone, Serialize)]
pub struct FaultSummary {
    /// The injected fault's kind, or the detected cause when nothing was
    /// injected.
    pub kind: String,
    /// When it was injected (s), if it was.
    pub injected_at_s: Option<f64>,
    /// When the supervisor detected it (s), if it did.
    pub detected_at_s: Option<f64>,
    /// The cause the supervisor saw.
    pub cause: Option<&'static str>,
    /// The reaction (`ramp_down`, `disable`).
    pub reaction: Option<&'static str>,
    /// When the rig was safe: force at the hold, or the drive confirmed
    /// disabled (s).
    pub safe_at_s: Option<f64>,
    /// How the safe state was confirmed, or why it was not.
    pub safe_by: Option<&'static str>,
    /// The supervisor's final state.
    pub state: &'static str,
}

/// Pair injected faults with the supervisor's detections.
pub fn fault_summaries(report: &LoopReport) -> Vec<FaultSummary> {
    let s = |us: u64| us as f64 * 1e-6;
    let state = report.supervisor_state.name();
    let mut used = vec![false; report.faults.len()];
    let mut out = Vec::new();
    for inj in &report.injected {
        let start = inj.start_us();
        let hit = report
            .faults
            .iter()
            .enumerate()
            .find(|(i, f)| !used[*i] && f.detected_at_us >= start);
        if let Some((i, _)) = hit {
            used[i] = true;
        }
        let f = hit.map(|(_, f)| f);
        out.push(FaultSummary {
            kind: inj.kind.name().to_string(),
            injected_at_s: Some(inj.at_s),
            detected_at_s: f.map(|f| s(f.detected_at_us)),
            cause: f.map(|f| f.cause.name()),
            reaction: f.map(|f| f.reaction.name()),
            safe_at_s: f.and_then(|f| f.safe_at_us).map(s),
            safe_by: f.and_then(|f| f.safe_by),
            state,
        });
    }
    for (f, _) in report.faults.iter().zip(&used).filter(|(_, u)| !**u) {
        out.push(FaultSummary {
            kind: f.cause.name().to_string(),
            injected_at_s: None,
            detected_at_s: Some(s(f.detected_at_us)),
            cause: Some(f.cause.name()),
            reaction: Some(f.reaction.name()),
            safe_at_s: f.safe_at_us.map(s),
            safe_by: f.safe_by,
            state,
        });
    }
    out
}

/// A scripted command of a lockstep run and how it went (`--reset-at`,
/// `--tare-at`, `--stop-at`, `--estop-at`).
#[derive(Debug, Clone, Serialize)]
pub struct ScriptSummary {
    /// Rig time of the tick that acted on it (s).
    pub at_s: f64,
    /// `reset`, `tare`, `stop` or `estop`.
    pub command: &'static str,
    /// `accepted`, `refused` or `nothing_to_reset`.
    pub outcome: &'static str,
    /// Why it was refused: the persisting cause, or `drive_enabled`.
    pub cause: Option<&'static str>,
}

/// The scripted commands of `report`.
pub fn script_summaries(report: &LoopReport) -> Vec<ScriptSummary> {
    use crate::run::runner::ScriptOutcome;
    report
        .script
        .iter()
        .map(|r| {
            let (outcome, cause) = match r.outcome {
                ScriptOutcome::Accepted => ("accepted", None),
                ScriptOutcome::Refused(c) => ("refused", Some(c)),
                ScriptOutcome::NothingToDo => ("nothing_to_reset", None),
            };
            ScriptSummary {
                at_s: r.t_us as f64 * 1e-6,
                command: match r.command {
                    LoopCommand::ResetFaults => "reset",
                    LoopCommand::TareQuad => "tare",
                    LoopCommand::Stop => "stop",
                    LoopCommand::EStop => "estop",
                    _ => "other",
                },
                outcome,
                cause,
            }
        })
        .collect()
}

/// The scripted commands of a lockstep run, in time order.
fn script(o: &RunOverrides) -> Vec<ScriptedCommand> {
    let us = |s: f64| (s * 1e6).round() as u64;
    let mut v: Vec<ScriptedCommand> = o
        .reset_at_s
        .iter()
        .map(|&s| ScriptedCommand {
            at_us: us(s),
            command: LoopCommand::ResetFaults,
        })
        .chain(o.tare_at_s.iter().map(|&s| ScriptedCommand {
            at_us: us(s),
            command: LoopCommand::TareQuad,
        }))
        .chain(o.stop_at_s.iter().map(|&s| ScriptedCommand {
            at_us: us(s),
            command: LoopCommand::Stop,
        }))
        .chain(o.estop_at_s.iter().map(|&s| ScriptedCommand {
            at_us: us(s),
            command: LoopCommand::EStop,
        }))
        .collect();
    v.sort_by_key(|c| c.at_us);
    v
}

/// The summary of a run (the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Final run state ([`crate::control::sequencer::RunState::name`]).
    pub state: &'static str,
    /// `sim` or `hardware`.
    pub backend: &'static str,
    /// `paced` or `lockstep`.
    pub clock: &'static str,
    /// Quadriceps force tracking RMSE over the phase-locked part (N).
    pub quad_rmse_n: f64,
    /// Largest absolute tracking error there (N).
    pub quad_max_abs_error_n: f64,
    /// Samples the tracking figures cover.
    pub tracking_samples: u64,
    /// Rig time run (s).
    pub rig_time_s: f64,
    /// Wall time the loop ran (s).
    pub wall_time_s: f64,
    /// Rig time over wall time.
    pub realtime_factor: f64,
    /// Loop ticks, skipped periods included.
    pub ticks: u64,
    /// Paced ticks that woke after their deadline (0 in lockstep).
    pub overruns: u64,
    /// VIVO steps received.
    pub vivo_steps: u64,
    /// VIVO steps missing.
    pub vivo_missing_steps: u64,
    /// Late VIVO steps.
    pub vivo_late_steps: u64,
    /// Messages in the recording.
    pub recording_messages: u64,
    /// Records dropped on the way to the recorder.
    pub recording_dropped: u64,
    /// The MCAP file, `None` when the run recorded nothing.
    pub recording: Option<PathBuf>,
    /// The backend error that ended the run, if any.
    pub error: Option<String>,
    /// Link statistics at the end (hardware backend).
    pub link: Option<crate::backend::LinkStats>,
    /// The serial devices' clocks against the loop's (hardware backend).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clocks: Option<crate::backend::link::ClockStats>,
    /// The safety supervisor's final state.
    pub supervisor_state: &'static str,
    /// Every fault of the run: injected, detected, reacted to.
    pub faults: Vec<FaultSummary>,
    /// Scripted resets and tares (lockstep `--reset-at`, `--tare-at`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub resets: Vec<ScriptSummary>,
    /// How the shadow model went, on a shadowed run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadow: Option<crate::shadow::ShadowReport>,
}

/// A backend per the config, with `inject` added to the simulated rig's
/// faults.
pub fn make_backend(
    cfg: &LoadedConfig,
    profile: &LoadedProfile,
    seed: u64,
    inject: &[sim_backend::FaultSpec],
) -> Result<Box<dyn RigBackend>, DaemonError> {
    match cfg.config.rig.backend {
        BackendKind::Sim => {
            let mut params = cfg.config.sim.clone();
            params.faults.extend_from_slice(inject);
            let b = SimBackend::new(params, profile.profile.vivo, seed).map_err(|source| DaemonError::SimParams {
                file: cfg.path.clone(),
                source,
            })?;
            Ok(Box::new(b))
        }
        BackendKind::Hardware => {
            if !inject.is_empty() {
                return Err(DaemonError::Unsupported(format!(
                    "{}: --inject needs the simulated rig (rig.backend = \"sim\")",
                    cfg.path.display()
                )));
            }
            let b =
                crate::hardware::backend::HardwareBackend::connect(&cfg.config.hardware, cfg.config.loop_.period_us)
                    .map_err(|source| DaemonError::Hardware {
                        file: cfg.path.clone(),
                        source,
                    })?;
            Ok(Box::new(b))
        }
    }
}

/// What the loop commands: a torque through the drive train's statics when
/// the hardware backend runs the drive in a torque mode, else a velocity.
pub fn loop_output(c: &crate::config::Config) -> crate::control::torque::LoopOutput {
    use crate::control::torque::{LoopOutput, TorqueOutput};
    let d = &c.hardware.drive;
    if c.rig.backend == BackendKind::Hardware && !d.mode.is_velocity() {
        LoopOutput::Torque(TorqueOutput::from_section(&d.torque))
    } else {
        LoopOutput::Velocity
    }
}

/// The supervisor's estimate of the strap tension from the drive's torque:
/// the drive train of `[hardware.drive.torque]` on the rig, of `[sim.drive]`
/// on the simulated rig.
pub fn force_estimator(c: &crate::config::Config) -> crate::safety::redundancy::ForceEstimator {
    use crate::safety::redundancy::ForceEstimator;
    match c.rig.backend {
        BackendKind::Hardware => {
            let t = &c.hardware.drive.torque;
            ForceEstimator::new(
                crate::control::torque::TorqueOutput::from_section(t).train,
                t.reflected_inertia_kgm2,
                t.viscous_friction_nm_s,
            )
        }
        BackendKind::Sim => ForceEstimator::for_sim(&c.sim.drive),
    }
}

pub use crate::recording::recorder::GIT_REVISION;

fn metadata(
    cfg: &LoadedConfig,
    profile: &LoadedProfile,
    run_id: &str,
    clock: ClockMode,
    seed: u64,
    gains: &ResolvedGains,
) -> RunMetadata {
    let c = &cfg.config;
    let mut m = RunMetadata::default();
    let mut put = |k: &str, v: String| {
        m.fields.insert(k.to_string(), v);
    };
    put("run_id", run_id.to_string());
    put("started_at", chrono::Utc::now().to_rfc3339());
    put("software", concat!("kneerig ", env!("CARGO_PKG_VERSION")).to_string());
    put("git_revision", GIT_REVISION.to_string());
    put("backend", c.rig.backend.name().to_string());
    put("clock", clock.name().to_string());
    put("mode", c.control.mode.name().to_string());
    put("seed", seed.to_string());
    put("period_us", c.loop_.period_us.to_string());
    put("loop_priority", c.loop_.priority.to_string());
    put("loop_cpu", c.loop_.cpu.map_or_else(|| "none".into(), |c| c.to_string()));
    put("config_path", cfg.path.display().to_string());
    put("profile_path", profile.path.display().to_string());
    put("profile", profile.profile.name.clone());
    put("pid", serde_json::to_string(&gains.pid).unwrap_or_default());
    // `config`: [control.pid] alone; `tuning`: the tuning file's gains;
    // `tuning+hand`: the tuning file's, some overridden in [control.pid].
    put("gains_source", gains.source().to_string());
    if let Some(t) = &gains.tuning_file {
        put("tuning_file", t.display().to_string());
        put("gains_overridden", gains.overridden.join(","));
    }
    m.attachments.push((
        "config.toml".into(),
        "application/toml".into(),
        cfg.text.clone().into_bytes(),
    ));
    m.attachments.push((
        "profile.toml".into(),
        "application/toml".into(),
        profile.text.clone().into_bytes(),
    ));
    if let Some(text) = &gains.tuning_text {
        m.attachments.push((
            "tuning.toml".into(),
            "application/toml".into(),
            text.clone().into_bytes(),
        ));
    }
    m
}

/// The loop's sink, the recorder and the shadow's side sink, as
/// [`recorder::start_with_side`] gives them.
type StartedRecorder = (RecordSink, Recorder, Option<RecordSink>);

/// The `n`-th candidate file of run `run_id`: `<run id>.mcap`, then
/// `<run id>-2.mcap`, `-3`, ….
fn recording_candidate(dir: &Path, run_id: &str, n: u32) -> PathBuf {
    if n <= 1 {
        dir.join(format!("{run_id}.mcap"))
    } else {
        dir.join(format!("{run_id}-{n}.mcap"))
    }
}

/// Start the recorder on the first free candidate of `run_id`. The file is
/// created with `create_new` (no separate existence check to race with), so
/// two runs that start in the same second (`sim isolated --jobs`, two
/// daemons on one data folder) each get their own: a name already taken
/// moves on to the next.
fn start_recording(
    dir: &Path,
    run_id: &str,
    meta: RunMetadata,
    opts: RecorderOptions,
    side: usize,
) -> Result<(PathBuf, StartedRecorder), RecorderError> {
    let mut n = 1;
    loop {
        let path = recording_candidate(dir, run_id, n);
        n += 1;
        match recorder::start_with_side(&path, meta.clone(), opts.clone(), side) {
            Err(RecorderError::Create { source, .. })
                if source.kind() == std::io::ErrorKind::AlreadyExists && n < 100_000 => {}
            r => return r.map(|started| (path, started)),
        }
    }
}

/// Everything a run needs, built but not started.
pub struct PreparedRun {
    /// Connected (hardware brought up) or built (simulated), not yet
    /// ticked.
    pub backend: Box<dyn RigBackend>,
    /// The loop's setup.
    pub setup: LoopSetup,
    /// The loop's end of the recording queue.
    pub sink: RecordSink,
    /// The recorder, already writing the file's header and metadata.
    pub recorder: Recorder,
    /// Facts for the status API.
    pub info: Arc<StaticStatus>,
    /// `<profile name>-<UTC start>`, also the recording's file stem (a
    /// `-2`, `-3`, … suffix if that file exists).
    pub run_id: String,
    /// The shadow model, built, on a shadowed run.
    pub shadow: Option<crate::shadow::Shadow>,
}

/// The loaded profiles a config offers, by name: `control.profile` first,
/// then `control.profiles`.
pub fn load_profiles(cfg: &LoadedConfig) -> Result<Vec<LoadedProfile>, DaemonError> {
    let mut out: Vec<LoadedProfile> = Vec::new();
    for p in std::iter::once(cfg.profile_path()).chain(cfg.extra_profile_paths()) {
        let lp = LoadedProfile::load(&p)?;
        if !out.iter().any(|o| o.profile.name == lp.profile.name) {
            out.push(lp);
        }
    }
    Ok(out)
}

/// Build a run of `profile` per `cfg`: check it can run, make the backend,
/// open the recording.
pub fn prepare(
    cfg: &LoadedConfig,
    profile: &LoadedProfile,
    overrides: &RunOverrides,
) -> Result<PreparedRun, DaemonError> {
    let c = &cfg.config;
    let clock = overrides.clock.unwrap_or(c.loop_.clock);
    let seed = overrides.seed.unwrap_or(c.rig.seed);
    let quad = profile.profile.quad.clone();
    if c.control.mode == ControlMode::Profile && quad.is_none() {
        return Err(DaemonError::Unsupported(format!(
            "{}: control.mode = \"profile\" but profile {} has no [quad] section",
            cfg.path.display(),
            profile.path.display()
        )));
    }
    if clock == ClockMode::Lockstep && (c.control.mode == ControlMode::Manual || profile.profile.vivo.cycles == 0) {
        return Err(DaemonError::Unsupported(format!(
            "{}: the lockstep clock runs a profile to its end; it needs control.mode = \"profile\" and a VIVO program with cycles > 0",
            cfg.path.display()
        )));
    }
    if clock == ClockMode::Lockstep && c.rig.backend == BackendKind::Hardware && !c.hardware.lockstep {
        return Err(DaemonError::Unsupported(format!(
            "{}: the hardware backend runs on the paced clock only (its rig runs on the wall clock; hardware.lockstep = true is for the rig emulator)",
            cfg.path.display()
        )));
    }
    let gains = resolve_gains(cfg)?;
    // The hardware backend waits for the emulator's answers only on the
    // lockstep clock.
    let mut backend_cfg = cfg.clone();
    backend_cfg.config.hardware.lockstep &= clock == ClockMode::Lockstep;
    let backend = match &overrides.knee_geometry {
        Some(geo) if c.rig.backend == BackendKind::Sim && c.sim.knee_model == sim_backend::params::KneeKind::Full => {
            let mut params = c.sim.clone();
            params.faults.extend_from_slice(&overrides.inject);
            let b =
                SimBackend::with_knee_geometry(params, profile.profile.vivo, seed, geo.clone()).map_err(|source| {
                    DaemonError::SimParams {
                        file: cfg.path.clone(),
                        source,
                    }
                })?;
            Box::new(b)
        }
        _ => make_backend(&backend_cfg, profile, seed, &overrides.inject)?,
    };
    let info = backend.info();
    if clock == ClockMode::Lockstep && !info.lockstep {
        return Err(DaemonError::Unsupported(format!(
            "the {} backend runs on the paced clock only",
            info.name
        )));
    }
    let data_dir = overrides.data_dir.clone().unwrap_or(c.recording.data_dir.clone());
    let run_id = format!(
        "{}-{}",
        profile.profile.name,
        chrono::Utc::now().format("%Y%m%dT%H%M%SZ")
    );
    let mut meta = metadata(cfg, profile, &run_id, clock, seed, &gains);
    if let Some(log) = backend.startup_log() {
        meta.fields.insert("hardware_bringup".into(), log);
    }
    let opts = RecorderOptions {
        capacity: c.recording.queue_capacity,
        zstd_level: c.recording.zstd_level,
        blocking: clock == ClockMode::Lockstep,
        condyles: c.condyles(),
        encoding: match c.recording.encoding {
            crate::config::RecordingEncoding::Protobuf => crate::recording::proto::Encoding::Protobuf,
            crate::config::RecordingEncoding::Json => crate::recording::proto::Encoding::Json,
        },
    };
    let shadowed = c.shadow.enabled || overrides.shadow;
    if shadowed {
        meta.fields.insert("shadow".into(), "on".into());
    }
    let side = if shadowed { c.shadow.record_capacity } else { 0 };
    let (path, (mut sink, recorder, side_sink)) = start_recording(&data_dir, &run_id, meta, opts, side)?;
    let shadow = if shadowed {
        let s = crate::shadow::build(
            &c.shadow,
            &c.sim.full_knee,
            profile.profile.vivo,
            c.condyles(),
            clock == ClockMode::Lockstep,
            side_sink,
        )
        .map_err(|e| DaemonError::Unsupported(format!("{}: {e}", cfg.path.display())))?;
        Some(s)
    } else {
        None
    };
    // The bring-up, step by step, as events before the loop's first.
    let bringup = backend.bringup().to_vec();
    for (k, s) in bringup.iter().enumerate() {
        sink.push(crate::recording::record::Record::Event(
            crate::recording::record::BringUpDetail::event(k, s),
        ));
    }
    tracing::info!(path = %path.display(), run_id = %run_id, "recording");
    let vivo = &profile.profile.vivo;
    let setup = LoopSetup {
        period_us: c.loop_.period_us,
        clock,
        rt: RtRequest {
            priority: c.loop_.priority,
            cpu: c.loop_.cpu,
            lock_memory: c.loop_.lock_memory,
        },
        status_every: c.loop_.status_every_ticks,
        pid: gains.pid,
        sequencer: Sequencer::new(c.control.mode, quad, c.control.ramp_n_per_s, c.control.unload_to_n),
        phase: PhaseTracker::new(
            vivo.frequency_hz,
            vivo.steps_per_cycle,
            vivo.cycles,
            c.loop_.late_step_factor,
        ),
        max_ticks: None,
        stay_after_done: false,
        supervisor: crate::safety::Supervisor::for_program(c.safety, vivo, c.loop_.late_step_factor)
            .with_force_estimate(force_estimator(c)),
        output: loop_output(c),
        stay_after_fault: false,
        script: script(overrides),
    };
    let info = Arc::new(StaticStatus {
        backend: info.name,
        mode: c.control.mode.name(),
        clock: clock.name(),
        period_us: c.loop_.period_us,
        recording_path: Some(path),
        profile: profile.profile.name.clone(),
        config_path: cfg.path.clone(),
        tuning_file: gains.tuning_file.clone(),
        gains_source: gains.source(),
        rt: Arc::new(OnceLock::new()),
        bringup,
        shadow: shadow.as_ref().map(|s| s.monitor.clone()),
    });
    Ok(PreparedRun {
        backend,
        setup,
        sink,
        recorder,
        info,
        run_id,
        shadow,
    })
}

/// The summary of a finished run.
pub fn summarize(
    report: &LoopReport,
    rec: Result<RecordingSummary, RecorderError>,
    info: &StaticStatus,
) -> Result<RunSummary, DaemonError> {
    if let Some(e) = &report.error {
        tracing::error!(error = %e, "run ended by a backend error");
    }
    let rec = rec?;
    tracing::info!(path = %rec.path.display(), messages = rec.messages, "recording finished");
    let rig_time_s = report.rig_time_us as f64 * 1e-6;
    Ok(RunSummary {
        state: report.state.name(),
        backend: info.backend,
        clock: info.clock,
        quad_rmse_n: report.tracking.rmse_n(),
        quad_max_abs_error_n: report.tracking.max_abs_error_n,
        tracking_samples: report.tracking.samples,
        rig_time_s,
        wall_time_s: report.wall_s,
        realtime_factor: if report.wall_s > 0.0 {
            rig_time_s / report.wall_s
        } else {
            0.0
        },
        ticks: report.ticks,
        overruns: report.overruns,
        vivo_steps: report.steps.0,
        vivo_missing_steps: report.steps.1,
        vivo_late_steps: report.steps.2,
        recording_messages: rec.messages,
        recording_dropped: report.records.1,
        recording: Some(rec.path),
        error: report.error.as_ref().map(|e| e.to_string()),
        link: report.link,
        clocks: report.link.map(|l| l.clocks),
        supervisor_state: report.supervisor_state.name(),
        faults: fault_summaries(report),
        resets: script_summaries(report),
        shadow: None,
    })
}

/// Raised by a second SIGINT/SIGTERM after the first raised a
/// [`signal_flag`]: the loop then disables at once instead of finishing its
/// controlled unload. Process-wide, as signals are.
static SECOND_SIGNAL: AtomicBool = AtomicBool::new(false);

/// Whether a second SIGINT/SIGTERM arrived after a [`signal_flag`] was raised.
pub fn second_signal() -> bool {
    SECOND_SIGNAL.load(Ordering::Relaxed)
}

/// Install SIGINT/SIGTERM handlers: the first signal raises the returned
/// flag (a stop: the loop unloads the force under control, then disables),
/// a second one raises [`second_signal`] (disable at once). The signals are
/// taken on a thread of their own, so nothing here runs in a handler.
pub fn signal_flag() -> Result<Arc<AtomicBool>, DaemonError> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    let mut signals =
        signal_hook::iterator::Signals::new([SIGINT, SIGTERM]).map_err(io_err("installing signal handlers"))?;
    let flag = stop.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for sig in signals.forever() {
                let name = if sig == SIGINT { "SIGINT" } else { "SIGTERM" };
                if flag.swap(true, Ordering::SeqCst) {
                    SECOND_SIGNAL.store(true, Ordering::SeqCst);
                    tracing::warn!(signal = name, "second signal: disabling the actuator at once");
                } else {
                    tracing::info!(
                        signal = name,
                        "stop: unloading the force under control, then disabling (a second signal disables at once)"
                    );
                }
            }
        })
        .map_err(io_err("starting the signal thread"))?;
    Ok(stop)
}

/// Apply the command line's real-time overrides to `cfg` and choose the
/// clock: `overrides.clock`, else the config's `[loop] clock`. The
/// overrides go into the config itself, so status, `GET /config` and the
/// recording's metadata show what ran. Scripted resets, tares, stops and
/// e-stops need the lockstep clock.
pub fn apply_overrides(cfg: &mut LoadedConfig, overrides: &RunOverrides) -> Result<ClockMode, DaemonError> {
    if let Some(p) = overrides.priority {
        if !(0..=99).contains(&p) {
            return Err(DaemonError::Unsupported(format!(
                "--priority {p}: a SCHED_FIFO priority is 1–99 (0 = normal scheduling)"
            )));
        }
        cfg.config.loop_.priority = p;
    }
    if let Some(cpu) = overrides.cpu {
        cfg.config.loop_.cpu = Some(cpu);
    }
    let clock = overrides.clock.unwrap_or(cfg.config.loop_.clock);
    let scripted = [
        &overrides.reset_at_s,
        &overrides.tare_at_s,
        &overrides.stop_at_s,
        &overrides.estop_at_s,
    ];
    if clock == ClockMode::Paced && scripted.iter().any(|v| !v.is_empty()) {
        return Err(DaemonError::Unsupported(
            "--reset-at, --tare-at, --stop-at and --estop-at script a lockstep run (--clock lockstep); on \
             the paced daemon use POST /api/v1/faults/reset, POST /api/v1/quad/tare, POST \
             /api/v1/runs/current/stop and POST /api/v1/estop"
                .to_string(),
        ));
    }
    Ok(clock)
}

/// One lockstep run of `cfg`'s first profile to its end (SIGINT/SIGTERM
/// stop it early); `cfg` has its overrides applied ([`apply_overrides`]).
pub fn run_lockstep(cfg: &LoadedConfig, overrides: &RunOverrides) -> Result<RunSummary, DaemonError> {
    let profiles = load_profiles(cfg)?;
    let stop = signal_flag()?;
    let prepared = prepare(cfg, &profiles[0], overrides)?;
    run_to_end(prepared, stop)
}

/// Run a prepared run on the calling thread's behalf to its end.
pub fn run_to_end(p: PreparedRun, stop: Arc<AtomicBool>) -> Result<RunSummary, DaemonError> {
    run_to_end_with(p, stop, &mut |_| {})
}

/// How often [`run_to_end_with`] looks at the loop's status.
const PROGRESS_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// [`run_to_end`], handing the loop's latest status to `progress` about
/// every 20 ms of wall time while it runs (progress bars of long lockstep
/// runs).
pub fn run_to_end_with(
    p: PreparedRun,
    stop: Arc<AtomicBool>,
    progress: &mut dyn FnMut(&LoopStatus),
) -> Result<RunSummary, DaemonError> {
    let first = p.setup.sequencer.state();
    let (mut io, mut status_out, _cmd_tx) = LoopIo::new(p.sink, stop.clone(), p.info.rt.clone(), first, 4);
    let shadow = match p.shadow {
        Some(s) => {
            io.shadow = s.feed;
            let flags = crate::shadow::ReactionFlags {
                stop: Box::new(move || stop.store(true, std::sync::atomic::Ordering::SeqCst)),
                estop: io.estop.clone(),
            };
            Some(crate::shadow::thread::start(s.pending, flags).map_err(io_err("starting the shadow thread"))?)
        }
        None => None,
    };
    let h = runner::spawn(p.backend, p.setup, io, || {}).map_err(io_err("starting the loop thread"))?;
    while !h.is_finished() {
        std::thread::sleep(PROGRESS_POLL);
        progress(status_out.read());
    }
    let joined = h.join();
    // The shadow ends once the loop's end of its queue is gone.
    let shadow = shadow.map(|h| h.join());
    // The recording is finished whatever happened to the loop.
    let rec = p.recorder.finish();
    let report = joined.map_err(|_| DaemonError::Unsupported("the control loop thread panicked".into()))?;
    let mut summary = summarize(&report, rec, &p.info)?;
    if let Some(s) = shadow {
        summary.shadow = Some(s.map_err(|_| DaemonError::Unsupported("the shadow thread panicked".into()))?);
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_started_in_the_same_second_get_their_own_files() {
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::write(dir.path().join("dkb-x.mcap"), b"an earlier run").expect("written");
        let n = 6;
        let barrier = std::sync::Barrier::new(n);
        let paths: Vec<PathBuf> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..n)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        let (path, (sink, rec, _)) = start_recording(
                            dir.path(),
                            "dkb-x",
                            RunMetadata::default(),
                            RecorderOptions::default(),
                            0,
                        )
                        .expect("a free name");
                        drop(sink);
                        rec.finish().expect("recording finished");
                        path
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("thread")).collect()
        });
        let mut names: Vec<String> = paths
            .iter()
            .map(|p| p.file_name().expect("name").to_string_lossy().into_owned())
            .collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n, "one file per run: {names:?}");
        assert!(
            !names.iter().any(|f| f == "dkb-x.mcap"),
            "the earlier run's file was taken: {names:?}"
        );
        assert_eq!(
            std::fs::read(dir.path().join("dkb-x.mcap")).expect("kept"),
            b"an earlier run"
        );
        for p in &paths {
            let m = crate::recording::mcaptools::inspect(p);
            assert!(m.is_ok(), "{} is a finished recording: {:?}", p.display(), m.err());
        }
    }
}

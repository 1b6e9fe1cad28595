//! The shadow's own thread: drains the loop's ticks, steps the model on
//! each, and every `eval_period_ms` of rig time records the predictions
//! (`/shadow/*`), compares them with what the rig measured and warns on a
//! divergence (log, status, `/metrics`, a `shadow_divergence` event, the
//! configured reaction). It never holds up the loop: on the paced clock a
//! backlog beyond `max_backlog` ticks is skipped (said in the log and the
//! recording), the model then taking the gap in one step.

use super::config::{Reaction, ShadowSection};
use super::divergence::{CHANNELS, Divergence, Divergences, N, index_of};
use super::feed::ShadowInput;
use super::monitor::{FirstWarning, ShadowMonitor, ShadowSnapshot};
use super::predict::{Prediction, ShadowModel};
use crate::control::sequencer::RunState;
use crate::kinematics::{CondyleParams, axial_rotation_deg, grood_suntay, isometry, lowest_points};
use crate::recording::record::{EventKind, EventRecord, Record, ShadowKinematics, ShadowLowest, ShadowRecord};
use crate::recording::recorder::RecordSink;
use firmware_protocol::{JointCoords, PfLoadSample, RigidBody, VivoState, Wrench};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A shadow built and waiting for its run to start.
pub struct PendingShadow {
    /// The shadow's end of the loop's queue.
    pub input: rtrb::Consumer<ShadowInput>,
    /// Where the predictions and events go (the recorder's side queue).
    pub records: Option<RecordSink>,
    /// The model.
    pub model: ShadowModel,
    /// `[shadow]`.
    pub section: ShadowSection,
    /// The lowest points' condyle geometry (the recorder's).
    pub condyles: CondyleParams,
    /// Whether the run is on the lockstep clock (nothing is skipped).
    pub lockstep: bool,
    /// Shared with the API.
    pub monitor: Arc<ShadowMonitor>,
}

impl std::fmt::Debug for PendingShadow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PendingShadow").finish_non_exhaustive()
    }
}

/// One warning of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WarningSummary {
    /// The channel's name.
    pub channel: &'static str,
    /// Rig time (s).
    pub rig_time_s: f64,
    /// The VIVO cycle then.
    pub cycle: Option<u32>,
    /// Measured − predicted then.
    pub diff: f64,
    /// Running RMSE then.
    pub rmse: f64,
}

/// How the shadow went.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ShadowReport {
    /// Ticks the model took.
    pub inputs: u64,
    /// Ticks skipped to catch up.
    pub skipped: u64,
    /// Evaluations.
    pub evaluations: u64,
    /// Every warning, in order.
    pub warnings: Vec<WarningSummary>,
    /// Largest running RMSE seen per channel while running, phase-locked.
    pub max_rmse: Vec<(&'static str, f64)>,
    /// Mean and largest model cost per tick (µs).
    pub step_cost_us: (f64, f64),
}

/// How the shadow reaches the run on a divergence, per [`Reaction`].
pub struct ReactionFlags {
    /// Called for `stop`: stops the run as the API's stop does (never
    /// blocks).
    pub stop: Box<dyn Fn() + Send>,
    /// Raised for `estop` (the daemon's e-stop latch, read by the loop).
    pub estop: Arc<AtomicBool>,
}

impl std::fmt::Debug for ReactionFlags {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReactionFlags").finish_non_exhaustive()
    }
}

/// Start the shadow thread.
pub fn start(p: PendingShadow, flags: ReactionFlags) -> std::io::Result<JoinHandle<ShadowReport>> {
    std::thread::Builder::new()
        .name("shadow".into())
        .spawn(move || run(p, flags))
}

/// The measured side at an evaluation.
#[derive(Debug, Clone, Copy, Default)]
struct Measured {
    frame: Option<u32>,
    tf: Option<JointCoords>,
    pf_kin: Option<JointCoords>,
    lowest: Option<[[f64; 3]; 2]>,
}

fn coords6(c: &JointCoords) -> [f64; 6] {
    [c.flexion_deg, c.varus_deg, c.internal_deg, c.ml_mm, c.ap_mm, c.si_mm].map(f64::from)
}

/// The tracker's kinematics of the latest complete, visible frame.
fn measured_kinematics(input: &ShadowInput, m: &mut Measured, c: &CondyleParams) {
    let [Some(f), Some(t), Some(p)] = input.tracker else {
        return;
    };
    if !(f.frame == t.frame && t.frame == p.frame && f.visible && t.visible && p.visible) || m.frame == Some(f.frame) {
        return;
    }
    m.frame = Some(f.frame);
    let (femur, tibia, patella) = (isometry(&f.pose), isometry(&t.pose), isometry(&p.pose));
    m.tf = Some(grood_suntay(&femur, &tibia));
    m.pf_kin = Some(grood_suntay(&femur, &patella));
    m.lowest = Some(lowest_points(&femur, &tibia, c));
}

fn run(mut p: PendingShadow, flags: ReactionFlags) -> ShadowReport {
    let sec = p.section.clone();
    let eval_us = (sec.eval_period_ms * 1000.0).round().max(1.0) as u64;
    let mut div = Divergences::new(sec.bounds, sec.window_s, sec.persist);
    let mut snap = ShadowSnapshot {
        state: "running",
        reaction: sec.reaction,
        ..ShadowSnapshot::default()
    };
    for (k, b) in snap.bounds.iter_mut().enumerate() {
        let bound = div.bound(k);
        *b = (bound.rmse, bound.abs);
    }
    p.monitor.publish(&snap);
    let mut report = ShadowReport::default();
    let mut max_rmse = [0.0f64; N];
    let mut measured = Measured::default();
    let mut next_eval = 0u64;
    let mut frame = 0u32;
    let (mut cost_sum, mut cost_max) = (0.0f64, 0.0f64);
    // Which tibial moments the model predicts: those of the axes the VIVO
    // holds in displacement (F-E about x, I-E about z).
    let tib = [
        (
            index_of("tibial.mx_nm").expect("channel"),
            3,
            p.model.displacement_controlled(0),
        ),
        (
            index_of("tibial.mz_nm").expect("channel"),
            5,
            p.model.displacement_controlled(2),
        ),
    ];
    loop {
        let backlog = p.input.slots();
        if backlog == 0 {
            if p.input.is_abandoned() {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
            continue;
        }
        if !p.lockstep && backlog > sec.max_backlog {
            // Fallen behind: keep the newest tick only.
            let skip = backlog - 1;
            let mut t_us = 0;
            for _ in 0..skip {
                if let Ok(i) = p.input.pop() {
                    t_us = i.t_us;
                }
            }
            snap.skipped += skip as u64;
            snap.behind += 1;
            tracing::warn!(
                rig_time_s = t_us as f64 * 1e-6,
                skipped = skip,
                max_backlog = sec.max_backlog,
                "shadow: the model fell behind the loop and skips to its newest tick"
            );
            push(
                &mut p.records,
                Record::Event(EventRecord {
                    t_us,
                    kind: EventKind::ShadowBehind,
                    state: RunState::default(),
                    value: skip as f64,
                    bringup: None,
                }),
            );
        }
        while let Ok(input) = p.input.pop() {
            if p.monitor.paused.load(Ordering::Relaxed) {
                continue;
            }
            let t0 = Instant::now();
            p.model.step(&input);
            let cost = t0.elapsed().as_secs_f64() * 1e6;
            cost_sum += cost;
            cost_max = cost_max.max(cost);
            snap.inputs += 1;
            snap.rig_time_us = input.t_us;
            measured_kinematics(&input, &mut measured, &p.condyles);
            if input.t_us < next_eval {
                continue;
            }
            next_eval = input.t_us + eval_us;
            frame = frame.wrapping_add(1);
            let pred = p.model.predict();
            record(&mut p.records, &pred, frame);
            snap.model_lost = pred.lost;
            snap.step_cost_us = (cost_sum / snap.inputs as f64, cost_max);
            // Compared only while the profile runs phase-locked: the
            // preload and the unloading are transients of the strap.
            let locked = input.state == RunState::Running && input.phase.is_some();
            if locked {
                snap.evaluations += 1;
                let mut hits: [Option<Divergence>; N] = [None; N];
                let mut upd = |k: usize, m: f64, pr: f64| hits[k] = div.update(k, input.t_us, m, pr);
                if input.pf_seen {
                    for a in 0..3 {
                        upd(a, input.pf_n[a], pred.pf_n[a]);
                    }
                }
                if let Some(v) = &input.vivo {
                    let w = &v.tibial_load;
                    let load = [w.fx_n, w.fy_n, w.fz_n, w.mx_nm, w.my_nm, w.mz_nm].map(f64::from);
                    for (k, axis, on) in tib {
                        if on {
                            upd(k, load[axis], pred.tibial_load[axis]);
                        }
                    }
                }
                if let (Some(tf), Some(pk), Some(lo)) = (measured.tf, measured.pf_kin, measured.lowest) {
                    let (mt, pt) = (coords6(&tf), coords6(&pred.tf));
                    let (mp, pp) = (coords6(&pk), coords6(&pred.pf_kin));
                    for a in 0..6 {
                        upd(5 + a, mt[a], pt[a]);
                        upd(11 + a, mp[a], pp[a]);
                    }
                    for (c, (m3, p3)) in lo.iter().zip(&pred.lowest_mm).enumerate() {
                        for (a, (m, pr)) in m3.iter().zip(p3).enumerate() {
                            upd(17 + 3 * c + a, *m, *pr);
                        }
                    }
                }
                for (k, m) in max_rmse.iter_mut().enumerate() {
                    *m = m.max(div.figures(k).rmse);
                }
                for d in hits.into_iter().flatten() {
                    warn(&mut p, &mut snap, &mut report, &d, &input, &flags);
                }
            }
            for (k, f) in snap.channels.iter_mut().enumerate() {
                *f = div.figures(k);
            }
            p.monitor.publish(&snap);
        }
    }
    snap.state = "finished";
    p.monitor.publish(&snap);
    report.inputs = snap.inputs;
    report.skipped = snap.skipped;
    report.evaluations = snap.evaluations;
    report.step_cost_us = snap.step_cost_us;
    report.max_rmse = CHANNELS.iter().zip(max_rmse).map(|((n, _), r)| (*n, r)).collect();
    report
}

fn push(records: &mut Option<RecordSink>, r: Record) {
    if let Some(s) = records.as_mut() {
        s.push(r);
    }
}

fn warn(
    p: &mut PendingShadow,
    snap: &mut ShadowSnapshot,
    report: &mut ShadowReport,
    d: &Divergence,
    input: &ShadowInput,
    flags: &ReactionFlags,
) {
    let name = CHANNELS[d.channel].0;
    let cycle = input.phase.map(|ph| ph.max(0.0).floor() as u32);
    let f = d.figures;
    tracing::warn!(
        channel = name,
        rig_time_s = d.t_us as f64 * 1e-6,
        cycle,
        measured = f.measured,
        predicted = f.predicted,
        diff = f.diff,
        rmse = f.rmse,
        bound_rmse = d.bound.rmse,
        bound_abs = d.bound.abs,
        reaction = p.section.reaction.name(),
        "shadow: the rig and the model part ways"
    );
    snap.warnings += 1;
    snap.first_warning.get_or_insert(FirstWarning {
        channel: d.channel,
        t_us: d.t_us,
        cycle,
    });
    report.warnings.push(WarningSummary {
        channel: name,
        rig_time_s: d.t_us as f64 * 1e-6,
        cycle,
        diff: f.diff,
        rmse: f.rmse,
    });
    push(
        &mut p.records,
        Record::Event(EventRecord {
            t_us: d.t_us,
            kind: EventKind::ShadowDivergence,
            state: input.state,
            value: d.channel as f64,
            bringup: None,
        }),
    );
    match p.section.reaction {
        Reaction::Warn => {}
        Reaction::Stop => (flags.stop)(),
        Reaction::Estop => flags.estop.store(true, Ordering::SeqCst),
    }
}

/// The predictions as `/shadow/*` records.
fn record(records: &mut Option<RecordSink>, pred: &Prediction, frame: u32) {
    let Some(s) = records.as_mut() else { return };
    let t_us = pred.t_us;
    let f32s = |a: [f64; 3]| a.map(|v| v as f32);
    let [ml_n, ap_n, si_n] = f32s(pred.pf_n);
    s.push(Record::Shadow(ShadowRecord::Pf(PfLoadSample {
        seq: frame,
        t_us,
        ml_n,
        ap_n,
        si_n,
    })));
    s.push(Record::Shadow(ShadowRecord::Vivo(VivoState {
        seq: frame,
        t_us,
        tibial_load: Wrench::from(pred.tibial_load.map(|v| v as f32)),
        kinematics: JointCoords::from(pred.stage.map(|v| v as f32)),
    })));
    let kin = |body, coords| ShadowKinematics {
        t_us,
        frame,
        body,
        relative_to: RigidBody::Femur.name(),
        coords,
    };
    s.push(Record::Shadow(ShadowRecord::TfKinematics(kin("tibia", pred.tf))));
    s.push(Record::Shadow(ShadowRecord::PfKinematics(kin("patella", pred.pf_kin))));
    let [m, l] = pred.lowest_mm;
    s.push(Record::Shadow(ShadowRecord::Lowest(ShadowLowest {
        t_us,
        frame,
        medial_mm: m,
        lateral_mm: l,
        axial_rotation_deg: axial_rotation_deg(&[m, l]),
    })));
}

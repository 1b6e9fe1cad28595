//! What the loop publishes for the API: a `Copy` snapshot written through a
//! triple buffer (wait-free for the loop, latest-wins for readers), plus the
//! facts fixed at start-up, and the JSON the status endpoint serves.

use crate::control::sequencer::RunState;
use crate::control::stats::TrackingStats;
use crate::rt::RtReport;
use crate::rt::histogram::LatencyHistogram;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

/// Largest decimation of the status stream (`GET /api/v1/stream?decimation=N`
/// sends every N-th snapshot); the route and the OpenAPI document both
/// state it.
pub const MAX_DECIMATION: u32 = 1000;

/// The loop's snapshot, written by the loop thread every `status_every`
/// ticks and at the end of the run; every field is as of that tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopStatus {
    /// Rig time (µs): ticks × period on either clock.
    pub rig_time_us: u64,
    /// Ticks run, skipped periods included.
    pub ticks: u64,
    /// The sequencer's state.
    pub state: RunState,
    /// The force the PID aims at this tick, ramps and profile applied (N).
    pub setpoint_n: f64,
    /// Measured quadriceps force (N).
    pub measured_n: f64,
    /// Actuator command (mm/s; 0 in the drive's torque modes).
    pub command_mm_s: f64,
    /// Motor torque command (N·m; the torque modes only).
    pub command_torque_nm: f64,
    /// Whether the drive was commanded enabled this tick.
    pub enabled: bool,
    /// The last setpoint `PUT /api/v1/setpoint` gave (N); the setpoint
    /// ramps toward it in manual mode.
    pub manual_target_n: f64,
    /// Flexion from the VIVO's stage kinematics (deg).
    pub flexion_deg: f64,
    /// Last VIVO step: cycle, step, steps per cycle.
    pub vivo_step: Option<(u32, u32, u32)>,
    /// VIVO phase (cycles since its program started), `None` before its
    /// first step.
    pub phase: Option<f64>,
    /// VIVO steps received.
    pub steps: u64,
    /// VIVO steps missing.
    pub missing_steps: u64,
    /// Times a VIVO step came later than `late_step_factor` step intervals
    /// (one per episode, not per tick).
    pub late_steps: u64,
    /// Triaxial P-F force [ml, ap, si] (N).
    pub pf_force_n: [f64; 3],
    /// VIVO tibial load cell [fx, fy, fz (N), mx, my, mz (N·m)], at the
    /// virtual knee centre.
    pub tibial_load: [f64; 6],
    /// Paced ticks that woke after their deadline had passed.
    pub overruns: u64,
    /// Wake-up latency histogram.
    pub latency: LatencyHistogram,
    /// Longest loop body seen (ns).
    pub max_busy_ns: u64,
    /// Tracking statistics of the phase-locked part.
    pub tracking: TrackingStats,
    /// Records queued for the recorder.
    pub records_pushed: u64,
    /// Records dropped (queue full).
    pub records_dropped: u64,
    /// Link statistics of a hardware backend.
    pub link: Option<crate::backend::LinkStats>,
    /// The supervisor's state and latched faults as of this tick.
    pub supervisor: crate::safety::SupervisorStatus,
}

/// Facts fixed when a run is prepared; `GET /api/v1/status` shows them
/// beside the loop's snapshot.
#[derive(Debug)]
pub struct StaticStatus {
    /// `sim` or `hardware` ([`crate::config::BackendKind::name`]).
    pub backend: &'static str,
    /// `profile` or `manual`.
    pub mode: &'static str,
    /// `paced` or `lockstep`.
    pub clock: &'static str,
    /// `[loop] period_us`, fixed for the run (µs).
    pub period_us: u32,
    /// `None` when the run records nothing.
    pub recording_path: Option<PathBuf>,
    /// The profile's `name`, as in the run id.
    pub profile: String,
    /// The config file as given on the command line.
    pub config_path: PathBuf,
    /// Tuning file whose gains are in force, if any.
    pub tuning_file: Option<PathBuf>,
    /// Where the gains came from: `config`, `tuning` or `tuning+hand`.
    pub gains_source: &'static str,
    /// What the loop thread got of its real-time requests (set by the loop).
    pub rt: Arc<OnceLock<RtReport>>,
    /// The hardware bring-up, step by step (empty for the simulated rig).
    pub bringup: Vec<crate::backend::bringup::BringUpStep>,
    /// The shadow model's monitor, on a shadowed run.
    pub shadow: Option<Arc<crate::shadow::ShadowMonitor>>,
}

/// The supervisor's part of the status.
pub fn supervisor_json(s: &crate::safety::SupervisorStatus) -> Value {
    use crate::safety::FaultCause;
    let secs = |t: Option<u64>| t.map(|t| t as f64 * 1e-6);
    json!({
        "state": s.state.name(),
        "cause": s.cause.map(|c| c.name()),
        "reaction": s.reaction.name(),
        "active": FaultCause::in_set(s.active).map(|c| c.name()).collect::<Vec<_>>(),
        "detected_at_s": secs(s.detected_at_us),
        "safe_at_s": secs(s.safe_at_us),
        "faults": s.faults,
        "resets": s.resets,
        "resets_refused": s.resets_refused,
        "last_refusal": s.last_refusal.map(|c| c.name()),
    })
}

/// The JSON of `GET /api/v1/status`.
pub fn status_json(s: &LoopStatus, info: &StaticStatus, recorder_written: u64, recorder_errors: u64) -> Value {
    let lat = s.latency.summary();
    let (cycle, step, steps_per_cycle) = match s.vivo_step {
        Some((c, st, n)) => (json!(c), json!(st), json!(n)),
        None => (Value::Null, Value::Null, Value::Null),
    };
    let rt = info.rt.get();
    json!({
        "state": s.state.name(),
        "backend": info.backend,
        "mode": info.mode,
        "clock": info.clock,
        "profile": info.profile,
        "gains": {
            "source": info.gains_source,
            "tuning_file": info.tuning_file.as_ref().map(|p| p.display().to_string()),
        },
        "rig_time_s": s.rig_time_us as f64 * 1e-6,
        "quad": {
            "setpoint_n": s.setpoint_n,
            "measured_n": s.measured_n,
            "command_mm_s": s.command_mm_s,
            "command_torque_nm": s.command_torque_nm,
            "enabled": s.enabled,
            "manual_target_n": s.manual_target_n,
        },
        "pf": { "ml_n": s.pf_force_n[0], "ap_n": s.pf_force_n[1], "si_n": s.pf_force_n[2] },
        "tibial_load": {
            "fx_n": s.tibial_load[0], "fy_n": s.tibial_load[1], "fz_n": s.tibial_load[2],
            "mx_nm": s.tibial_load[3], "my_nm": s.tibial_load[4], "mz_nm": s.tibial_load[5],
        },
        "vivo": {
            "flexion_deg": s.flexion_deg,
            "cycle": cycle,
            "step": step,
            "steps_per_cycle": steps_per_cycle,
            "phase": s.phase,
            "steps": s.steps,
            "missing_steps": s.missing_steps,
            "late_steps": s.late_steps,
        },
        "loop": {
            "period_us": info.period_us,
            "ticks": s.ticks,
            "overruns": s.overruns,
            "latency_us": lat,
            "max_busy_us": s.max_busy_ns as f64 / 1000.0,
            "realtime": rt,
            "realtime_refused": rt.map(|r| r.any_refused()),
        },
        "tracking": {
            "rmse_n": s.tracking.rmse_n(),
            "max_abs_error_n": s.tracking.max_abs_error_n,
            "samples": s.tracking.samples,
        },
        "link": s.link,
        "clocks": s.link.map(|l| l.clocks),
        "bringup": info.bringup.iter().enumerate().map(|(k, b)| json!({
            "step": k,
            "action": b.action.name(),
            "index": b.index,
            "sub": b.sub,
            "value": b.value,
            "what": b.what,
        })).collect::<Vec<_>>(),
        "supervisor": supervisor_json(&s.supervisor),
        "recording": {
            "path": info.recording_path.as_ref().map(|p| p.display().to_string()),
            "queued": s.records_pushed,
            "dropped": s.records_dropped,
            "written": recorder_written,
            "errors": recorder_errors,
        },
        "shadow": info.shadow.as_ref().map(|m| m.json()),
    })
}

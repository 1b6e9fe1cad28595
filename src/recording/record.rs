//! What the loop hands the recorder: one `Copy` record per sample, control
//! tick, event or timing report, with the topic and JSON schema of each.
//! Records carry no heap data, so pushing one never allocates.

use crate::backend::{RigEvent, Truth};
use crate::control::sequencer::RunState;
use crate::safety::{SupervisorRecord, SupervisorState};
use serde::Serialize;

/// One control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ControlRecord {
    /// Rig time (µs).
    pub t_us: u64,
    /// Tick number.
    pub tick: u64,
    /// Run state.
    pub state: RunState,
    /// VIVO phase the setpoint was taken at (cycles), when phase-locked.
    pub phase: Option<f64>,
    /// Setpoint (N).
    pub setpoint_n: f64,
    /// Setpoint rate (N/s).
    pub setpoint_rate_n_s: f64,
    /// Measured quadriceps force (N).
    pub measured_n: f64,
    /// Setpoint minus measured (N), also while the slack floor holds the
    /// carriage (when the PID is not run).
    pub error_n: f64,
    /// Actuator velocity command (mm/s; 0 in the drive's torque modes).
    pub command_mm_s: f64,
    /// Motor torque command (N·m; the torque modes only, else 0).
    pub command_torque_nm: f64,
    /// PID proportional term (mm/s; N of force command in the torque modes).
    pub p: f64,
    /// PID integral term (mm/s; N in the torque modes).
    pub i: f64,
    /// PID derivative term (mm/s; N in the torque modes).
    pub d: f64,
    /// Feed-forward terms (mm/s; N in the torque modes).
    pub ff: f64,
    /// Output limited, integrator held.
    pub saturated: bool,
    /// Actuator enabled.
    pub enabled: bool,
    /// The slack floor holds the carriage: enabled, but the setpoint is
    /// below [`crate::run::runner::SLACK_FLOOR_N`], so the PID is reset and
    /// the command is zero.
    pub slack_hold: bool,
}

/// Kinds of loop event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The loop started.
    LoopStarted,
    /// The run state changed (to `state`).
    StateChanged,
    /// The VIVO's first step arrived.
    VivoStarted,
    /// VIVO steps went missing (`value` = how many).
    StepsMissing,
    /// No VIVO step for longer than the late limit.
    StepLate,
    /// A VIVO step out of time order.
    StepOutOfOrder,
    /// The VIVO announced the end of its program.
    VivoFinished,
    /// A stop was requested (signal or API).
    StopRequested,
    /// The e-stop was pressed (API).
    EStop,
    /// A manual setpoint was accepted (`value` = N).
    ManualSetpoint,
    /// The backend failed; the run stopped.
    BackendError,
    /// A device reported a fault (`value` = code).
    DeviceFault,
    /// The loop missed deadlines (`value` = periods missed).
    Overrun,
    /// The loop stopped.
    LoopStopped,
    /// A fault was injected into the simulated rig (`value` = start, s).
    FaultInjected,
    /// One step of the hardware bring-up, before the loop started (`value`
    /// = the step's number, see `bringup`).
    BringUp,
    /// The quadriceps cell was tared (`value` = its reading before, N).
    QuadTare,
    /// A tare was refused: the drive is enabled, or the backend cannot
    /// (`value` = 1 drive enabled, 2 backend).
    QuadTareRefused,
    /// A fault reset was refused (`value` = the persisting cause's code).
    ResetRefused,
    /// The shadow model and the rig parted ways on a channel (`value` =
    /// the channel's index in `shadow::divergence::CHANNELS`).
    ShadowDivergence,
    /// The shadow model fell behind and skipped ticks (`value` = how many).
    ShadowBehind,
}

impl EventKind {
    /// Whether this event deserves a warning in the log.
    pub fn is_warning(self) -> bool {
        matches!(
            self,
            EventKind::StepsMissing
                | EventKind::StepLate
                | EventKind::StepOutOfOrder
                | EventKind::BackendError
                | EventKind::DeviceFault
                | EventKind::Overrun
                | EventKind::EStop
                | EventKind::QuadTareRefused
                | EventKind::ResetRefused
                | EventKind::ShadowDivergence
                | EventKind::ShadowBehind
        )
    }
}

/// A loop event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventRecord {
    /// Rig time (µs).
    pub t_us: u64,
    /// What happened.
    pub kind: EventKind,
    /// The run state after it.
    pub state: RunState,
    /// A number qualifying it (see [`EventKind`]).
    pub value: f64,
    /// The step, for a `bring_up` event.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bringup: Option<BringUpDetail>,
}

/// One hardware bring-up step in `/events` (no text: records carry no heap
/// data; the readable transcript is the `hardware_bringup` metadata and
/// `bringup` in `GET /api/v1/status`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BringUpDetail {
    /// Step number, from 0.
    pub step: u32,
    /// What kind of step.
    pub action: crate::backend::bringup::BringUpAction,
    /// Object index (SDO steps), else 0.
    pub index: u16,
    /// Object sub-index (SDO steps), else 0.
    pub sub: u8,
    /// The number the step carries (data, NMT code, statusword, controlword, bit/s).
    pub value: i64,
}

impl BringUpDetail {
    /// The `/events` record of step `k`.
    pub fn event(k: usize, s: &crate::backend::bringup::BringUpStep) -> EventRecord {
        EventRecord {
            t_us: 0,
            kind: EventKind::BringUp,
            state: RunState::default(),
            value: k as f64,
            bringup: Some(BringUpDetail {
                step: k as u32,
                action: s.action,
                index: s.index,
                sub: s.sub,
                value: s.value,
            }),
        }
    }
}

/// Loop timing over a window of ticks (paced clock only: wall-clock figures
/// would break lockstep determinism).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct TimingRecord {
    /// Rig time (µs).
    pub t_us: u64,
    /// Loop period (µs).
    pub period_us: u32,
    /// Ticks so far.
    pub ticks: u64,
    /// Overruns so far.
    pub overruns: u64,
    /// Largest wake-up latency in the window (µs).
    pub max_latency_us: f64,
    /// Mean wake-up latency in the window (µs).
    pub mean_latency_us: f64,
    /// Longest loop body in the window (µs).
    pub max_busy_us: f64,
}

/// One record for the recorder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// A device message and its aligned time: the loop time (µs) the
    /// device's own stamp (`t_us` in the payload, the device's clock)
    /// corresponds to, through the loop's estimate of that device's clock
    /// (`rt::clocksync`; the identity on a simulated rig). The recorder
    /// writes the aligned time as the message's MCAP log time, so every
    /// channel's log times are on one clock; the payload keeps the stamp.
    Rig(RigEvent, u64),
    /// A control tick.
    Control(ControlRecord),
    /// A loop event.
    Event(EventRecord),
    /// Loop timing.
    Timing(TimingRecord),
    /// Model-only truths (simulated backend).
    Truth(Truth),
    /// A supervisor state transition.
    Supervisor(SupervisorRecord),
    /// A prediction of the shadow knee model (`/shadow/*`).
    Shadow(ShadowRecord),
    /// The device clocks' estimates (`/clock/sync`, once a second of rig
    /// time, on a backend with device links).
    ClockSync(ClockSyncRecord),
}

/// `kneerig.ClockSync`: each serial device's clock against the loop's, as
/// the status shows it (`rt::clocksync`): a reader lines up a device's
/// stamps with loop time by `loop = device − offset_us` near `t_us`
/// (drift and uncertainty say how far that holds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClockSyncRecord {
    /// Loop time of the estimate (µs).
    pub t_us: u64,
    /// DAQ board (quadriceps, P-F, VIVO steps and state).
    pub daq: crate::backend::link::LinkClock,
    /// Tracker bridge.
    pub tracker: crate::backend::link::LinkClock,
}

/// `kneerig.JointKinematics` of the shadow model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShadowKinematics {
    /// Rig time (µs).
    pub t_us: u64,
    /// Evaluation number of the shadow.
    pub frame: u32,
    /// `tibia` or `patella`.
    pub body: &'static str,
    /// `femur`.
    pub relative_to: &'static str,
    /// Grood–Suntay coordinates.
    pub coords: firmware_protocol::JointCoords,
}

/// `kneerig.LowestPoints` of the shadow model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShadowLowest {
    /// Rig time (µs).
    pub t_us: u64,
    /// Evaluation number of the shadow.
    pub frame: u32,
    /// Medial condyle's lowest point, tibial frame (mm).
    pub medial_mm: [f64; 3],
    /// Lateral condyle's lowest point, tibial frame (mm).
    pub lateral_mm: [f64; 3],
    /// Axial rotation from the two points (degrees, + tibia external).
    pub axial_rotation_deg: f64,
}

/// What the shadow model predicts, each in the schema of the measured
/// channel it shadows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShadowRecord {
    /// `/shadow/pf/load`.
    Pf(firmware_protocol::PfLoadSample),
    /// `/shadow/vivo/state`: the tibial load cell and stage kinematics.
    Vivo(firmware_protocol::VivoState),
    /// `/shadow/kinematics/tibiofemoral`.
    TfKinematics(ShadowKinematics),
    /// `/shadow/kinematics/patellofemoral`.
    PfKinematics(ShadowKinematics),
    /// `/shadow/kinematics/lowest_points`.
    Lowest(ShadowLowest),
}

/// Names of the supervisor's states, in schema order.
pub const SUPERVISOR_STATES: [&str; 6] = [
    SupervisorState::Idle.name_const(),
    SupervisorState::Armed.name_const(),
    SupervisorState::Running.name_const(),
    SupervisorState::Holding.name_const(),
    SupervisorState::Faulted.name_const(),
    SupervisorState::Estopped.name_const(),
];

/// Every channel of a recording: topic and JSON schema name.
pub const CHANNELS: &[(&str, &str)] = &[
    ("/quad/load", "kneerig.QuadLoadSample"),
    ("/pf/load", "kneerig.PfLoadSample"),
    ("/vivo/step", "kneerig.VivoStep"),
    ("/vivo/state", "kneerig.VivoState"),
    ("/tracker/femur", "kneerig.TrackerFrame"),
    ("/tracker/tibia", "kneerig.TrackerFrame"),
    ("/tracker/patella", "kneerig.TrackerFrame"),
    ("/drive/feedback", "kneerig.DriveFeedback"),
    ("/drive/fault", "kneerig.DeviceFault"),
    ("/control", "kneerig.Control"),
    ("/events", "kneerig.Event"),
    ("/loop/timing", "kneerig.LoopTiming"),
    ("/sim/truth", "kneerig.SimTruth"),
    // Derived by the recorder from the records above.
    ("/tf", "foxglove.FrameTransform"),
    ("/log", "foxglove.Log"),
    ("/kinematics/tibiofemoral", "kneerig.JointKinematics"),
    ("/kinematics/patellofemoral", "kneerig.JointKinematics"),
    ("/kinematics/lowest_points", "kneerig.LowestPoints"),
    // Supervisor state transitions, with their causes.
    ("/supervisor", "kneerig.SupervisorTransition"),
    // The shadow knee model's predictions (`[shadow]`, docs/shadow.md).
    ("/shadow/pf/load", "kneerig.PfLoadSample"),
    ("/shadow/vivo/state", "kneerig.VivoState"),
    ("/shadow/kinematics/tibiofemoral", "kneerig.JointKinematics"),
    ("/shadow/kinematics/patellofemoral", "kneerig.JointKinematics"),
    ("/shadow/kinematics/lowest_points", "kneerig.LowestPoints"),
    // The device clocks' estimates (hardware backend; docs/hardware.md).
    ("/clock/sync", "kneerig.ClockSync"),
];

/// Index of `/tf` in [`CHANNELS`].
pub const CH_TF: usize = 13;
/// Index of `/log`.
pub const CH_LOG: usize = 14;
/// Index of `/kinematics/tibiofemoral`.
pub const CH_TF_KIN: usize = 15;
/// Index of `/kinematics/patellofemoral`.
pub const CH_PF_KIN: usize = 16;
/// Index of `/kinematics/lowest_points`.
pub const CH_LOWEST: usize = 17;
/// Index of `/supervisor`.
pub const CH_SUPERVISOR: usize = 18;
/// Index of `/shadow/pf/load`; the shadow's other channels follow in
/// [`ShadowRecord`]'s order.
pub const CH_SHADOW: usize = 19;
/// Index of `/clock/sync`.
pub const CH_CLOCK_SYNC: usize = 24;

impl Record {
    /// Index into [`CHANNELS`] and the record's rig time (µs, loop clock:
    /// a device message's aligned time).
    pub fn channel(&self) -> (usize, u64) {
        match self {
            Record::Rig(e, aligned_us) => match e {
                RigEvent::Quad(_) => (0, *aligned_us),
                RigEvent::Pf(_) => (1, *aligned_us),
                RigEvent::Step(_) => (2, *aligned_us),
                RigEvent::Vivo(_) => (3, *aligned_us),
                RigEvent::Tracker(f) => (4 + f.body.index(), *aligned_us),
                RigEvent::Drive(_) => (7, *aligned_us),
                RigEvent::Fault(_) => (8, *aligned_us),
            },
            Record::Control(c) => (9, c.t_us),
            Record::Event(e) => (10, e.t_us),
            Record::Timing(t) => (11, t.t_us),
            Record::Truth(t) => (12, t.t_us),
            Record::Supervisor(s) => (CH_SUPERVISOR, s.t_us),
            Record::Shadow(s) => match s {
                ShadowRecord::Pf(p) => (CH_SHADOW, p.t_us),
                ShadowRecord::Vivo(v) => (CH_SHADOW + 1, v.t_us),
                ShadowRecord::TfKinematics(k) => (CH_SHADOW + 2, k.t_us),
                ShadowRecord::PfKinematics(k) => (CH_SHADOW + 3, k.t_us),
                ShadowRecord::Lowest(l) => (CH_SHADOW + 4, l.t_us),
            },
            Record::ClockSync(c) => (CH_CLOCK_SYNC, c.t_us),
        }
    }

    /// Serialise the payload as JSON into `buf` (cleared first).
    pub fn write_json(&self, buf: &mut Vec<u8>) -> serde_json::Result<()> {
        buf.clear();
        match self {
            Record::Rig(e, _) => match e {
                RigEvent::Quad(s) => serde_json::to_writer(buf, s),
                RigEvent::Pf(s) => serde_json::to_writer(buf, s),
                RigEvent::Step(s) => serde_json::to_writer(buf, s),
                RigEvent::Vivo(s) => serde_json::to_writer(buf, s),
                RigEvent::Tracker(f) => serde_json::to_writer(buf, f),
                RigEvent::Drive(s) => serde_json::to_writer(buf, s),
                RigEvent::Fault(f) => serde_json::to_writer(buf, f),
            },
            Record::Control(c) => serde_json::to_writer(buf, c),
            Record::Event(e) => serde_json::to_writer(buf, e),
            Record::Timing(t) => serde_json::to_writer(buf, t),
            Record::Truth(t) => serde_json::to_writer(buf, t),
            Record::Supervisor(s) => serde_json::to_writer(buf, s),
            Record::Shadow(s) => match s {
                ShadowRecord::Pf(p) => serde_json::to_writer(buf, p),
                ShadowRecord::Vivo(v) => serde_json::to_writer(buf, v),
                ShadowRecord::TfKinematics(k) | ShadowRecord::PfKinematics(k) => serde_json::to_writer(buf, k),
                ShadowRecord::Lowest(l) => serde_json::to_writer(buf, l),
            },
            Record::ClockSync(c) => serde_json::to_writer(buf, c),
        }
    }
}

/// JSON Schema of a channel's messages, by schema name.
pub fn json_schema(name: &str) -> serde_json::Value {
    use serde_json::json;
    let num = json!({"type": "number"});
    let int = json!({"type": "integer"});
    let obj = |props: &[(&str, serde_json::Value)]| {
        let mut m = serde_json::Map::new();
        for (k, v) in props {
            m.insert(k.to_string(), v.clone());
        }
        json!({"type": "object", "properties": m, "required": props.iter().map(|p| p.0).collect::<Vec<_>>()})
    };
    let wrench = obj(&[
        ("fx_n", num.clone()),
        ("fy_n", num.clone()),
        ("fz_n", num.clone()),
        ("mx_nm", num.clone()),
        ("my_nm", num.clone()),
        ("mz_nm", num.clone()),
    ]);
    let coords = obj(&[
        ("flexion_deg", num.clone()),
        ("varus_deg", num.clone()),
        ("internal_deg", num.clone()),
        ("ml_mm", num.clone()),
        ("ap_mm", num.clone()),
        ("si_mm", num.clone()),
    ]);
    let body = json!({"type": "string", "enum": ["femur", "tibia", "patella"]});
    let state = json!({"type": "string", "enum": RunState::ALL.map(|s| s.name())});
    let sup_state = json!({"type": "string", "enum": SUPERVISOR_STATES});
    let mut schema = match name {
        "kneerig.QuadLoadSample" => obj(&[("seq", int.clone()), ("t_us", int.clone()), ("force_n", num.clone())]),
        "kneerig.PfLoadSample" => obj(&[
            ("seq", int.clone()),
            ("t_us", int.clone()),
            ("ml_n", num.clone()),
            ("ap_n", num.clone()),
            ("si_n", num.clone()),
        ]),
        "kneerig.VivoStep" => obj(&[
            ("t_us", int.clone()),
            ("cycle", int.clone()),
            ("step", int.clone()),
            ("steps_per_cycle", int.clone()),
            ("flexion_cmd_deg", num.clone()),
        ]),
        "kneerig.VivoState" => obj(&[
            ("seq", int.clone()),
            ("t_us", int.clone()),
            ("tibial_load", wrench),
            ("kinematics", coords),
        ]),
        "kneerig.TrackerFrame" => obj(&[
            ("frame", int.clone()),
            ("t_us", int.clone()),
            ("body", body),
            ("visible", json!({"type": "boolean"})),
            (
                "pose",
                obj(&[
                    (
                        "q_wxyz",
                        json!({"type": "array", "items": num, "minItems": 4, "maxItems": 4}),
                    ),
                    (
                        "t_mm",
                        json!({"type": "array", "items": num, "minItems": 3, "maxItems": 3}),
                    ),
                ]),
            ),
            ("rms_mm", num.clone()),
        ]),
        "kneerig.DriveFeedback" => obj(&[
            ("t_us", int.clone()),
            ("position_mm", num.clone()),
            ("velocity_mm_s", num.clone()),
            ("torque_nm", num.clone()),
            ("statusword", int.clone()),
        ]),
        "kneerig.DeviceFault" => obj(&[
            ("t_us", int.clone()),
            ("source", json!({"type": "string"})),
            ("code", int.clone()),
            ("register", int.clone()),
        ]),
        "kneerig.Control" => obj(&[
            ("t_us", int.clone()),
            ("tick", int.clone()),
            ("state", state),
            ("phase", json!({"type": ["number", "null"]})),
            ("setpoint_n", num.clone()),
            ("setpoint_rate_n_s", num.clone()),
            ("measured_n", num.clone()),
            ("error_n", num.clone()),
            ("command_mm_s", num.clone()),
            ("command_torque_nm", num.clone()),
            ("p", num.clone()),
            ("i", num.clone()),
            ("d", num.clone()),
            ("ff", num.clone()),
            ("saturated", json!({"type": "boolean"})),
            ("enabled", json!({"type": "boolean"})),
            ("slack_hold", json!({"type": "boolean"})),
        ]),
        "kneerig.Event" => {
            let mut e = obj(&[
                ("t_us", int.clone()),
                ("kind", json!({"type": "string"})),
                ("state", state),
                ("value", num.clone()),
                (
                    "bringup",
                    json!({"type": "object", "properties": {
                        "step": {"type": "integer"},
                        "action": {"type": "string"},
                        "index": {"type": "integer"},
                        "sub": {"type": "integer"},
                        "value": {"type": "integer"},
                    }}),
                ),
            ]);
            // `bringup` only on bring-up events.
            e["required"] = json!(["t_us", "kind", "state", "value"]);
            e
        }
        "kneerig.SupervisorTransition" => obj(&[
            ("t_us", int.clone()),
            ("from", sup_state.clone()),
            ("to", sup_state),
            (
                "cause",
                json!({"type": "string", "description": "a fault cause (see docs/faults.md) or run_started, vivo_started, stopping, run_ended, stopped, hold_complete, reset, reset_refused"}),
            ),
            (
                "reaction",
                json!({"type": "string", "enum": ["none", "ramp_down", "disable"]}),
            ),
            ("value", json!({"type": ["number", "null"]})),
        ]),
        "kneerig.ClockSync" => {
            let link = obj(&[
                ("locked", json!({"type": "boolean"})),
                ("offset_us", num.clone()),
                ("drift_ppm", num.clone()),
                ("jitter_us", num.clone()),
                ("uncertainty_us", num.clone()),
                ("samples", int.clone()),
                ("steps", int.clone()),
                ("out_of_bounds", json!({"type": "boolean"})),
            ]);
            obj(&[("t_us", int.clone()), ("daq", link.clone()), ("tracker", link)])
        }
        "kneerig.LoopTiming" => obj(&[
            ("t_us", int.clone()),
            ("period_us", int.clone()),
            ("ticks", int.clone()),
            ("overruns", int.clone()),
            ("max_latency_us", num.clone()),
            ("mean_latency_us", num.clone()),
            ("max_busy_us", num.clone()),
        ]),
        "kneerig.SimTruth" => obj(&[
            ("t_us", int.clone()),
            ("quad_tension_n", num.clone()),
            ("chain_stretch_mm", num.clone()),
            ("pf_force_n", json!({"type": "array", "items": num})),
            ("patellar_tendon_n", num.clone()),
            ("quad_path_mm", num.clone()),
            ("wrap_force_n", num.clone()),
            ("tf_contact_n", json!({"type": "array", "items": num})),
            ("flexion_deg", num.clone()),
            ("carriage_mm", num.clone()),
            ("tf_compression_n", json!({"type": ["number", "null"]})),
        ]),
        "foxglove.FrameTransform" => {
            let time = obj(&[("sec", int.clone()), ("nsec", int.clone())]);
            obj(&[
                ("timestamp", time),
                ("parent_frame_id", json!({"type": "string"})),
                ("child_frame_id", json!({"type": "string"})),
                (
                    "translation",
                    obj(&[("x", num.clone()), ("y", num.clone()), ("z", num.clone())]),
                ),
                (
                    "rotation",
                    obj(&[
                        ("x", num.clone()),
                        ("y", num.clone()),
                        ("z", num.clone()),
                        ("w", num.clone()),
                    ]),
                ),
            ])
        }
        "foxglove.Log" => {
            let time = obj(&[("sec", int.clone()), ("nsec", int.clone())]);
            obj(&[
                ("timestamp", time),
                ("level", json!({"type": "integer", "enum": [0, 1, 2, 3, 4, 5]})),
                ("message", json!({"type": "string"})),
                ("name", json!({"type": "string"})),
                ("file", json!({"type": "string"})),
                ("line", int.clone()),
            ])
        }
        "kneerig.JointKinematics" => obj(&[
            ("t_us", int.clone()),
            ("frame", int.clone()),
            ("body", json!({"type": "string"})),
            ("relative_to", json!({"type": "string"})),
            ("coords", coords),
        ]),
        "kneerig.LowestPoints" => obj(&[
            ("t_us", int.clone()),
            ("frame", int.clone()),
            (
                "medial_mm",
                json!({"type": "array", "items": num, "minItems": 3, "maxItems": 3}),
            ),
            (
                "lateral_mm",
                json!({"type": "array", "items": num, "minItems": 3, "maxItems": 3}),
            ),
            ("axial_rotation_deg", num.clone()),
        ]),
        _ => json!({"type": "object"}),
    };
    schema["title"] = json!(name);
    schema["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    schema
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_protocol::{QuadLoadSample, RigidBody, TrackerFrame};

    #[test]
    fn every_channel_has_a_specific_schema_listing_its_fields() {
        for (_, schema) in CHANNELS {
            let s = json_schema(schema);
            assert!(s["properties"].is_object(), "{schema} has no properties");
        }
    }

    #[test]
    fn payloads_carry_the_schema_fields() {
        let recs = [
            Record::Rig(
                RigEvent::Quad(QuadLoadSample {
                    seq: 1,
                    t_us: 5,
                    force_n: 2.5,
                }),
                5,
            ),
            Record::Rig(
                RigEvent::Tracker(TrackerFrame {
                    body: RigidBody::Patella,
                    ..Default::default()
                }),
                0,
            ),
            Record::Control(ControlRecord::default()),
        ];
        let mut buf = Vec::new();
        for r in recs {
            let (ch, _) = r.channel();
            r.write_json(&mut buf).unwrap();
            let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
            let schema = json_schema(CHANNELS[ch].1);
            for req in schema["required"].as_array().unwrap() {
                assert!(v.get(req.as_str().unwrap()).is_some(), "{} lacks {req}", CHANNELS[ch].0);
            }
        }
        assert_eq!(recs[1].channel().0, 6);
    }
}

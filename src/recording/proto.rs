//! The protobuf encoding of the high-rate channels: which schemas have one
//! (`proto/kneerig/recording.proto`, Foxglove's `foxglove.FrameTransform`),
//! the descriptor set each protobuf schema record carries, and the encoders
//! that write a record straight into the recorder's reused buffer.
//!
//! The encoding is chosen per schema, not per topic: every channel of a
//! schema listed in [`PROTOBUF_SCHEMAS`] is written as protobuf when the
//! recording asks for it, whichever producer feeds it.

use super::pb;
use crate::backend::{RigEvent, Truth};
use crate::recording::record::{ControlRecord, Record, ShadowRecord};
use firmware_protocol::{JointCoords, TrackerFrame, Wrench};

/// The `FileDescriptorSet` of `proto/` (every file, imports included),
/// compiled by `build.rs` with `protox`: the schema data of every protobuf
/// channel.
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/recording.fds"));

/// Schemas with a protobuf form; the others (low-rate channels) stay JSON.
pub const PROTOBUF_SCHEMAS: &[&str] = &[
    "kneerig.QuadLoadSample",
    "kneerig.PfLoadSample",
    "kneerig.VivoStep",
    "kneerig.VivoState",
    "kneerig.TrackerFrame",
    "kneerig.DriveFeedback",
    "kneerig.Control",
    "kneerig.SimTruth",
    "foxglove.FrameTransform",
    "kneerig.JointKinematics",
    "kneerig.LowestPoints",
];

/// How a recording's messages are encoded (`recording.encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoding {
    /// Protobuf for every schema in [`PROTOBUF_SCHEMAS`], JSON for the rest.
    #[default]
    Protobuf,
    /// JSON (with JSON Schemas) for every channel.
    Json,
}

impl Encoding {
    /// Whether channels of `schema` are written as protobuf.
    pub fn protobuf_for(self, schema: &str) -> bool {
        self == Encoding::Protobuf && PROTOBUF_SCHEMAS.contains(&schema)
    }
}

fn wrench(b: &mut Vec<u8>, w: &Wrench) {
    pb::float(b, 1, w.fx_n);
    pb::float(b, 2, w.fy_n);
    pb::float(b, 3, w.fz_n);
    pb::float(b, 4, w.mx_nm);
    pb::float(b, 5, w.my_nm);
    pb::float(b, 6, w.mz_nm);
}

/// `kneerig.JointCoords`.
pub fn joint_coords(b: &mut Vec<u8>, c: &JointCoords) {
    pb::float(b, 1, c.flexion_deg);
    pb::float(b, 2, c.varus_deg);
    pb::float(b, 3, c.internal_deg);
    pb::float(b, 4, c.ml_mm);
    pb::float(b, 5, c.ap_mm);
    pb::float(b, 6, c.si_mm);
}

fn tracker(b: &mut Vec<u8>, f: &TrackerFrame) {
    pb::uint(b, 1, u64::from(f.frame));
    pb::uint(b, 2, f.t_us);
    pb::uint(b, 3, f.body.index() as u64);
    pb::boolean(b, 4, f.visible);
    pb::message(b, 5, |b| {
        pb::floats(b, 1, &f.pose.q_wxyz);
        pb::floats(b, 2, &f.pose.t_mm);
    });
    pb::float(b, 6, f.rms_mm);
}

fn control(b: &mut Vec<u8>, c: &ControlRecord) {
    pb::uint(b, 1, c.t_us);
    pb::uint(b, 2, c.tick);
    // `Control.State` lists the states in `RunState` order.
    pb::uint(b, 3, c.state as u64);
    pb::optional_double(b, 4, c.phase);
    pb::float(b, 5, c.setpoint_n as f32);
    pb::float(b, 6, c.setpoint_rate_n_s as f32);
    pb::float(b, 7, c.measured_n as f32);
    pb::float(b, 8, c.error_n as f32);
    pb::float(b, 9, c.command_mm_s as f32);
    pb::float(b, 10, c.command_torque_nm as f32);
    pb::float(b, 11, c.p as f32);
    pb::float(b, 12, c.i as f32);
    pb::float(b, 13, c.d as f32);
    pb::float(b, 14, c.ff as f32);
    pb::boolean(b, 15, c.saturated);
    pb::boolean(b, 16, c.enabled);
    pb::boolean(b, 17, c.slack_hold);
}

fn truth(b: &mut Vec<u8>, t: &Truth) {
    pb::uint(b, 1, t.t_us);
    pb::float(b, 2, t.quad_tension_n as f32);
    pb::float(b, 3, t.chain_stretch_mm as f32);
    pb::floats(b, 4, &t.pf_force_n.map(|v| v as f32));
    pb::float(b, 5, t.patellar_tendon_n as f32);
    pb::float(b, 6, t.quad_path_mm as f32);
    pb::float(b, 7, t.wrap_force_n as f32);
    pb::floats(b, 8, &t.tf_contact_n.map(|v| v as f32));
    pb::float(b, 9, t.flexion_deg as f32);
    pb::float(b, 10, t.carriage_mm as f32);
    pb::optional_float(b, 11, t.tf_compression_n.map(|v| v as f32));
}

/// `kneerig.PfLoadSample`.
fn pf_load(b: &mut Vec<u8>, s: &firmware_protocol::PfLoadSample) {
    pb::uint(b, 1, u64::from(s.seq));
    pb::uint(b, 2, s.t_us);
    pb::float(b, 3, s.ml_n);
    pb::float(b, 4, s.ap_n);
    pb::float(b, 5, s.si_n);
}

/// `kneerig.VivoState`.
fn vivo_state(b: &mut Vec<u8>, s: &firmware_protocol::VivoState) {
    pb::uint(b, 1, u64::from(s.seq));
    pb::uint(b, 2, s.t_us);
    pb::message(b, 3, |b| wrench(b, &s.tibial_load));
    pb::message(b, 4, |b| joint_coords(b, &s.kinematics));
}

/// Encode `r` as protobuf into `buf` (cleared first); `false`, with `buf`
/// empty, for a record whose schema has no protobuf form.
pub fn encode_record(r: &Record, buf: &mut Vec<u8>) -> bool {
    buf.clear();
    let b = buf;
    match r {
        Record::Rig(e, _) => match e {
            RigEvent::Quad(s) => {
                pb::uint(b, 1, u64::from(s.seq));
                pb::uint(b, 2, s.t_us);
                pb::float(b, 3, s.force_n);
            }
            RigEvent::Pf(s) => pf_load(b, s),
            RigEvent::Step(s) => {
                pb::uint(b, 1, s.t_us);
                pb::uint(b, 2, u64::from(s.cycle));
                pb::uint(b, 3, u64::from(s.step));
                pb::uint(b, 4, u64::from(s.steps_per_cycle));
                pb::float(b, 5, s.flexion_cmd_deg);
            }
            RigEvent::Vivo(s) => vivo_state(b, s),
            RigEvent::Tracker(f) => tracker(b, f),
            RigEvent::Drive(s) => {
                pb::uint(b, 1, s.t_us);
                pb::float(b, 2, s.position_mm);
                pb::float(b, 3, s.velocity_mm_s);
                pb::float(b, 4, s.torque_nm);
                pb::uint(b, 5, u64::from(s.statusword));
            }
            RigEvent::Fault(_) => return false,
        },
        Record::Control(c) => control(b, c),
        Record::Truth(t) => truth(b, t),
        // The shadow's predictions, in the schemas of the channels they
        // shadow.
        Record::Shadow(s) => match s {
            ShadowRecord::Pf(p) => pf_load(b, p),
            ShadowRecord::Vivo(v) => vivo_state(b, v),
            ShadowRecord::TfKinematics(k) | ShadowRecord::PfKinematics(k) => {
                joint_kinematics(b, k.t_us, k.frame, k.body, k.relative_to, &k.coords)
            }
            ShadowRecord::Lowest(l) => {
                lowest_points(b, l.t_us, l.frame, &l.medial_mm, &l.lateral_mm, l.axial_rotation_deg)
            }
        },
        Record::Event(_) | Record::Timing(_) | Record::Supervisor(_) | Record::ClockSync(_) => return false,
    }
    true
}

/// `foxglove.FrameTransform` (translation m, rotation x-y-z-w) stamped at
/// `t_us`.
pub fn frame_transform(b: &mut Vec<u8>, t_us: u64, parent: &str, child: &str, t_m: [f64; 3], q_xyzw: [f64; 4]) {
    b.clear();
    pb::message(b, 1, |b| {
        pb::int(b, 1, (t_us / 1_000_000) as i64);
        pb::int(b, 2, ((t_us % 1_000_000) * 1000) as i64);
    });
    pb::string(b, 2, parent);
    pb::string(b, 3, child);
    pb::message(b, 4, |b| {
        pb::double(b, 1, t_m[0]);
        pb::double(b, 2, t_m[1]);
        pb::double(b, 3, t_m[2]);
    });
    pb::message(b, 5, |b| {
        pb::double(b, 1, q_xyzw[0]);
        pb::double(b, 2, q_xyzw[1]);
        pb::double(b, 3, q_xyzw[2]);
        pb::double(b, 4, q_xyzw[3]);
    });
}

/// `kneerig.JointKinematics`.
pub fn joint_kinematics(b: &mut Vec<u8>, t_us: u64, frame: u32, body: &str, relative_to: &str, c: &JointCoords) {
    b.clear();
    pb::uint(b, 1, t_us);
    pb::uint(b, 2, u64::from(frame));
    pb::string(b, 3, body);
    pb::string(b, 4, relative_to);
    pb::message(b, 5, |b| joint_coords(b, c));
}

/// `kneerig.LowestPoints`.
pub fn lowest_points(b: &mut Vec<u8>, t_us: u64, frame: u32, medial: &[f64; 3], lateral: &[f64; 3], axial_deg: f64) {
    b.clear();
    pb::uint(b, 1, t_us);
    pb::uint(b, 2, u64::from(frame));
    pb::floats(b, 3, &medial.map(|v| v as f32));
    pb::floats(b, 4, &lateral.map(|v| v as f32));
    pb::float(b, 5, axial_deg as f32);
}

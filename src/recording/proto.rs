//! The protobuf encoding of the high-rate channels: which schemas have one
//! (`proto/kneerig/recording.proto`, Foxglove's `foxglove.FrameTransform`),
//! the descriptor set each protobuf schema record carries, and the encoders
//! that write a record straight into the recorder's reused buffer.
//!
//! The encoding is chosen per schema, not per topic: every channel of a
//! schema listed in [`PROTOBUF_SCHEMAS`] is written as protobuf when the
//! recording asks for it, whichever producer feeds it.

use super::pb::{self, Out};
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

fn wrench<O: pb::Out>(b: &mut O, w: &Wrench) {
    b.float(1, w.fx_n);
    b.float(2, w.fy_n);
    b.float(3, w.fz_n);
    b.float(4, w.mx_nm);
    b.float(5, w.my_nm);
    b.float(6, w.mz_nm);
}

/// `kneerig.JointCoords`.
pub fn joint_coords<O: pb::Out>(b: &mut O, c: &JointCoords) {
    b.float(1, c.flexion_deg);
    b.float(2, c.varus_deg);
    b.float(3, c.internal_deg);
    b.float(4, c.ml_mm);
    b.float(5, c.ap_mm);
    b.float(6, c.si_mm);
}

fn tracker<O: pb::Out>(b: &mut O, f: &TrackerFrame) {
    b.uint(1, u64::from(f.frame));
    b.uint(2, f.t_us);
    b.uint(3, f.body.index() as u64);
    b.boolean(4, f.visible);
    b.message(5, |b| {
        b.floats(1, &f.pose.q_wxyz);
        b.floats(2, &f.pose.t_mm);
    });
    b.float(6, f.rms_mm);
}

fn control<O: pb::Out>(b: &mut O, c: &ControlRecord) {
    b.uint(1, c.t_us);
    b.uint(2, c.tick);
    // `Control.State` lists the states in `RunState` order.
    b.uint(3, c.state as u64);
    b.optional_double(4, c.phase);
    b.float(5, c.setpoint_n as f32);
    b.float(6, c.setpoint_rate_n_s as f32);
    b.float(7, c.measured_n as f32);
    b.float(8, c.error_n as f32);
    b.float(9, c.command_mm_s as f32);
    b.float(10, c.command_torque_nm as f32);
    b.float(11, c.p as f32);
    b.float(12, c.i as f32);
    b.float(13, c.d as f32);
    b.float(14, c.ff as f32);
    b.boolean(15, c.saturated);
    b.boolean(16, c.enabled);
    b.boolean(17, c.slack_hold);
}

fn truth<O: pb::Out>(b: &mut O, t: &Truth) {
    b.uint(1, t.t_us);
    b.float(2, t.quad_tension_n as f32);
    b.float(3, t.chain_stretch_mm as f32);
    b.floats(4, &t.pf_force_n.map(|v| v as f32));
    b.float(5, t.patellar_tendon_n as f32);
    b.float(6, t.quad_path_mm as f32);
    b.float(7, t.wrap_force_n as f32);
    b.floats(8, &t.tf_contact_n.map(|v| v as f32));
    b.float(9, t.flexion_deg as f32);
    b.float(10, t.carriage_mm as f32);
    b.optional_float(11, t.tf_compression_n.map(|v| v as f32));
}

/// `kneerig.PfLoadSample`.
fn pf_load<O: pb::Out>(b: &mut O, s: &firmware_protocol::PfLoadSample) {
    b.uint(1, u64::from(s.seq));
    b.uint(2, s.t_us);
    b.float(3, s.ml_n);
    b.float(4, s.ap_n);
    b.float(5, s.si_n);
}

/// `kneerig.VivoState`.
fn vivo_state<O: pb::Out>(b: &mut O, s: &firmware_protocol::VivoState) {
    b.uint(1, u64::from(s.seq));
    b.uint(2, s.t_us);
    b.message(3, |b| wrench(b, &s.tibial_load));
    b.message(4, |b| joint_coords(b, &s.kinematics));
}

/// Encode `r` as protobuf into `buf` (cleared first); `false`, with `buf`
/// empty, for a record whose schema has no protobuf form.
pub fn encode_record(r: &Record, buf: &mut Vec<u8>) -> bool {
    buf.clear();
    encode_into(r, buf)
}

/// Encode `r`'s fields into `b` (the wire format or a batch's columns);
/// `false`, with nothing written, for a record whose schema has no
/// protobuf form.
pub fn encode_into<O: pb::Out>(r: &Record, b: &mut O) -> bool {
    match r {
        Record::Rig(e, _) => match e {
            RigEvent::Quad(s) => {
                b.uint(1, u64::from(s.seq));
                b.uint(2, s.t_us);
                b.float(3, s.force_n);
            }
            RigEvent::Pf(s) => pf_load(b, s),
            RigEvent::Step(s) => {
                b.uint(1, s.t_us);
                b.uint(2, u64::from(s.cycle));
                b.uint(3, u64::from(s.step));
                b.uint(4, u64::from(s.steps_per_cycle));
                b.float(5, s.flexion_cmd_deg);
            }
            RigEvent::Vivo(s) => vivo_state(b, s),
            RigEvent::Tracker(f) => tracker(b, f),
            RigEvent::Drive(s) => {
                b.uint(1, s.t_us);
                b.float(2, s.position_mm);
                b.float(3, s.velocity_mm_s);
                b.float(4, s.torque_nm);
                b.uint(5, u64::from(s.statusword));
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
                joint_kinematics_into(b, k.t_us, k.frame, k.body, k.relative_to, &k.coords)
            }
            ShadowRecord::Lowest(l) => {
                lowest_points_into(b, l.t_us, l.frame, &l.medial_mm, &l.lateral_mm, l.axial_rotation_deg)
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
    b.message(1, |b| {
        b.int(1, (t_us / 1_000_000) as i64);
        b.int(2, ((t_us % 1_000_000) * 1000) as i64);
    });
    b.string(2, parent);
    b.string(3, child);
    b.message(4, |b| {
        b.double(1, t_m[0]);
        b.double(2, t_m[1]);
        b.double(3, t_m[2]);
    });
    b.message(5, |b| {
        b.double(1, q_xyzw[0]);
        b.double(2, q_xyzw[1]);
        b.double(3, q_xyzw[2]);
        b.double(4, q_xyzw[3]);
    });
}

/// `kneerig.JointKinematics` (the derived channels' and the shadow's).
fn joint_kinematics_into<O: pb::Out>(b: &mut O, t_us: u64, frame: u32, body: &str, relative_to: &str, c: &JointCoords) {
    b.uint(1, t_us);
    b.uint(2, u64::from(frame));
    b.string(3, body);
    b.string(4, relative_to);
    b.message(5, |b| joint_coords(b, c));
}

/// `kneerig.LowestPoints` (the derived channel's and the shadow's).
fn lowest_points_into<O: pb::Out>(
    b: &mut O,
    t_us: u64,
    frame: u32,
    medial: &[f64; 3],
    lateral: &[f64; 3],
    axial_deg: f64,
) {
    b.uint(1, t_us);
    b.uint(2, u64::from(frame));
    b.floats(3, &medial.map(|v| v as f32));
    b.floats(4, &lateral.map(|v| v as f32));
    b.float(5, axial_deg as f32);
}

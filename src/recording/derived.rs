//! Channels the recorder derives from the loop's records, off the real-time
//! path: tracker poses as `foxglove.FrameTransform` (metres, x-y-z-w
//! quaternions), loop events as `foxglove.Log` lines, and the joint
//! kinematics of each complete tracker frame (Grood–Suntay T-F and P-F, the
//! condyles' lowest points).

use crate::backend::RigEvent;
use crate::kinematics::{CondyleParams, axial_rotation_deg, grood_suntay, isometry, lowest_points};
use crate::recording::proto::{self, Encoding};
use crate::recording::record::{
    CH_LOG, CH_LOWEST, CH_PF_KIN, CH_TF, CH_TF_KIN, CHANNELS, Record, ShadowKinematics, ShadowLowest, ShadowRecord,
};
use firmware_protocol::{JointCoords, RigidBody, TrackerFrame};
use serde::Serialize;

/// A derived message as the deriver hands it to the recorder.
#[derive(Debug, Clone, Copy)]
pub enum Derived<'a> {
    /// Serialised in its channel's encoding.
    Bytes(&'a [u8]),
    /// A sample of a batched protobuf channel, as a record whose encoder
    /// writes the channel's schema (the shadow's kinematics and lowest
    /// points are the same schemas): the recorder puts its fields straight
    /// into the open batch, with no message in between.
    Sample(&'a Record),
}

impl<'a> Derived<'a> {
    /// The serialised message, if it is one.
    pub fn bytes(self) -> Option<&'a [u8]> {
        match self {
            Derived::Bytes(b) => Some(b),
            Derived::Sample(_) => None,
        }
    }
}

/// The deriver's state: the latest frame of each body, and the buffer the
/// derived messages are serialised into.
#[derive(Debug, Clone)]
pub struct Deriver {
    condyles: CondyleParams,
    latest: [Option<TrackerFrame>; 3],
    buf: Vec<u8>,
    encoding: Encoding,
}

#[derive(Serialize)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

fn stamp(t_us: u64) -> Stamp {
    Stamp {
        sec: t_us / 1_000_000,
        nsec: (t_us % 1_000_000) * 1000,
    }
}

/// The tracker's translation (mm, float) in metres for Foxglove's double
/// `Vector3`, converted in float: a float's value in a double, whose low
/// mantissa bytes are zero and compress (a double product would carry 29
/// bits of rounding noise into every message).
fn metres(t_mm: [f32; 3]) -> [f64; 3] {
    t_mm.map(|v| f64::from(v * 1e-3))
}

#[derive(Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quat {
    x: f32,
    y: f32,
    z: f32,
    w: f32,
}

/// `foxglove.FrameTransform`.
#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Stamp,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Vec3,
    rotation: Quat,
}

/// `foxglove.Log`.
#[derive(Serialize)]
struct Log<'a> {
    timestamp: Stamp,
    level: u8,
    message: &'a str,
    name: &'a str,
    file: &'a str,
    line: u32,
}

/// `kneerig.JointKinematics`.
#[derive(Serialize)]
struct Kinematics<'a> {
    t_us: u64,
    frame: u32,
    body: &'a str,
    relative_to: &'a str,
    coords: JointCoords,
}

/// `kneerig.LowestPoints`.
#[derive(Serialize)]
struct Lowest {
    t_us: u64,
    frame: u32,
    medial_mm: [f64; 3],
    lateral_mm: [f64; 3],
    /// Axial rotation from the two points (degrees, + tibia external).
    axial_rotation_deg: f64,
}

impl Deriver {
    /// A deriver using `condyles` for the lowest points, writing JSON.
    pub fn new(condyles: CondyleParams) -> Self {
        Self::with_encoding(condyles, Encoding::Json)
    }

    /// A deriver writing its channels in `encoding` (protobuf where the
    /// channel's schema has a protobuf form).
    pub fn with_encoding(condyles: CondyleParams, encoding: Encoding) -> Self {
        Deriver {
            condyles,
            latest: [None; 3],
            buf: Vec::with_capacity(512),
            encoding,
        }
    }

    fn protobuf(&self, ch: usize) -> bool {
        self.encoding.protobuf_for(CHANNELS[ch].1)
    }

    /// The derived messages of `record`, each handed to `out` as (channel
    /// index, rig time µs, its payload in the channel's encoding). Typed payloads serialised
    /// straight into one reused buffer: nothing is allocated per message.
    pub fn derive(&mut self, record: &Record, out: &mut impl FnMut(usize, u64, serde_json::Result<Derived<'_>>)) {
        match record {
            Record::Rig(RigEvent::Tracker(f), t) => self.tracker(f, *t, out),
            Record::Event(e) => {
                let level = if e.kind.is_warning() { 3 } else { 2 };
                let message = format!("{:?} (state {}, value {})", e.kind, e.state.name(), e.value);
                let log = Log {
                    timestamp: stamp(e.t_us),
                    level,
                    message: &message,
                    name: "kneerig.loop",
                    file: "",
                    line: 0,
                };
                self.emit(CH_LOG, e.t_us, &log, out);
            }
            _ => {}
        }
    }

    fn emit(
        &mut self,
        ch: usize,
        t_us: u64,
        msg: &impl Serialize,
        out: &mut impl FnMut(usize, u64, serde_json::Result<Derived<'_>>),
    ) {
        self.buf.clear();
        match serde_json::to_writer(&mut self.buf, msg) {
            Ok(()) => out(ch, t_us, Ok(Derived::Bytes(&self.buf))),
            Err(e) => out(ch, t_us, Err(e)),
        }
    }

    fn tracker(&mut self, f: &TrackerFrame, t: u64, out: &mut impl FnMut(usize, u64, serde_json::Result<Derived<'_>>)) {
        if f.visible && self.protobuf(CH_TF) {
            let [w, x, y, z] = f.pose.q_wxyz.map(f64::from);
            let t_m = metres(f.pose.t_mm);
            proto::frame_transform(&mut self.buf, f.t_us, "tracker", f.body.name(), t_m, [x, y, z, w]);
            out(CH_TF, t, Ok(Derived::Bytes(&self.buf)));
        } else if f.visible {
            let [w, x, y, z] = f.pose.q_wxyz;
            let [x_m, y_m, z_m] = metres(f.pose.t_mm);
            let tf = FrameTransform {
                timestamp: stamp(f.t_us),
                parent_frame_id: "tracker",
                child_frame_id: f.body.name(),
                translation: Vec3 { x: x_m, y: y_m, z: z_m },
                rotation: Quat { x, y, z, w },
            };
            self.emit(CH_TF, t, &tf, out);
        }
        self.latest[f.body.index()] = Some(*f);
        // Kinematics once every body of this frame is in and visible.
        let frames = self.latest;
        let complete = frames
            .iter()
            .all(|b| b.is_some_and(|b| b.frame == f.frame && b.visible));
        if !complete {
            return;
        }
        let pose = |b: RigidBody| isometry(&frames[b.index()].expect("complete frame").pose);
        let (femur, tibia, patella) = (pose(RigidBody::Femur), pose(RigidBody::Tibia), pose(RigidBody::Patella));
        let kin = |body, coords| Kinematics {
            t_us: f.t_us,
            frame: f.frame,
            body,
            relative_to: "femur",
            coords,
        };
        let tf_kin = kin("tibia", grood_suntay(&femur, &tibia));
        let pf_kin = kin("patella", grood_suntay(&femur, &patella));
        let [m, l] = lowest_points(&femur, &tibia, &self.condyles);
        if self.protobuf(CH_TF_KIN) {
            let sample = |k: &Kinematics<'static>| ShadowKinematics {
                t_us: k.t_us,
                frame: k.frame,
                body: k.body,
                relative_to: k.relative_to,
                coords: k.coords,
            };
            let tf = Record::Shadow(ShadowRecord::TfKinematics(sample(&tf_kin)));
            let pf = Record::Shadow(ShadowRecord::PfKinematics(sample(&pf_kin)));
            out(CH_TF_KIN, t, Ok(Derived::Sample(&tf)));
            out(CH_PF_KIN, t, Ok(Derived::Sample(&pf)));
        } else {
            self.emit(CH_TF_KIN, t, &tf_kin, out);
            self.emit(CH_PF_KIN, t, &pf_kin, out);
        }
        if self.protobuf(CH_LOWEST) {
            let lowest = Record::Shadow(ShadowRecord::Lowest(ShadowLowest {
                t_us: f.t_us,
                frame: f.frame,
                medial_mm: m,
                lateral_mm: l,
                axial_rotation_deg: axial_rotation_deg(&[m, l]),
            }));
            out(CH_LOWEST, t, Ok(Derived::Sample(&lowest)));
            return;
        }
        let lowest = Lowest {
            t_us: f.t_us,
            frame: f.frame,
            medial_mm: m,
            lateral_mm: l,
            axial_rotation_deg: axial_rotation_deg(&[m, l]),
        };
        self.emit(CH_LOWEST, t, &lowest, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_protocol::Pose;

    #[test]
    fn complete_frames_give_kinematics() {
        let mut d = Deriver::new(CondyleParams::default());
        let mut got = Vec::new();
        let s = (40f64.to_radians() / 2.0).sin_cos();
        for body in RigidBody::ALL {
            let q = if body == RigidBody::Tibia {
                [s.1 as f32, -s.0 as f32, 0.0, 0.0]
            } else {
                [1.0, 0.0, 0.0, 0.0]
            };
            let f = TrackerFrame {
                frame: 7,
                t_us: 70_000,
                body,
                visible: true,
                pose: Pose {
                    q_wxyz: q,
                    t_mm: [0.0; 3],
                },
                rms_mm: 0.1,
            };
            d.derive(&Record::Rig(RigEvent::Tracker(f), f.t_us), &mut |ch, t, v| {
                got.push((
                    ch,
                    t,
                    serde_json::from_slice::<serde_json::Value>(v.unwrap().bytes().unwrap()).unwrap(),
                ))
            });
        }
        let chans: Vec<usize> = got.iter().map(|g| g.0).collect();
        assert_eq!(chans, vec![CH_TF, CH_TF, CH_TF, CH_TF_KIN, CH_PF_KIN, CH_LOWEST]);
        let flex = got[3].2["coords"]["flexion_deg"].as_f64().unwrap();
        assert!((flex - 40.0).abs() < 1e-3, "{flex}");
        assert_eq!(got[0].2["translation"]["x"], 0.0);
    }

    #[test]
    fn hidden_body_means_no_kinematics() {
        let mut d = Deriver::new(CondyleParams::default());
        let mut n = 0;
        for body in RigidBody::ALL {
            let f = TrackerFrame {
                frame: 1,
                body,
                visible: body != RigidBody::Patella,
                ..Default::default()
            };
            d.derive(&Record::Rig(RigEvent::Tracker(f), f.t_us), &mut |ch, _, _| {
                assert_eq!(ch, CH_TF);
                n += 1;
            });
        }
        assert_eq!(n, 2);
    }
}

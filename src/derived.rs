//! Channels the recorder derives from the loop's records, off the real-time
//! path: tracker poses as `foxglove.FrameTransform` (metres, x-y-z-w
//! quaternions), loop events as `foxglove.Log` lines, and the joint
//! kinematics of each complete tracker frame (Grood–Suntay T-F and P-F, the
//! condyles' lowest points).

use crate::backend::RigEvent;
use crate::kinematics::{CondyleParams, grood_suntay, isometry, lowest_points};
use crate::record::{CH_LOG, CH_LOWEST, CH_PF_KIN, CH_TF, CH_TF_KIN, Record};
use firmware_protocol::{RigidBody, TrackerFrame};
use serde_json::{Value, json};

/// The deriver's state: the latest frame of each body.
#[derive(Debug, Clone)]
pub struct Deriver {
    condyles: CondyleParams,
    latest: [Option<TrackerFrame>; 3],
}

fn stamp(t_us: u64) -> Value {
    json!({"sec": t_us / 1_000_000, "nsec": (t_us % 1_000_000) * 1000})
}

impl Deriver {
    /// A deriver using `condyles` for the lowest points.
    pub fn new(condyles: CondyleParams) -> Self {
        Deriver {
            condyles,
            latest: [None; 3],
        }
    }

    /// The derived messages of `record`: (channel index, rig time µs, payload).
    pub fn derive(&mut self, record: &Record, out: &mut impl FnMut(usize, u64, Value)) {
        match record {
            Record::Rig(RigEvent::Tracker(f)) => self.tracker(f, out),
            Record::Event(e) => {
                let level = if e.kind.is_warning() { 3 } else { 2 };
                let message = format!("{:?} (state {}, value {})", e.kind, e.state.name(), e.value);
                out(
                    CH_LOG,
                    e.t_us,
                    json!({"timestamp": stamp(e.t_us), "level": level, "message": message,
                           "name": "kneerig.loop", "file": "", "line": 0}),
                );
            }
            _ => {}
        }
    }

    fn tracker(&mut self, f: &TrackerFrame, out: &mut impl FnMut(usize, u64, Value)) {
        if f.visible {
            let [w, x, y, z] = f.pose.q_wxyz;
            let [tx, ty, tz] = f.pose.t_mm;
            out(
                CH_TF,
                f.t_us,
                json!({
                    "timestamp": stamp(f.t_us),
                    "parent_frame_id": "tracker",
                    "child_frame_id": f.body.name(),
                    "translation": {"x": tx as f64 * 1e-3, "y": ty as f64 * 1e-3, "z": tz as f64 * 1e-3},
                    "rotation": {"x": x, "y": y, "z": z, "w": w},
                }),
            );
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
        let kin = |body: &str, c: firmware_protocol::JointCoords| json!({"t_us": f.t_us, "frame": f.frame, "body": body, "relative_to": "femur", "coords": c});
        out(CH_TF_KIN, f.t_us, kin("tibia", grood_suntay(&femur, &tibia)));
        out(CH_PF_KIN, f.t_us, kin("patella", grood_suntay(&femur, &patella)));
        let [m, l] = lowest_points(&femur, &tibia, &self.condyles);
        out(
            CH_LOWEST,
            f.t_us,
            json!({"t_us": f.t_us, "frame": f.frame, "medial_mm": m, "lateral_mm": l}),
        );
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
            d.derive(&Record::Rig(RigEvent::Tracker(f)), &mut |ch, t, v| got.push((ch, t, v)));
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
            d.derive(&Record::Rig(RigEvent::Tracker(f)), &mut |ch, _, _| {
                assert_eq!(ch, CH_TF);
                n += 1;
            });
        }
        assert_eq!(n, 2);
    }
}

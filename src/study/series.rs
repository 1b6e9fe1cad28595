//! A recording read back as the series the analyses bin: one [`Sample`]
//! per model-truth message (every 10th loop tick, 100 Hz at 1 kHz), each
//! holding the latest value of every channel it draws on — the P-F cell
//! (`/pf/load`), the uniaxial cell (`/quad/load`), the loop's state and
//! VIVO phase (`/control`), the VIVO's stage flexion (`/vivo/state`), the
//! tracker-derived kinematics (`/kinematics/*`) and the model truths
//! (`/sim/truth`: tendon tension, wrap force, T-F compression).
//!
//! Protobuf messages of the schemas this module knows are read straight
//! from the wire by field number ([`pb::fields`]): no descriptor, no JSON
//! in between. JSON messages, and protobuf ones of any other schema, go
//! through [`Decoder`].

use super::StudyError;
use crate::recording::decode::Decoder;
use crate::recording::pb::{self, Wire, WireError};
use serde::Deserialize;
use std::path::Path;

/// One instant of a run, as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Rig time (µs).
    pub t_us: u64,
    /// The loop was in its phase-locked `running` state.
    pub running: bool,
    /// VIVO phase (cycles since its program started), when phase-locked.
    pub phase: Option<f64>,
    /// Quadriceps setpoint (N).
    pub setpoint_n: f64,
    /// Uniaxial cell: quadriceps force (N).
    pub quad_n: f64,
    /// Triaxial cell: femur on patella, patella frame `[ml, ap, si]` (N).
    pub pf_n: [f64; 3],
    /// VIVO stage flexion (degrees).
    pub flexion_deg: f64,
    /// Patellar tendon tension (model truth, N).
    pub patellar_tendon_n: f64,
    /// Quadriceps strap wrap contact force (model truth, N).
    pub wrap_force_n: f64,
    /// T-F compressive load (model truth, N; NaN if not recorded).
    pub tf_compression_n: f64,
    /// T-F Grood–Suntay coordinates from the tracker.
    pub tf_kin: [f64; 6],
    /// P-F Grood–Suntay coordinates from the tracker.
    pub pf_kin: [f64; 6],
    /// Lowest points `[medial, lateral]`, tibial frame (mm).
    pub lowest_mm: [[f64; 3]; 2],
}

#[derive(Deserialize)]
struct Quad {
    force_n: f64,
}

#[derive(Deserialize)]
struct Pf {
    ml_n: f64,
    ap_n: f64,
    si_n: f64,
}

#[derive(Deserialize)]
struct Control<'a> {
    state: &'a str,
    phase: Option<f64>,
    setpoint_n: f64,
}

#[derive(Deserialize)]
struct VivoKin {
    flexion_deg: f64,
}

#[derive(Deserialize)]
struct Vivo {
    kinematics: VivoKin,
}

#[derive(Deserialize)]
struct Truth {
    t_us: u64,
    patellar_tendon_n: f64,
    wrap_force_n: f64,
    tf_compression_n: Option<f64>,
}

#[derive(Deserialize)]
struct JointCoords {
    flexion_deg: f64,
    varus_deg: f64,
    internal_deg: f64,
    ml_mm: f64,
    ap_mm: f64,
    si_mm: f64,
}

#[derive(Deserialize)]
struct Kin {
    coords: JointCoords,
}

#[derive(Deserialize)]
struct Lowest {
    medial_mm: [f64; 3],
    lateral_mm: [f64; 3],
}

fn coords(k: Kin) -> [f64; 6] {
    let c = k.coords;
    [c.flexion_deg, c.varus_deg, c.internal_deg, c.ml_mm, c.ap_mm, c.si_mm]
}

/// The topics a series is read from.
const TOPICS: [&str; 8] = [
    "/quad/load",
    "/pf/load",
    "/control",
    "/vivo/state",
    "/kinematics/tibiofemoral",
    "/kinematics/patellofemoral",
    "/kinematics/lowest_points",
    "/sim/truth",
];

/// The schema each topic of [`TOPICS`] is read with on the fast path.
const SCHEMAS: [&str; 8] = [
    "kneerig.QuadLoadSample",
    "kneerig.PfLoadSample",
    "kneerig.Control",
    "kneerig.VivoState",
    "kneerig.JointKinematics",
    "kneerig.JointKinematics",
    "kneerig.LowestPoints",
    "kneerig.SimTruth",
];

/// `kneerig.JointCoords` (field numbers 1–6 in [`Sample::tf_kin`] order).
fn pb_coords(b: &[u8]) -> Result<[f64; 6], WireError> {
    let mut c = [0.0; 6];
    for f in pb::fields(b) {
        let (k, v) = f?;
        if (1..=6).contains(&k) {
            c[k as usize - 1] = v.num();
        }
    }
    Ok(c)
}

/// Read one protobuf message of `TOPICS[topic]` into `cur` (fields left
/// out on the wire are at their default, 0); `true` for a `/sim/truth`
/// message, which closes a sample.
fn read_protobuf(topic: usize, data: &[u8], cur: &mut Sample) -> Result<bool, WireError> {
    let each = |f: &mut dyn FnMut(u32, Wire<'_>) -> Result<(), WireError>| -> Result<(), WireError> {
        for field in pb::fields(data) {
            let (k, v) = field?;
            f(k, v)?;
        }
        Ok(())
    };
    match topic {
        0 => {
            cur.quad_n = 0.0;
            each(&mut |k, v| {
                if k == 3 {
                    cur.quad_n = v.num();
                }
                Ok(())
            })?;
        }
        1 => {
            cur.pf_n = [0.0; 3];
            each(&mut |k, v| {
                if (3..=5).contains(&k) {
                    cur.pf_n[k as usize - 3] = v.num();
                }
                Ok(())
            })?;
        }
        2 => {
            let (mut state, mut phase, mut setpoint) = (0, None, 0.0);
            each(&mut |k, v| {
                match k {
                    3 => state = v.uint(),
                    4 => phase = Some(v.num()),
                    5 => setpoint = v.num(),
                    _ => {}
                }
                Ok(())
            })?;
            // `Control.State`: running = 1.
            cur.running = state == 1;
            cur.phase = phase;
            cur.setpoint_n = setpoint;
        }
        3 => {
            cur.flexion_deg = 0.0;
            each(&mut |k, v| {
                if k == 4 {
                    cur.flexion_deg = pb_coords(v.bytes())?[0];
                }
                Ok(())
            })?;
        }
        4 | 5 => {
            let mut c = [0.0; 6];
            each(&mut |k, v| {
                if k == 5 {
                    c = pb_coords(v.bytes())?;
                }
                Ok(())
            })?;
            if topic == 4 {
                cur.tf_kin = c;
            } else {
                cur.pf_kin = c;
            }
        }
        6 => {
            let (mut m, mut l) = ([0.0; 3], [0.0; 3]);
            let (mut nm, mut nl) = (0, 0);
            each(&mut |k, v| {
                // Packed: three doubles are 24 bytes, three floats 12.
                let double = v.bytes().len() == 24;
                match k {
                    3 => pb::read_repeated(v, double, &mut m, &mut nm),
                    4 => pb::read_repeated(v, double, &mut l, &mut nl),
                    _ => {}
                }
                Ok(())
            })?;
            cur.lowest_mm = [m, l];
        }
        7 => {
            let (mut t, mut tendon, mut wrap, mut tf) = (0, 0.0, 0.0, f64::NAN);
            each(&mut |k, v| {
                match k {
                    1 => t = v.uint(),
                    5 => tendon = v.num(),
                    7 => wrap = v.num(),
                    11 => tf = v.num(),
                    _ => {}
                }
                Ok(())
            })?;
            cur.t_us = t;
            cur.patellar_tendon_n = tendon;
            cur.wrap_force_n = wrap;
            cur.tf_compression_n = tf;
            return Ok(true);
        }
        _ => {}
    }
    Ok(false)
}

/// Read `path` back into its series (either message encoding).
pub fn read_series(path: &Path) -> Result<Vec<Sample>, StudyError> {
    let err = |reason: String| StudyError::Recording {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    let mut cur = Sample {
        tf_compression_n: f64::NAN,
        ..Sample::default()
    };
    let mut out = Vec::new();
    let mut decoder = Decoder::new();
    let mut one = |channel: &mcap::Channel, data: &[u8]| -> Result<(), StudyError> {
        let Some(topic) = TOPICS.iter().position(|t| *t == channel.topic) else {
            return Ok(());
        };
        let known =
            channel.message_encoding == "protobuf" && channel.schema.as_ref().is_some_and(|s| s.name == SCHEMAS[topic]);
        if known {
            let closes =
                read_protobuf(topic, data, &mut cur).map_err(|e| err(format!("message on {}: {e}", channel.topic)))?;
            if closes {
                out.push(cur);
            }
            return Ok(());
        }
        let data = decoder
            .json(channel, data)
            .map_err(|e| err(format!("message on {}: {e}", channel.topic)))?;
        let bad = |topic: &str, e: serde_json::Error| err(format!("message on {topic}: {e}"));
        match channel.topic.as_str() {
            t @ "/quad/load" => cur.quad_n = serde_json::from_slice::<Quad>(data).map_err(|e| bad(t, e))?.force_n,
            t @ "/pf/load" => {
                let p: Pf = serde_json::from_slice(data).map_err(|e| bad(t, e))?;
                cur.pf_n = [p.ml_n, p.ap_n, p.si_n];
            }
            t @ "/control" => {
                let c: Control = serde_json::from_slice(data).map_err(|e| bad(t, e))?;
                cur.running = c.state == "running";
                cur.phase = c.phase;
                cur.setpoint_n = c.setpoint_n;
            }
            t @ "/vivo/state" => {
                cur.flexion_deg = serde_json::from_slice::<Vivo>(data)
                    .map_err(|e| bad(t, e))?
                    .kinematics
                    .flexion_deg;
            }
            t @ "/kinematics/tibiofemoral" => cur.tf_kin = coords(serde_json::from_slice(data).map_err(|e| bad(t, e))?),
            t @ "/kinematics/patellofemoral" => {
                cur.pf_kin = coords(serde_json::from_slice(data).map_err(|e| bad(t, e))?)
            }
            t @ "/kinematics/lowest_points" => {
                let l: Lowest = serde_json::from_slice(data).map_err(|e| bad(t, e))?;
                cur.lowest_mm = [l.medial_mm, l.lateral_mm];
            }
            t @ "/sim/truth" => {
                let s: Truth = serde_json::from_slice(data).map_err(|e| bad(t, e))?;
                cur.t_us = s.t_us;
                cur.patellar_tendon_n = s.patellar_tendon_n;
                cur.wrap_force_n = s.wrap_force_n;
                cur.tf_compression_n = s.tf_compression_n.unwrap_or(f64::NAN);
                out.push(cur);
            }
            _ => {}
        }
        Ok(())
    };
    // Sample by sample, batches expanded, in the order the recorder wrote
    // them (the recorder's files chunk by chunk, decompressed a chunk ahead
    // on a second thread).
    crate::recording::samples::for_each_sample(&bytes, |t| TOPICS.contains(&t), false, |c, _, data| one(c, data), err)?;
    if out.is_empty() {
        return Err(StudyError::NoData {
            path: path.to_path_buf(),
            what: "no /sim/truth messages: not a recording of the simulated rig".into(),
        });
    }
    Ok(out)
}

/// A running mean of a fixed number of values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mean<const N: usize> {
    sum: [f64; N],
    /// Values added.
    pub n: u64,
}

impl<const N: usize> Default for Mean<N> {
    fn default() -> Self {
        Mean { sum: [0.0; N], n: 0 }
    }
}

impl<const N: usize> Mean<N> {
    /// Add one set of values.
    pub fn add(&mut self, v: &[f64; N]) {
        for (s, x) in self.sum.iter_mut().zip(v) {
            *s += x;
        }
        self.n += 1;
    }

    /// The means (NaN when empty).
    pub fn mean(&self) -> [f64; N] {
        let n = self.n as f64;
        self.sum.map(|s| if self.n > 0 { s / n } else { f64::NAN })
    }
}

//! A recording read back as the series the analyses bin: one [`Sample`]
//! per model-truth message (every 10th loop tick, 100 Hz at 1 kHz), each
//! holding the latest value of every channel it draws on — the P-F cell
//! (`/pf/load`), the uniaxial cell (`/quad/load`), the loop's state and
//! VIVO phase (`/control`), the VIVO's stage flexion (`/vivo/state`), the
//! tracker-derived kinematics (`/kinematics/*`) and the model truths
//! (`/sim/truth`: tendon tension, wrap force, T-F compression).

use super::StudyError;
use crate::recording::decode::Decoder;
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

/// Read `path` back into its series (either message encoding).
pub fn read_series(path: &Path) -> Result<Vec<Sample>, StudyError> {
    let err = |reason: String| StudyError::Recording {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| err(e.to_string()))?;
    let mut cur = Sample {
        tf_compression_n: f64::NAN,
        ..Sample::default()
    };
    let mut out = Vec::new();
    let mut decoder = Decoder::new();
    for m in stream {
        let m = m.map_err(|e| err(e.to_string()))?;
        if !TOPICS.contains(&m.channel.topic.as_str()) {
            continue;
        }
        let data = decoder
            .json(&m.channel, &m.data)
            .map_err(|e| err(format!("message on {}: {e}", m.channel.topic)))?;
        let bad = |topic: &str, e: serde_json::Error| err(format!("message on {topic}: {e}"));
        match m.channel.topic.as_str() {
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
    }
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

//! The JSON shapes of the study commands' outputs: the two protocols'
//! reports and what they share (forces in the patella's frame,
//! Grood–Suntay coordinates, what each run was). The protocols fill them;
//! [`super::table`] prints and writes them.

use super::setup::Patella;
use crate::run::RunSummary;
use serde::Serialize;
use std::path::PathBuf;

/// A force the femur exerts on the patella, in the patella's frame (N):
/// `ml` positive lateral, `ap` positive anterior, `si` positive superior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PfForce {
    /// Medial-lateral (+ lateral).
    pub ml: f64,
    /// Anterior-posterior (+ anterior).
    pub ap: f64,
    /// Superior-inferior (+ superior).
    pub si: f64,
    /// Magnitude of the averaged vector.
    pub resultant: f64,
}

impl PfForce {
    /// From `[ml, ap, si]`.
    pub fn new(v: [f64; 3]) -> Self {
        PfForce {
            ml: v[0],
            ap: v[1],
            si: v[2],
            resultant: (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
        }
    }
}

/// Grood–Suntay coordinates (degrees, mm), signs as `src/kinematics.rs`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Coords {
    /// Flexion (+ flexed).
    pub flexion_deg: f64,
    /// Varus (adduction) (+ varus).
    pub varus_deg: f64,
    /// Internal rotation (+ internal).
    pub internal_deg: f64,
    /// M-L translation (+ lateral).
    pub ml_mm: f64,
    /// A-P translation (+ anterior).
    pub ap_mm: f64,
    /// S-I translation (+ superior).
    pub si_mm: f64,
}

impl Coords {
    /// From the order flexion, varus, internal, ml, ap, si.
    pub fn new(v: [f64; 6]) -> Self {
        Coords {
            flexion_deg: v[0],
            varus_deg: v[1],
            internal_deg: v[2],
            ml_mm: v[3],
            ap_mm: v[4],
            si_mm: v[5],
        }
    }
}

/// The condyles' lowest points in the tibial frame `[ml, ap, si]` (mm),
/// and the axial rotation they give.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LowestPoints {
    /// Medial condyle.
    pub medial_mm: [f64; 3],
    /// Lateral condyle.
    pub lateral_mm: [f64; 3],
    /// Axial rotation of the tibia relative to the femur from the line
    /// joining the two points, as fluoroscopic TKA studies report it:
    /// `atan2(ap_lateral − ap_medial, ml_lateral − ml_medial)`, degrees,
    /// positive = tibia external (`kinematics::axial_rotation_deg`).
    pub axial_rotation_deg: f64,
}

impl LowestPoints {
    /// From the two points, with their axial rotation.
    pub fn new(medial_mm: [f64; 3], lateral_mm: [f64; 3]) -> Self {
        LowestPoints {
            medial_mm,
            lateral_mm,
            axial_rotation_deg: crate::kinematics::axial_rotation_deg(&[medial_mm, lateral_mm]),
        }
    }
}

/// One run of a study command.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunInfo {
    /// The profile run.
    pub profile: String,
    /// Its recording.
    pub recording: Option<PathBuf>,
    /// Final run state (`done` when it went to its end).
    pub state: &'static str,
    /// The supervisor's final state.
    pub supervisor_state: &'static str,
    /// Quadriceps force tracking RMSE over the phase-locked part (N).
    pub quad_rmse_n: f64,
    /// Largest absolute tracking error there (N).
    pub quad_max_abs_error_n: f64,
    /// Rig time run (s).
    pub rig_time_s: f64,
    /// Wall time the loop ran (s).
    pub wall_time_s: f64,
    /// Rig time over wall time.
    pub realtime_factor: f64,
    /// The backend error that ended the run, if any.
    pub error: Option<String>,
}

impl RunInfo {
    /// From a run's summary.
    pub fn new(profile: &str, s: &RunSummary) -> Self {
        RunInfo {
            profile: profile.to_string(),
            recording: s.recording.clone(),
            state: s.state,
            supervisor_state: s.supervisor_state,
            quad_rmse_n: s.quad_rmse_n,
            quad_max_abs_error_n: s.quad_max_abs_error_n,
            rig_time_s: s.rig_time_s,
            wall_time_s: s.wall_time_s,
            realtime_factor: s.realtime_factor,
            error: s.error.clone(),
        }
    }
}

/// Direction of motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Flexion increasing.
    Flexing,
    /// Flexion decreasing.
    Extending,
}

impl Direction {
    /// Its name in the JSON, the CSV and the table.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Flexing => "flexing",
            Direction::Extending => "extending",
        }
    }
}

/// One degree of flexion in one direction, averaged over the cycles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DkbSample {
    /// Flexion (degrees, the bin centre).
    pub flexion_deg: f64,
    /// Direction of motion.
    pub phase: Direction,
    /// Recorded samples averaged (100 Hz).
    pub samples_averaged: u64,
    /// Quadriceps force (uniaxial cell, N).
    pub quad_force_n: f64,
    /// P-F force (triaxial cell), femur on patella, patella frame.
    pub pf_force_n: PfForce,
    /// T-F compressive load (model truth, N).
    pub tf_compression_n: f64,
    /// Patellar tendon tension (model truth, N).
    pub patellar_tendon_n: f64,
    /// Quadriceps wrap contact force (model truth, N).
    pub wrap_force_n: f64,
    /// Tibia relative to femur (tracker, Grood–Suntay).
    pub tf_kinematics: Coords,
    /// Patella relative to femur (tracker, Grood–Suntay).
    pub pf_kinematics: Coords,
    /// The condyles' lowest points (tracker, tibial frame).
    pub lowest_points: LowestPoints,
}

/// The `--json` output of `kneerig sim dkb`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DkbReport {
    /// `"dkb"`.
    pub protocol: &'static str,
    /// Patella height.
    pub patella: Patella,
    /// Peak flexion (degrees).
    pub max_flexion_deg: f64,
    /// Cycles.
    pub cycles: u32,
    /// Flexion cycles per second.
    pub frequency_hz: f64,
    /// The constant quadriceps setpoint (N).
    pub quad_setpoint_n: f64,
    /// Flexing samples by ascending flexion, then extending ones.
    pub samples: Vec<DkbSample>,
    /// The run.
    pub runs: Vec<RunInfo>,
    /// The results table beside the recording.
    pub table_csv: Option<PathBuf>,
}

impl DkbReport {
    /// Whether the run went to its end cleanly.
    pub fn all_completed(&self) -> bool {
        self.runs
            .iter()
            .all(|r| r.state == "done" && r.error.is_none() && r.supervisor_state != "faulted")
    }
}

/// The result at one flexion: the means at the quadriceps peaks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IsolatedResult {
    /// Flexion held (degrees).
    pub flexion_deg: f64,
    /// Measured VIVO flexion at the peaks (degrees).
    pub measured_flexion_deg: f64,
    /// P-F force (triaxial cell), femur on patella, patella frame.
    pub pf_force_n: PfForce,
    /// Quadriceps force (uniaxial cell) at the peaks (N).
    pub quad_force_n: f64,
    /// Patellar tendon tension (model truth, N).
    pub patellar_tendon_n: f64,
    /// T-F compressive load (model truth, N).
    pub tf_compression_n: f64,
    /// Quadriceps wrap contact force (model truth, N).
    pub wrap_force_n: f64,
    /// Cycles whose peak was found in the recording.
    pub cycles: usize,
    /// The run's recording.
    pub recording: Option<PathBuf>,
    /// The run's quadriceps tracking RMSE (N).
    pub quad_rmse_n: f64,
}

/// The `--json` output of `kneerig sim isolated`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IsolatedReport {
    /// `"isolated"`.
    pub protocol: &'static str,
    /// Patella height.
    pub patella: Patella,
    /// Quadriceps cosine minimum and maximum (N).
    pub quad_range_n: [f64; 2],
    /// Cycles per flexion.
    pub cycles: u32,
    /// Quadriceps cycles per second.
    pub frequency_hz: f64,
    /// One entry per flexion.
    pub results: Vec<IsolatedResult>,
    /// Every run, in order.
    pub runs: Vec<RunInfo>,
    /// The results table beside the recordings.
    pub table_csv: Option<PathBuf>,
}

impl IsolatedReport {
    /// Whether every run went to its end cleanly.
    pub fn all_completed(&self) -> bool {
        self.runs
            .iter()
            .all(|r| r.state == "done" && r.error.is_none() && r.supervisor_state != "faulted")
    }
}

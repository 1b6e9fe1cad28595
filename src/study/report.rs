//! The JSON shapes of the study commands' outputs, shared by both
//! protocols: forces in the patella's frame, Grood–Suntay coordinates, and
//! what each run was.

use crate::daemon::RunSummary;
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

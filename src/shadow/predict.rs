//! The shadow's knee: a full knee model driven by what the rig measured —
//! the VIVO's measured flexion (its displacement-controlled F-E), the
//! program's held loads in its load-controlled axes, and the measured
//! quadriceps force as the strap tension (not the setpoint) — and what it
//! predicts, in the measured channels' terms: the P-F cell's three axes,
//! the tibial moments in the axes the VIVO holds in displacement, the T-F
//! and P-F kinematics and the condyles' lowest points, the last three
//! through the same Grood–Suntay and lowest-point code as the tracker's.

use crate::kinematics::{CondyleParams, grood_suntay, lowest_points};
use crate::shadow::feed::ShadowInput;
use firmware_protocol::JointCoords;
use sim_backend::VivoProgram;
use sim_backend::knee::full::{FullKnee, FullKneeParams, GeometryError};
use sim_backend::knee::{KneeModel, VivoTargets};

/// Strap tension of the model's first step at the start pose (N), as the
/// simulated rig seats its knee (`sim_backend::rig::FULL_KNEE_SEAT_N`).
const SEAT_N: f64 = sim_backend::rig::FULL_KNEE_SEAT_N;

/// The model's outputs, as the rig's sensors would read them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Prediction {
    /// Rig time (µs).
    pub t_us: u64,
    /// P-F force, patella frame [ml, ap, si] (N).
    pub pf_n: [f64; 3],
    /// Tibial load cell wrench [fx, fy, fz, mx, my, mz] (N, N·m).
    pub tibial_load: [f64; 6],
    /// VIVO stage kinematics, Grood–Suntay order.
    pub stage: [f64; 6],
    /// Tibia relative to femur.
    pub tf: JointCoords,
    /// Patella relative to femur.
    pub pf_kin: JointCoords,
    /// Lowest points [medial, lateral], tibial frame [ml, ap, si] (mm).
    pub lowest_mm: [[f64; 3]; 2],
    /// Whether the model lost its equilibrium (its outputs are no physics).
    pub lost: bool,
}

/// The knee model and how it is driven.
pub struct ShadowModel {
    knee: FullKnee,
    program: VivoProgram,
    condyles: CondyleParams,
    last_t_us: Option<u64>,
}

impl std::fmt::Debug for ShadowModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShadowModel")
            .field("last_t_us", &self.last_t_us)
            .finish_non_exhaustive()
    }
}

/// Smallest and largest model step (s): the loop's tick normally; a gap
/// (skipped ticks) is taken in one step of at most this.
const MIN_DT_S: f64 = 1e-6;
const MAX_DT_S: f64 = 0.1;

impl ShadowModel {
    /// A full knee of `params` (its geometry built here: seconds), following
    /// `program`'s boundary conditions, its lowest points on `condyles`.
    pub fn new(params: FullKneeParams, program: VivoProgram, condyles: CondyleParams) -> Result<Self, GeometryError> {
        let mut knee = FullKnee::new(params)?;
        knee.step(&program.targets(0.0), SEAT_N, 1e-3);
        Ok(ShadowModel {
            knee,
            program,
            condyles,
            last_t_us: None,
        })
    }

    /// The VIVO's targets for the model at `input`: F-E at the measured
    /// flexion (the program's start before the first VIVO state), the
    /// program's held loads elsewhere.
    pub fn targets(&self, input: &ShadowInput) -> VivoTargets {
        let flexion = input
            .vivo
            .map_or(self.program.flexion_deg(0.0), |v| v.kinematics.flexion_deg as f64);
        VivoTargets::study(flexion, self.program.compression_n, self.program.ie_locked)
    }

    /// Step the model to `input`'s time under its measurements.
    pub fn step(&mut self, input: &ShadowInput) {
        let dt = match self.last_t_us {
            Some(t0) => (input.t_us.saturating_sub(t0) as f64 * 1e-6).clamp(MIN_DT_S, MAX_DT_S),
            None => 1e-3,
        };
        self.last_t_us = Some(input.t_us);
        let targets = self.targets(input);
        self.knee.step(&targets, input.quad_n.max(0.0), dt);
    }

    /// What the model predicts now.
    pub fn predict(&self) -> Prediction {
        let o = self.knee.outputs();
        let [femur, tibia, patella] = self.knee.poses();
        let lowest_mm = lowest_points(&femur, &tibia, &self.condyles);
        Prediction {
            t_us: self.last_t_us.unwrap_or(0),
            pf_n: o.pf_force_n,
            tibial_load: o.tibial_load,
            stage: o.tf_kinematics,
            tf: grood_suntay(&femur, &tibia),
            pf_kin: grood_suntay(&femur, &patella),
            lowest_mm,
            lost: self.knee.equilibrium_lost(),
        }
    }

    /// Whether the VIVO holds `dof` in displacement (its load is then the
    /// model's to predict).
    pub fn displacement_controlled(&self, dof: usize) -> bool {
        matches!(
            VivoTargets::study(0.0, self.program.compression_n, self.program.ie_locked).dofs[dof],
            sim_backend::knee::DofTarget::Displacement(_)
        )
    }
}

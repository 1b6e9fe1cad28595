//! The knee under test, as the rig's mechanics see it: the [`KneeModel`]
//! trait between the rig (actuator, VIVO program, sensors) and a model of the
//! knee and its fixtures, plus the models that implement it.
//!
//! The rig couples to a knee model through two things only: the VIVO's
//! per-DoF targets (load or displacement control, the simulator's own PI
//! controllers live inside the model because they act on its mechanics) and
//! the quadriceps strap tension at the actuator clamp. The model returns
//! everything the rig's sensors measure plus model-only truths.

pub mod full;
pub mod reduced;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// Index of each Grood–Suntay degree of freedom in six-element arrays.
pub mod dof {
    /// Flexion-extension rotation (about the femoral M-L axis).
    pub const FLEXION: usize = 0;
    /// Adduction-abduction (varus-valgus) rotation (floating axis).
    pub const VARUS: usize = 1;
    /// Internal-external rotation (tibial S-I axis).
    pub const INTERNAL: usize = 2;
    /// Medial-lateral translation (femoral M-L axis).
    pub const ML: usize = 3;
    /// Anterior-posterior translation (floating axis).
    pub const AP: usize = 4;
    /// Superior-inferior translation (tibial S-I axis).
    pub const SI: usize = 5;
}

/// How the VIVO controls one degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DofTarget {
    /// Displacement control to this value (degrees for rotations, mm for
    /// translations).
    Displacement(f64),
    /// Load control to this value, read from the tibial load cell (N·m for
    /// rotations, N for translations; for S-I, positive is compressive).
    Load(f64),
}

/// What the VIVO program asks of its six DoFs at one instant, in the order
/// of [`dof`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VivoTargets {
    /// Per-DoF targets.
    pub dofs: [DofTarget; 6],
}

impl VivoTargets {
    /// The study's boundary conditions at a given flexion: F-E in
    /// displacement, S-I compression in load control, I-E held at 0° in
    /// displacement if `ie_locked` (the DKB) or at zero torque otherwise,
    /// the rest at zero force/torque.
    pub fn study(flexion_deg: f64, compression_n: f64, ie_locked: bool) -> Self {
        let mut dofs = [DofTarget::Load(0.0); 6];
        dofs[dof::FLEXION] = DofTarget::Displacement(flexion_deg);
        dofs[dof::SI] = DofTarget::Load(compression_n);
        if ie_locked {
            dofs[dof::INTERNAL] = DofTarget::Displacement(0.0);
        }
        VivoTargets { dofs }
    }

    /// The commanded flexion, if F-E is in displacement control.
    pub fn flexion_deg(&self) -> Option<f64> {
        match self.dofs[dof::FLEXION] {
            DofTarget::Displacement(v) => Some(v),
            DofTarget::Load(_) => None,
        }
    }
}

/// Everything a knee model reports after a step. Units: N, N·m, mm, degrees.
/// Forces are those acting at the end of the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeOutputs {
    /// Length of the quadriceps strap's path from the actuator's line-of-action
    /// reference point to its attachment on the patella fixture, including
    /// any wrap over the femur. The actuator clamp must sit this far along the
    /// line of action (plus the strap chain's stretch) to hold the strap taut.
    pub quad_path_mm: f64,
    /// Force the femur exerts on the patella, patella frame
    /// `[ml (+lateral), ap (+anterior), si (+superior)]`: what the triaxial
    /// cell measures.
    pub pf_force_n: [f64; 3],
    /// Tibial load cell wrench at the virtual knee centre
    /// `[fx, fy, fz, mx, my, mz]` (x M-L, y A-P, z S-I).
    pub tibial_load: [f64; 6],
    /// VIVO stage kinematics, Grood–Suntay order of [`dof`].
    pub tf_kinematics: [f64; 6],
    /// Patella relative to femur, Grood–Suntay order of [`dof`].
    pub pf_kinematics: [f64; 6],
    /// Patellar tendon tension.
    pub patellar_tendon_n: f64,
    /// Contact force between the quadriceps strap and the femur where it
    /// wraps (0 when it does not).
    pub wrap_force_n: f64,
    /// T-F contact force magnitude per condyle `[medial, lateral]`.
    pub tf_contact_n: [f64; 2],
    /// Lowest points of the medial and lateral condyles, tibial frame
    /// `[ml, ap, si]` mm.
    pub lowest_points_mm: [[f64; 3]; 2],
}

impl Default for KneeOutputs {
    fn default() -> Self {
        KneeOutputs {
            quad_path_mm: 0.0,
            pf_force_n: [0.0; 3],
            tibial_load: [0.0; 6],
            tf_kinematics: [0.0; 6],
            pf_kinematics: [0.0; 6],
            patellar_tendon_n: 0.0,
            wrap_force_n: 0.0,
            tf_contact_n: [0.0; 2],
            lowest_points_mm: [[0.0; 3]; 2],
        }
    }
}

impl KneeOutputs {
    /// Axial rotation of the tibia relative to the femur from the lowest
    /// points (see [`axial_rotation_deg`]).
    pub fn axial_rotation_deg(&self) -> f64 {
        axial_rotation_deg(&self.lowest_points_mm)
    }
}

/// Axial (I-E) rotation of the tibia relative to the femur as fluoroscopic
/// TKA studies report it: the angle, seen from above, of the line joining
/// the medial and lateral lowest points `[[ml, ap, si]; 2]` (tibial frame,
/// mm, right knee: x lateral, y anterior) against the tibia's M-L axis,
/// `atan2(ap_lateral − ap_medial, ml_lateral − ml_medial)` in degrees.
/// Positive = tibia external relative to the femur (the femur's lateral
/// condyle ahead of its medial one: the femur turned internally on the
/// tibia).
pub fn axial_rotation_deg(lowest_points_mm: &[[f64; 3]; 2]) -> f64 {
    let [m, l] = lowest_points_mm;
    (l[1] - m[1]).atan2(l[0] - m[0]).to_degrees()
}

/// A model of the knee, its fixtures and the VIVO stages that move them.
///
/// The step is explicit: it takes the targets, the strap tension and `dt`,
/// and keeps all its state in `self` (no globals), so the same inputs give
/// the same outputs.
pub trait KneeModel: Send {
    /// A short name for logs and recordings.
    fn name(&self) -> &'static str;

    /// Advance the model by `dt_s` seconds under the VIVO's `targets` with the
    /// quadriceps strap pulled by `quad_tension_n` (0 when slack).
    fn step(&mut self, targets: &VivoTargets, quad_tension_n: f64, dt_s: f64) -> KneeOutputs;

    /// The outputs of the last step (or of the initial state).
    fn outputs(&self) -> &KneeOutputs;

    /// Poses of the femur, tibia and patella fixtures in the lab frame
    /// (translations in mm), ordered as `firmware_protocol::RigidBody::ALL`,
    /// at the last step. Built when asked (the tracker asks at its own rate,
    /// a tenth of the loop's), not on every step.
    fn poses(&self) -> [Isometry3<f64>; 3];

    /// Whether the model has lost its equilibrium: its outputs are no
    /// longer physics (a quasi-static model whose solves keep failing with
    /// large residuals, e.g. a dislocated patella). The simulated rig
    /// reports it as a fault of the simulated VIVO. Models that cannot fail
    /// keep the default.
    fn equilibrium_lost(&self) -> bool {
        false
    }
}

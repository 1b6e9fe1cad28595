//! A reduced sagittal model of the extensor mechanism: the patella as a
//! point follower sliding on a circular trochlea, held by an inextensible
//! patellar tendon to the tibial tuberosity and pulled by the quadriceps
//! strap toward its upper attachment, with the strap wrapping the femur's
//! anterior surface when its straight line would cut it.
//!
//! Geometry in the femoral frame's sagittal plane (y anterior, z superior,
//! origin on the F-E axis). The tibia rotates about the F-E axis by the
//! VIVO's flexion. The patella's position follows from the tendon's length
//! (a one-dimensional root find, warm-started); its equilibrium under the
//! two strap tensions and a frictionless normal contact gives the P-F force.
//! Only F-E and the S-I compression act: the other DoFs are ideal load
//! control at zero. The full model is [`super`]'s other implementations.

use super::{DofTarget, KneeModel, KneeOutputs, VivoTargets, dof};
use crate::error::ParamError;
use crate::stage::{StagePi, StagePiParams};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of the reduced knee.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReducedKneeParams {
    /// Radius of the trochlear surface about the F-E axis (mm).
    pub trochlea_radius_mm: f64,
    /// Patella composite thickness (bone/fixture plus button, mm).
    pub patella_thickness_mm: f64,
    /// Patella height, inferior to superior pole (mm).
    pub patella_height_mm: f64,
    /// Patellar tendon length (mm): 40 baja, 60 neutral, 80 alta.
    pub patellar_tendon_mm: f64,
    /// Tibial tuberosity, anterior of the F-E axis in the tibial frame (mm).
    pub tuberosity_ap_mm: f64,
    /// Tibial tuberosity, superior of the F-E axis in the tibial frame (mm,
    /// negative: below).
    pub tuberosity_si_mm: f64,
    /// Height of the quadriceps actuator's upper attachment above the F-E
    /// axis (mm).
    pub quad_origin_si_mm: f64,
    /// A-P position of the upper attachment at the height of the F-E axis
    /// (mm); with the sagittal angle it sets the line of action.
    pub quad_origin_ap_mm: f64,
    /// Quadriceps sagittal angle: the attachment moves anteriorly by
    /// `tan(angle)·height` (degrees).
    pub quad_sagittal_angle_deg: f64,
    /// The VIVO's F-E stage controller.
    pub flexion_stage: StagePiParams,
    /// Bandwidth of the VIVO's load control on S-I (Hz).
    pub load_control_hz: f64,
}

impl Default for ReducedKneeParams {
    fn default() -> Self {
        ReducedKneeParams {
            trochlea_radius_mm: 30.0,
            patella_thickness_mm: 22.0,
            patella_height_mm: 35.0,
            patellar_tendon_mm: 60.0,
            tuberosity_ap_mm: 30.0,
            tuberosity_si_mm: -48.0,
            quad_origin_si_mm: 350.0,
            quad_origin_ap_mm: 35.0,
            quad_sagittal_angle_deg: 0.0,
            flexion_stage: StagePiParams::default(),
            load_control_hz: 5.0,
        }
    }
}

impl ReducedKneeParams {
    /// `Ok`, or the first parameter out of its range, by its `sim.*` key.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (key, v) in [
            ("sim.reduced_knee.trochlea_radius_mm", self.trochlea_radius_mm),
            ("sim.reduced_knee.patella_thickness_mm", self.patella_thickness_mm),
            ("sim.reduced_knee.patella_height_mm", self.patella_height_mm),
            ("sim.reduced_knee.patellar_tendon_mm", self.patellar_tendon_mm),
            ("sim.reduced_knee.quad_origin_si_mm", self.quad_origin_si_mm),
            ("sim.reduced_knee.load_control_hz", self.load_control_hz),
        ] {
            ParamError::require(key, v, v.is_finite() && v > 0.0, "must be a positive number")?;
        }
        let a = self.quad_sagittal_angle_deg;
        ParamError::require(
            "sim.reduced_knee.quad_sagittal_angle_deg",
            a,
            a.abs() <= 30.0,
            "must be within ±30°",
        )
    }

    fn track_radius(&self) -> f64 {
        self.trochlea_radius_mm + 0.5 * self.patella_thickness_mm
    }

    fn quad_origin(&self) -> Vector2<f64> {
        let h = self.quad_origin_si_mm;
        Vector2::new(
            self.quad_origin_ap_mm + h * self.quad_sagittal_angle_deg.to_radians().tan(),
            h,
        )
    }
}

/// Geometry of the extensor mechanism at one flexion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtensorGeometry {
    /// Patella angle on its track (rad; 0 = straight anterior of the axis,
    /// positive sliding distally).
    pub patella_angle_rad: f64,
    /// Patella centre (y, z) mm.
    pub patella_centre: Vector2<f64>,
    /// Quadriceps path length from the upper attachment (mm).
    pub quad_path_mm: f64,
    /// Unit direction of the quadriceps pull at the patella.
    pub quad_dir: Vector2<f64>,
    /// Unit direction of the patellar tendon pull at the patella.
    pub tendon_dir: Vector2<f64>,
    /// Unit outward normal of the trochlea at the patella.
    pub normal: Vector2<f64>,
    /// Tuberosity (y, z) mm.
    pub tuberosity: Vector2<f64>,
    /// Angle the strap wraps over the femur (rad, 0 when straight).
    pub wrap_angle_rad: f64,
}

fn tibial_point(p: &ReducedKneeParams, flexion_rad: f64) -> Vector2<f64> {
    let (s, c) = flexion_rad.sin_cos();
    let anterior = Vector2::new(c, -s);
    let superior = Vector2::new(s, c);
    anterior * p.tuberosity_ap_mm + superior * p.tuberosity_si_mm
}

fn patella_points(p: &ReducedKneeParams, alpha: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>, Vector2<f64>) {
    let (s, c) = alpha.sin_cos();
    let normal = Vector2::new(c, -s);
    let superior = Vector2::new(s, c);
    let centre = normal * p.track_radius();
    let half = 0.5 * p.patella_height_mm;
    (centre, centre - superior * half, centre + superior * half, normal)
}

/// Path of a strap from `a` to `b` around a circle of radius `r` at the
/// origin: length, unit direction at `b` (pointing along the strap toward
/// `a`) and the wrapped angle.
fn wrapped_path(a: Vector2<f64>, b: Vector2<f64>, r: f64) -> (f64, Vector2<f64>, f64) {
    let ab = a - b;
    let len = ab.norm();
    let dir = ab / len;
    // Closest approach of the segment to the origin.
    let t = (-b.dot(&dir)).clamp(0.0, len);
    let closest = b + dir * t;
    if closest.norm() >= r || a.norm() <= r || b.norm() <= r {
        return (len, dir, 0.0);
    }
    // Tangent points: the strap leaves each end tangent to the circle on the
    // side the straight line passed.
    let side = (closest.x * -dir.y + closest.y * dir.x).signum();
    // Seen from the two ends, the tangent points lie on opposite rotational
    // senses of their own radius lines.
    let tangent = |q: Vector2<f64>, sense: f64| -> (Vector2<f64>, f64) {
        let d = q.norm();
        let l = (d * d - r * r).sqrt();
        let angle = q.y.atan2(q.x) + sense * (r / d).acos();
        (Vector2::new(angle.cos(), angle.sin()) * r, l)
    };
    let (ta, la) = tangent(a, side);
    let (tb, lb) = tangent(b, -side);
    let cross = ta.x * tb.y - ta.y * tb.x;
    let arc = cross.atan2(ta.dot(&tb)).abs();
    let dir_b = (tb - b).normalize();
    (la + lb + r * arc, dir_b, arc)
}

/// Solve the extensor geometry at `flexion_rad`, starting the root find
/// from `alpha_guess`.
pub fn geometry(p: &ReducedKneeParams, flexion_rad: f64, alpha_guess: f64) -> ExtensorGeometry {
    let tub = tibial_point(p, flexion_rad);
    let l2 = p.patellar_tendon_mm * p.patellar_tendon_mm;
    let g = |a: f64| (patella_points(p, a).1 - tub).norm_squared() - l2;
    // The tendon's distance grows as the patella rises (alpha falls) over
    // the working range; bracket around the guess and bisect.
    let (mut lo, mut hi) = (alpha_guess - 0.2, alpha_guess + 0.2);
    let mut widen = 0;
    while !(g(lo) > 0.0 && g(hi) < 0.0) && widen < 20 {
        lo -= 0.2;
        hi += 0.2;
        widen += 1;
    }
    let lo_bound = -PI * 0.75;
    let hi_bound = PI * 0.9;
    lo = lo.max(lo_bound);
    hi = hi.min(hi_bound);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-10 {
            break;
        }
    }
    let alpha = 0.5 * (lo + hi);
    let (centre, inferior, superior_pole, normal) = patella_points(p, alpha);
    let (quad_path_mm, quad_dir, wrap) = wrapped_path(p.quad_origin(), superior_pole, p.trochlea_radius_mm);
    let tendon_dir = (tub - inferior).normalize();
    ExtensorGeometry {
        patella_angle_rad: alpha,
        patella_centre: centre,
        quad_path_mm,
        quad_dir,
        tendon_dir,
        normal,
        tuberosity: tub,
        wrap_angle_rad: wrap,
    }
}

/// Static equilibrium of the point patella: patellar tendon tension and
/// P-F normal force for quadriceps tension `quad_n`.
pub fn equilibrium(g: &ExtensorGeometry, quad_n: f64) -> (f64, f64) {
    // quad·u_q + tendon·u_t + normal·n = 0, solved for (tendon, normal).
    let (ut, n, uq) = (g.tendon_dir, g.normal, g.quad_dir);
    let det = ut.x * n.y - ut.y * n.x;
    if det.abs() < 1e-9 || quad_n <= 0.0 {
        return (0.0, 0.0);
    }
    let rhs = -uq * quad_n;
    let tendon = (rhs.x * n.y - rhs.y * n.x) / det;
    let normal = (ut.x * rhs.y - ut.y * rhs.x) / det;
    (tendon.max(0.0), normal.max(0.0))
}

/// The reduced knee with the VIVO's F-E stage and S-I load control.
#[derive(Debug, Clone)]
pub struct ReducedKnee {
    params: ReducedKneeParams,
    flexion_deg: f64,
    stage: StagePi,
    compression_n: f64,
    alpha: f64,
    out: KneeOutputs,
}

impl ReducedKnee {
    /// A knee at `flexion_deg`, unloaded.
    pub fn new(params: ReducedKneeParams, flexion_deg: f64) -> Self {
        let mut k = ReducedKnee {
            params,
            flexion_deg,
            stage: StagePi::default(),
            compression_n: 0.0,
            alpha: -0.6,
            out: KneeOutputs::default(),
        };
        k.solve(0.0);
        k
    }

    fn solve(&mut self, quad_n: f64) {
        let p = &self.params;
        let g = geometry(p, self.flexion_deg.to_radians(), self.alpha);
        self.alpha = g.patella_angle_rad;
        let (tendon_n, pf_n) = equilibrium(&g, quad_n);
        let wrap_n = 2.0 * quad_n * (0.5 * g.wrap_angle_rad).sin();
        // The tendon pulls the tibia toward the patella; its moment about the
        // F-E axis is what the displacement-controlled F-E stage reacts.
        let pull = -g.tendon_dir * tendon_n;
        let moment_nmm = g.tuberosity.x * pull.y - g.tuberosity.y * pull.x;
        let c = g.patella_centre;
        self.out = KneeOutputs {
            quad_path_mm: g.quad_path_mm,
            pf_force_n: [0.0, pf_n, 0.0],
            tibial_load: [0.0, 0.0, -self.compression_n, moment_nmm * 1e-3, 0.0, 0.0],
            tf_kinematics: [self.flexion_deg, 0.0, 0.0, 0.0, 0.0, 0.0],
            pf_kinematics: [self.alpha.to_degrees(), 0.0, 0.0, 0.0, c.x, c.y],
            patellar_tendon_n: tendon_n,
            wrap_force_n: wrap_n,
            tf_contact_n: [0.5 * self.compression_n; 2],
            lowest_points_mm: [[-20.0, 0.0, 0.0], [20.0, 0.0, 0.0]],
        };
    }
}

impl KneeModel for ReducedKnee {
    fn name(&self) -> &'static str {
        "reduced-sagittal"
    }

    fn step(&mut self, targets: &VivoTargets, quad_tension_n: f64, dt_s: f64) -> KneeOutputs {
        let p = self.params;
        if let DofTarget::Displacement(target) = targets.dofs[dof::FLEXION] {
            self.flexion_deg += self.stage.rate(&p.flexion_stage, target, self.flexion_deg, dt_s) * dt_s;
        }
        let target_n = match targets.dofs[dof::SI] {
            DofTarget::Load(n) => n,
            DofTarget::Displacement(_) => self.compression_n,
        };
        let a = 1.0 - (-2.0 * PI * p.load_control_hz * dt_s).exp();
        self.compression_n += a * (target_n - self.compression_n);
        self.solve(quad_tension_n.max(0.0));
        self.out
    }

    fn outputs(&self) -> &KneeOutputs {
        &self.out
    }

    fn poses(&self) -> [Isometry3<f64>; 3] {
        // The state the last solve used: the flexion, the patella's angle
        // and its centre (the last two P-F outputs).
        let rot_x = |angle: f64| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle);
        let [.., cx, cy] = self.out.pf_kinematics;
        [
            Isometry3::identity(),
            Isometry3::from_parts(Translation3::identity(), rot_x(-self.flexion_deg.to_radians())),
            Isometry3::from_parts(Translation3::new(0.0, cx, cy), rot_x(-self.alpha)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tendon_length_is_kept() {
        let p = ReducedKneeParams::default();
        let mut guess = -0.6;
        for deg in (0..=120).step_by(10) {
            let g = geometry(&p, (deg as f64).to_radians(), guess);
            guess = g.patella_angle_rad;
            let (_, inf, _, _) = patella_points(&p, g.patella_angle_rad);
            let l = (inf - g.tuberosity).norm();
            assert!((l - p.patellar_tendon_mm).abs() < 1e-6, "{deg}°: {l}");
        }
    }

    #[test]
    fn quadriceps_lengthens_with_flexion_with_a_plausible_moment_arm() {
        let p = ReducedKneeParams::default();
        let g0 = geometry(&p, 0.0, -0.6);
        let g80 = geometry(&p, 80f64.to_radians(), g0.patella_angle_rad);
        let elongation = g80.quad_path_mm - g0.quad_path_mm;
        let arm = elongation / 80f64.to_radians();
        assert!((25.0..60.0).contains(&arm), "mean moment arm {arm} mm");
    }

    #[test]
    fn patella_in_equilibrium_and_pf_force_grows_with_flexion() {
        let p = ReducedKneeParams::default();
        let mut last = 0.0;
        let mut guess = -0.6;
        for deg in [15.0, 30.0, 45.0, 60.0] {
            let g = geometry(&p, f64::to_radians(deg), guess);
            guess = g.patella_angle_rad;
            let (t, n) = equilibrium(&g, 1000.0);
            let sum = g.quad_dir * 1000.0 + g.tendon_dir * t + g.normal * n;
            assert!(sum.norm() < 1e-6, "{deg}°: residual {}", sum.norm());
            assert!(n > last, "{deg}°: {n} after {last}");
            last = n;
        }
    }

    #[test]
    fn stage_follows_flexion_target() {
        let mut k = ReducedKnee::new(ReducedKneeParams::default(), 0.0);
        let t = VivoTargets::study(30.0, 200.0, false);
        for _ in 0..3000 {
            k.step(&t, 0.0, 1e-3);
        }
        let o = k.outputs();
        assert!((o.tf_kinematics[0] - 30.0).abs() < 0.01);
        assert!((o.tibial_load[2] + 200.0).abs() < 0.01);
    }

    #[test]
    fn wrap_adds_length_over_a_circle() {
        let (l, dir, arc) = wrapped_path(Vector2::new(0.0, 100.0), Vector2::new(0.0, -100.0), 10.0);
        // Symmetric case: the strap wraps 2·asin(r/d) of the circle.
        assert!((arc - 2.0 * (0.1f64).asin()).abs() < 1e-9, "{arc}");
        let straight = 2.0 * (100.0f64.powi(2) - 100.0).sqrt();
        assert!((l - (straight + 10.0 * arc)).abs() < 1e-9);
        assert!(l > 200.0);
        assert!((dir.norm() - 1.0).abs() < 1e-12);
        let (l2, _, a2) = wrapped_path(Vector2::new(50.0, 100.0), Vector2::new(50.0, -100.0), 10.0);
        assert_eq!(a2, 0.0);
        assert!((l2 - 200.0).abs() < 1e-12);
    }
}

//! Joint kinematics from tracker frames: the Grood–Suntay three-cylinder
//! decomposition of one rigid body relative to another (T-F: tibia relative
//! to femur; P-F: patella relative to femur), and the femoral condyles'
//! lowest points relative to the tibial resection plane.
//!
//! Frames: x medial-lateral (positive lateral), y anterior, z superior. The
//! chain's axes are e1 = the femur's x (flexion, M-L translation), e3 = the
//! moving body's z (I-E, S-I translation) and the floating axis
//! e2 = e3 × e1 (Ad-Ab, A-P translation). Signs: flexion positive when the
//! moving body's anterior axis turns inferiorly; varus (adduction) positive
//! when the moving body's z tilts toward −x of the femur; internal rotation
//! positive counter-clockwise about e3 seen from above. Translations are the
//! moving origin's offset from the femoral origin along e1, e2 and e3.

use firmware_protocol::{JointCoords, Pose};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A tracker pose as an isometry (mm).
pub fn isometry(p: &Pose) -> Isometry3<f64> {
    let [w, x, y, z] = p.q_wxyz.map(|v| v as f64);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    let [tx, ty, tz] = p.t_mm.map(|v| v as f64);
    Isometry3::from_parts(Translation3::new(tx, ty, tz), q)
}

/// Grood–Suntay coordinates of `moving` relative to `femur`, both in the
/// same (tracker) frame.
pub fn grood_suntay(femur: &Isometry3<f64>, moving: &Isometry3<f64>) -> JointCoords {
    let xf = femur.rotation * Vector3::x();
    let yf = femur.rotation * Vector3::y();
    let zf = femur.rotation * Vector3::z();
    let xm = moving.rotation * Vector3::x();
    let ym = moving.rotation * Vector3::y();
    let e1 = xf;
    let e3 = moving.rotation * Vector3::z();
    let cross = e3.cross(&e1);
    // At ±90° Ad-Ab the floating axis is undefined; fall back to the femur's y.
    let e2 = if cross.norm() > 1e-9 { cross.normalize() } else { yf };
    let flexion = (-e2.dot(&zf)).atan2(e2.dot(&yf));
    let varus = (-e1.dot(&e3)).clamp(-1.0, 1.0).asin();
    let internal = (e2.dot(&xm)).atan2(e2.dot(&ym));
    let d = moving.translation.vector - femur.translation.vector;
    JointCoords {
        flexion_deg: flexion.to_degrees() as f32,
        varus_deg: varus.to_degrees() as f32,
        internal_deg: internal.to_degrees() as f32,
        ml_mm: d.dot(&e1) as f32,
        ap_mm: d.dot(&e2) as f32,
        si_mm: d.dot(&e3) as f32,
    }
}

/// The femoral condyles as spheres in the femoral implant frame, for the
/// lowest-point calculation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CondyleParams {
    /// Medial condyle centre (mm, femoral frame).
    pub medial_centre_mm: [f64; 3],
    /// Lateral condyle centre (mm, femoral frame).
    pub lateral_centre_mm: [f64; 3],
    /// Condyle radius in the contact region (mm).
    pub radius_mm: f64,
}

impl Default for CondyleParams {
    /// Centres ±21 mm from the implant origin, 27 mm mid-condyle radius (the
    /// tka-dm implant set's measured dimensions).
    fn default() -> Self {
        CondyleParams {
            medial_centre_mm: [-21.0, 0.0, 0.0],
            lateral_centre_mm: [21.0, 0.0, 0.0],
            radius_mm: 27.0,
        }
    }
}

/// Lowest points of the medial and lateral condyles in the tibial frame
/// `[ml, ap, si]` (mm): each condyle's point closest to the tibial
/// resection plane (the tibia's x-y plane).
pub fn lowest_points(femur: &Isometry3<f64>, tibia: &Isometry3<f64>, c: &CondyleParams) -> [[f64; 3]; 2] {
    let to_tibia = tibia.inverse() * femur;
    [c.medial_centre_mm, c.lateral_centre_mm].map(|centre| {
        let p = to_tibia * Point3::from(Vector3::from(centre));
        [p.x, p.y, p.z - c.radius_mm]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot(axis: Vector3<f64>, deg: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians())
    }

    #[test]
    fn pure_flexion_and_translation() {
        let femur = Isometry3::identity();
        // The sim's convention: flexion θ rotates the tibia by −θ about x.
        let tibia = Isometry3::from_parts(Translation3::new(1.0, 2.0, 3.0), rot(Vector3::x(), -40.0));
        let g = grood_suntay(&femur, &tibia);
        assert!((g.flexion_deg - 40.0).abs() < 1e-4, "{g:?}");
        assert!(g.varus_deg.abs() < 1e-4 && g.internal_deg.abs() < 1e-4);
        assert!((g.ml_mm - 1.0).abs() < 1e-4);
    }

    #[test]
    fn chain_order_recovers_each_angle() {
        // Build flexion about e1, then varus about the floating axis, then
        // internal rotation about the tibial axis, and decompose again.
        let femur = Isometry3::from_parts(Translation3::new(5.0, -3.0, 7.0), rot(Vector3::z(), 20.0));
        let (f, v, i) = (35.0, 4.0, -7.0);
        let r = femur.rotation * rot(Vector3::x(), -f) * rot(Vector3::y(), -v) * rot(Vector3::z(), i);
        let tibia = Isometry3::from_parts(Translation3::new(5.0, -3.0, 7.0), r);
        let g = grood_suntay(&femur, &tibia);
        assert!((g.flexion_deg as f64 - f).abs() < 1e-3, "{g:?}");
        assert!((g.varus_deg as f64 - v).abs() < 1e-3, "{g:?}");
        assert!((g.internal_deg as f64 - i).abs() < 1e-3, "{g:?}");
    }

    #[test]
    fn lowest_points_in_extension() {
        let c = CondyleParams::default();
        let lp = lowest_points(&Isometry3::identity(), &Isometry3::translation(0.0, 0.0, -30.0), &c);
        assert_eq!(lp[0], [-21.0, 0.0, 3.0]);
        assert_eq!(lp[1], [21.0, 0.0, 3.0]);
    }
}

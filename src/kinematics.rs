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

/// One sagittal arc of a condyle's J-curve, femoral frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SagittalArc {
    /// Arc centre `[y (anterior), z (superior)]` (mm).
    pub centre_yz_mm: [f64; 2],
    /// Arc radius (mm).
    pub radius_mm: f64,
    /// Sagittal normal angle where this arc ends and the next begins
    /// (degrees; 0 = distal, 90 = posterior).
    pub to_deg: f64,
}

/// The femoral condyles in the femoral implant frame, for the lowest-point
/// calculation: spheres (`*_centre_mm`, `radius_mm`), or, when a condyle's
/// `*_arcs` are given, its sagittal J-curve (arcs distal to posterior) swept
/// by a coronal circle of `coronal_radius_mm` at the M-L position of its
/// centre: the implant's own geometry, whose lowest point moves along the
/// curve with flexion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CondyleParams {
    /// Medial condyle centre (mm, femoral frame); with arcs only its x.
    pub medial_centre_mm: [f64; 3],
    /// Lateral condyle centre (mm, femoral frame); with arcs only its x.
    pub lateral_centre_mm: [f64; 3],
    /// Sphere radius in the contact region (mm), without arcs.
    pub radius_mm: f64,
    /// Medial sagittal J-curve, distal to posterior (empty: sphere).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub medial_arcs: Vec<SagittalArc>,
    /// Lateral sagittal J-curve, distal to posterior (empty: sphere).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lateral_arcs: Vec<SagittalArc>,
    /// Coronal radius of condyles given by arcs (mm).
    pub coronal_radius_mm: f64,
}

impl Default for CondyleParams {
    /// Spheres: centres ±21 mm from the implant origin, 27 mm mid-condyle
    /// radius (the tka-dm implant set's measured dimensions).
    fn default() -> Self {
        CondyleParams {
            medial_centre_mm: [-21.0, 0.0, 0.0],
            lateral_centre_mm: [21.0, 0.0, 0.0],
            radius_mm: 27.0,
            medial_arcs: Vec::new(),
            lateral_arcs: Vec::new(),
            coronal_radius_mm: 25.0,
        }
    }
}

impl CondyleParams {
    /// The J-curves of a parametric femoral component (the simulated rig's
    /// implant): what a lab enters from its implant's CAD geometry.
    pub fn from_parametric(f: &sim_backend::mesh::FemurDims) -> Self {
        let arcs = |side: f64| {
            f.sagittal_arcs(side)
                .iter()
                .map(|&((cy, cz), r, to)| SagittalArc {
                    centre_yz_mm: [cy, cz],
                    radius_mm: r,
                    to_deg: to,
                })
                .collect()
        };
        CondyleParams {
            medial_centre_mm: [-f.condyle_ml, 0.0, 0.0],
            lateral_centre_mm: [f.condyle_ml, 0.0, 0.0],
            radius_mm: f.r_mid,
            medial_arcs: arcs(-1.0),
            lateral_arcs: arcs(1.0),
            coronal_radius_mm: f.r_coronal,
        }
    }

    /// Check the geometry: positive radii, arcs in ascending normal angle.
    /// The error names the key (below `kinematics.`), the value and why.
    pub fn validate(&self) -> Result<(), (String, f64, &'static str)> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((key.to_string(), v, "must be positive and finite"))
            }
        };
        positive("radius_mm", self.radius_mm)?;
        positive("coronal_radius_mm", self.coronal_radius_mm)?;
        for (name, arcs) in [("medial_arcs", &self.medial_arcs), ("lateral_arcs", &self.lateral_arcs)] {
            let mut last = f64::NEG_INFINITY;
            for (k, a) in arcs.iter().enumerate() {
                positive(&format!("{name}[{k}].radius_mm"), a.radius_mm)?;
                if !(a.to_deg.is_finite() && a.to_deg > last) {
                    return Err((
                        format!("{name}[{k}].to_deg"),
                        a.to_deg,
                        "arcs must run distal to posterior (ascending to_deg)",
                    ));
                }
                last = a.to_deg;
                for (j, c) in a.centre_yz_mm.iter().enumerate() {
                    if !c.is_finite() {
                        return Err((format!("{name}[{k}].centre_yz_mm[{j}]"), *c, "must be finite"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Lowest point of one condyle in the femoral frame, for the tibia's
/// inferior direction `down` (unit, femoral frame).
fn condyle_lowest(
    centre: &[f64; 3],
    arcs: &[SagittalArc],
    coronal: f64,
    radius: f64,
    down: &Vector3<f64>,
) -> Vector3<f64> {
    if arcs.is_empty() {
        return Vector3::from(*centre) + down * radius;
    }
    let sag = Vector3::new(0.0, down.y, down.z);
    let n = if sag.norm() > 1e-9 {
        sag.normalize()
    } else {
        -Vector3::z()
    };
    let alpha = (-n.y).atan2(-n.z).to_degrees();
    let arc = arcs.iter().find(|a| alpha <= a.to_deg).unwrap_or(&arcs[arcs.len() - 1]);
    let [cy, cz] = arc.centre_yz_mm;
    let spine = Vector3::new(centre[0], cy, cz) + n * (arc.radius_mm - coronal);
    spine + down * coronal
}

/// Lowest points of the medial and lateral condyles in the tibial frame
/// `[ml, ap, si]` (mm): each condyle's point closest to the tibial
/// resection plane (the tibia's x-y plane).
pub fn lowest_points(femur: &Isometry3<f64>, tibia: &Isometry3<f64>, c: &CondyleParams) -> [[f64; 3]; 2] {
    let to_tibia = tibia.inverse() * femur;
    let down = to_tibia.rotation.inverse() * -Vector3::z();
    [
        (&c.medial_centre_mm, &c.medial_arcs),
        (&c.lateral_centre_mm, &c.lateral_arcs),
    ]
    .map(|(centre, arcs)| {
        let p = condyle_lowest(centre, arcs, c.coronal_radius_mm, c.radius_mm, &down);
        let p = to_tibia * Point3::from(p);
        [p.x, p.y, p.z]
    })
}

/// Axial rotation of the tibia relative to the femur from the lowest
/// points, as fluoroscopic TKA studies report it (degrees, + tibia
/// external): see `sim_backend::knee::axial_rotation_deg`.
pub fn axial_rotation_deg(lowest: &[[f64; 3]; 2]) -> f64 {
    sim_backend::knee::axial_rotation_deg(lowest)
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
    fn j_curve_lowest_point_follows_the_active_arc() {
        // Medial: one arc, centre 10 mm above the origin, radius 30 mm;
        // lateral: a sphere. At 40° flexion the arc's lowest point lies at
        // y' = c_y cos θ − c_z sin θ in the tibial frame.
        let arc = |cy: f64, cz: f64, r: f64, to: f64| SagittalArc {
            centre_yz_mm: [cy, cz],
            radius_mm: r,
            to_deg: to,
        };
        let c = CondyleParams {
            medial_arcs: vec![arc(0.0, 10.0, 30.0, 20.0), arc(-2.0, 10.0, 20.0, 140.0)],
            ..CondyleParams::default()
        };
        c.validate().unwrap();
        let th = 40f64.to_radians();
        let tibia = Isometry3::from_parts(Translation3::identity(), rot(Vector3::x(), -40.0));
        let lp = lowest_points(&Isometry3::identity(), &tibia, &c);
        let (cy, cz) = (-2.0, 10.0);
        assert!((lp[0][1] - (cy * th.cos() - cz * th.sin())).abs() < 1e-9, "{lp:?}");
        assert!(
            (lp[0][2] - (cy * th.sin() + cz * th.cos() - 20.0)).abs() < 1e-9,
            "{lp:?}"
        );
        assert!((lp[0][0] + 21.0).abs() < 1e-9);
        // at 10° the distal arc is active
        let tibia = Isometry3::from_parts(Translation3::identity(), rot(Vector3::x(), -10.0));
        let lp = lowest_points(&Isometry3::identity(), &tibia, &c);
        let th = 10f64.to_radians();
        assert!((lp[0][2] - (10.0 * th.cos() - 30.0)).abs() < 1e-9, "{lp:?}");
    }

    #[test]
    fn arcs_out_of_order_are_refused_naming_the_arc() {
        let arc = |radius_mm: f64, to_deg: f64| SagittalArc {
            centre_yz_mm: [0.0, 0.0],
            radius_mm,
            to_deg,
        };
        let c = CondyleParams {
            lateral_arcs: vec![arc(30.0, 50.0), arc(20.0, 40.0)],
            ..CondyleParams::default()
        };
        let (key, value, _) = c.validate().unwrap_err();
        assert_eq!((key.as_str(), value), ("lateral_arcs[1].to_deg", 40.0));
    }

    #[test]
    fn axial_rotation_sign_is_tibial_external_positive() {
        // The femur turned 5° internally (counter-clockwise from above, a
        // right knee) on the tibia: its lateral condyle ahead.
        let psi = 5f64.to_radians();
        let lp = [
            [-22.0 * psi.cos(), -22.0 * psi.sin(), 0.0],
            [22.0 * psi.cos(), 22.0 * psi.sin(), 0.0],
        ];
        assert!((axial_rotation_deg(&lp) - 5.0).abs() < 1e-9);
        // Consistent with the Grood–Suntay I-E: a tibia rotated 5°
        // internally (its own z, counter-clockwise from above) reads −5°.
        let tibia = Isometry3::from_parts(Translation3::new(0.0, 0.0, -30.0), rot(Vector3::z(), 5.0));
        let femur = Isometry3::identity();
        assert!((grood_suntay(&femur, &tibia).internal_deg - 5.0).abs() < 1e-4);
        let lp = lowest_points(&femur, &tibia, &CondyleParams::default());
        assert!((axial_rotation_deg(&lp) + 5.0).abs() < 1e-9, "{lp:?}");
    }

    #[test]
    fn lowest_points_in_extension() {
        let c = CondyleParams::default();
        let lp = lowest_points(&Isometry3::identity(), &Isometry3::translation(0.0, 0.0, -30.0), &c);
        assert_eq!(lp[0], [-21.0, 0.0, 3.0]);
        assert_eq!(lp[1], [21.0, 0.0, 3.0]);
    }
}

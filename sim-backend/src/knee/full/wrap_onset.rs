//! What moves the quadriceps strap's wrap onset (issue 21). For a solved
//! patella pose this module measures, in the sagittal plane, how far the
//! strap's path is from touching the femur under the model's line model (a
//! line of zero width over the groove arc's cylinder) and under each
//! refinement a real strap brings:
//!
//! * **band on the flanks**: a flat band 6 mm wide cannot reach the floor of
//!   a V-groove; it rests on the flanks at ±w/2, [`band_lift_mm`] above the
//!   floor (adopted in the model: [`super::FullKneeParams::wrap_band_flanks`]);
//! * **proximal surface**: the straight groove and the anterior cortex above
//!   the arc (the femur proximal to the implant's flange), which the
//!   cylinder does not contain;
//! * **carriage**: the actuator as a translator whose clamp runs along the
//!   fixed line of action toward the knee by the quadriceps elongation,
//!   instead of the strap pointing at a fixed reference point;
//! * **bending**: a strap with bending stiffness EI leaves a clamped end
//!   along the fixture's S-I axis and turns toward the far end over
//!   λ = √(EI/T); far from the clamp its line is displaced by ≈ λ·sin α
//!   toward the clamp axis (α the angle between the two).
//!
//! A clearance is in mm: positive, the strap is that far from the femur;
//! negative, it wraps. The wrap onset of a DKB is where the clearance of
//! the flexing branch first turns negative.

use super::model::FullKnee;
use super::straps::WrapCylinder;
pub use super::wrap_path::band_lift_mm;
use nalgebra::{Isometry3, Vector3};

/// Sagittal clearances of the quadriceps strap from the femur (mm; negative:
/// wrapping), one per mechanism of the module doc.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrapClearance {
    /// Line over the groove arc's cylinder, without the band lift (the
    /// model before issue 21).
    pub line_mm: f64,
    /// Band resting on the groove's flanks (the cylinder grown by
    /// [`band_lift_mm`]).
    pub band_mm: f64,
    /// Band against the straight groove and anterior cortex proximal to the
    /// arc (infinite when the strap does not span them).
    pub proximal_mm: f64,
    /// Band with the clamp on the actuator's carriage, moved toward the knee
    /// by the elongation.
    pub carriage_mm: f64,
    /// Band with a bending strap (the departure line displaced toward the
    /// fixture's S-I axis by λ·sin α).
    pub bending_mm: f64,
}

impl StrapClearance {
    /// The clearances in the order of [`MECHANISMS`].
    pub fn values(&self) -> [f64; 5] {
        [
            self.line_mm,
            self.band_mm,
            self.proximal_mm,
            self.carriage_mm,
            self.bending_mm,
        ]
    }
}

/// Names of the mechanisms, in the order of [`StrapClearance::values`].
pub const MECHANISMS: [&str; 5] = ["line", "band", "proximal", "carriage", "bending"];

/// Sagittal (y, z) distance from `c` to the segment `q`–`a`.
fn segment_distance(q: (f64, f64), a: (f64, f64), c: (f64, f64)) -> f64 {
    let seg = (a.0 - q.0, a.1 - q.1);
    let l2 = (seg.0 * seg.0 + seg.1 * seg.1).max(1e-12);
    let s = (((c.0 - q.0) * seg.0 + (c.1 - q.1) * seg.1) / l2).clamp(0.0, 1.0);
    let p = (q.0 + s * seg.0 - c.0, q.1 + s * seg.1 - c.1);
    (p.0 * p.0 + p.1 * p.1).sqrt()
}

/// Clearance of the sagittal segment `q`–`a` from `cyl` (mm; negative when
/// it passes inside).
pub fn cylinder_clearance(q: &Vector3<f64>, a: &Vector3<f64>, cyl: &WrapCylinder) -> f64 {
    segment_distance((q.y, q.z), (a.y, a.z), (cyl.cy, cyl.cz)) - cyl.r
}

/// Clearance of the segment `q`–`a` from the vertical strip `y = y0` for
/// `z0 ≤ z ≤ z1` (the straight groove and cortex), anterior positive;
/// infinite where the segment does not span the strip's heights.
fn strip_clearance(q: &Vector3<f64>, a: &Vector3<f64>, y0: f64, z0: f64, z1: f64) -> f64 {
    let (lo, hi) = (q.z.min(a.z).max(z0), q.z.max(a.z).min(z1));
    if lo > hi || (a.z - q.z).abs() < 1e-9 {
        return f64::INFINITY;
    }
    let y_at = |z: f64| q.y + (a.y - q.y) * (z - q.z) / (a.z - q.z);
    y_at(lo).min(y_at(hi)) - y0
}

/// The strap geometry of one knee, for [`WrapOnset::clearance`].
#[derive(Debug, Clone, Copy)]
pub struct WrapOnset {
    /// Quadriceps hinge in the patella frame.
    hinge_local: Vector3<f64>,
    /// Fixed reference point of the line model (femur frame).
    reference: Vector3<f64>,
    /// Unit direction of the actuator's line of action, toward the
    /// reference point.
    line_dir: Vector3<f64>,
    /// Wrap cylinder of the line model (no band lift).
    cylinder: WrapCylinder,
    /// Band lift on the flanks (mm).
    lift: f64,
    /// Straight groove: A-P of its floor and its S-I extent (bottom, top).
    strip: (f64, f64, f64),
    /// Half the strap thickness (mm).
    half_thickness: f64,
    /// Strap bending stiffness EI (N·mm²).
    bending_n_mm2: f64,
}

impl WrapOnset {
    /// The geometry of `knee` with a strap bending stiffness of
    /// `bending_n_mm2` (N·mm²; the solid 6 × 3 mm Kevlar section's
    /// E·w·t³/12 is the upper bound, [`Self::solid_bending_n_mm2`]).
    pub fn of(knee: &FullKnee, bending_n_mm2: f64) -> Self {
        let p = &knee.p;
        let f = &p.implant.femur;
        let line_dir = p.quad_line_dir();
        let (gy, gz) = f.groove_centre();
        WrapOnset {
            hinge_local: knee.quad_local,
            reference: knee.quad_ref,
            line_dir,
            cylinder: WrapCylinder {
                cy: gy,
                cz: gz,
                r: f.r_trochlea + p.wrap_offset_mm,
            },
            lift: band_lift_mm(f, 0.5 * p.strap_width_mm),
            strip: (f.groove_ap, f.groove_arc_top, f.groove_top + f.anterior_extension),
            half_thickness: 0.5 * p.strap_thickness_mm,
            bending_n_mm2,
        }
    }

    /// E·w·t³/12 of the solid strap section of `knee` (N·mm²).
    pub fn solid_bending_n_mm2(knee: &FullKnee) -> f64 {
        let p = &knee.p;
        p.strap_modulus_gpa * 1000.0 * p.strap_width_mm * p.strap_thickness_mm.powi(3) / 12.0
    }

    /// The quadriceps hinge in the femur frame for the patella pose
    /// `patella` (femur frame).
    pub fn hinge(&self, patella: &Isometry3<f64>) -> Vector3<f64> {
        (patella * nalgebra::Point3::from(self.hinge_local)).coords
    }

    /// Clearances for the patella pose `patella`, quadriceps tension
    /// `tension_n` and quadriceps elongation since extension
    /// `elongation_mm`.
    pub fn clearance(&self, patella: &Isometry3<f64>, tension_n: f64, elongation_mm: f64) -> StrapClearance {
        let q = self.hinge(patella);
        let a = self.reference;
        let band = WrapCylinder {
            r: self.cylinder.r + self.lift,
            ..self.cylinder
        };
        let clamp = a - self.line_dir * elongation_mm;
        let d = (a - q).normalize();
        let axis = patella.rotation * Vector3::z();
        let lambda = (self.bending_n_mm2 / tension_n.max(1.0)).sqrt();
        let q_bent = q + (axis - d * axis.dot(&d)) * lambda;
        let (y0, z0, z1) = self.strip;
        StrapClearance {
            line_mm: cylinder_clearance(&q, &a, &self.cylinder),
            band_mm: cylinder_clearance(&q, &a, &band),
            proximal_mm: strip_clearance(&q, &a, y0 + self.lift + self.half_thickness, z0, z1),
            carriage_mm: cylinder_clearance(&q, &clamp, &band),
            bending_mm: cylinder_clearance(&q_bent, &a, &band),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::FemurDims;

    #[test]
    fn a_band_rests_on_the_flanks_above_the_floor() {
        let f = FemurDims::default();
        assert_eq!(band_lift_mm(&f, 0.0), 0.0);
        let lift = band_lift_mm(&f, 3.0);
        // 148° sulcus, 5 mm rounding: tan 16° · (√34 − 5) = 0.238 mm
        assert!((lift - 0.2867 * (34f64.sqrt() - 5.0)).abs() < 1e-3, "{lift}");
        assert!(band_lift_mm(&f, 6.0) > lift);
        assert!(band_lift_mm(&f, 1e3) <= f.groove_depth + 1e-9);
    }

    #[test]
    fn clearances_have_the_sign_of_contact() {
        let cyl = WrapCylinder {
            cy: 0.0,
            cz: 0.0,
            r: 10.0,
        };
        let a = Vector3::new(0.0, 0.0, 300.0);
        assert!(
            (cylinder_clearance(&Vector3::new(0.0, 15.0, -5.0), &Vector3::new(0.0, 15.0, 300.0), &cyl) - 5.0).abs()
                < 1e-9
        );
        assert!(cylinder_clearance(&Vector3::new(0.0, 5.0, -20.0), &a, &cyl) < 0.0);
        // the strip: a line 2 mm in front of it, and one not reaching it
        let s = strip_clearance(
            &Vector3::new(0.0, 12.0, -5.0),
            &Vector3::new(0.0, 12.0, 300.0),
            10.0,
            0.0,
            50.0,
        );
        assert!((s - 2.0).abs() < 1e-9);
        let none = strip_clearance(
            &Vector3::new(0.0, 12.0, 60.0),
            &Vector3::new(0.0, 12.0, 300.0),
            10.0,
            0.0,
            50.0,
        );
        assert!(none.is_infinite());
    }
}

//! The quadriceps strap's path over the whole anterior femur (issue 21):
//! the groove arc's cylinder of [`super::straps::quad_path`] **and** the
//! straight groove with the anterior cortex above it, up to the top of the
//! cortex. The cylinder alone lets a strap that leaves the patella in front
//! of the arc and runs up and back toward the actuator pass through the
//! femur proximal to the arc (baja from 72° flexion, neutral from 101°,
//! 5° and 3° before it touches the arc); here it bends over that surface
//! instead: tangent – arc – up the straight groove – over its top edge –
//! straight to the reference point, a taut string over the convex hull.

use super::straps::{QuadPath, WrapCylinder, quad_path};
use crate::mesh::FemurDims;
use nalgebra::Vector3;

/// How far above the groove floor a flat band of half-width `half_width_mm`
/// rests on the trochlear flanks of `f` (mm): the groove section's height
/// `tan((180° − sulcus)/2)·(√(u² + b²) − b)` (b the floor rounding) at
/// u = the half-width, limited to the facets.
pub fn band_lift_mm(f: &FemurDims, half_width_mm: f64) -> f64 {
    let slope = ((180.0 - f.sulcus_angle_deg) * 0.5).to_radians().tan();
    let b = f.groove_rounding;
    let u = half_width_mm.clamp(0.0, f.facet_half_width());
    slope * ((u * u + b * b).sqrt() - b)
}

/// The wrap obstacle: the groove arc's cylinder and the straight groove
/// tangent to its anterior point, from the arc's centre height up to
/// `top_z` (femur frame, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrooveObstacle {
    /// The arc's cylinder (radius including the strap's half thickness and
    /// the band's lift).
    pub cylinder: WrapCylinder,
    /// S-I of the top edge of the straight groove and cortex.
    pub top_z: f64,
}

impl GrooveObstacle {
    /// A-P of the straight part (the cylinder's anterior tangent).
    fn front_y(&self) -> f64 {
        self.cylinder.cy + self.cylinder.r
    }

    /// Whether the sagittal segment `q`–`a` passes behind the straight part
    /// (into the femur) between the arc's centre height and the top.
    fn crosses_front(&self, q: (f64, f64), a: (f64, f64)) -> bool {
        let (z0, z1) = (self.cylinder.cz, self.top_z);
        let (lo, hi) = (q.1.min(a.1).max(z0), q.1.max(a.1).min(z1));
        if lo > hi || (a.1 - q.1).abs() < 1e-12 {
            return false;
        }
        let y_at = |z: f64| q.0 + (a.0 - q.0) * (z - q.1) / (a.1 - q.1);
        y_at(lo).min(y_at(hi)) < self.front_y()
    }
}

/// Path of the strap from `q` (patella hinge) to `a` (reference point),
/// both in the femur frame, over `obs`. Equal to [`quad_path`] over the
/// cylinder whenever that path stays clear of the straight part.
pub fn groove_path(q: &Vector3<f64>, a: &Vector3<f64>, obs: &GrooveObstacle) -> QuadPath {
    let arc = quad_path(q, a, &obs.cylinder);
    let front = obs.front_y();
    let (q2, a2) = ((q.y, q.z), (a.y, a.z));
    if (q.y <= front && q.z >= obs.cylinder.cz) || q.z >= obs.top_z {
        // the hinge behind the straight part or above it: the arc alone
        return arc;
    }
    // Where the path leaves the obstacle toward `a`: the cylinder's tangent
    // point (back along the direction to `a`) or the hinge itself.
    let leave = if arc.wrap_angle > 0.0 {
        tangent_point_towards(a2, &obs.cylinder)
    } else {
        q2
    };
    if !obs.crosses_front(leave, a2) {
        return arc;
    }
    // Over the top edge C: q → (arc) → straight part → C → a.
    let c2 = (front, obs.top_z);
    let sub = quad_path(q, &Vector3::new(q.x, c2.0, c2.1), &obs.cylinder);
    let l_sub = sub.length; // sagittal: the end shares the hinge's M-L
    let ca = (a2.0 - c2.0, a2.1 - c2.1);
    let l_ca = (ca.0 * ca.0 + ca.1 * ca.1).sqrt();
    let l2d = l_sub + l_ca;
    let dx = a.x - q.x;
    let slope = dx / l2d.max(1e-12);
    let d_q = sub.dir_at_patella;
    let dir_at_patella = Vector3::new(slope, d_q.y, d_q.z).normalize();
    let dir_to_a = Vector3::new(slope * l_ca, ca.0, ca.1) / (l_ca * (1.0 + slope * slope).sqrt()).max(1e-12);
    let turn = (d_q.y * ca.0 + d_q.z * ca.1) / l_ca.max(1e-12);
    QuadPath {
        length: (l2d * l2d + dx * dx).sqrt(),
        dir_at_patella,
        wrap_angle: turn.clamp(-1.0, 1.0).acos(),
        wrap_force_per_n: dir_to_a - dir_at_patella,
    }
}

/// The point where a taut strap from the far end `a` touches `cyl` on its
/// anterior side (sagittal y, z).
fn tangent_point_towards(a: (f64, f64), cyl: &WrapCylinder) -> (f64, f64) {
    let ap = (a.0 - cyl.cy, a.1 - cyl.cz);
    let da = (ap.0 * ap.0 + ap.1 * ap.1).sqrt();
    if da <= cyl.r {
        return (cyl.cy + cyl.r, cyl.cz);
    }
    // the anterior one of the two tangent points
    let base = ap.1.atan2(ap.0);
    let off = (cyl.r / da).acos();
    let t1 = (cyl.cy + cyl.r * (base - off).cos(), cyl.cz + cyl.r * (base - off).sin());
    let t2 = (cyl.cy + cyl.r * (base + off).cos(), cyl.cz + cyl.r * (base + off).sin());
    if t1.0 >= t2.0 { t1 } else { t2 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obstacle() -> GrooveObstacle {
        GrooveObstacle {
            cylinder: WrapCylinder {
                cy: 0.0,
                cz: 0.0,
                r: 10.0,
            },
            top_z: 50.0,
        }
    }

    #[test]
    fn clear_of_the_front_it_is_the_arc_path() {
        let obs = obstacle();
        let a = Vector3::new(0.0, 15.0, 300.0);
        for q in [Vector3::new(1.0, 14.0, -10.0), Vector3::new(0.0, 3.0, -14.0)] {
            let p = groove_path(&q, &a, &obs);
            assert_eq!(p, quad_path(&q, &a, &obs.cylinder));
        }
    }

    #[test]
    fn a_strap_running_up_and_back_bends_over_the_top_edge() {
        let obs = obstacle();
        // in front of the arc, toward a point far behind the front: the
        // straight line crosses the straight part (y < 10 at z = 50)
        let q = Vector3::new(0.0, 14.0, -5.0);
        let a = Vector3::new(0.0, -40.0, 300.0);
        assert_eq!(quad_path(&q, &a, &obs.cylinder).wrap_angle, 0.0);
        let p = groove_path(&q, &a, &obs);
        assert!(p.wrap_angle > 0.01, "{p:?}");
        let c = Vector3::new(0.0, 10.0, 50.0);
        let expect = (c - q).norm() + (a - c).norm();
        assert!((p.length - expect).abs() < 1e-9, "{} vs {expect}", p.length);
        // the force on the femur: T(e_a − e_q), pointing into the femur
        assert!(p.wrap_force_per_n.y < 0.0);
        assert!((p.wrap_force_per_n.norm() - 2.0 * (p.wrap_angle / 2.0).sin()).abs() < 1e-9);
    }

    #[test]
    fn the_path_is_continuous_across_the_onsets() {
        let obs = obstacle();
        let a = Vector3::new(2.0, -30.0, 300.0);
        let mut last: Option<QuadPath> = None;
        // the hinge swept on a circle of 16 mm from in front of the
        // straight part down around the arc: corner only, arc and corner
        let mut kinds = [false; 2];
        for i in 0..=400 {
            let ang = 0.5 - 1.9 * i as f64 / 400.0;
            let q = Vector3::new(0.0, 16.0 * ang.cos(), 16.0 * ang.sin());
            let arc = quad_path(&q, &a, &obs.cylinder);
            let p = groove_path(&q, &a, &obs);
            if let Some(l) = last {
                assert!(
                    (p.length - l.length).abs() < 0.2,
                    "step {i}: {} → {}",
                    l.length,
                    p.length
                );
                assert!((p.dir_at_patella - l.dir_at_patella).norm() < 0.05, "step {i}");
            }
            kinds[usize::from(arc.wrap_angle > 0.0)] |= p != arc;
            last = Some(p);
        }
        assert_eq!(
            kinds,
            [true, true],
            "the sweep covers the corner with and without the arc"
        );
    }
}

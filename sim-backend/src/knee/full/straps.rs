//! The two Kevlar straps: the quadriceps strap from the actuator's
//! line-of-action reference point to the top of the patella fixture,
//! wrapping the femur's trochlear cylinder in deep flexion, and the patellar
//! tendon from the bottom of the fixture to the tibial tuberosity slot.
//! Hinged ends: each strap resists the patella's rotation out of the
//! strap's plane (in-plane bending) and, weakly, twist about its length.

use nalgebra::Vector3;

/// The wrap obstacle: a cylinder along the femoral M-L axis, given by its
/// sagittal centre (y, z) and radius (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrapCylinder {
    /// Centre A-P.
    pub cy: f64,
    /// Centre S-I.
    pub cz: f64,
    /// Radius.
    pub r: f64,
}

/// Geometry of the quadriceps strap path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadPath {
    /// Total length from the reference point to the patella hinge (mm).
    pub length: f64,
    /// Unit direction of the strap at the patella hinge (pointing away
    /// from the patella, along the strap).
    pub dir_at_patella: Vector3<f64>,
    /// Wrap angle (rad), 0 when straight.
    pub wrap_angle: f64,
    /// Force on the femur per newton of tension (zero when straight).
    pub wrap_force_per_n: Vector3<f64>,
}

fn cross2(a: (f64, f64), b: (f64, f64)) -> f64 {
    a.0 * b.1 - a.1 * b.0
}

/// Path of a strap from `q` (patella hinge) to `a` (reference point), both
/// in the femur frame, over `cyl`.
pub fn quad_path(q: &Vector3<f64>, a: &Vector3<f64>, cyl: &WrapCylinder) -> QuadPath {
    let straight = || {
        let d = a - q;
        let len = d.norm();
        QuadPath {
            length: len,
            dir_at_patella: d / len.max(1e-12),
            wrap_angle: 0.0,
            wrap_force_per_n: Vector3::zeros(),
        }
    };
    let qp = (q.y - cyl.cy, q.z - cyl.cz);
    let ap = (a.y - cyl.cy, a.z - cyl.cz);
    let dq = (qp.0 * qp.0 + qp.1 * qp.1).sqrt();
    let da = (ap.0 * ap.0 + ap.1 * ap.1).sqrt();
    if dq <= cyl.r * 1.0001 || da <= cyl.r * 1.0001 {
        return straight();
    }
    // Does the sagittal segment q→a pass closer than r to the centre?
    let seg = (ap.0 - qp.0, ap.1 - qp.1);
    let l2 = seg.0 * seg.0 + seg.1 * seg.1;
    let s = (-(qp.0 * seg.0 + qp.1 * seg.1) / l2.max(1e-12)).clamp(0.0, 1.0);
    let closest = (qp.0 + s * seg.0, qp.1 + s * seg.1);
    if closest.0 * closest.0 + closest.1 * closest.1 >= cyl.r * cyl.r {
        return straight();
    }
    // Wrap on the side away from the centre: counter-clockwise if the centre
    // lies left of q→a.
    let ccw = cross2(seg, (-qp.0, -qp.1)) > 0.0;
    let sgn = if ccw { 1.0 } else { -1.0 };
    let th_q = qp.1.atan2(qp.0) + sgn * (cyl.r / dq).acos();
    let th_a = ap.1.atan2(ap.0) - sgn * (cyl.r / da).acos();
    let mut delta = sgn * (th_a - th_q);
    let tau = std::f64::consts::TAU;
    delta = delta.rem_euclid(tau);
    if delta > std::f64::consts::PI {
        // Numerically a non-wrap; fall back.
        return straight();
    }
    let tq = (cyl.r * th_q.cos(), cyl.r * th_q.sin());
    let ta = (cyl.r * th_a.cos(), cyl.r * th_a.sin());
    let lq = (dq * dq - cyl.r * cyl.r).sqrt();
    let la = (da * da - cyl.r * cyl.r).sqrt();
    let l2d = lq + la + cyl.r * delta;
    let dx = a.x - q.x;
    let length = (l2d * l2d + dx * dx).sqrt();
    let slope = dx / l2d;
    let u_q = Vector3::new(slope * lq, tq.0 - qp.0, tq.1 - qp.1);
    let dir_at_patella = u_q / u_q.norm().max(1e-12);
    let u_a = Vector3::new(slope * la, ap.0 - ta.0, ap.1 - ta.1);
    let dir_to_a = u_a / u_a.norm().max(1e-12);
    // Force on the femur: tension pulling towards both free ends.
    let wrap_force_per_n = dir_to_a - dir_at_patella;
    QuadPath {
        length,
        dir_at_patella,
        wrap_angle: delta,
        wrap_force_per_n,
    }
}

/// Tension of a nearly inextensible strap: k·w·ln(1 + e^{(L−L0)/w}), a
/// smooth one-sided spring with a transition width `w` (mm) much smaller
/// than any stretch of interest. Returns (tension, dT/dL).
pub fn strap_tension(len: f64, rest: f64, k: f64, w: f64) -> (f64, f64) {
    let x = (len - rest) / w;
    if x > 30.0 {
        (k * (len - rest), k)
    } else if x < -30.0 {
        (0.0, 0.0)
    } else {
        let e = x.exp();
        (k * w * (1.0 + e).ln(), k * e / (1.0 + e))
    }
}

/// Elastic energy of [`strap_tension`] (N·mm), to second order.
pub fn strap_energy(len: f64, rest: f64, k: f64) -> f64 {
    let e = (len - rest).max(0.0);
    0.5 * k * e * e
}

/// Restoring moment of a strap hinge on the patella: the patella's hinge
/// axis `xp` should stay perpendicular to the strap direction `s` (in-plane
/// bending, stiffness `kb`) and to the far end's normal `s × w_far` (twist,
/// stiffness `kt`). Moments in N·mm for stiffnesses in N·mm/rad.
pub fn hinge_moment(xp: &Vector3<f64>, s: &Vector3<f64>, w_far: &Vector3<f64>, kb: f64, kt: f64) -> Vector3<f64> {
    let mut m = -xp.cross(s) * (kb * xp.dot(s));
    if let Some(n) = s.cross(w_far).try_normalize(1e-9) {
        m -= xp.cross(&n) * (kt * xp.dot(&n));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_when_clear_and_wraps_when_crossing() {
        let cyl = WrapCylinder {
            cy: 0.0,
            cz: 0.0,
            r: 10.0,
        };
        let a = Vector3::new(0.0, 20.0, 300.0);
        let clear = quad_path(&Vector3::new(0.0, 25.0, -10.0), &a, &cyl);
        assert_eq!(clear.wrap_angle, 0.0);
        let wrapped = quad_path(&Vector3::new(0.0, 5.0, -15.0), &a, &cyl);
        assert!(wrapped.wrap_angle > 0.1);
        let chord = (a - Vector3::new(0.0, 5.0, -15.0)).norm();
        assert!(wrapped.length > chord);
        // wrap force has magnitude 2 sin(angle/2)
        let m = wrapped.wrap_force_per_n.norm();
        assert!((m - 2.0 * (wrapped.wrap_angle / 2.0).sin()).abs() < 1e-6);
    }

    #[test]
    fn wrap_onset_is_continuous() {
        let cyl = WrapCylinder {
            cy: 0.0,
            cz: 0.0,
            r: 10.0,
        };
        let a = Vector3::new(0.0, 10.0, 300.0);
        let mut last: Option<f64> = None;
        for i in 0..200 {
            let q = Vector3::new(0.0, 14.0 - i as f64 * 0.01, -12.0);
            let p = quad_path(&q, &a, &cyl);
            if let Some(l) = last {
                assert!((p.length - l).abs() < 0.02);
            }
            last = Some(p.length);
        }
    }
}

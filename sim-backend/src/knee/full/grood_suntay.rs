//! The Grood–Suntay joint coordinate system (J. Biomech. Eng. 105, 1983) as
//! used by the VIVO and the tracker: F-E about the femoral M-L axis, Ad-Ab
//! about the floating axis, I-E about the distal body's S-I axis, with
//! translations along the same three axes.
//!
//! Frames are right-knee, x lateral, y anterior, z superior, so flexion is
//! a rotation about −x, varus about +y (floating), internal rotation about
//! +z. Coordinates here are radians and millimetres.

use nalgebra::{Rotation3, Vector3};

/// Rotation and origin of the distal body in the proximal frame for the
/// coordinates `q = [flexion, varus, internal, ml, ap, si]`.
pub fn pose(q: &[f64; 6]) -> (Rotation3<f64>, Vector3<f64>) {
    let r1 = Rotation3::from_axis_angle(&Vector3::x_axis(), -q[0]);
    let r2 = Rotation3::from_axis_angle(&Vector3::y_axis(), q[1]);
    let r3 = Rotation3::from_axis_angle(&Vector3::z_axis(), q[2]);
    let r = r1 * r2 * r3;
    let e1 = Vector3::x();
    let e3 = r * Vector3::z();
    let e2 = r1 * Vector3::y();
    (r, e1 * q[3] + e2 * q[4] + e3 * q[5])
}

/// Inverse of [`pose`].
pub fn coordinates(r: &Rotation3<f64>, t: &Vector3<f64>) -> [f64; 6] {
    let m = r.matrix();
    let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let b = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
    let e1 = Vector3::x();
    let e3 = r * Vector3::z();
    let e2 = Rotation3::from_axis_angle(&Vector3::x_axis(), a) * Vector3::y();
    let basis = nalgebra::Matrix3::from_columns(&[e1, e2, e3]);
    let d = basis.try_inverse().map(|inv| inv * t).unwrap_or(*t);
    [-a, b, c, d.x, d.y, d.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let q = [0.9, -0.05, 0.12, 1.5, -4.0, 2.5];
        let (r, t) = pose(&q);
        let back = coordinates(&r, &t);
        for k in 0..6 {
            assert!((q[k] - back[k]).abs() < 1e-12, "{k}: {} {}", q[k], back[k]);
        }
    }

    #[test]
    fn flexion_moves_the_tibial_shaft_posteriorly() {
        let (r, _) = pose(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let shaft = r * -Vector3::z();
        assert!(shaft.y < 0.0);
    }
}

/// Analytic twist Jacobian of [`pose`]: for each coordinate, the velocity
/// of the distal origin and the angular velocity per unit coordinate rate
/// (columns `[δo; δθ]`).
pub fn twist_jacobian(q: &[f64; 6]) -> nalgebra::SMatrix<f64, 6, 6> {
    let r1 = Rotation3::from_axis_angle(&Vector3::x_axis(), -q[0]);
    let r2 = Rotation3::from_axis_angle(&Vector3::y_axis(), q[1]);
    let e1 = Vector3::x();
    let e2 = r1 * Vector3::y();
    let e3 = r1 * r2 * Vector3::z();
    let w0 = -e1;
    let cols: [(Vector3<f64>, Vector3<f64>); 6] = [
        (w0.cross(&(e2 * q[4] + e3 * q[5])), w0),
        (e2.cross(&e3) * q[5], e2),
        (Vector3::zeros(), e3),
        (e1, Vector3::zeros()),
        (e2, Vector3::zeros()),
        (e3, Vector3::zeros()),
    ];
    let mut g = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    for (j, (v, w)) in cols.iter().enumerate() {
        for i in 0..3 {
            g[(i, j)] = v[i];
            g[(i + 3, j)] = w[i];
        }
    }
    g
}

/// Rotation vector of a small rotation from its skew part (accurate where
/// `scaled_axis` loses digits through `acos`).
pub fn small_rotvec(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let v = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let s = v.norm();
    if s < 1e-3 { v } else { r.scaled_axis() }
}

#[cfg(test)]
mod jac_tests {
    use super::*;

    #[test]
    fn twist_jacobian_matches_differences() {
        let q = [0.7, 0.05, -0.1, 1.0, 3.0, -2.0];
        let g = twist_jacobian(&q);
        let (r0, o0) = pose(&q);
        for j in 0..6 {
            let h = 1e-6;
            let mut qq = q;
            qq[j] += h;
            let (r1, o1) = pose(&qq);
            let dv = (o1 - o0) / h;
            let dw = small_rotvec(&(r1 * r0.inverse())) / h;
            for i in 0..3 {
                assert!((g[(i, j)] - dv[i]).abs() < 1e-4, "v {i} {j}");
                assert!((g[(i + 3, j)] - dw[i]).abs() < 1e-4, "w {i} {j}");
            }
        }
    }
}

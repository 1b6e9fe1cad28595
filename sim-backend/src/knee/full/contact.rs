//! Elastic-foundation contact of a polyethylene surface (its mesh vertices,
//! each carrying a third of its triangles' area) against the femur's
//! signed-distance field, with regularised Coulomb friction.
//!
//! For a vertex at p with overclosure d = −φ(p) and femoral normal
//! n = ∇φ/|∇φ|, the normal force is p(d)·a·n; friction opposes the slip
//! velocity v_t with −μ·p·a·v_t/√(|v_t|²+ε²) (stick below ε). The field is
//! sampled through per-vertex second-order Taylor models ([`LocalModels`])
//! so the residual is smooth within a solve and its tangent exact.

use super::foundation::Foundation;
use crate::mesh::{SignedDistanceField, TriMesh};
use nalgebra::{Matrix6, Rotation3, Vector3};

/// A polyethylene contact surface: points, areas and compartment labels.
#[derive(Debug, Clone)]
pub struct ContactSurface {
    /// Vertex positions in the body frame (mm).
    pub points: Vec<Vector3<f64>>,
    /// Vertex areas (mm²).
    pub areas: Vec<f64>,
    /// Compartment: 0 medial (x < 0 in a right knee), 1 lateral.
    pub side: Vec<u8>,
}

impl ContactSurface {
    /// From a mesh; the compartment is the sign of x relative to `split_x`.
    pub fn from_mesh(mesh: &TriMesh, split_x: f64) -> Self {
        let areas = mesh.vertex_areas();
        let side = mesh.vertices.iter().map(|v| u8::from(v.x >= split_x)).collect();
        ContactSurface {
            points: mesh.vertices.clone(),
            areas,
            side,
        }
    }
}

/// Friction settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Coulomb coefficient.
    pub mu: f64,
    /// Regularisation slip speed (mm/s).
    pub eps: f64,
}

/// Result of one contact evaluation, in the femur frame, moments about the
/// moving body's origin.
#[derive(Debug, Clone, Copy)]
pub struct ContactEval {
    /// Total force on the moving body (normal + friction).
    pub force: Vector3<f64>,
    /// Total moment on the moving body about its origin (N·mm).
    pub moment: Vector3<f64>,
    /// Tangent stiffness −∂W/∂twist (twist at the body origin).
    pub stiffness: Matrix6<f64>,
    /// Force per compartment.
    pub side_force: [Vector3<f64>; 2],
    /// Normal-force-weighted centre of pressure per compartment (femur
    /// frame); zero where there is no contact.
    pub side_cop: [Vector3<f64>; 2],
    /// Sum of normal force magnitudes per compartment.
    pub side_normal: [f64; 2],
    /// Stored elastic energy (N·mm).
    pub energy: f64,
    /// Number of vertices in contact.
    pub in_contact: usize,
}

impl Default for ContactEval {
    fn default() -> Self {
        ContactEval {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            stiffness: Matrix6::zeros(),
            side_force: [Vector3::zeros(); 2],
            side_cop: [Vector3::zeros(); 2],
            side_normal: [0.0; 2],
            energy: 0.0,
            in_contact: 0,
        }
    }
}

/// Second-order Taylor models of the femur's distance field at the
/// candidate vertices of one polyethylene surface: value, gradient and
/// curvature (Hessian) at the point where each model was built. Within a
/// solve the contact is evaluated on these smooth models, so the residual is
/// C¹ and its tangent exact, curvature (conformity) stiffness included; a
/// vertex's model is rebuilt when it has moved more than `rebuild` from its
/// build point.
#[derive(Debug, Clone, Default)]
pub struct LocalModels {
    /// Vertex index.
    pub idx: Vec<u32>,
    /// Build point (femur frame).
    pub p0: Vec<Vector3<f64>>,
    /// Distance at the build point.
    pub phi0: Vec<f64>,
    /// Gradient at the build point.
    pub g0: Vec<Vector3<f64>>,
    /// Hessian at the build point.
    pub hess: Vec<nalgebra::Matrix3<f64>>,
}

fn build_one(sdf: &SignedDistanceField, p: &Vector3<f64>) -> (f64, Vector3<f64>, nalgebra::Matrix3<f64>) {
    let (phi, g) = sdf.sample(p);
    let h = 0.5 * sdf.spacing();
    let mut hm = nalgebra::Matrix3::zeros();
    for j in 0..3 {
        let mut e = Vector3::zeros();
        e[j] = h;
        let gp = sdf.sample(&(p + e)).1;
        let gm = sdf.sample(&(p - e)).1;
        hm.set_column(j, &((gp - gm) / (2.0 * h)));
    }
    let hs = (hm + hm.transpose()) * 0.5;
    (phi, g, hs)
}

impl LocalModels {
    /// Bring the models of `active` vertices (posed by `r`, `t`) up to
    /// date: keep those within `rebuild` of their build point, rebuild the
    /// others, drop vertices no longer active. Returns how many were rebuilt.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        sdf: &SignedDistanceField,
        surf: &ContactSurface,
        active: &[u32],
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
        rebuild: f64,
        scratch: &mut Vec<u32>,
    ) -> usize {
        // map vertex -> slot of the old models
        scratch.clear();
        scratch.resize(surf.points.len(), u32::MAX);
        for (k, &i) in self.idx.iter().enumerate() {
            scratch[i as usize] = k as u32;
        }
        let mut out = LocalModels::default();
        let mut rebuilt = 0;
        let r2 = rebuild * rebuild;
        for &i in active {
            let p = r * surf.points[i as usize] + t;
            let old = scratch[i as usize];
            let keep = old != u32::MAX && (p - self.p0[old as usize]).norm_squared() <= r2;
            out.idx.push(i);
            if keep {
                let k = old as usize;
                out.p0.push(self.p0[k]);
                out.phi0.push(self.phi0[k]);
                out.g0.push(self.g0[k]);
                out.hess.push(self.hess[k]);
            } else {
                let (phi, g, h) = build_one(sdf, &p);
                out.p0.push(p);
                out.phi0.push(phi);
                out.g0.push(g);
                out.hess.push(h);
                rebuilt += 1;
            }
        }
        *self = out;
        rebuilt
    }
}

fn skew(v: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Where the moving body was at the previous solve, for implicit friction.
#[derive(Debug, Clone, Copy)]
pub struct PrevPose<'a> {
    /// Rotation at the previous solve.
    pub r: &'a Rotation3<f64>,
    /// Origin at the previous solve.
    pub t: &'a Vector3<f64>,
    /// Time since the previous solve (s).
    pub dt: f64,
}

/// Evaluate the contact on the local models; the stiffness is the exact
/// derivative −∂W/∂twist of the modelled forces (normal law, curvature of
/// the normal, moment arms, implicit friction).
///
/// Friction is backward Euler: the slip velocity of each material point is
/// its tangential displacement since the previous solve over the elapsed
/// time, and the force is −μ·p·a·v_t/√(|v_t|²+ε²).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_models(
    m: &LocalModels,
    surf: &ContactSurface,
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
    law: &Foundation,
    fric: &Friction,
    prev: Option<PrevPose<'_>>,
    want_stiffness: bool,
) -> ContactEval {
    let mut out = ContactEval::default();
    let mut cop_acc = [Vector3::zeros(); 2];
    let eps2 = fric.eps * fric.eps;
    let mut kff = nalgebra::Matrix3::zeros();
    let mut kft = nalgebra::Matrix3::zeros();
    let mut kmf = nalgebra::Matrix3::zeros();
    let mut kmt = nalgebra::Matrix3::zeros();
    let id = nalgebra::Matrix3::identity();
    let use_fric = fric.mu > 0.0 && prev.is_some_and(|p| p.dt > 0.0);
    for k in 0..m.idx.len() {
        let i = m.idx[k] as usize;
        let p = r * surf.points[i] + t;
        let dl = p - m.p0[k];
        let hd = m.hess[k] * dl;
        let phi = m.phi0[k] + m.g0[k].dot(&dl) + 0.5 * dl.dot(&hd);
        if phi >= 0.0 {
            continue;
        }
        let g = m.g0[k] + hd;
        let gn = g.norm();
        if gn < 1e-9 {
            continue;
        }
        let n = g / gn;
        let d = -phi;
        let (pr, dpr) = law.pressure(d);
        let a = surf.areas[i];
        let fnorm = pr * a;
        let arm = p - t;
        let proj = id - n * n.transpose();
        let (tau, dtau) = match prev {
            Some(pp) if use_fric => {
                let pprev = pp.r * surf.points[i] + pp.t;
                let vt = proj * (p - pprev) / pp.dt;
                let s2 = vt.norm_squared() + eps2;
                let s1 = s2.sqrt();
                let tau = vt * (-fric.mu / s1);
                let dphi = (id * s2 - vt * vt.transpose()) / (s2 * s1);
                (tau, dphi * proj * (-fric.mu / pp.dt))
            }
            _ => (Vector3::zeros(), nalgebra::Matrix3::zeros()),
        };
        let dir = n + tau;
        let f = dir * fnorm;
        out.force += f;
        out.moment += arm.cross(&f);
        let s = surf.side[i] as usize;
        out.side_force[s] += f;
        out.side_normal[s] += fnorm;
        cop_acc[s] += p * fnorm;
        out.energy += law.energy(d) * a;
        out.in_contact += 1;
        if want_stiffness {
            // A = ∂f/∂p = dir·(p'a)·(−gᵀ) + p·a·[(I − n nᵀ)·H/|g| + ∂τ/∂p]
            let amat = dir * g.transpose() * (-dpr * a) + proj * m.hess[k] * (fnorm / gn) + dtau * fnorm;
            let sa = skew(&arm);
            let sf = skew(&f);
            kff -= amat;
            kft -= -amat * sa;
            kmf -= sa * amat;
            kmt -= -sa * amat * sa + sf * sa;
        }
    }
    if want_stiffness {
        out.stiffness.fixed_view_mut::<3, 3>(0, 0).copy_from(&kff);
        out.stiffness.fixed_view_mut::<3, 3>(0, 3).copy_from(&kft);
        out.stiffness.fixed_view_mut::<3, 3>(3, 0).copy_from(&kmf);
        out.stiffness.fixed_view_mut::<3, 3>(3, 3).copy_from(&kmt);
    }
    for ((cop, acc), &nrm) in out.side_cop.iter_mut().zip(&cop_acc).zip(&out.side_normal) {
        if nrm > 0.0 {
            *cop = acc / nrm;
        }
    }
    out
}

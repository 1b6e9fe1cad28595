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

/// One vertex's second-order Taylor model of the femur's distance field:
/// value, gradient and curvature (Hessian) at the point where it was built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalModel {
    /// Vertex index.
    pub idx: u32,
    /// Build point (femur frame).
    pub p0: Vector3<f64>,
    /// Distance at the build point.
    pub phi0: f64,
    /// Gradient at the build point.
    pub g0: Vector3<f64>,
    /// Hessian at the build point.
    pub hess: nalgebra::Matrix3<f64>,
}

/// Second-order Taylor models of the femur's distance field at the
/// candidate vertices of one polyethylene surface ([`LocalModel`]). Within a
/// solve the contact is evaluated on these smooth models, so the residual is
/// C¹ and its tangent exact, curvature (conformity) stiffness included; a
/// vertex's model is rebuilt when it has moved more than `rebuild` from its
/// build point. Updates reuse their buffers (no allocation once warm).
#[derive(Debug, Clone, Default)]
pub struct LocalModels {
    /// The models, in the order of the active vertices.
    pub models: Vec<LocalModel>,
    spare: Vec<LocalModel>,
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
    /// Number of models.
    pub fn len(&self) -> usize {
        self.models.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }

    /// Bring the models of `active` vertices (posed by `r`, `t`) up to
    /// date: keep those within `rebuild` of their build point, rebuild the
    /// others, drop vertices no longer active. `scratch` maps vertices to
    /// old slots (kept all `u32::MAX` between calls). Returns how many were
    /// rebuilt.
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
        let r2 = rebuild * rebuild;
        if active.len() == self.models.len() && active.iter().zip(&self.models).all(|(&i, m)| m.idx == i) {
            // The same vertices in the same order (most updates): rebuild
            // the stale models in place, nothing moves.
            let mut rebuilt = 0;
            for m in &mut self.models {
                let p = r * surf.points[m.idx as usize] + t;
                let keep = (p - m.p0).norm_squared() <= r2;
                if !keep {
                    let (phi0, g0, hess) = build_one(sdf, &p);
                    (m.p0, m.phi0, m.g0, m.hess) = (p, phi0, g0, hess);
                    rebuilt += 1;
                }
            }
            return rebuilt;
        }
        if scratch.len() != surf.points.len() {
            scratch.clear();
            scratch.resize(surf.points.len(), u32::MAX);
        }
        for (k, m) in self.models.iter().enumerate() {
            scratch[m.idx as usize] = k as u32;
        }
        let mut out = std::mem::take(&mut self.spare);
        out.clear();
        let mut rebuilt = 0;
        for &i in active {
            let p = r * surf.points[i as usize] + t;
            let old = scratch[i as usize];
            match self.models.get(old as usize) {
                Some(m) if (p - m.p0).norm_squared() <= r2 => out.push(*m),
                _ => {
                    let (phi0, g0, hess) = build_one(sdf, &p);
                    out.push(LocalModel {
                        idx: i,
                        p0: p,
                        phi0,
                        g0,
                        hess,
                    });
                    rebuilt += 1;
                }
            }
        }
        for m in &self.models {
            scratch[m.idx as usize] = u32::MAX;
        }
        self.spare = std::mem::replace(&mut self.models, out);
        rebuilt
    }
}

/// `a·b`, written out: the same products summed in the same order as
/// nalgebra's product (column by column, k = 0, 1, 2), so the same bits,
/// without its generic loops.
#[inline(always)]
fn mul3(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::from_fn(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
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
    for lm in &m.models {
        let i = lm.idx as usize;
        let p = r * surf.points[i] + t;
        let dl = p - lm.p0;
        let hd = lm.hess * dl;
        let phi = lm.phi0 + lm.g0.dot(&dl) + 0.5 * dl.dot(&hd);
        if phi >= 0.0 {
            continue;
        }
        let g = lm.g0 + hd;
        let gn = g.norm();
        if gn < 1e-9 {
            continue;
        }
        let n = g / gn;
        let d = -phi;
        let (pr, dpr, energy) = law.pressure_energy(d);
        let a = surf.areas[i];
        let fnorm = pr * a;
        let arm = p - t;
        let proj = id - n * n.transpose();
        // the friction direction, and what its tangent needs (built only
        // for the tangent)
        let (tau, slip) = match prev {
            Some(pp) if use_fric => {
                let pprev = pp.r * surf.points[i] + pp.t;
                let vt = proj * (p - pprev) / pp.dt;
                let s2 = vt.norm_squared() + eps2;
                let s1 = s2.sqrt();
                (vt * (-fric.mu / s1), Some((vt, s2, s1, pp.dt)))
            }
            _ => (Vector3::zeros(), None),
        };
        let dir = n + tau;
        let f = dir * fnorm;
        out.force += f;
        out.moment += arm.cross(&f);
        let s = surf.side[i] as usize;
        out.side_force[s] += f;
        out.side_normal[s] += fnorm;
        cop_acc[s] += p * fnorm;
        out.energy += energy * a;
        out.in_contact += 1;
        if want_stiffness {
            let dtau = match slip {
                Some((vt, s2, s1, dt)) => {
                    let dphi = (id * s2 - vt * vt.transpose()) / (s2 * s1);
                    mul3(&dphi, &proj) * (-fric.mu / dt)
                }
                None => nalgebra::Matrix3::zeros(),
            };
            // A = ∂f/∂p = dir·(p'a)·(−gᵀ) + p·a·[(I − n nᵀ)·H/|g| + ∂τ/∂p]
            let amat = dir * g.transpose() * (-dpr * a) + mul3(&proj, &lm.hess) * (fnorm / gn) + dtau * fnorm;
            let sa = skew(&arm);
            let sf = skew(&f);
            kff -= amat;
            kft -= mul3(&-amat, &sa);
            kmf -= mul3(&sa, &amat);
            kmt -= mul3(&mul3(&-sa, &amat), &sa) + mul3(&sf, &sa);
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

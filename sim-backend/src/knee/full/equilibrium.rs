//! The quasi-static equilibrium of a [`FullKnee`]: residual (generalised
//! loads on the tibia against the VIVO, net wrench on the patella), its
//! tangent, and the damped Newton solve.

use super::contact;
use super::grood_suntay as gs;
use super::model::{Eval, FIXED_ROW, FullKnee, MOMENT_ARM, Mat12, STRAP_W, StrapTerms, Vec12, dof_target_value};
use super::straps;
use crate::knee::{DofTarget, VivoTargets, dof};
use nalgebra::{Rotation3, SMatrix, UnitQuaternion, Vector3};

impl FullKnee {
    /// Straps, hinges and gravity: residual contributions (tibia generalised
    /// rows need `g`), plus the strap state.
    pub(super) fn strap_terms(
        &self,
        q: &[f64; 6],
        pr: &Rotation3<f64>,
        pt: &Vector3<f64>,
        tension: f64,
        regularise: bool,
    ) -> StrapTerms {
        let (rt, ot) = gs::pose(q);
        let qw = pr * self.quad_local + pt;
        let quad = super::wrap_path::groove_path(&qw, &self.quad_reference(q[0]), &self.wrap);
        let fq = quad.dir_at_patella * tension;
        let bp = pr * self.pt_local + pt;
        let bt = rt * self.tuberosity + ot;
        let d = bt - bp;
        let len = d.norm();
        let u = d / len.max(1e-12);
        let (tpt, _) = straps::strap_tension(len, self.p.patellar_tendon_mm, self.k_pt, STRAP_W);
        // For the tangent only: a slack tendon keeps a fraction of its
        // stiffness so the Newton matrix stays regular.
        let treg = if regularise {
            tpt + 0.05 * self.k_pt * (len - self.p.patellar_tendon_mm)
        } else {
            tpt
        };
        let fpt = u * treg;
        let mut fp = fq + fpt;
        let mut mp = (qw - pt).cross(&fq) + (bp - pt).cross(&fpt);
        // hinges
        let xp = pr * Vector3::x();
        let b2 = self.p.strap_width_mm * self.p.strap_width_mm;
        let kb = self.p.hinge_bending_nm_rad * 1000.0;
        let kt0 = self.p.strap_torsion_nm_rad * 1000.0;
        let kt_q = kt0 + tension.max(0.0) * b2 / (12.0 * quad.length.max(1.0));
        let kt_p = kt0 + tpt * b2 / (12.0 * len.max(1.0));
        mp += straps::hinge_moment(&xp, &quad.dir_at_patella, &Vector3::x(), kb, kt_q);
        mp += straps::hinge_moment(&xp, &u, &(rt * Vector3::x()), kb, kt_p);
        if self.p.gravity_m_s2 != 0.0 {
            fp -= Vector3::z() * (self.p.patella_mass_kg * self.p.gravity_m_s2);
        }
        let ftib = -fpt;
        let mtib = (bt - ot).cross(&ftib);
        let energy = straps::strap_energy(len, self.p.patellar_tendon_mm, self.k_pt);
        ([fp, mp], [ftib, mtib], quad, tpt, len, energy)
    }

    /// Twist Jacobian of the tibia pose w.r.t. the GS coordinates.
    pub(super) fn gs_jacobian(q: &[f64; 6]) -> SMatrix<f64, 6, 6> {
        gs::twist_jacobian(q)
    }

    pub(super) fn fixed_mask(targets: &VivoTargets) -> [Option<f64>; 6] {
        let mut m = [None; 6];
        for (k, slot) in m.iter_mut().enumerate() {
            if let DofTarget::Displacement(_) = targets.dofs[k] {
                *slot = Some(dof_target_value(&targets.dofs[k], k));
            }
        }
        m
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn evaluate(
        &self,
        q: &[f64; 6],
        pr: &Rotation3<f64>,
        pt: &Vector3<f64>,
        tension: f64,
        fixed: &[Option<f64>; 6],
        g: &SMatrix<f64, 6, 6>,
        stiffness: bool,
    ) -> Eval {
        let mut c = self.counters.get();
        c[0] += 1;
        c[1] += (self.planes_tf.len() + self.planes_pf.len()) as u64;
        self.counters.set(c);
        let (rt, ot) = gs::pose(q);
        let tf = contact::evaluate_models(
            &self.planes_tf,
            &self.geo.insert,
            &rt,
            &ot,
            &self.law_tf,
            &self.fric,
            self.prev_tib
                .as_ref()
                .map(|(r, t, dt)| contact::PrevPose { r, t, dt: *dt }),
            stiffness,
        );
        let pf = contact::evaluate_models(
            &self.planes_pf,
            &self.geo.button,
            pr,
            pt,
            &self.law_pf,
            &self.fric,
            self.prev_pat
                .as_ref()
                .map(|(r, t, dt)| contact::PrevPose { r, t, dt: *dt }),
            stiffness,
        );
        let (wp, wt, quad, tpt, len, se) = self.strap_terms(q, pr, pt, tension, false);
        let ft = tf.force + wt[0];
        let mt = tf.moment + wt[1];
        let mut r = Vec12::zeros();
        for k in 0..6 {
            r[k] = match fixed[k] {
                Some(v) => FIXED_ROW * (q[k] - v),
                None => {
                    let col = g.column(k);
                    col[0] * ft.x
                        + col[1] * ft.y
                        + col[2] * ft.z
                        + col[3] * mt.x
                        + col[4] * mt.y
                        + col[5] * mt.z
                        + self.vivo_u[k]
                }
            };
        }
        let fp = pf.force + wp[0];
        let mp = pf.moment + wp[1];
        for i in 0..3 {
            r[6 + i] = fp[i];
            r[9 + i] = mp[i];
        }
        Eval {
            r,
            tf,
            pf,
            quad,
            pt_tension: tpt,
            pt_len: len,
            tib_wrench: [ft, mt],
            strap_energy: se,
        }
    }

    pub(super) fn merit(r: &Vec12) -> f64 {
        let mut s = 0.0;
        for k in 0..12 {
            let w = if (k < 3) || (9..12).contains(&k) {
                1.0 / MOMENT_ARM
            } else {
                1.0
            };
            s += (r[k] * w).powi(2);
        }
        s
    }

    pub(super) fn converged(&self, r: &Vec12, fixed: &[Option<f64>; 6]) -> bool {
        let tf = self.p.tol_force_n;
        let tm = self.p.tol_moment_nmm;
        for k in 0..6 {
            let tol = if fixed[k].is_some() {
                1e-9 * FIXED_ROW
            } else if k < 3 {
                tm
            } else {
                tf
            };
            if r[k].abs() > tol {
                return false;
            }
        }
        (0..3).all(|i| r[6 + i].abs() <= tf && r[9 + i].abs() <= tm)
    }

    pub(super) fn apply(&self, q: &mut [f64; 6], pr: &mut Rotation3<f64>, pt: &mut Vector3<f64>, dx: &Vec12) {
        for k in 0..6 {
            q[k] += dx[k];
        }
        *pt += Vector3::new(dx[6], dx[7], dx[8]);
        *pr = Rotation3::new(Vector3::new(dx[9], dx[10], dx[11])) * *pr;
    }

    /// The stored Jacobian with Levenberg–Marquardt damping `lambda`.
    pub(super) fn damped(&self, lambda: f64, fixed: &[Option<f64>; 6]) -> Mat12 {
        let mut a = self.jac;
        if lambda > 0.0 {
            for k in 0..12 {
                if k < 6 && fixed[k].is_some() {
                    continue;
                }
                let floor = if !(3..9).contains(&k) { 1e3 } else { 10.0 };
                a[(k, k)] -= lambda * a[(k, k)].abs().max(floor);
            }
        }
        a
    }

    /// Solve the equilibrium at the current inputs: Newton on the exact
    /// tangent of the local contact models, with step limits, backtracking
    /// and a Levenberg–Marquardt fallback; active sets and models are
    /// refreshed after large motion (0.2 mm). Returns the final evaluation.
    pub(super) fn solve(&mut self, targets: &VivoTargets, tension: f64, max_iter: usize) -> Eval {
        let fixed = Self::fixed_mask(targets);
        for (q, f) in self.q.iter_mut().zip(&fixed) {
            if let Some(v) = f {
                *q = *v;
            }
        }
        self.refresh_active(false);
        self.build_planes();
        let g = Self::gs_jacobian(&self.q);
        let mut ev = self.evaluate(&self.q, &self.pat_r, &self.pat_t, tension, &fixed, &g, true);
        let mut iters = 0;
        let mut conv = self.converged(&ev.r, &fixed);
        let start = (self.q, self.pat_r, self.pat_t, ev, Self::merit(&ev.r));
        let mut lambda = 0.0;
        let mut moved = 0.0;
        // Line-search trials skip the contact tangent (most accepted trials
        // end the solve); it is evaluated when an iteration needs it. The
        // residual is the same either way.
        let mut ev_has_tangent = true;
        while !conv && iters < max_iter {
            iters += 1;
            let g = Self::gs_jacobian(&self.q);
            if !ev_has_tangent {
                ev = self.evaluate(&self.q, &self.pat_r, &self.pat_t, tension, &fixed, &g, true);
                ev_has_tangent = true;
            }
            self.jac = self.jacobian(&ev, &fixed, &g, tension);
            let Some(dx) = self.damped(lambda, &fixed).lu().solve(&(-ev.r)) else {
                lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
                if lambda > 1e4 {
                    break;
                }
                continue;
            };
            let tmax = (3..9).map(|k| dx[k].abs()).fold(0.0, f64::max);
            let rmax = (0..3).chain(9..12).map(|k| dx[k].abs()).fold(0.0, f64::max);
            let mut step = (0.5 / tmax.max(1e-300)).min(0.03 / rmax.max(1e-300)).min(1.0);
            let m0 = Self::merit(&ev.r);
            let mut accepted = None;
            for _ in 0..8 {
                let (mut q, mut pr, mut pt) = (self.q, self.pat_r, self.pat_t);
                self.apply(&mut q, &mut pr, &mut pt, &(dx * step));
                let g1 = Self::gs_jacobian(&q);
                let ev1 = self.evaluate(&q, &pr, &pt, tension, &fixed, &g1, false);
                let m1 = Self::merit(&ev1.r);
                if m1 < m0 {
                    accepted = Some((q, pr, pt, ev1));
                    break;
                }
                step *= 0.5;
            }
            match accepted {
                Some((q, pr, pt, ev1)) => {
                    self.q = q;
                    self.pat_r = pr;
                    self.pat_t = pt;
                    ev = ev1;
                    ev_has_tangent = false;
                    lambda = if lambda < 1e-3 { 0.0 } else { lambda * 0.1 };
                    moved += step * (tmax + 40.0 * rmax);
                    if moved > 0.2 {
                        moved = 0.0;
                        self.refresh_active(false);
                        self.build_planes();
                        let g = Self::gs_jacobian(&self.q);
                        ev = self.evaluate(&self.q, &self.pat_r, &self.pat_t, tension, &fixed, &g, true);
                        ev_has_tangent = true;
                    }
                }
                None => {
                    lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
                    if lambda > 1e4 {
                        break;
                    }
                }
            }
            conv = self.converged(&ev.r, &fixed);
        }
        if !conv && Self::merit(&ev.r) > start.4 {
            // Never leave a solve worse than it started (keep the warm start).
            (self.q, self.pat_r, self.pat_t, ev) = (start.0, start.1, start.2, start.3);
        }
        self.pat_r = UnitQuaternion::from_rotation_matrix(&self.pat_r).to_rotation_matrix();
        self.details.iterations = iters;
        self.details.converged = conv;
        ev
    }

    /// A staged solve for when [`Self::solve`] stalls: the load-controlled
    /// rotations (Ad-Ab, I-E) are first held where they are while the rest
    /// settles, then released. On a coronally flat insert (the DM set) the
    /// free I-E and Ad-Ab rows are soft and coupled to the patella's tilt,
    /// and Newton from an unsettled state wandered 7° off in I-E and
    /// stalled there, although the equilibrium sits within 1° of the start.
    pub(super) fn solve_staged(&mut self, targets: &VivoTargets, tension: f64, max_iter: usize) -> Eval {
        let mut held = *targets;
        let mut any = false;
        for k in [dof::VARUS, dof::INTERNAL] {
            if let DofTarget::Load(_) = targets.dofs[k] {
                held.dofs[k] = DofTarget::Displacement(self.q[k].to_degrees());
                any = true;
            }
        }
        if any {
            self.solve(&held, tension, max_iter);
        }
        self.solve(targets, tension, max_iter)
    }

    /// Tangent of the residual: exact contact stiffness mapped through the
    /// Grood–Suntay twist Jacobian (plus the change of that map), finite
    /// differences for the straps and hinges.
    pub(super) fn jacobian(&self, ev: &Eval, fixed: &[Option<f64>; 6], g: &SMatrix<f64, 6, 6>, tension: f64) -> Mat12 {
        let mut j = Mat12::zeros();
        let kt = g.transpose() * ev.tf.stiffness * g;
        for a in 0..6 {
            for b in 0..6 {
                j[(a, b)] = -kt[(a, b)];
                j[(6 + a, 6 + b)] = -ev.pf.stiffness[(a, b)];
            }
        }
        let wt = [ev.tib_wrench[0], ev.tib_wrench[1]];
        for c in 0..6 {
            if fixed[c].is_some() {
                continue;
            }
            let h = if c < 3 { 1e-6 } else { 1e-5 };
            let mut qq = self.q;
            qq[c] += h;
            let dg = (Self::gs_jacobian(&qq) - g) / h;
            for k in 0..6 {
                let col = dg.column(k);
                j[(k, c)] += col[0] * wt[0].x
                    + col[1] * wt[0].y
                    + col[2] * wt[0].z
                    + col[3] * wt[1].x
                    + col[4] * wt[1].y
                    + col[5] * wt[1].z;
            }
        }
        let base = self.strap_rows(&self.q, &self.pat_r, &self.pat_t, tension, g);
        for c in 0..12 {
            if c < 6 && fixed[c].is_some() {
                continue;
            }
            let h = if !(3..9).contains(&c) { 1e-6 } else { 1e-5 };
            let mut dx = Vec12::zeros();
            dx[c] = h;
            let (mut q, mut pr, mut pt) = (self.q, self.pat_r, self.pat_t);
            self.apply(&mut q, &mut pr, &mut pt, &dx);
            let rr = self.strap_rows(&q, &pr, &pt, tension, g);
            for r in 0..12 {
                j[(r, c)] += (rr[r] - base[r]) / h;
            }
        }
        for k in 0..6 {
            if fixed[k].is_some() {
                for c in 0..12 {
                    j[(k, c)] = if c == k { FIXED_ROW } else { 0.0 };
                }
            }
        }
        j
    }

    pub(super) fn strap_rows(
        &self,
        q: &[f64; 6],
        pr: &Rotation3<f64>,
        pt: &Vector3<f64>,
        tension: f64,
        g: &SMatrix<f64, 6, 6>,
    ) -> Vec12 {
        let (wp, wt, ..) = self.strap_terms(q, pr, pt, tension, true);
        let mut r = Vec12::zeros();
        for k in 0..6 {
            let col = g.column(k);
            r[k] = col[0] * wt[0].x
                + col[1] * wt[0].y
                + col[2] * wt[0].z
                + col[3] * wt[1].x
                + col[4] * wt[1].y
                + col[5] * wt[1].z;
        }
        for i in 0..3 {
            r[6 + i] = wp[0][i];
            r[9 + i] = wp[1][i];
        }
        r
    }
}

impl FullKnee {
    /// Debug aid: the analytic/finite-difference Jacobian of the
    /// equilibrium residual at the current state (rows, columns in the
    /// solver's order), for checking the tangent used by Newton.
    #[doc(hidden)]
    pub fn jacobian_check(&mut self, targets: &VivoTargets, tension: f64) -> (Mat12, Mat12) {
        let fixed = Self::fixed_mask(targets);
        let g = Self::gs_jacobian(&self.q);
        let ev = self.evaluate(&self.q, &self.pat_r, &self.pat_t, tension, &fixed, &g, true);
        let ja = self.jacobian(&ev, &fixed, &g, tension);
        let mut jn = Mat12::zeros();
        for c in 0..12 {
            let h = if !(3..9).contains(&c) { 1e-6 } else { 1e-5 };
            let mut dx = Vec12::zeros();
            dx[c] = h;
            let (mut q, mut pr, mut pt) = (self.q, self.pat_r, self.pat_t);
            self.apply(&mut q, &mut pr, &mut pt, &dx);
            let g1 = Self::gs_jacobian(&q);
            let e1 = self.evaluate(&q, &pr, &pt, tension, &fixed, &g1, false);
            let (mut q, mut pr, mut pt) = (self.q, self.pat_r, self.pat_t);
            self.apply(&mut q, &mut pr, &mut pt, &(-dx));
            let g0 = Self::gs_jacobian(&q);
            let e0 = self.evaluate(&q, &pr, &pt, tension, &fixed, &g0, false);
            for r in 0..12 {
                jn[(r, c)] = (e1.r[r] - e0.r[r]) / (2.0 * h);
            }
        }
        (ja, jn)
    }
}

//! The initial state of a [`FullKnee`]: the tibia brought onto the insert
//! under the femoral lowest points and the patella placed along the groove
//! where its tendon is just taut, then the first equilibrium found by
//! continuation in flexion and in quadriceps tension.

use super::grood_suntay as gs;
use super::model::{Eval, FullKnee, INIT_FLEXION_DEG, INIT_TENSION_N, dof_target_value};
use crate::knee::{DofTarget, VivoTargets, dof};
use nalgebra::{Rotation3, Vector3};

/// Flexions tried in turn for the first solve when one does not converge
/// (requested flexions above them start there).
const INIT_FLEXIONS_DEG: [f64; 4] = [INIT_FLEXION_DEG, 45.0, 20.0, 60.0];

impl FullKnee {
    /// The first equilibrium at `targets` and `tension` (already floored at
    /// the seating tension): solved at 30° flexion (patella engaged; the
    /// extended knee alone is near-degenerate, straps almost collinear) and
    /// at least `INIT_TENSION_N`, continued in 0.25° flexion steps with a
    /// secant predictor to the requested flexion, then in tension steps of
    /// ×0.8 down to the requested tension. If that attempt does not end
    /// converged it is made again, from a fresh guess, at the next of
    /// `INIT_FLEXIONS_DEG` (a baja tendon with the slot far anterior
    /// diverged from 30°, and the whole run with it, yet starts from 45°);
    /// if none does, the starts are tried once more with staged solves
    /// (free rotations held, then released: the DM surfaces with the
    /// search's 9.5 mm tendon hinge, docs/knee-model.md §4, stalled 7° off
    /// in I-E from every start otherwise).
    pub(super) fn initial_solve(&mut self, targets: &VivoTargets, tension: f64) -> Eval {
        let flex = targets.flexion_deg().unwrap_or(0.0);
        let mut starts: Vec<f64> = Vec::with_capacity(INIT_FLEXIONS_DEG.len());
        for s in INIT_FLEXIONS_DEG {
            let s = flex.max(s);
            if !starts.contains(&s) {
                starts.push(s);
            }
        }
        let mut ev = None;
        for staged in [false, true] {
            for &s in &starts {
                let e = self.initial_attempt(targets, tension, s, staged);
                let done = self.details.converged;
                ev = Some(e);
                if done {
                    return e;
                }
            }
        }
        ev.expect("at least one start")
    }

    /// One attempt of [`Self::initial_solve`] from `start` degrees of
    /// flexion; `staged` uses [`Self::solve_staged`] throughout.
    fn initial_attempt(&mut self, targets: &VivoTargets, tension: f64, start: f64, staged: bool) -> Eval {
        let iters = 10 * self.p.max_iterations;
        let flex = targets.flexion_deg().unwrap_or(0.0);
        let high = tension.max(INIT_TENSION_N);
        let run = |k: &mut Self, t: &VivoTargets, tension: f64, n: usize| {
            if staged {
                k.solve_staged(t, tension, n)
            } else {
                k.solve(t, tension, n)
            }
        };
        let mut t0 = *targets;
        t0.dofs[dof::FLEXION] = DofTarget::Displacement(start);
        self.initial_guess(&t0);
        self.refresh_active(true);
        let mut ev = run(self, &t0, high, 6 * iters);
        if !self.details.converged {
            return ev;
        }
        let mut f = start;
        let mut prev: Option<([f64; 6], Rotation3<f64>, Vector3<f64>)> = None;
        // A step of the continuation that does not converge ends the
        // attempt: carried on from, it lost the branch (the DM surfaces at
        // 45°, continued from 60°, landed on a second equilibrium with the
        // tibia 9° rotated and the lateral condyle nearly unloaded).
        let mut ok = true;
        while ok && f > flex {
            let step = (f - flex).min(0.25);
            f -= step;
            t0.dofs[dof::FLEXION] = DofTarget::Displacement(f);
            let here = (self.q, self.pat_r, self.pat_t);
            if let Some((q0, r0, p0)) = prev {
                for (q, (a, b)) in self.q.iter_mut().zip(here.0.iter().zip(&q0)) {
                    *q = a + (a - b);
                }
                self.pat_t = here.2 + (here.2 - p0);
                self.pat_r = Rotation3::new(gs::small_rotvec(&(here.1 * r0.inverse()))) * here.1;
            }
            prev = Some(here);
            self.refresh_active(true);
            ev = run(self, &t0, high, iters);
            ok = self.details.converged;
        }
        let mut t = high;
        while ok && t > tension {
            t = (t * 0.8).max(tension);
            self.refresh_active(true);
            ev = run(self, targets, t, iters);
            ok = self.details.converged;
        }
        if !ok {
            return ev;
        }
        self.refresh_active(true);
        run(self, targets, tension, iters)
    }

    pub(super) fn initial_guess(&mut self, targets: &VivoTargets) {
        let theta = targets.flexion_deg().unwrap_or(0.0).to_radians();
        self.q = [theta, 0.0, 0.0, 0.0, 0.0, 0.0];
        for k in 1..6 {
            if let DofTarget::Displacement(_) = targets.dofs[k] {
                self.q[k] = dof_target_value(&targets.dofs[k], k);
            }
        }
        // Ad-Ab free: tilt the tibia so that both lowest points are level
        // (one secant step; an asymmetric set's condyles differ in height
        // with flexion, and a start on one condyle can roll the femur off
        // the insert's edge before the other one touches).
        if !matches!(targets.dofs[dof::VARUS], DofTarget::Displacement(_)) {
            let dz = |q: &[f64; 6]| {
                let (r, t) = gs::pose(q);
                let lp = self.geo.lowest.lowest(r.matrix(), &t);
                lp[1][2] - lp[0][2]
            };
            const PROBE_RAD: f64 = 0.01;
            let d0 = dz(&self.q);
            let mut q1 = self.q;
            q1[dof::VARUS] += PROBE_RAD;
            let d1 = dz(&q1);
            if (d1 - d0).abs() > 1e-9 {
                self.q[dof::VARUS] -= PROBE_RAD * d0 / (d1 - d0);
            }
        }
        // Tibia: bring the insert to 5 µm overclosure under the lowest points.
        let (r, t) = gs::pose(&self.q);
        let lp = self.geo.lowest.lowest(r.matrix(), &t);
        let lp_y = 0.5 * (lp[0][1] + lp[1][1]);
        self.q[dof::AP] += lp_y - self.insert_low.y;
        let (r, t) = gs::pose(&self.q);
        let minphi = self.min_phi_tf(&r, &t);
        if minphi < self.p.sdf_band_mm - 1e-9 {
            self.q[dof::SI] += minphi + 0.005;
        } else {
            let lp = self.geo.lowest.lowest(r.matrix(), &t);
            self.q[dof::SI] += lp[0][2].min(lp[1][2]) - self.insert_low.z + 0.005;
        }
        // Patella: along the groove (or its straight extension above the
        // trochlea) where the patellar tendon is just taut.
        let (rt_, ot_) = gs::pose(&self.q);
        let bt = rt_ * self.tuberosity + ot_;
        let f = self.p.implant.femur;
        let (gy, gz, rt) = self.geo.groove;
        let composite = self.p.patella_composite_mm;
        let med = self.p.implant.patella.medialisation;
        let place = |s: f64| {
            let (pg, m, up) = if s <= 0.0 {
                let z = gz - s;
                (Vector3::new(f.groove_x(z), f.groove_ap, z), Vector3::y(), Vector3::z())
            } else {
                let phi = s / rt;
                let z = gz - rt * phi.sin();
                (
                    Vector3::new(f.groove_x(z), gy + rt * phi.cos(), z),
                    Vector3::new(0.0, phi.cos(), -phi.sin()),
                    Vector3::new(0.0, phi.sin(), phi.cos()),
                )
            };
            let x = m.cross(&up);
            let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, m, up]));
            (r, pg + m * composite + x * med)
        };
        let s_end = rt * f.groove_arc_deg.to_radians();
        // Scan down the groove from above the flange: the tendon shortens as
        // the patella descends; take the first position where it is just
        // taut (a deeper second crossing exists in the arc).
        let target = self.p.patellar_tendon_mm + 0.02;
        let mut best = (f64::INFINITY, -80.0);
        let mut s = -80.0;
        while s <= s_end {
            let (r, t) = place(s);
            let len = (bt - (r * self.pt_local + t)).norm();
            let err = (len - target).abs();
            if err < best.0 {
                best = (err, s);
            }
            if len <= target {
                best = (err, s);
                break;
            }
            s += 0.25;
        }
        let (r, t) = place(best.1);
        self.pat_r = r;
        self.pat_t = t;
        let minphi = self.min_phi_pf(&self.pat_r.clone(), &self.pat_t.clone());
        if minphi < self.p.sdf_band_mm - 1e-9 {
            let m = self.pat_r * Vector3::y();
            self.pat_t += m * (-minphi - 0.005);
        }
    }

    pub(super) fn min_phi_tf(&self, r: &Rotation3<f64>, t: &Vector3<f64>) -> f64 {
        self.geo
            .insert
            .points
            .iter()
            .map(|v| self.geo.femur_tf.distance(&(r * v + t)))
            .fold(f64::INFINITY, f64::min)
    }

    pub(super) fn min_phi_pf(&self, r: &Rotation3<f64>, t: &Vector3<f64>) -> f64 {
        self.geo
            .button
            .points
            .iter()
            .map(|v| self.geo.femur_pf.distance(&(r * v + t)))
            .fold(f64::INFINITY, f64::min)
    }
}

//! Active contact vertices of a [`FullKnee`]: candidates near the femur
//! from full scans after large motion, the active band picked from them,
//! and the per-vertex local contact models kept up to date.

use super::contact;
use super::grood_suntay as gs;
use super::model::{ACTIVE_MARGIN, CANDIDATE_MARGIN, FullKnee, REBUILD_MM};
use nalgebra::{Rotation3, Vector3};

/// Lipschitz bound of the interpolated distance field used for the
/// odometer skips: each axis derivative of the trilinear field is a node
/// difference over the spacing (≤ 1 for a distance), so |∇φ| ≤ √3.
const LIPSCHITZ: f64 = 1.732_050_807_568_877_2;

impl FullKnee {
    pub(super) fn moved_since(&self, pose: &([f64; 6], Vector3<f64>, Rotation3<f64>)) -> f64 {
        let (r, t) = gs::pose(&self.q);
        let (q0, pt0, pr0) = pose;
        let (r0, t0) = gs::pose(q0);
        let moved_t = (t - t0).norm() + (r * r0.inverse()).angle() * 50.0;
        let moved_p = (self.pat_t - pt0).norm() + (self.pat_r * pr0.inverse()).angle() * 30.0;
        if moved_t.is_finite() {
            moved_t.max(moved_p)
        } else {
            f64::INFINITY
        }
    }

    /// Two-level active sets: candidates within `CANDIDATE_MARGIN` from a
    /// full scan (repeated after large motion), and the active vertices
    /// within `ACTIVE_MARGIN` picked from the candidates.
    pub(super) fn refresh_active(&mut self, force: bool) {
        let (r, t) = gs::pose(&self.q);
        if force || self.moved_since(&self.cand_pose) > 0.5 * (CANDIDATE_MARGIN - ACTIVE_MARGIN) {
            // A scan is followed by a full pick at the same pose (the
            // odometer restarts): the pick's distances are the scan's, so
            // both are made in one pass over the surface.
            let mut c = self.counters.get();
            c[3] += Self::scan_and_pick(
                [&mut self.cand_tf, &mut self.active_tf],
                &mut self.cand_next[0],
                &self.geo.femur_tf,
                &self.geo.insert,
                &r,
                &t,
            );
            c[3] += Self::scan_and_pick(
                [&mut self.cand_pf, &mut self.active_pf],
                &mut self.cand_next[1],
                &self.geo.femur_pf,
                &self.geo.button,
                &self.pat_r,
                &self.pat_t,
            );
            self.counters.set(c);
            self.cand_pose = (self.q, self.pat_t, self.pat_r);
            self.refresh_pose = self.cand_pose;
            self.pick_odometer = 0.0;
            return;
        }
        let moved = self.moved_since(&self.refresh_pose);
        if force || moved > 0.5 * ACTIVE_MARGIN {
            // Odometer of the motion bound since the candidates were
            // scanned: a candidate found at distance d cannot come within
            // the margin before the bound has grown by (d − margin)/L, so
            // it is skipped until then. The active set is the same as a
            // full pick's.
            if moved.is_finite() && !force {
                self.pick_odometer += moved;
            } else {
                self.pick_odometer = 0.0;
                self.cand_next[0].clear();
                self.cand_next[1].clear();
            }
            self.cand_next[0].resize(self.cand_tf.len(), 0.0);
            self.cand_next[1].resize(self.cand_pf.len(), 0.0);
            let mut c = self.counters.get();
            c[3] += Self::pick_into(
                &mut self.active_tf,
                &mut self.cand_next[0],
                self.pick_odometer,
                &self.geo.femur_tf,
                &self.geo.insert,
                &self.cand_tf,
                &r,
                &t,
            );
            c[3] += Self::pick_into(
                &mut self.active_pf,
                &mut self.cand_next[1],
                self.pick_odometer,
                &self.geo.femur_pf,
                &self.geo.button,
                &self.cand_pf,
                &self.pat_r,
                &self.pat_t,
            );
            self.counters.set(c);
            self.refresh_pose = (self.q, self.pat_t, self.pat_r);
        }
    }

    /// A full candidate scan of `surf` (posed by `r`, `t`) and the pick that
    /// follows it at the same pose, in one pass: `cand` gets the vertices
    /// within `CANDIDATE_MARGIN`, `active` those
    /// within `ACTIVE_MARGIN` and `next` the odometer readings of a pick
    /// from a zero odometer (as [`Self::pick_into`]). Returns how many
    /// distances the pick would have evaluated (the work counter).
    fn scan_and_pick(
        [cand, active]: [&mut Vec<u32>; 2],
        next: &mut Vec<f64>,
        sdf: &crate::mesh::SignedDistanceField,
        surf: &contact::ContactSurface,
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
    ) -> u64 {
        cand.clear();
        active.clear();
        next.clear();
        let mut evaluated = 0;
        for (i, q) in surf.points.iter().enumerate() {
            let (lb, d) = sdf.bound_and_distance(&(r * q + t), CANDIDATE_MARGIN);
            if lb >= CANDIDATE_MARGIN || d >= CANDIDATE_MARGIN {
                continue;
            }
            cand.push(i as u32);
            // the pick: the lower bound where it clears the margin
            let d = if lb >= ACTIVE_MARGIN {
                lb
            } else {
                evaluated += 1;
                d
            };
            if d < ACTIVE_MARGIN {
                active.push(i as u32);
                next.push(0.0);
            } else {
                next.push((d - ACTIVE_MARGIN) / LIPSCHITZ);
            }
        }
        evaluated
    }

    /// The candidates within `ACTIVE_MARGIN`, written into `out`; `next[k]`
    /// is the odometer reading before which candidate `k` need not be
    /// checked again. Returns how many distances were evaluated.
    #[allow(clippy::too_many_arguments)]
    fn pick_into(
        out: &mut Vec<u32>,
        next: &mut [f64],
        odometer: f64,
        sdf: &crate::mesh::SignedDistanceField,
        surf: &contact::ContactSurface,
        cand: &[u32],
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
    ) -> u64 {
        out.clear();
        let mut evaluated = 0;
        for (&i, nx) in cand.iter().zip(next.iter_mut()) {
            if odometer < *nx {
                continue;
            }
            let (lb, d) = sdf.bound_and_distance(&(r * surf.points[i as usize] + t), ACTIVE_MARGIN);
            if lb < ACTIVE_MARGIN {
                evaluated += 1;
            }
            if d < ACTIVE_MARGIN {
                out.push(i);
            } else {
                *nx = odometer + (d - ACTIVE_MARGIN) / LIPSCHITZ;
            }
        }
        evaluated
    }

    pub(super) fn build_planes(&mut self) {
        let (r, t) = gs::pose(&self.q);
        let [mut s_tf, mut s_pf] = std::mem::take(&mut self.scratch);
        let mut c = self.counters.get();
        c[2] += self.planes_tf.update(
            &self.geo.femur_tf,
            &self.geo.insert,
            &self.active_tf,
            &r,
            &t,
            REBUILD_MM,
            &mut s_tf,
        ) as u64;
        c[2] += self.planes_pf.update(
            &self.geo.femur_pf,
            &self.geo.button,
            &self.active_pf,
            &self.pat_r,
            &self.pat_t,
            REBUILD_MM,
            &mut s_pf,
        ) as u64;
        self.counters.set(c);
        self.scratch = [s_tf, s_pf];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::knee::full::FullKneeParams;
    use crate::knee::{KneeModel, VivoTargets};

    /// A full scan and then a pick from a zero odometer, as two passes.
    fn scan_then_pick(
        sdf: &crate::mesh::SignedDistanceField,
        surf: &contact::ContactSurface,
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
    ) -> (Vec<u32>, Vec<u32>, Vec<f64>, u64) {
        let cand: Vec<u32> = (0..surf.points.len() as u32)
            .filter(|&i| {
                let p = r * surf.points[i as usize] + t;
                sdf.lower_bound(&p) < CANDIDATE_MARGIN && sdf.distance(&p) < CANDIDATE_MARGIN
            })
            .collect();
        let (mut active, mut next) = (Vec::new(), vec![0.0; cand.len()]);
        let evaluated = FullKnee::pick_into(&mut active, &mut next, 0.0, sdf, surf, &cand, r, t);
        (cand, active, next, evaluated)
    }

    /// The one-pass scan and pick gives the candidates, active vertices,
    /// odometer readings and work count of a scan followed by a pick, on
    /// both surfaces of a knee at 20–80° flexion. Checked by breaking it:
    /// odometer readings from the distance where the block's bound already
    /// clears the margin (or no work counted) fail here.
    #[test]
    fn a_scan_and_its_pick_in_one_pass_equal_the_two_passes() {
        let mut k = FullKnee::new(FullKneeParams::default()).expect("knee");
        for flex in [20.0, 50.0, 80.0] {
            for _ in 0..3 {
                k.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.02);
            }
            let (r, t) = gs::pose(&k.q);
            let cases = [
                (&k.geo.femur_tf, &k.geo.insert, r, t),
                (&k.geo.femur_pf, &k.geo.button, k.pat_r, k.pat_t),
            ];
            for (which, (sdf, surf, r, t)) in cases.into_iter().enumerate() {
                let want = scan_then_pick(sdf, surf, &r, &t);
                let (mut cand, mut active, mut next) = (vec![7], vec![7], vec![7.0]);
                let evaluated = FullKnee::scan_and_pick([&mut cand, &mut active], &mut next, sdf, surf, &r, &t);
                assert!(!want.1.is_empty(), "surface {which} at {flex}°: nothing active");
                assert_eq!(cand, want.0, "surface {which} at {flex}°: candidates");
                assert_eq!(active, want.1, "surface {which} at {flex}°: active");
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&next),
                    bits(&want.2),
                    "surface {which} at {flex}°: odometer readings"
                );
                assert_eq!(evaluated, want.3, "surface {which} at {flex}°: work count");
            }
        }
    }
}

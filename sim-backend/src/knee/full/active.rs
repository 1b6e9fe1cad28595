//! Active contact vertices of a [`FullKnee`]: candidates near the femur
//! from full scans after large motion, the active band picked from them,
//! and the per-vertex local contact models kept up to date.

use super::contact;
use super::grood_suntay as gs;
use super::model::{ACTIVE_MARGIN, CANDIDATE_MARGIN, FullKnee, REBUILD_MM};
use nalgebra::{Rotation3, Vector3};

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
            let all_tf: Vec<u32> = (0..self.geo.insert.points.len() as u32).collect();
            let all_pf: Vec<u32> = (0..self.geo.button.points.len() as u32).collect();
            self.cand_tf = Self::within(&self.geo.femur_tf, &self.geo.insert, &all_tf, &r, &t, CANDIDATE_MARGIN);
            self.cand_pf = Self::within(
                &self.geo.femur_pf,
                &self.geo.button,
                &all_pf,
                &self.pat_r,
                &self.pat_t,
                CANDIDATE_MARGIN,
            );
            self.cand_pose = (self.q, self.pat_t, self.pat_r);
            self.refresh_pose = ([f64::NAN; 6], Vector3::zeros(), Rotation3::identity());
        }
        if force || self.moved_since(&self.refresh_pose) > 0.5 * ACTIVE_MARGIN {
            let mut c = self.counters.get();
            c[3] += self.cand_tf.len() as u64 + self.cand_pf.len() as u64;
            self.counters.set(c);
            self.active_tf = Self::within(
                &self.geo.femur_tf,
                &self.geo.insert,
                &self.cand_tf,
                &r,
                &t,
                ACTIVE_MARGIN,
            );
            self.active_pf = Self::within(
                &self.geo.femur_pf,
                &self.geo.button,
                &self.cand_pf,
                &self.pat_r,
                &self.pat_t,
                ACTIVE_MARGIN,
            );
            self.refresh_pose = (self.q, self.pat_t, self.pat_r);
        }
    }

    pub(super) fn within(
        sdf: &crate::mesh::SignedDistanceField,
        surf: &contact::ContactSurface,
        from: &[u32],
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
        margin: f64,
    ) -> Vec<u32> {
        from.iter()
            .copied()
            .filter(|&i| sdf.distance(&(r * surf.points[i as usize] + t)) < margin)
            .collect()
    }

    pub(super) fn build_planes(&mut self) {
        let (r, t) = gs::pose(&self.q);
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut c = self.counters.get();
        c[2] += self.planes_tf.update(
            &self.geo.femur_tf,
            &self.geo.insert,
            &self.active_tf,
            &r,
            &t,
            REBUILD_MM,
            &mut scratch,
        ) as u64;
        c[2] += self.planes_pf.update(
            &self.geo.femur_pf,
            &self.geo.button,
            &self.active_pf,
            &self.pat_r,
            &self.pat_t,
            REBUILD_MM,
            &mut scratch,
        ) as u64;
        self.counters.set(c);
        self.scratch = scratch;
    }
}

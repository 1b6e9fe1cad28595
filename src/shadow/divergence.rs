//! Divergence between what the rig measured and what the shadow predicted,
//! per channel: the instantaneous difference and a running RMSE over a
//! window of rig time, against the configured bounds, with the warnings
//! they raise (a channel warns once on leaving its bounds for `persist`
//! evaluations running, and clears once back within them).

use super::config::{Bound, Bounds};
use std::collections::VecDeque;

/// Unit group of a channel, which picks its bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// P-F cell forces (N).
    PfForce,
    /// Tibial moments (N·m).
    TibialMoment,
    /// Angles (degrees).
    Angle,
    /// Translations (mm).
    Translation,
}

impl Group {
    /// The bound of this group in `b`.
    pub fn bound(self, b: &Bounds) -> Bound {
        match self {
            Group::PfForce => b.pf_force_n,
            Group::TibialMoment => b.tibial_moment_nm,
            Group::Angle => b.angle_deg,
            Group::Translation => b.translation_mm,
        }
    }
}

/// Every channel the shadow compares, in a fixed order (their index is the
/// `value` of a `shadow_divergence` event): name and unit group.
pub const CHANNELS: [(&str, Group); N] = [
    ("pf.ml_n", Group::PfForce),
    ("pf.ap_n", Group::PfForce),
    ("pf.si_n", Group::PfForce),
    ("tibial.mx_nm", Group::TibialMoment),
    ("tibial.mz_nm", Group::TibialMoment),
    ("tf.flexion_deg", Group::Angle),
    ("tf.varus_deg", Group::Angle),
    ("tf.internal_deg", Group::Angle),
    ("tf.ml_mm", Group::Translation),
    ("tf.ap_mm", Group::Translation),
    ("tf.si_mm", Group::Translation),
    ("pf_kin.flexion_deg", Group::Angle),
    ("pf_kin.tilt_deg", Group::Angle),
    ("pf_kin.rotation_deg", Group::Angle),
    ("pf_kin.ml_mm", Group::Translation),
    ("pf_kin.ap_mm", Group::Translation),
    ("pf_kin.si_mm", Group::Translation),
    ("lowest.medial_ml_mm", Group::Translation),
    ("lowest.medial_ap_mm", Group::Translation),
    ("lowest.medial_si_mm", Group::Translation),
    ("lowest.lateral_ml_mm", Group::Translation),
    ("lowest.lateral_ap_mm", Group::Translation),
    ("lowest.lateral_si_mm", Group::Translation),
];

/// Number of channels.
pub const N: usize = 23;

/// Index of a channel by name.
pub fn index_of(name: &str) -> Option<usize> {
    CHANNELS.iter().position(|(n, _)| *n == name)
}

/// One channel's figures at the last evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelFigures {
    /// Measured value.
    pub measured: f64,
    /// Predicted value.
    pub predicted: f64,
    /// Measured − predicted.
    pub diff: f64,
    /// Running RMSE over the window.
    pub rmse: f64,
    /// Whether the channel is warning now.
    pub warning: bool,
    /// Warnings raised so far.
    pub warnings: u64,
}

/// A channel that left its bounds at an evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    /// Index into [`CHANNELS`].
    pub channel: usize,
    /// Rig time of the evaluation (µs).
    pub t_us: u64,
    /// The figures then.
    pub figures: ChannelFigures,
    /// The bound it left.
    pub bound: Bound,
}

#[derive(Debug, Clone, Default)]
struct Channel {
    window: VecDeque<(u64, f64)>,
    sum_sq: f64,
    out_for: u32,
    fig: ChannelFigures,
}

/// The running statistics of every channel.
#[derive(Debug, Clone)]
pub struct Divergences {
    bounds: Bounds,
    window_us: u64,
    persist: u32,
    channels: Vec<Channel>,
}

impl Divergences {
    /// Statistics over `window_s` of rig time, warning after `persist`
    /// evaluations out of `bounds`.
    pub fn new(bounds: Bounds, window_s: f64, persist: u32) -> Self {
        Divergences {
            bounds,
            window_us: (window_s * 1e6).round() as u64,
            persist: persist.max(1),
            channels: vec![Channel::default(); N],
        }
    }

    /// The figures of channel `k`.
    pub fn figures(&self, k: usize) -> ChannelFigures {
        self.channels[k].fig
    }

    /// Channel `k`'s bound.
    pub fn bound(&self, k: usize) -> Bound {
        CHANNELS[k].1.bound(&self.bounds)
    }

    /// Evaluate channel `k` at `t_us` (non-finite values skip it); returns
    /// the divergence if the channel starts warning now.
    pub fn update(&mut self, k: usize, t_us: u64, measured: f64, predicted: f64) -> Option<Divergence> {
        if !(measured.is_finite() && predicted.is_finite()) {
            return None;
        }
        let bound = self.bound(k);
        let (window_us, persist) = (self.window_us, self.persist);
        let c = &mut self.channels[k];
        let diff = measured - predicted;
        c.window.push_back((t_us, diff * diff));
        c.sum_sq += diff * diff;
        while let Some(&(t0, sq)) = c.window.front() {
            if t_us.saturating_sub(t0) < window_us {
                break;
            }
            c.sum_sq -= sq;
            c.window.pop_front();
        }
        // Rounding may leave a tiny negative sum after many subtractions.
        let rmse = (c.sum_sq.max(0.0) / c.window.len().max(1) as f64).sqrt();
        c.fig.measured = measured;
        c.fig.predicted = predicted;
        c.fig.diff = diff;
        c.fig.rmse = rmse;
        let out = rmse > bound.rmse || diff.abs() > bound.abs;
        c.out_for = if out { c.out_for.saturating_add(1) } else { 0 };
        if c.out_for >= persist && !c.fig.warning {
            c.fig.warning = true;
            c.fig.warnings += 1;
            return Some(Divergence {
                channel: k,
                t_us,
                figures: c.fig,
                bound,
            });
        }
        if !out {
            c.fig.warning = false;
        }
        None
    }

    /// Names of the channels warning now.
    pub fn warning(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.channels
            .iter()
            .zip(CHANNELS)
            .filter(|(c, _)| c.fig.warning)
            .map(|(_, (n, _))| n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_warns_once_after_persisting_then_clears() {
        let mut d = Divergences::new(Bounds::default(), 1.0, 3);
        let k = index_of("pf.ap_n").unwrap();
        for i in 0..100 {
            assert!(d.update(k, i * 10_000, 100.0, 99.0).is_none());
        }
        let hits: Vec<_> = (100..110)
            .filter_map(|i| d.update(k, i * 10_000, 400.0, 100.0))
            .collect();
        assert_eq!(hits.len(), 1);
        assert_eq!(hits[0].t_us, 102 * 10_000);
        assert!((hits[0].figures.diff - 300.0).abs() < 1e-9);
        assert_eq!(d.warning().collect::<Vec<_>>(), vec!["pf.ap_n"]);
        // Back within bounds once the window has forgotten the step.
        for i in 110..300 {
            d.update(k, i * 10_000, 100.0, 100.0);
        }
        assert_eq!(d.warning().count(), 0);
        assert_eq!(d.figures(k).warnings, 1);
    }

    #[test]
    fn the_rmse_covers_the_window_only() {
        let mut d = Divergences::new(Bounds::default(), 0.1, 3);
        for i in 0..100u64 {
            d.update(0, i * 10_000, if i < 50 { 10.0 } else { 2.0 }, 0.0);
        }
        assert!((d.figures(0).rmse - 2.0).abs() < 1e-9);
    }
}

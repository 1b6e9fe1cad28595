//! Device clock against loop clock, per link: each device (DAQ board,
//! tracker bridge) stamps its samples with its own clock (`SPEC.md` §1);
//! [`ClockEstimator`] estimates the offset and drift of that clock against
//! the loop's from the stamps and the loop times the samples arrived at,
//! and gives the [`ClockMap`] that turns a device stamp into aligned loop
//! time.
//!
//! **Method: a minimum-delay (lower-envelope) fit over a sliding window.**
//! A sample stamped `d` on the device arrives at loop time `a = t + δ`,
//! where `t` is the loop time it was taken at and `δ ≥ 0` the transmission
//! delay. Writing `r = a − d`, the device clock `d = c + (1 + ε)·t` gives
//! `r = δ − c − ε·t`: the undelayed samples lie on a line, every delayed
//! one above it. The window is cut into buckets of `bucket_us` device time;
//! each keeps only its least-delayed sample (smallest `r`), and a
//! least-squares line through the bucket minima is the map. Delayed frames
//! (a stalled link, a burst) never become a bucket's minimum unless the
//! whole bucket was delayed, so they do not pull the fit.
//!
//! **Bounds** (tested on synthetic stamps in this module, 1 kHz samples,
//! buckets of 0.5 s, window 16 buckets): with delays uniform in
//! 0–1 ms, the offset is within 50 µs of the truth and the drift within
//! 20 ppm once the window spans 4 s; the residual jitter reported is the
//! rms delay over the fit (≈ 0.58 ms for uniform 0–1 ms). `uncertainty_us`
//! is the rms of the bucket minima about the line plus the mean of their
//! distances above it, an estimate of how far an aligned time may be off.

use serde::Serialize;
use std::collections::VecDeque;

/// Estimator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockSyncConfig {
    /// Device time per bucket (µs).
    pub bucket_us: u64,
    /// Buckets kept (the window is `bucket_us × buckets`).
    pub buckets: usize,
}

impl Default for ClockSyncConfig {
    fn default() -> Self {
        ClockSyncConfig {
            bucket_us: 500_000,
            buckets: 16,
        }
    }
}

/// Device stamp → aligned loop time: `loop = d + alpha + beta·(d − d_ref)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    d_ref: u64,
    alpha: f64,
    beta: f64,
}

impl ClockMap {
    /// The map of a device that shares the loop's clock.
    pub const IDENTITY: ClockMap = ClockMap {
        d_ref: 0,
        alpha: 0.0,
        beta: 0.0,
    };

    /// The aligned loop time (µs) of device stamp `device_us` (saturating
    /// at 0).
    pub fn to_loop_us(&self, device_us: u64) -> u64 {
        let dd = device_us as i128 - self.d_ref as i128;
        let corr = self.alpha + self.beta * dd as f64;
        let t = device_us as i128 + corr.round() as i128;
        t.clamp(0, u64::MAX as i128) as u64
    }

    /// Whether this is the identity.
    pub fn is_identity(&self) -> bool {
        self.alpha == 0.0 && self.beta == 0.0
    }
}

impl Default for ClockMap {
    fn default() -> Self {
        ClockMap::IDENTITY
    }
}

/// The maps of the serial devices whose samples meet in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClockMaps {
    /// DAQ board (quadriceps, P-F, VIVO steps and state).
    pub daq: ClockMap,
    /// Tracker bridge.
    pub tracker: ClockMap,
}

/// What the estimator says of one link, for status, metrics and the
/// recording.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ClockEstimate {
    /// Whether any sample was seen (else the map is the identity).
    pub locked: bool,
    /// Device clock minus loop clock at the newest sample (µs).
    pub offset_us: f64,
    /// Device clock rate against the loop's, parts per million (positive:
    /// the device clock runs fast).
    pub drift_ppm: f64,
    /// Residual jitter: rms delay of the samples above the fitted line (µs).
    pub jitter_us: f64,
    /// How far an aligned time may be off (µs; see the module doc).
    pub uncertainty_us: f64,
    /// Samples taken.
    pub samples: u64,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    start_d: u64,
    /// The least-delayed sample: device stamp and `r = a − d`.
    min_d: u64,
    min_r: f64,
    n: u64,
    /// Sum of squared delays over the fit of the time.
    sum_delay2: f64,
}

/// The per-link estimator (see the module doc).
#[derive(Debug, Clone)]
pub struct ClockEstimator {
    cfg: ClockSyncConfig,
    buckets: VecDeque<Bucket>,
    map: ClockMap,
    last_d: u64,
    samples: u64,
    uncertainty_us: f64,
    /// Scratch of the fit (bucket minima, their residuals, the kept
    /// ones), allocated once: the fit runs on the loop thread.
    pts: Vec<(f64, f64)>,
    res: Vec<f64>,
    kept: Vec<(f64, f64)>,
}

impl ClockEstimator {
    /// An estimator with no samples (identity map).
    pub fn new(cfg: ClockSyncConfig) -> Self {
        let buckets = cfg.buckets.max(2);
        ClockEstimator {
            cfg: ClockSyncConfig {
                bucket_us: cfg.bucket_us.max(1),
                buckets,
            },
            // One over the window: a new bucket is pushed before the oldest
            // is dropped.
            buckets: VecDeque::with_capacity(buckets + 1),
            map: ClockMap::IDENTITY,
            last_d: 0,
            samples: 0,
            uncertainty_us: 0.0,
            pts: Vec::with_capacity(buckets + 1),
            res: Vec::with_capacity(buckets + 1),
            kept: Vec::with_capacity(buckets + 1),
        }
    }

    /// One sample: stamped `device_us` by the device, arrived at loop time
    /// `arrival_us`.
    pub fn observe(&mut self, device_us: u64, arrival_us: i64) {
        let r = arrival_us as f64 - device_us as f64;
        let delay = if self.samples == 0 {
            0.0
        } else {
            arrival_us as f64 - self.map.to_loop_us(device_us) as f64
        };
        self.samples += 1;
        self.last_d = self.last_d.max(device_us);
        let bucket_us = self.cfg.bucket_us;
        let new_bucket = match self.buckets.back() {
            None => true,
            Some(b) => device_us >= b.start_d + bucket_us || device_us < b.start_d,
        };
        let mut refit = new_bucket;
        if new_bucket {
            if self.buckets.back().is_some_and(|b| device_us < b.start_d) {
                // The device clock went back (a reset): start over.
                self.buckets.clear();
            }
            self.buckets.push_back(Bucket {
                start_d: device_us - device_us % bucket_us,
                min_d: device_us,
                min_r: r,
                n: 1,
                sum_delay2: 0.0,
            });
            while self.buckets.len() > self.cfg.buckets {
                self.buckets.pop_front();
            }
        } else if let Some(b) = self.buckets.back_mut() {
            b.n += 1;
            b.sum_delay2 += delay * delay;
            if r < b.min_r {
                b.min_r = r;
                b.min_d = device_us;
                // Once two buckets are complete only they are fitted.
                refit = self.buckets.len() <= 2;
            }
        }
        if refit {
            self.fit();
        }
    }

    fn fit(&mut self) {
        // Completed buckets only, once there are two: a bucket still
        // filling may so far hold only delayed samples.
        let complete = self.buckets.len().saturating_sub(1);
        let used = if complete >= 2 { complete } else { self.buckets.len() };
        let Some(d_ref) = self.buckets.front().map(|b| b.min_d) else {
            return;
        };
        let (pts, res, kept) = (&mut self.pts, &mut self.res, &mut self.kept);
        pts.clear();
        pts.extend(
            self.buckets
                .iter()
                .take(used)
                .map(|b| ((b.min_d - d_ref) as f64, b.min_r)),
        );
        let line = |pts: &[(f64, f64)]| -> (f64, f64) {
            let nf = pts.len() as f64;
            if pts.len() < 2 {
                return (pts.first().map_or(0.0, |p| p.1), 0.0);
            }
            let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / nf, b + y / nf));
            let (sxx, sxy) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
                (a + (x - mx).powi(2), b + (x - mx) * (y - my))
            });
            let beta = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            (my - beta * mx, beta)
        };
        let (mut alpha, mut beta) = line(pts);
        // One robust pass: drop buckets whose least-delayed sample still
        // lies well above the line (a bucket that was delayed throughout).
        if pts.len() >= 4 {
            res.clear();
            res.extend(pts.iter().map(|(x, y)| (y - (alpha + beta * x)).abs()));
            res.sort_by(f64::total_cmp);
            let limit = 3.0 * res[res.len() / 2] + 50.0;
            kept.clear();
            kept.extend(pts.iter().copied().filter(|(x, y)| y - (alpha + beta * x) <= limit));
            if kept.len() >= 2 && kept.len() < pts.len() {
                (alpha, beta) = line(kept);
            }
        }
        // Lower envelope: shift the line down onto the lowest minimum, so
        // that no bucket's least-delayed sample lies below it.
        let resid = |&(x, y): &(f64, f64)| y - (alpha + beta * x);
        let shift = pts.iter().map(resid).fold(f64::INFINITY, f64::min).min(0.0);
        let n = pts.len() as f64;
        let mean = pts.iter().map(|p| resid(p) - shift).sum::<f64>() / n;
        let rms = (pts.iter().map(|p| (resid(p) - shift - mean).powi(2)).sum::<f64>() / n).sqrt();
        self.uncertainty_us = rms + mean;
        self.map = ClockMap {
            d_ref,
            alpha: alpha + shift,
            beta,
        };
    }

    /// Device time the window spans (µs).
    pub fn window_us(&self) -> u64 {
        match (self.buckets.front(), self.buckets.back()) {
            (Some(a), Some(b)) => self.last_d.max(b.min_d) - a.min_d,
            _ => 0,
        }
    }

    /// The current map (identity before the first sample).
    pub fn map(&self) -> ClockMap {
        self.map
    }

    /// The current estimate.
    pub fn estimate(&self) -> ClockEstimate {
        if self.samples == 0 {
            return ClockEstimate::default();
        }
        let d = self.last_d;
        let loop_t = self.map.to_loop_us(d) as f64;
        let beta = self.map.beta;
        // loop = d·(1 + beta) + const → device rate = 1 / (1 + beta).
        let drift_ppm = if (1.0 + beta).abs() > 1e-9 {
            (1.0 / (1.0 + beta) - 1.0) * 1e6
        } else {
            0.0
        };
        let (n, s2) = self
            .buckets
            .iter()
            .fold((0u64, 0.0), |(n, s), b| (n + b.n.saturating_sub(1), s + b.sum_delay2));
        ClockEstimate {
            locked: true,
            offset_us: d as f64 - loop_t,
            drift_ppm,
            jitter_us: if n > 0 { (s2 / n as f64).sqrt() } else { 0.0 },
            uncertainty_us: self.uncertainty_us,
            samples: self.samples,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A device clock `d = offset + (1 + ppm·1e-6)·t` sampled at 1 kHz of
    /// loop time for `secs`, each sample delayed by `delay(i)` µs.
    fn run(offset_us: f64, ppm: f64, secs: u64, delay: impl Fn(u64) -> f64) -> (ClockEstimator, f64, f64) {
        let mut e = ClockEstimator::new(ClockSyncConfig::default());
        let dev = |t: f64| offset_us + (1.0 + ppm * 1e-6) * t;
        let mut worst = 0.0f64;
        for i in 0..secs * 1000 {
            let t = 1_000_000.0 + i as f64 * 1000.0;
            let d = dev(t).round() as u64;
            e.observe(d, (t + delay(i)).round() as i64);
            // After 4 s of window: how far the aligned time is off.
            if i > 4000 {
                worst = worst.max((e.map().to_loop_us(d) as f64 - t).abs());
            }
        }
        let t_end = 1_000_000.0 + (secs * 1000 - 1) as f64 * 1000.0;
        (e, worst, dev(t_end) - t_end)
    }

    /// Deterministic pseudo-random in [0, 1).
    fn u(i: u64) -> f64 {
        let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
        x ^= x >> 31;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 29;
        (x >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn identity_before_samples_and_exact_without_delay() {
        let e = ClockEstimator::new(ClockSyncConfig::default());
        assert!(e.map().is_identity());
        assert!(!e.estimate().locked);
        let (e, worst, true_offset) = run(5_000_000.0, 200.0, 10, |_| 0.0);
        let est = e.estimate();
        assert!((est.offset_us - true_offset).abs() < 2.0, "{est:?} vs {true_offset}");
        assert!((est.drift_ppm - 200.0).abs() < 1.0, "{est:?}");
        assert!(worst < 3.0, "{worst}");
        assert!(est.jitter_us < 2.0, "{est:?}");
    }

    #[test]
    fn offset_and_drift_through_jitter() {
        for (off, ppm) in [(5e6, 200.0), (5e6, -200.0), (50_000.0, -200.0), (1e7, 0.0)] {
            let (e, worst, true_offset) = run(off, ppm, 10, |i| 1000.0 * u(i));
            let est = e.estimate();
            assert!(
                (est.offset_us - true_offset).abs() < 50.0,
                "{off} {ppm}: {est:?} vs {true_offset}"
            );
            assert!((est.drift_ppm - ppm).abs() < 20.0, "{off} {ppm}: {est:?}");
            assert!(worst < 100.0, "{off} {ppm}: aligned time off by {worst} µs");
            // Uniform 0–1 ms: rms 577 µs.
            assert!((450.0..700.0).contains(&est.jitter_us), "{est:?}");
            assert!(est.uncertainty_us < 100.0, "{est:?}");
        }
    }

    #[test]
    fn delayed_frames_do_not_pull_the_fit() {
        // One frame in 20 held back 30 ms (a stalled link), a burst of 200
        // frames 50 ms late: the fit follows the undelayed ones.
        let (e, worst, true_offset) = run(2e6, 100.0, 10, |i| {
            if (6000..6200).contains(&i) {
                50_000.0
            } else if i % 20 == 7 {
                30_000.0
            } else {
                0.0
            }
        });
        let est = e.estimate();
        assert!((est.offset_us - true_offset).abs() < 5.0, "{est:?} vs {true_offset}");
        assert!((est.drift_ppm - 100.0).abs() < 2.0, "{est:?}");
        assert!(worst < 10.0, "{worst}");
    }

    #[test]
    fn a_device_reset_starts_over() {
        let mut e = ClockEstimator::new(ClockSyncConfig::default());
        for i in 0..3000u64 {
            e.observe(9_000_000 + i * 1000, (i * 1000) as i64);
        }
        for i in 3000..6000u64 {
            e.observe((i - 3000) * 1000, (i * 1000) as i64);
        }
        let est = e.estimate();
        assert!((est.offset_us + 3_000_000.0).abs() < 2.0, "{est:?}");
    }
}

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
//!
//! **Clock steps.** A device clock can step against the loop's (a board
//! reset or resync; the paced rig emulator, whose device time counts the
//! daemon's SYNCs, falls back by every tick the loop skips). A line through
//! a window straddling a step is wrong on both sides (its drift bogus by
//! thousands of ppm), so the estimator looks for one at every sample: a run
//! of samples all more than `step_us` off the current line on the same side,
//! spanning at least `step_confirm_us` of device time, whose arrivals are
//! spread like their stamps (within 10 %: a burst of frames held back by a
//! stalled link arrives at once, and is delay, not a step). A delay that
//! stays constant for longer than `step_confirm_us` cannot be told from a
//! step: it is followed as one, and its end is a step back (tested). A step
//! restarts the window from the run's least-delayed sample and keeps the
//! drift of the line before it until the new window spans `DRIFT_BUCKETS`
//! complete buckets (so does the first window, with no drift: a line
//! through two short buckets can be off by thousands of ppm); the map is
//! continuous except at the step. A device clock that runs back past its
//! bucket (a reset to 0) is a step too. Steps are counted
//! ([`ClockEstimate::steps`]). Bounds, on synthetic stamps with steps of
//! −150 ms and +50 ms and 0–1 ms delays: detected within `step_confirm_us`
//! plus one sample, the drift within 20 ppm after the step, the aligned
//! time within 100 µs once the step is detected.

use serde::Serialize;
use std::collections::VecDeque;

/// Estimator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockSyncConfig {
    /// Device time per bucket (µs).
    pub bucket_us: u64,
    /// Buckets kept (the window is `bucket_us × buckets`).
    pub buckets: usize,
    /// A clock step is a run of samples more than this off the line (µs).
    pub step_us: u64,
    /// ... spanning at least this much device time (µs).
    pub step_confirm_us: u64,
}

/// Complete buckets a window restarted by a clock step needs before its
/// own drift replaces the one carried over the step.
pub const DRIFT_BUCKETS: usize = 4;

impl Default for ClockSyncConfig {
    fn default() -> Self {
        ClockSyncConfig {
            bucket_us: 500_000,
            buckets: 16,
            step_us: 5_000,
            step_confirm_us: 50_000,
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
        if self.is_identity() {
            // The simulated rig's and an unfitted link's map: every event
            // of every tick passes here.
            return device_us;
        }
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
    /// Clock steps detected (each restarted the window; see the module doc).
    pub steps: u64,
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

/// A run of samples off the line on one side: a clock step once it is
/// long enough (see the module doc).
#[derive(Debug, Clone, Copy)]
struct Run {
    /// +1: samples later than the line (the device clock fell back), −1:
    /// earlier (it jumped ahead).
    side: i8,
    first_d: u64,
    first_a: i64,
    n: u32,
    /// The run's least-delayed sample: stamp and `r`.
    min_d: u64,
    min_r: f64,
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
    steps: u64,
    /// A first bucket was completed (step detection is on).
    primed: bool,
    run: Option<Run>,
    /// The drift (map slope) used until the window spans `DRIFT_BUCKETS`
    /// complete buckets: 0 at the start, the one from before a step after
    /// it.
    carried_beta: Option<f64>,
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
                ..cfg
            },
            // One over the window: a new bucket is pushed before the oldest
            // is dropped.
            buckets: VecDeque::with_capacity(buckets + 1),
            map: ClockMap::IDENTITY,
            last_d: 0,
            samples: 0,
            uncertainty_us: 0.0,
            steps: 0,
            primed: false,
            run: None,
            // No drift until the window is long enough to fit one: a line
            // through two short buckets (the first one is cut short by the
            // bucket grid) may be off by thousands of ppm.
            carried_beta: Some(0.0),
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
        if self.buckets.back().is_some_and(|b| device_us < b.start_d) {
            // The device clock went back past its bucket (a reset): a step;
            // start over.
            self.restart(device_us, r, device_us);
            return;
        }
        // Steps are looked for once a first bucket is complete (before, the
        // map follows each new minimum).
        self.primed |= self.buckets.len() >= 2;
        if self.primed {
            if self.step_seen(device_us, arrival_us, r, delay) {
                return;
            }
            if self.run.is_some() {
                // Off the line, perhaps the start of a step: counted in the
                // jitter, kept out of the bucket minima until it is known.
                self.last_d = self.last_d.max(device_us);
                if let Some(b) = self.buckets.back_mut() {
                    b.n += 1;
                    b.sum_delay2 += delay * delay;
                }
                return;
            }
        }
        self.last_d = self.last_d.max(device_us);
        let bucket_us = self.cfg.bucket_us;
        let new_bucket = match self.buckets.back() {
            None => true,
            Some(b) => device_us >= b.start_d + bucket_us,
        };
        let mut refit = new_bucket;
        if new_bucket {
            self.push_bucket(device_us, r);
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

    fn push_bucket(&mut self, device_us: u64, r: f64) {
        let bucket_us = self.cfg.bucket_us;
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
    }

    /// Follow the run of samples off the line; on a step, restart the
    /// window from the run's least-delayed sample (true: the sample is
    /// taken).
    fn step_seen(&mut self, device_us: u64, arrival_us: i64, r: f64, off: f64) -> bool {
        let thr = self.cfg.step_us as f64;
        let side = if off > thr {
            1
        } else if off < -thr {
            -1
        } else {
            0
        };
        if side == 0 {
            self.run = None;
            return false;
        }
        let run = match &mut self.run {
            Some(run) if run.side == side && device_us >= run.first_d => {
                run.n += 1;
                if r < run.min_r {
                    run.min_r = r;
                    run.min_d = device_us;
                }
                *run
            }
            _ => {
                let run = Run {
                    side,
                    first_d: device_us,
                    first_a: arrival_us,
                    n: 1,
                    min_d: device_us,
                    min_r: r,
                };
                self.run = Some(run);
                run
            }
        };
        let span_d = device_us - run.first_d;
        let span_a = arrival_us - run.first_a;
        // Arrivals spread like the stamps: a shift, not a burst of held
        // frames.
        if span_d >= self.cfg.step_confirm_us && run.n >= 4 && (span_a as f64) >= 0.9 * span_d as f64 {
            self.restart(run.min_d, run.min_r, self.last_d.max(device_us));
            return true;
        }
        false
    }

    /// A clock step: a new window from the sample `(d, r)`, the drift
    /// before it carried; `newest` the newest stamp after it.
    fn restart(&mut self, d: u64, r: f64, newest: u64) {
        self.steps += 1;
        self.run = None;
        self.carried_beta = Some(self.map.beta);
        self.buckets.clear();
        self.last_d = newest;
        self.push_bucket(d, r);
        self.fit();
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
        // A window restarted by a step keeps the drift from before it until
        // it is long enough to fit its own.
        if used >= DRIFT_BUCKETS {
            self.carried_beta = None;
        }
        let (mut alpha, mut beta) = match self.carried_beta {
            Some(beta) => (
                pts.iter().map(|(x, y)| y - beta * x).fold(f64::INFINITY, f64::min),
                beta,
            ),
            None => line(pts),
        };
        // One robust pass: drop buckets whose least-delayed sample still
        // lies well above the line (a bucket that was delayed throughout).
        if pts.len() >= 4 && self.carried_beta.is_none() {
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
            steps: self.steps,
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
        // One frame in 20 held back 30 ms, and a stalled link: 300 frames
        // held and then delivered at once.
        let (e, worst, true_offset) = run(2e6, 100.0, 10, |i| {
            if (6000..6300).contains(&i) {
                (6300 - i) as f64 * 1000.0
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
        assert_eq!(est.steps, 0, "a burst is delay, not a clock step: {est:?}");
    }

    /// 1 kHz samples of a device clock `5 s + (1 + 200 ppm)·t` with
    /// 0–1 ms delays, for 12 s; from sample 6000 on, `loop_jump_us` is
    /// added to the loop's time (the loop skipped ticks: the device clock
    /// falls back against it) and `device_jump_us` to the device's stamps
    /// (the device clock jumped). Returns the estimator, the sample at
    /// which the step was detected, the worst aligned-time error after
    /// it, the worst drift error after it, and the largest change of the
    /// map between two samples other than at the detection.
    fn stepped(loop_jump_us: f64, device_jump_us: f64) -> (ClockEstimator, u64, f64, f64, f64) {
        let mut e = ClockEstimator::new(ClockSyncConfig::default());
        let (off, ppm) = (5e6, 200.0);
        let (mut detected, mut worst, mut worst_ppm, mut worst_move) = (None, 0.0f64, 0.0f64, 0.0f64);
        let mut prev_map = e.map();
        for i in 0..12_000u64 {
            let after = i >= 6000;
            let t = 1_000_000.0 + i as f64 * 1000.0 + if after { loop_jump_us } else { 0.0 };
            let d_clean = off + (1.0 + ppm * 1e-6) * (1_000_000.0 + i as f64 * 1000.0);
            let d = (d_clean + if after { device_jump_us } else { 0.0 }).round() as u64;
            e.observe(d, (t + 1000.0 * u(i)).round() as i64);
            let est = e.estimate();
            if est.steps > 0 && detected.is_none() {
                detected = Some(i);
            } else if i > 3000 {
                // The map moves little between samples (evaluated at the
                // same stamp), except at the step, once the first window
                // fits its own drift (four complete buckets).
                let moved = (e.map().to_loop_us(d) as f64 - prev_map.to_loop_us(d) as f64).abs();
                worst_move = worst_move.max(moved);
            }
            if let Some(at) = detected
                && i > at
            {
                worst = worst.max((e.map().to_loop_us(d) as f64 - t).abs());
                worst_ppm = worst_ppm.max((est.drift_ppm - ppm).abs());
            }
            prev_map = e.map();
        }
        (e, detected.expect("the step is detected"), worst, worst_ppm, worst_move)
    }

    /// A step of the device clock (`back` µs back or `ahead` µs ahead, at
    /// 6 s) is detected within 51 samples, once, and the fit is right again
    /// after it: aligned time within 100 µs, drift within 20 ppm, the map
    /// moving at most 50 µs between samples, the offset the new one.
    fn assert_step_is_followed(label: &str, back: f64, ahead: f64) {
        let (e, at, worst, worst_ppm, worst_move) = stepped(back, ahead);
        let est = e.estimate();
        eprintln!(
            "{label} step: detected at +{} ms, aligned within {worst:.0} µs, drift within {worst_ppm:.1} ppm, map moves ≤ {worst_move:.0} µs; {est:?}",
            at - 6000
        );
        assert_eq!(est.steps, 1, "{est:?}");
        assert!(at - 6000 <= 51, "detected {} samples after the step", at - 6000);
        assert!(worst < 100.0, "aligned time off by {worst} µs after the step");
        assert!(worst_ppm < 20.0, "drift off by {worst_ppm} ppm after the step");
        assert!(worst_move < 50.0, "the map moved {worst_move} µs between samples");
        // The offset is the new one: 5 s + drift − back + ahead.
        let true_off = 5e6 + 200e-6 * 12_999_000.0 - back + ahead;
        assert!((est.offset_us - true_off).abs() < 100.0, "{est:?} vs {true_off}");
    }

    #[test]
    fn a_clock_step_back_restarts_the_window() {
        // −150 ms: the device clock falls back against the loop's (as the
        // paced emulator's does when the loop skips 150 ticks).
        assert_step_is_followed("−150 ms", 150_000.0, 0.0);
    }

    #[test]
    fn a_clock_step_ahead_restarts_the_window() {
        // +50 ms: the device clock jumped ahead.
        assert_step_is_followed("+50 ms", 0.0, 50_000.0);
    }

    #[test]
    fn a_long_constant_delay_is_followed_as_a_step_and_its_end_as_one_back() {
        // 300 frames each 40 ms late (not a burst: spread like their
        // stamps): two steps, and the map is right again after the second.
        let mut e = ClockEstimator::new(ClockSyncConfig::default());
        let mut worst_after = 0.0f64;
        for i in 0..12_000u64 {
            let t = 1_000_000.0 + i as f64 * 1000.0;
            let late = if (6000..6300).contains(&i) { 40_000.0 } else { 0.0 };
            let d = (2e6 + t).round() as u64;
            e.observe(d, (t + late + 1000.0 * u(i)).round() as i64);
            if i > 6400 {
                worst_after = worst_after.max((e.map().to_loop_us(d) as f64 - t).abs());
            }
        }
        let est = e.estimate();
        assert_eq!(est.steps, 2, "{est:?}");
        assert!(worst_after < 100.0, "{worst_after}");
        assert!(est.drift_ppm.abs() < 20.0, "{est:?}");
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
        assert_eq!(est.steps, 1, "{est:?}");
    }
}

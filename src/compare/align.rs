//! Alignment as the study does it, computed only from what the tidy CSV
//! holds (so an export reproduces it):
//!
//! - **Isolated loading**: in each cycle, the quadriceps peak is the first
//!   sample of largest quadriceps force; the cycle's value of every channel
//!   is its mean over the samples within ±1 % of the cycle's duration (its
//!   first to last sample) of the peak. Mean ± SD over the cycles.
//! - **DKB**: in each cycle, samples up to the first of largest flexion are
//!   the flexing branch, the rest the extending one. Each sample goes to the
//!   1° bin `floor(flexion + 0.5)`; a cycle's bin value is the mean of its
//!   samples there. A bin enters a side's curve only if every cycle has it;
//!   its value is the mean ± SD over the cycles.
//!
//! SDs over cycles are sample SDs (n − 1; NaN with one cycle).

use super::channel::{self, N};
use super::data::{Run, Sample};
use serde::Serialize;
use std::collections::BTreeMap;

/// Half-width of the window around each quadriceps peak, as a fraction of
/// the cycle's duration.
pub const PEAK_WINDOW: f64 = 0.01;

/// What the alignment says in every output.
pub const ISOLATED_TEXT: &str = "Isolated loading: each channel averaged within ±1 % of the cycle's duration of each cycle's quadriceps peak (largest quadriceps force), then mean ± SD (sample, n − 1) over the cycles.";
/// What the DKB alignment is.
pub const DKB_TEXT: &str = "DKB: every channel resampled onto the VIVO's measured flexion in 1° bins (floor(flexion + 0.5)), flexing (up to each cycle's largest flexion) and extending branches kept apart, averaged per cycle and bin, then mean ± SD (sample, n − 1) over the cycles; bins every cycle of both sides covers.";

/// Mean and SD over cycles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Sample SD (n − 1; NaN with one value).
    pub sd: f64,
    /// Values.
    pub n: usize,
}

impl Stat {
    /// Of `v`.
    pub fn of(v: &[f64]) -> Stat {
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            f64::NAN
        };
        Stat { mean, sd, n }
    }
}

/// Means of every channel (and flexion, last) over `s`.
fn mean_of(s: &[&Sample]) -> [f64; N + 1] {
    let mut m = [0.0; N + 1];
    for x in s {
        for (a, v) in m.iter_mut().zip(x.values.iter()) {
            *a += v;
        }
        m[N] += x.flexion_deg;
    }
    m.map(|a| a / s.len() as f64)
}

fn by_cycle(run: &Run) -> BTreeMap<u32, Vec<&Sample>> {
    let mut c: BTreeMap<u32, Vec<&Sample>> = BTreeMap::new();
    for s in &run.samples {
        c.entry(s.cycle).or_default().push(s);
    }
    c
}

fn stats(per_cycle: &[[f64; N + 1]]) -> ([Stat; N], Stat) {
    let col = |i: usize| Stat::of(&per_cycle.iter().map(|c| c[i]).collect::<Vec<_>>());
    (std::array::from_fn(col), col(N))
}

/// One side of isolated loading at one condition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Peaks {
    /// Every channel at the peaks.
    pub values: Vec<Stat>,
    /// The VIVO's flexion at the peaks.
    pub flexion: Stat,
    /// Cycles.
    pub cycles: usize,
}

/// The quadriceps peaks of the runs of one side and condition.
pub fn peaks(runs: &[&Run]) -> Peaks {
    let mut per_cycle = Vec::new();
    for run in runs {
        for samples in by_cycle(run).values() {
            let (first, last) = (samples[0].time_s, samples[samples.len() - 1].time_s);
            let mut peak = samples[0];
            for s in samples {
                if s.values[channel::QUAD] > peak.values[channel::QUAD] {
                    peak = s;
                }
            }
            let half = PEAK_WINDOW * (last - first);
            let window: Vec<&Sample> = samples
                .iter()
                .copied()
                .filter(|s| (s.time_s - peak.time_s).abs() <= half)
                .collect();
            per_cycle.push(mean_of(&window));
        }
    }
    let (values, flexion) = stats(&per_cycle);
    Peaks {
        values: values.to_vec(),
        flexion,
        cycles: per_cycle.len(),
    }
}

/// Direction of motion in a DKB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Branch {
    /// Up to the cycle's largest flexion.
    Flexing,
    /// After it.
    Extending,
}

impl Branch {
    /// Both, in order.
    pub const ALL: [Branch; 2] = [Branch::Flexing, Branch::Extending];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Branch::Flexing => "flexing",
            Branch::Extending => "extending",
        }
    }
}

/// One side of a DKB at one condition: per branch, flexion bin → every
/// channel's mean ± SD over the cycles.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Curves {
    /// Flexing and extending curves, bins ascending.
    pub branches: [BTreeMap<i64, Vec<Stat>>; 2],
    /// Cycles.
    pub cycles: usize,
}

/// The flexion bin of a sample.
pub fn bin_of(flexion_deg: f64) -> i64 {
    (flexion_deg + 0.5).floor() as i64
}

/// The flexion-binned curves of the runs of one side and condition.
pub fn curves(runs: &[&Run]) -> Curves {
    // branch → bin → per-cycle means
    let mut acc: [BTreeMap<i64, Vec<[f64; N + 1]>>; 2] = Default::default();
    let mut cycles = 0usize;
    for run in runs {
        for samples in by_cycle(run).values() {
            cycles += 1;
            let mut top = 0usize;
            for (k, s) in samples.iter().enumerate() {
                if s.flexion_deg > samples[top].flexion_deg {
                    top = k;
                }
            }
            let mut bins: [BTreeMap<i64, Vec<&Sample>>; 2] = Default::default();
            for (k, s) in samples.iter().enumerate() {
                bins[usize::from(k > top)]
                    .entry(bin_of(s.flexion_deg))
                    .or_default()
                    .push(s);
            }
            for (b, m) in bins.iter().enumerate() {
                for (bin, s) in m {
                    acc[b].entry(*bin).or_default().push(mean_of(s));
                }
            }
        }
    }
    let mut out = Curves {
        cycles,
        ..Curves::default()
    };
    for (b, m) in acc.iter().enumerate() {
        for (bin, per_cycle) in m {
            if per_cycle.len() == cycles {
                out.branches[b].insert(*bin, stats(per_cycle).0.to_vec());
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::data::{Protocol, Provenance};

    fn run(samples: Vec<Sample>) -> Run {
        Run::new(Provenance::default(), Protocol::Dkb, "neutral".into(), samples)
    }

    fn s(t: f64, cycle: u32, flex: f64, quad: f64, x: f64) -> Sample {
        let mut values = [0.0; N];
        values[channel::QUAD] = quad;
        values[channel::PF_FORCE[1]] = x;
        Sample {
            time_s: t,
            cycle,
            flexion_deg: flex,
            values,
        }
    }

    #[test]
    fn peaks_average_the_window_then_the_cycles() {
        // Cycle 0 spans 0–100 s: window ±1 s around the peak at 50 s.
        let r = run(vec![
            s(0.0, 0, 30.0, 100.0, 9e9),
            s(49.5, 0, 30.0, 999.0, 10.0),
            s(50.0, 0, 30.0, 1000.0, 20.0),
            s(100.0, 0, 30.0, 100.0, 9e9),
            s(100.0, 1, 30.0, 100.0, 9e9),
            s(150.0, 1, 30.0, 1000.0, 60.0),
            s(200.0, 1, 30.0, 100.0, 9e9),
        ]);
        let p = peaks(&[&r]);
        assert_eq!(p.cycles, 2);
        let ap = p.values[channel::PF_FORCE[1]];
        assert!((ap.mean - 37.5).abs() < 1e-12, "{ap:?}");
        assert!((ap.sd - (2.0f64 * 22.5 * 22.5).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn branches_split_at_the_largest_flexion_and_bins_need_every_cycle() {
        let r = run(vec![
            s(0.0, 0, 0.2, 0.0, 1.0),
            s(1.0, 0, 1.0, 0.0, 2.0),
            s(2.0, 0, 2.0, 0.0, 3.0),
            s(3.0, 0, 1.4, 0.0, 4.0),
            s(4.0, 1, 0.0, 0.0, 5.0),
            s(5.0, 1, 1.2, 0.0, 6.0),
            s(6.0, 1, 0.9, 0.0, 7.0),
        ]);
        let c = curves(&[&r]);
        assert_eq!(c.cycles, 2);
        let flex: Vec<i64> = c.branches[0].keys().copied().collect();
        // bin 2 only in cycle 0's flexing branch
        assert_eq!(flex, vec![0, 1]);
        let m = c.branches[0][&1][channel::PF_FORCE[1]];
        assert!((m.mean - 4.0).abs() < 1e-12, "{m:?}");
        let ext: Vec<i64> = c.branches[1].keys().copied().collect();
        assert_eq!(ext, vec![1]);
    }
}

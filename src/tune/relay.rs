//! The relay-feedback experiment (Åström–Hägglund). A relay with hysteresis
//! ε on the force error around the preload drives the actuator velocity
//! ±d around the command that held the preload; the loop settles into a
//! limit cycle at (close to) the ultimate frequency. From several stable
//! cycles, after a few discarded ones:
//!
//! - Tu is the mean period between upward switches (switching instants
//!   interpolated between ticks);
//! - a is the amplitude of the force oscillation's first harmonic (what
//!   the describing function means by the amplitude; for a sinusoidal
//!   oscillation it is the peak amplitude, for the triangular one of a
//!   lag-dominated plant it avoids the peak's bias), and the ultimate gain
//!   follows with the hysteresis correction: Ku = 4d/(π·√(a² − ε²)), where
//!   4d/π is taken as the measured first harmonic of the relay output
//!   (exactly 4d/π for a symmetric relay).
//!
//! The per-cycle periods and peak amplitudes give the consistency report
//! (relative spread = standard deviation over mean); an oscillation that
//! grows cycle after cycle aborts the experiment.

use super::TuneError;
use super::session::Session;
use super::settings::TuneSettings;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What the relay experiment measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelayReport {
    /// Ultimate gain, with the hysteresis correction ((mm/s)/N).
    pub ku: f64,
    /// Ultimate period (s).
    pub tu_s: f64,
    /// Ultimate gain without the correction, 4d/(π·a) ((mm/s)/N).
    pub ku_uncorrected: f64,
    /// Ultimate gain from the peak amplitude, 4d/(π·a_peak), the textbook
    /// shortcut ((mm/s)/N).
    pub ku_from_peak: f64,
    /// First-harmonic amplitude a of the force oscillation (N).
    pub amplitude_n: f64,
    /// Mean peak amplitude (half peak-to-peak) of the used cycles (N).
    pub peak_amplitude_n: f64,
    /// First harmonic of the relay output (mm/s); 4d/π for a symmetric relay.
    pub relay_fundamental_mm_s: f64,
    /// Relay amplitude d (mm/s).
    pub relay_amplitude_mm_s: f64,
    /// Relay hysteresis ε (N).
    pub hysteresis_n: f64,
    /// Command the relay switched around (mm/s).
    pub bias_mm_s: f64,
    /// Cycles Ku and Tu were estimated from.
    pub cycles_used: u32,
    /// Cycles discarded first.
    pub cycles_discarded: u32,
    /// Period of each used cycle (s).
    pub periods_s: Vec<f64>,
    /// Peak amplitude of each used cycle (N).
    pub amplitudes_n: Vec<f64>,
    /// Relative spread of the periods.
    pub period_spread: f64,
    /// Relative spread of the amplitudes.
    pub amplitude_spread: f64,
    /// Whether both spreads are within `tune.max_spread`.
    pub consistent: bool,
}

/// Relative spread (standard deviation over mean).
pub fn spread(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    if m == 0.0 { f64::INFINITY } else { var.sqrt() / m.abs() }
}

/// Amplitude of the first harmonic at `omega` of `x` sampled at `t`
/// (uniformly), mean removed.
fn fundamental(t: &[f64], x: &[f64], omega: f64) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let (mut re, mut im) = (0.0, 0.0);
    for (ti, xi) in t.iter().zip(x) {
        let v = xi - mean;
        re += v * (omega * ti).cos();
        im += v * (omega * ti).sin();
    }
    2.0 * (re * re + im * im).sqrt() / n
}

/// Run the relay at the preload the loop holds now, with the relay around
/// `bias_mm_s`.
pub fn run(sess: &mut Session, s: &TuneSettings, bias_mm_s: f64) -> Result<RelayReport, TuneError> {
    sess.phase = "relay";
    let d = s.relay_amplitude_mm_s;
    let eps = s.hysteresis_n;
    let sp = s.preload_n;
    let total = (s.warmup_cycles + s.cycles) as usize;
    let max_ticks = (s.timeout_s / sess.dt).ceil() as u64;
    let mut ups: Vec<f64> = Vec::new();
    let mut samples: Vec<(f64, f64, f64)> = Vec::new();
    let mut cycle_amps: Vec<f64> = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut state = 0.0f64;
    let mut prev_e: Option<f64> = None;
    let mut streak = 0u32;
    for _ in 0..max_ticks {
        let f = sess.sense()?;
        let t = sess.t_s();
        let e = sp - f;
        match prev_e {
            None => state = if e > 0.0 { 1.0 } else { -1.0 },
            Some(pe) => {
                if state > 0.0 && e < -eps {
                    state = -1.0;
                } else if state < 0.0 && e > eps {
                    state = 1.0;
                    let frac = ((eps - pe) / (e - pe)).clamp(0.0, 1.0);
                    ups.push(t - sess.dt + frac * sess.dt);
                    if ups.len() >= 2 {
                        let amp = 0.5 * (hi - lo);
                        // Growth check from the second full cycle on (the
                        // first holds the start-up transient).
                        if let Some(&last) = cycle_amps.last() {
                            if amp > s.growth_floor_n && amp > s.growth_ratio * last {
                                streak += 1;
                            } else {
                                streak = 0;
                            }
                        }
                        cycle_amps.push(amp);
                        if streak >= s.growth_cycles {
                            return Err(TuneError::OscillationGrowing {
                                phase: "relay",
                                amplitudes_n: cycle_amps[cycle_amps.len() - 1 - s.growth_cycles as usize..].to_vec(),
                                ratio: s.growth_ratio,
                            });
                        }
                    }
                    lo = f64::INFINITY;
                    hi = f64::NEG_INFINITY;
                }
            }
        }
        prev_e = Some(e);
        lo = lo.min(e);
        hi = hi.max(e);
        let u = sess.actuate(bias_mm_s + state * d)?;
        samples.push((t, e, u));
        if ups.len() > total {
            return analyse(&ups, &samples, s, bias_mm_s, &cycle_amps);
        }
    }
    Err(TuneError::Timeout {
        phase: "relay",
        timeout_s: s.timeout_s,
    })
}

/// Estimate Ku and Tu from the upward switching times `ups`, the samples
/// (t, error, command) and the per-cycle amplitudes (`cycle_amps[i]` is the
/// cycle from `ups[i]` to `ups[i + 1]`).
fn analyse(
    ups: &[f64],
    samples: &[(f64, f64, f64)],
    s: &TuneSettings,
    bias_mm_s: f64,
    cycle_amps: &[f64],
) -> Result<RelayReport, TuneError> {
    let w = s.warmup_cycles as usize;
    let n = s.cycles as usize;
    let (t0, t1) = (ups[w], ups[w + n]);
    let periods: Vec<f64> = ups[w..=w + n].windows(2).map(|p| p[1] - p[0]).collect();
    let amps: Vec<f64> = cycle_amps[w..w + n].to_vec();
    let tu = (t1 - t0) / n as f64;
    let omega = 2.0 * PI / tu;
    let window: Vec<&(f64, f64, f64)> = samples.iter().filter(|x| x.0 >= t0 && x.0 < t1).collect();
    let t: Vec<f64> = window.iter().map(|x| x.0).collect();
    let e: Vec<f64> = window.iter().map(|x| x.1).collect();
    let u: Vec<f64> = window.iter().map(|x| x.2).collect();
    let a = fundamental(&t, &e, omega);
    let u1 = fundamental(&t, &u, omega);
    let eps = s.hysteresis_n;
    if a.is_nan() || a <= eps * 1.01 {
        return Err(TuneError::BadEstimate {
            what: "relay oscillation amplitude (N), at or below the hysteresis",
            value: a,
        });
    }
    let peak = amps.iter().sum::<f64>() / amps.len() as f64;
    let ku = u1 / (a * a - eps * eps).sqrt();
    let period_spread = spread(&periods);
    let amplitude_spread = spread(&amps);
    let consistent = period_spread <= s.max_spread && amplitude_spread <= s.max_spread;
    let report = RelayReport {
        ku,
        tu_s: tu,
        ku_uncorrected: u1 / a,
        ku_from_peak: 4.0 * s.relay_amplitude_mm_s / (PI * peak),
        amplitude_n: a,
        peak_amplitude_n: peak,
        relay_fundamental_mm_s: u1,
        relay_amplitude_mm_s: s.relay_amplitude_mm_s,
        hysteresis_n: eps,
        bias_mm_s,
        cycles_used: n as u32,
        cycles_discarded: w as u32,
        periods_s: periods,
        amplitudes_n: amps,
        period_spread,
        amplitude_spread,
        consistent,
    };
    if !consistent {
        return Err(TuneError::Inconsistent {
            period_spread,
            amplitude_spread,
            limit: s.max_spread,
        });
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_and_fundamental() {
        assert_eq!(spread(&[2.0, 2.0, 2.0]), 0.0);
        assert!((spread(&[1.0, 3.0]) - 2f64.sqrt() / 2.0).abs() < 1e-12);
        let t: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-3).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|t| 5.0 + 3.0 * (2.0 * PI * 10.0 * t + 0.3).sin())
            .collect();
        assert!((fundamental(&t, &x, 2.0 * PI * 10.0) - 3.0).abs() < 1e-9);
        // A square wave of ±d has a first harmonic of 4d/π.
        let sq: Vec<f64> = t
            .iter()
            .map(|t| if (t * 10.0).fract() < 0.5 { 2.0 } else { -2.0 })
            .collect();
        assert!((fundamental(&t, &sq, 2.0 * PI * 10.0) - 8.0 / PI).abs() < 0.01);
    }
}

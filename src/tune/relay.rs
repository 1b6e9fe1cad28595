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
//!
//! The describing function is an approximation: the force's harmonics make
//! the relay switch a little off the fundamental's zero crossing, so the
//! limit cycle runs somewhat below the ultimate frequency (about 3 % on a
//! third-order lag, 8 % on the rig's integrator with delay and lag), and Ku
//! comes out 6–10 % low. With `tune.relay_refine` (the default) a second
//! relay run with a larger hysteresis puts a second point on the Nyquist
//! curve ~15° earlier in phase; both points are exact (the first harmonics
//! of command and force over whole cycles give G(jω) = F₁/U₁ at the cycle's
//! frequency, whatever the waveform), and phase and log-magnitude,
//! extrapolated linearly in log-frequency through them to −180°, give the
//! ultimate point. The describing-function estimates stay in the report.

use super::TuneError;
use super::session::Session;
use crate::config::tune::TuneSettings;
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
    /// Frequency of the limit cycle (rad/s).
    pub omega_rad_s: f64,
    /// |G(jω)| there, from the first harmonics (N per mm/s).
    pub gain_at_omega: f64,
    /// arg G(jω) there (deg).
    pub phase_at_omega_deg: f64,
    /// Ku of the describing function (with the hysteresis correction).
    pub ku_describing_function: f64,
    /// Tu of the describing function: the limit cycle's period (s).
    pub tu_describing_function_s: f64,
    /// Whether `ku` and `tu_s` come from the two-point refinement.
    pub refined: bool,
    /// The second run's hysteresis (N), when refined.
    pub second_hysteresis_n: Option<f64>,
    /// The second point's frequency (rad/s), when refined.
    pub second_omega_rad_s: Option<f64>,
    /// The second point's phase (deg), when refined.
    pub second_phase_deg: Option<f64>,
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

/// First harmonic at `omega` of `x` sampled (uniformly) at `t`, mean
/// removed: the phasor (re, im) of `x ≈ Re[(re + j·im)·e^{jωt}]`.
fn harmonic(t: &[f64], x: &[f64], omega: f64) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let (mut re, mut im) = (0.0, 0.0);
    for (ti, xi) in t.iter().zip(x) {
        let v = xi - mean;
        re += v * (omega * ti).cos();
        im += v * (omega * ti).sin();
    }
    (2.0 * re / n, -2.0 * im / n)
}

/// Amplitude of the first harmonic.
#[cfg(test)]
fn fundamental(t: &[f64], x: &[f64], omega: f64) -> f64 {
    let (re, im) = harmonic(t, x, omega);
    (re * re + im * im).sqrt()
}

/// Phase lag of the hysteresis the second refinement run adds (deg).
const REFINE_LAG_DEG: f64 = 15.0;

/// Run the relay at the preload the loop holds now, with the relay around
/// `bias_mm_s`; with `tune.relay_refine`, run it a second time with a
/// larger hysteresis and refine Ku and Tu from the two points.
pub fn run(sess: &mut Session, s: &TuneSettings, bias_mm_s: f64) -> Result<RelayReport, TuneError> {
    sess.phase = "relay";
    let a = run_once(sess, s, bias_mm_s, s.hysteresis_n)?;
    if !s.relay_refine {
        return Ok(a);
    }
    sess.phase = "relay (second point)";
    let eps2 = s.hysteresis_n + a.amplitude_n * REFINE_LAG_DEG.to_radians().sin();
    let b = run_once(sess, s, bias_mm_s, eps2)?;
    Ok(refine(a, &b))
}

/// Extrapolate phase and log-magnitude, linear in log-frequency through
/// the points of `a` and `b`, to −180°; `a` unchanged if the points do not
/// allow it (phase not falling with frequency, or a step beyond 30 %).
fn refine(mut a: RelayReport, b: &RelayReport) -> RelayReport {
    let (xa, xb) = (a.omega_rad_s.ln(), b.omega_rad_s.ln());
    let (pa, pb) = (a.phase_at_omega_deg.to_radians(), b.phase_at_omega_deg.to_radians());
    let (ga, gb) = (a.gain_at_omega.ln(), b.gain_at_omega.ln());
    a.second_hysteresis_n = Some(b.hysteresis_n);
    a.second_omega_rad_s = Some(b.omega_rad_s);
    a.second_phase_deg = Some(b.phase_at_omega_deg);
    if (xa - xb).abs() < 1e-6 {
        return a;
    }
    let m = (pa - pb) / (xa - xb);
    if m.is_nan() || m >= 0.0 {
        return a;
    }
    let xu = xa + (-PI - pa) / m;
    if (xu - xa).abs() > 0.3f64.ln_1p() {
        return a;
    }
    let gu = ga + (ga - gb) / (xa - xb) * (xu - xa);
    a.ku = (-gu).exp();
    a.tu_s = 2.0 * PI / xu.exp();
    a.refined = true;
    a
}

/// One relay run with hysteresis `eps`.
fn run_once(sess: &mut Session, s: &TuneSettings, bias_mm_s: f64, eps: f64) -> Result<RelayReport, TuneError> {
    let d = s.relay_amplitude_mm_s;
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
                                phase: sess.phase,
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
            return analyse(&ups, &samples, s, bias_mm_s, eps, &cycle_amps);
        }
    }
    Err(TuneError::Timeout {
        phase: sess.phase,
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
    eps: f64,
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
    let (er, ei) = harmonic(&t, &e, omega);
    let (ur, ui) = harmonic(&t, &u, omega);
    let a = (er * er + ei * ei).sqrt();
    let u1 = (ur * ur + ui * ui).sqrt();
    // G(jω) = F₁/U₁ with the force F = preload − e.
    let (fr, fi) = (-er, -ei);
    let den = ur * ur + ui * ui;
    let (gr, gi) = ((fr * ur + fi * ui) / den, (fi * ur - fr * ui) / den);
    let mut phase = gi.atan2(gr);
    if phase > 0.0 {
        phase -= 2.0 * PI;
    }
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
        omega_rad_s: omega,
        gain_at_omega: (gr * gr + gi * gi).sqrt(),
        phase_at_omega_deg: phase.to_degrees(),
        ku_describing_function: ku,
        tu_describing_function_s: tu,
        refined: false,
        second_hysteresis_n: None,
        second_omega_rad_s: None,
        second_phase_deg: None,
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

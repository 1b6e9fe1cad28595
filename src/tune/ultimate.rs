//! The classic ultimate-gain procedure: the loop under proportional control
//! only (`u = bias + Kp·e`), the gain raised stepwise, each step excited by
//! a small setpoint step inside the force band. Each step's response gives
//! the half-cycle decay ratio r (each swing between successive extrema of
//! the force over the swing before) and the oscillation period. When r
//! approaches 1 the oscillation is sustained: Ku is where ln r, taken as
//! linear in Kp through the last two steps, crosses zero; Tu is the period
//! of the last step. The factor shrinks once the response is lightly damped,
//! so the gain approaches Ku in small steps; a step that grows is cut short.

use super::TuneError;
use super::session::Session;
use crate::config::tune::TuneSettings;
use serde::{Deserialize, Serialize};

/// Decay ratio at which the oscillation counts as sustained.
const SUSTAINED: f64 = 0.9;
/// Decay ratio above which the gain is raised in fine steps.
const FINE: f64 = 0.5;
/// The fine step factor.
const FINE_FACTOR: f64 = 1.03;

/// One gain step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GainStep {
    /// Proportional gain ((mm/s)/N).
    pub kp: f64,
    /// Half-cycle decay ratio (0 = no overshoot).
    pub ratio: f64,
    /// Oscillation period (s), if it oscillated.
    pub period_s: Option<f64>,
}

/// What the procedure measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UltimateReport {
    /// Ultimate gain ((mm/s)/N).
    pub ku: f64,
    /// Ultimate period (s).
    pub tu_s: f64,
    /// Every step.
    pub steps: Vec<GainStep>,
    /// Half-cycles the last step's period came from.
    pub cycles_used: u32,
}

struct Observed {
    ratio: f64,
    period_s: Option<f64>,
    half_cycles: u32,
}

fn observe(sess: &mut Session, s: &TuneSettings, kp: f64, target: f64, bias: f64) -> Result<Observed, TuneError> {
    let ticks = (s.ultimate_observe_s / sess.dt).ceil() as u64;
    let h = s.hysteresis_n.max(0.02 * s.ultimate_step_n);
    // Extrema of the force, confirmed once it turns back by h; the first
    // entry is where the step started.
    let mut ext: Vec<(f64, f64)> = Vec::new();
    let mut dir = 0.0f64;
    let mut cur = (0.0, 0.0);
    for _ in 0..ticks {
        let f = sess.sense()?;
        let t = sess.t_s();
        if ext.is_empty() {
            ext.push((t, f));
            cur = (t, f);
        } else if dir == 0.0 {
            if (f - ext[0].1).abs() > h {
                dir = (f - ext[0].1).signum();
                cur = (t, f);
            }
        } else if dir * (f - cur.1) > 0.0 {
            cur = (t, f);
        } else if dir * (cur.1 - f) > h {
            ext.push(cur);
            dir = -dir;
            cur = (t, f);
        }
        sess.actuate(bias + kp * (target - f))?;
        // Cut a growing response short.
        let n = ext.len();
        if n >= 4 {
            let d = |i: usize| (ext[i + 1].1 - ext[i].1).abs();
            if d(n - 2) > 1.3 * d(n - 3) && d(n - 3) > 1.3 * d(n - 4) {
                break;
            }
        }
    }
    // Swings between successive extrema: their ratio is the half-cycle
    // decay ratio, whatever the offset a self-regulating plant leaves.
    // Swings below the floor are noise: the run of swings is judged up to
    // the first of them.
    let floor = 3.0 * h;
    let swings: Vec<f64> = ext.windows(2).map(|w| (w[1].1 - w[0].1).abs()).collect();
    let ratios: Vec<f64> = swings
        .windows(2)
        .take_while(|w| w[0] >= floor)
        .map(|w| w[1] / w[0])
        .collect();
    let ratio = if ratios.is_empty() {
        0.0
    } else {
        (ratios.iter().map(|r| r.ln()).sum::<f64>() / ratios.len() as f64).exp()
    };
    let judged = ratios.len() + 1;
    let peaks = &ext[ext.len().min(1)..ext.len().min(judged + 1)];
    let period_s = (peaks.len() >= 3).then(|| 2.0 * (peaks[peaks.len() - 1].0 - peaks[0].0) / (peaks.len() - 1) as f64);
    Ok(Observed {
        ratio,
        period_s,
        half_cycles: peaks.len().saturating_sub(1) as u32,
    })
}

/// Run the procedure at the preload the loop holds now, around `bias`.
pub fn run(sess: &mut Session, s: &TuneSettings, bias: f64) -> Result<UltimateReport, TuneError> {
    sess.phase = "ultimate";
    let mut kp = s.ultimate_kp_start;
    let mut factor = s.ultimate_kp_factor;
    let mut steps: Vec<GainStep> = Vec::new();
    let mut side = 1.0;
    for _ in 0..s.ultimate_max_steps {
        let target = s.preload_n + side * 0.5 * s.ultimate_step_n;
        side = -side;
        let o = observe(sess, s, kp, target, bias)?;
        steps.push(GainStep {
            kp,
            ratio: o.ratio,
            period_s: o.period_s,
        });
        if o.ratio >= SUSTAINED
            && let Some(tu) = o.period_s
        {
            let (ku, tu_s) = interpolate(&steps, tu);
            return Ok(UltimateReport {
                ku,
                tu_s,
                steps,
                cycles_used: o.half_cycles / 2,
            });
        }
        if o.ratio > FINE {
            factor = factor.min(FINE_FACTOR);
        }
        kp *= factor;
    }
    if std::env::var_os("KNEERIG_TUNE_DEBUG").is_some() {
        eprintln!("{steps:#?}");
    }
    Err(TuneError::NoOscillation {
        kp,
        steps: steps.len() as u32,
    })
}

/// Ku where ln r, linear in Kp through the last two oscillating steps,
/// crosses zero, and Tu extrapolated there linearly from their periods
/// (a damped oscillation below Ku is slower than the sustained one); the
/// last step's gain and period `tu` if that is not defined.
fn interpolate(steps: &[GainStep], tu: f64) -> (f64, f64) {
    let last = steps[steps.len() - 1];
    let prev = steps[..steps.len() - 1].iter().rev().find(|g| g.ratio > 0.05);
    match prev {
        Some(p) if last.ratio != p.ratio => {
            let slope = (last.ratio.ln() - p.ratio.ln()) / (last.kp - p.kp);
            if slope > 0.0 {
                let ku = (last.kp - last.ratio.ln() / slope).clamp(p.kp, last.kp * 1.2);
                let tu_s = match p.period_s {
                    Some(tp) => {
                        let t = tu + (tu - tp) / (last.kp - p.kp) * (ku - last.kp);
                        t.clamp(0.8 * tu, 1.2 * tu)
                    }
                    None => tu,
                };
                (ku, tu_s)
            } else {
                (last.kp, tu)
            }
        }
        _ => (last.kp, tu),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_to_unit_ratio() {
        let s = [
            GainStep {
                kp: 1.0,
                ratio: (-0.4f64).exp(),
                period_s: Some(1.2),
            },
            GainStep {
                kp: 1.6,
                ratio: (-0.1f64).exp(),
                period_s: Some(1.1),
            },
        ];
        let (ku, tu) = interpolate(&s, 1.1);
        assert!((ku - 1.8).abs() < 1e-9, "{ku}");
        assert!((tu - (1.1 - 0.1 / 0.6 * 0.2)).abs() < 1e-9, "{tu}");
    }
}

//! The step-response report: the tuned PID, from the preload, given a
//! setpoint step of `tune.step_n`; rise time (10–90 %), overshoot, settling
//! time (last exit from a ±2 % band around the target, at least ±1 N for
//! the load-cell noise) and steady-state error (mean over the last fifth of
//! the window), so a user sees what the gains do before using them.

use super::TuneError;
use super::session::Session;
use crate::config::tune::TuneSettings;
use crate::control::pid::{Pid, PidParams};
use serde::{Deserialize, Serialize};

/// The report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// Force before the step (N).
    pub from_n: f64,
    /// Setpoint after the step (N).
    pub to_n: f64,
    /// 10–90 % rise time (s); absent if the response never got there.
    pub rise_time_s: Option<f64>,
    /// Overshoot beyond the target, in % of the step.
    pub overshoot_pct: f64,
    /// Settling time into the tolerance band (s); absent if it never settled.
    pub settling_time_s: Option<f64>,
    /// The settling tolerance (N).
    pub settling_tolerance_n: f64,
    /// Target minus the mean force over the last fifth of the window (N).
    pub steady_state_error_n: f64,
    /// Largest force seen (N).
    pub peak_n: f64,
}

/// Judge the response `y` sampled at `t` (s from the step) to a step from
/// `from` to `to`.
pub fn analyse(t: &[f64], y: &[f64], from: f64, to: f64) -> StepReport {
    let s = to - from;
    let cross = |frac: f64| t.iter().zip(y).find(|(_, y)| (*y - from) / s >= frac).map(|(t, _)| *t);
    let rise = match (cross(0.1), cross(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let peak = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let extreme = if s >= 0.0 {
        peak
    } else {
        y.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let overshoot = ((extreme - to) / s * 100.0).max(0.0);
    let tol = (0.02 * s.abs()).max(1.0);
    let last_out = y.iter().rposition(|v| (v - to).abs() > tol);
    let settling = match last_out {
        None => Some(0.0),
        Some(i) if i + 1 < t.len() => Some(t[i + 1]),
        Some(_) => None,
    };
    let tail = (y.len() / 5).max(1);
    let mean_tail = y[y.len() - tail..].iter().sum::<f64>() / tail as f64;
    StepReport {
        from_n: from,
        to_n: to,
        rise_time_s: rise,
        overshoot_pct: overshoot,
        settling_time_s: settling,
        settling_tolerance_n: tol,
        steady_state_error_n: to - mean_tail,
        peak_n: peak,
    }
}

/// Step the loop, holding at the preload now, with the PID `tuned`.
pub fn run(sess: &mut Session, s: &TuneSettings, tuned: &PidParams) -> Result<StepReport, TuneError> {
    sess.phase = "step response";
    let (lo, _) = s.band();
    sess.set_band(Some((lo, (s.preload_n + s.step_n + s.band_n).min(s.max_force_n))));
    let from = sess.force_n;
    let to = s.preload_n + s.step_n;
    let ticks = (s.step_window_s / sess.dt).ceil() as usize;
    let mut pid = Pid::default();
    let (mut t, mut y) = (Vec::with_capacity(ticks), Vec::with_capacity(ticks));
    let t0 = sess.t_s();
    for _ in 0..ticks {
        let f = sess.sense()?;
        t.push(sess.t_s() - t0);
        y.push(f);
        let out = pid.update(tuned, to, 0.0, f, sess.dt, true).out;
        sess.actuate(out)?;
    }
    Ok(analyse(&t, &y, from, to))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_response() {
        // y = 1 - exp(-t/τ), τ = 0.1 s: rise 0.1·ln 9, no overshoot,
        // settles (2 % of 100) at 0.1·ln 50.
        let t: Vec<f64> = (0..2000).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|t| 100.0 * (1.0 - (-t / 0.1).exp())).collect();
        let r = analyse(&t, &y, 0.0, 100.0);
        assert!((r.rise_time_s.unwrap() - 0.1 * 9f64.ln()).abs() < 2e-3);
        assert_eq!(r.overshoot_pct, 0.0);
        assert!((r.settling_time_s.unwrap() - 0.1 * 50f64.ln()).abs() < 2e-3);
        assert!(r.steady_state_error_n.abs() < 1e-3);
    }

    #[test]
    fn overshoot_is_measured() {
        let t: Vec<f64> = (0..3000).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|t| 300.0 + 100.0 * (1.0 - (-t / 0.05).exp() * (t * 40.0).cos()))
            .collect();
        let r = analyse(&t, &y, 300.0, 400.0);
        assert!(r.overshoot_pct > 10.0 && r.overshoot_pct < 80.0, "{r:?}");
        assert!(r.settling_time_s.unwrap() < 0.5);
    }
}

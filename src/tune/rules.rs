//! The Ziegler–Nichols table and its less aggressive variants: from the
//! ultimate gain Ku and period Tu to P, PI or PID gains, and their
//! conversion to this daemon's PID (`kp`, `ki = kp/Ti`, `kd = kp·Td`, with a
//! derivative low-pass at `N/(2π·Td)`).
//!
//! | rule | Kp | Ti | Td |
//! |---|---|---|---|
//! | `p` | 0.5 Ku | — | — |
//! | `pi` | 0.45 Ku | Tu/1.2 | — |
//! | `classic-pid` | 0.6 Ku | Tu/2 | Tu/8 |
//! | `pessen` (Pessen integral rule) | 0.7 Ku | 0.4 Tu | 0.15 Tu |
//! | `some-overshoot` | 0.33 Ku | Tu/2 | Tu/3 |
//! | `no-overshoot` | 0.2 Ku | Tu/2 | Tu/3 |

use crate::control::pid::PidParams;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub use crate::config::tune::Rule;

impl Rule {
    /// Name as on the command line and in tuning files.
    pub fn name(self) -> &'static str {
        match self {
            Rule::P => "p",
            Rule::Pi => "pi",
            Rule::ClassicPid => "classic-pid",
            Rule::Pessen => "pessen",
            Rule::SomeOvershoot => "some-overshoot",
            Rule::NoOvershoot => "no-overshoot",
        }
    }

    /// (Kp/Ku, Ti/Tu, Td/Tu); `None` for a term the rule leaves out.
    pub fn coefficients(self) -> (f64, Option<f64>, Option<f64>) {
        match self {
            Rule::P => (0.5, None, None),
            Rule::Pi => (0.45, Some(1.0 / 1.2), None),
            Rule::ClassicPid => (0.6, Some(0.5), Some(0.125)),
            Rule::Pessen => (0.7, Some(0.4), Some(0.15)),
            Rule::SomeOvershoot => (0.33, Some(0.5), Some(1.0 / 3.0)),
            Rule::NoOvershoot => (0.2, Some(0.5), Some(1.0 / 3.0)),
        }
    }

    /// The rule's gains for `ku` and `tu_s`.
    pub fn gains(self, ku: f64, tu_s: f64) -> Gains {
        let (kp_k, ti_k, td_k) = self.coefficients();
        let kp = kp_k * ku;
        let ti_s = ti_k.map(|k| k * tu_s);
        let td_s = td_k.map(|k| k * tu_s);
        Gains {
            kp,
            ti_s,
            td_s,
            ki: ti_s.map_or(0.0, |ti| kp / ti),
            kd: td_s.map_or(0.0, |td| kp * td),
        }
    }
}

/// Gains in both the textbook (Kp, Ti, Td) and this PID's (kp, ki, kd) form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// Proportional gain ((mm/s)/N).
    pub kp: f64,
    /// Integral time (s), if the rule has an integral term.
    pub ti_s: Option<f64>,
    /// Derivative time (s), if the rule has a derivative term.
    pub td_s: Option<f64>,
    /// Integral gain kp/Ti ((mm/s)/(N·s)).
    pub ki: f64,
    /// Derivative gain kp·Td ((mm/s)/(N/s)).
    pub kd: f64,
}

impl Gains {
    /// Corner of the derivative filter: `ratio/(2π·Td)` (the textbook `N`
    /// of `Td·s/(1 + Td·s/N)`), capped at a fifth of the loop rate so the
    /// filter stays well inside Nyquist; `fallback_hz` without a D term.
    pub fn d_filter_hz(&self, ratio: f64, period_us: u32, fallback_hz: f64) -> f64 {
        let cap = 0.2 * 1e6 / period_us.max(1) as f64;
        match self.td_s {
            Some(td) if td > 0.0 => (ratio / (2.0 * PI * td)).min(cap),
            _ => fallback_hz.min(cap),
        }
    }

    /// These gains in `base` (whose feed-forward and limits are kept).
    pub fn apply(&self, base: &PidParams, d_filter_hz: f64) -> PidParams {
        PidParams {
            kp: self.kp,
            ki: self.ki,
            kd: self.kd,
            d_filter_hz,
            ..*base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_table() {
        let g = Rule::ClassicPid.gains(2.0, 0.4);
        assert!((g.kp - 1.2).abs() < 1e-12);
        assert!((g.ti_s.unwrap() - 0.2).abs() < 1e-12);
        assert!((g.td_s.unwrap() - 0.05).abs() < 1e-12);
        assert!((g.ki - 6.0).abs() < 1e-12);
        assert!((g.kd - 0.06).abs() < 1e-12);
        let p = Rule::P.gains(2.0, 0.4);
        assert_eq!((p.kp, p.ki, p.kd), (1.0, 0.0, 0.0));
        let pi = Rule::Pi.gains(2.0, 0.4);
        assert!((pi.ki - 0.9 / (0.4 / 1.2)).abs() < 1e-12);
    }

    #[test]
    fn variants_are_gentler() {
        let c = Rule::ClassicPid.gains(1.0, 1.0);
        let s = Rule::SomeOvershoot.gains(1.0, 1.0);
        let n = Rule::NoOvershoot.gains(1.0, 1.0);
        assert!(c.kp > s.kp && s.kp > n.kp);
        assert!((s.td_s.unwrap() - 1.0 / 3.0).abs() < 1e-12);
        assert!((n.kp - 0.2).abs() < 1e-12);
    }

    #[test]
    fn conversion_keeps_feed_forward_and_limits() {
        let base = PidParams::default();
        let g = Rule::ClassicPid.gains(1.5, 0.02);
        let hz = g.d_filter_hz(10.0, 1000, 100.0);
        assert!(hz <= 200.0);
        let p = g.apply(&base, hz);
        assert_eq!(p.ff1, base.ff1);
        assert_eq!(p.out_max_mm_s, base.out_max_mm_s);
        assert_eq!(p.kp, g.kp);
        // No D term: the fallback corner.
        assert_eq!(Rule::Pi.gains(1.0, 1.0).d_filter_hz(10.0, 1000, 100.0), 100.0);
    }
}

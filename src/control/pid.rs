//! The quadriceps force PID, in the manner of LinuxCNC's `pid` component:
//! proportional, integral and a low-pass-filtered derivative of the error,
//! feed-forward of the setpoint (`ff0`) and of its derivative (`ff1`), output
//! and output-rate limits, the integrator held while the output saturates in
//! the direction of the error, and everything reset when disabled.
//!
//! Units: error in N, output in mm/s of actuator carriage velocity.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Gains and limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PidParams {
    /// Proportional gain ((mm/s)/N).
    pub kp: f64,
    /// Integral gain ((mm/s)/(N·s)).
    pub ki: f64,
    /// Derivative gain ((mm/s)/(N/s)).
    pub kd: f64,
    /// Corner frequency of the derivative's low-pass filter (Hz).
    pub d_filter_hz: f64,
    /// Feed-forward of the setpoint ((mm/s)/N).
    pub ff0: f64,
    /// Feed-forward of the setpoint's rate ((mm/s)/(N/s) = mm/N; the strap
    /// chain's compliance).
    pub ff1: f64,
    /// Output limit (mm/s).
    pub out_max_mm_s: f64,
    /// Output rate limit (mm/s²).
    pub rate_max_mm_s2: f64,
}

impl Default for PidParams {
    /// Hand gains for the default simulated rig (a 250 N/mm strap chain
    /// behind an 80 Hz velocity loop): crossover near 16 Hz.
    fn default() -> Self {
        PidParams {
            kp: 0.4,
            ki: 8.0,
            kd: 0.0,
            d_filter_hz: 100.0,
            ff0: 0.0,
            ff1: 0.004,
            out_max_mm_s: 50.0,
            rate_max_mm_s2: 5000.0,
        }
    }
}

impl PidParams {
    /// Check ranges; on error, the key (within `[control.pid]`), the value and
    /// the reason.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let finite_nonneg = [
            ("kp", self.kp),
            ("ki", self.ki),
            ("kd", self.kd),
            ("ff0", self.ff0),
            ("ff1", self.ff1),
        ];
        for (k, v) in finite_nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err((k, v, "must be a finite number ≥ 0"));
            }
        }
        for (k, v) in [
            ("d_filter_hz", self.d_filter_hz),
            ("out_max_mm_s", self.out_max_mm_s),
            ("rate_max_mm_s2", self.rate_max_mm_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, v, "must be a positive number"));
            }
        }
        Ok(())
    }
}

/// The terms of one update, for recording.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PidTerms {
    /// Error (N).
    pub error_n: f64,
    /// Proportional term (mm/s).
    pub p: f64,
    /// Integral term (mm/s).
    pub i: f64,
    /// Derivative term (mm/s).
    pub d: f64,
    /// Feed-forward terms (mm/s).
    pub ff: f64,
    /// Output after limits (mm/s).
    pub out: f64,
    /// Whether the output was limited (integrator held).
    pub saturated: bool,
}

/// PID state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pid {
    integral: f64,
    prev_error: Option<f64>,
    d_filtered: f64,
    prev_out: f64,
}

impl Pid {
    /// Reset to rest: integrator, derivative and output history cleared.
    pub fn reset(&mut self) {
        *self = Pid::default();
    }

    /// The current integrator state (N·s).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// One update over `dt_s`. When `enabled` is false the controller resets
    /// and outputs zero.
    pub fn update(
        &mut self,
        p: &PidParams,
        setpoint: f64,
        setpoint_rate: f64,
        measured: f64,
        dt_s: f64,
        enabled: bool,
    ) -> PidTerms {
        if !enabled || dt_s.is_nan() || dt_s <= 0.0 {
            self.reset();
            return PidTerms::default();
        }
        let e = setpoint - measured;
        let raw_d = self.prev_error.map_or(0.0, |prev| (e - prev) / dt_s);
        self.prev_error = Some(e);
        let a = 1.0 - (-2.0 * PI * p.d_filter_hz * dt_s).exp();
        self.d_filtered += a * (raw_d - self.d_filtered);

        let candidate = self.integral + e * dt_s;
        let pterm = p.kp * e;
        let dterm = p.kd * self.d_filtered;
        let ff = p.ff0 * setpoint + p.ff1 * setpoint_rate;
        let unlimited = pterm + p.ki * candidate + dterm + ff;

        let step = p.rate_max_mm_s2 * dt_s;
        let limited = unlimited
            .clamp(-p.out_max_mm_s, p.out_max_mm_s)
            .clamp(self.prev_out - step, self.prev_out + step);
        let saturated = limited != unlimited;
        // Hold the integrator while saturated, unless the error would drive
        // the output back out of saturation.
        if !saturated || (unlimited > limited) != (e > 0.0) {
            self.integral = candidate;
        }
        self.prev_out = limited;
        PidTerms {
            error_n: e,
            p: pterm,
            i: p.ki * self.integral,
            d: dterm,
            ff,
            out: limited,
            saturated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> PidParams {
        PidParams {
            kp: 1.0,
            ki: 10.0,
            kd: 0.0,
            ff0: 0.0,
            ff1: 0.0,
            out_max_mm_s: 5.0,
            rate_max_mm_s2: 1e9,
            d_filter_hz: 50.0,
        }
    }

    #[test]
    fn proportional_and_integral() {
        let mut pid = Pid::default();
        let t = pid.update(&gains(), 1.0, 0.0, 0.0, 0.01, true);
        assert!((t.p - 1.0).abs() < 1e-12);
        assert!((t.i - 0.1).abs() < 1e-12);
        assert!((t.out - 1.1).abs() < 1e-12);
    }

    #[test]
    fn integrator_holds_while_saturated() {
        let mut pid = Pid::default();
        for _ in 0..1000 {
            let t = pid.update(&gains(), 100.0, 0.0, 0.0, 0.001, true);
            assert_eq!(t.out, 5.0);
            assert!(t.saturated);
        }
        assert_eq!(pid.integral(), 0.0);
        // Error reverses: the output leaves saturation and the integrator
        // moves again at once.
        let t = pid.update(&gains(), 100.0, 0.0, 100.5, 0.001, true);
        assert!(!t.saturated);
        assert!(pid.integral() < 0.0);
        assert!(t.out < 0.0);
    }

    #[test]
    fn reset_on_disable() {
        let mut pid = Pid::default();
        for _ in 0..10 {
            pid.update(&gains(), 1.0, 0.0, 0.0, 0.001, true);
        }
        assert!(pid.integral() > 0.0);
        let t = pid.update(&gains(), 1.0, 0.0, 0.0, 0.001, false);
        assert_eq!(t.out, 0.0);
        assert_eq!(pid.integral(), 0.0);
    }

    #[test]
    fn rate_limit_bounds_output_change() {
        let g = PidParams {
            rate_max_mm_s2: 100.0,
            ..gains()
        };
        let mut pid = Pid::default();
        let t = pid.update(&g, 3.0, 0.0, 0.0, 0.001, true);
        assert!((t.out - 0.1).abs() < 1e-12);
        let t = pid.update(&g, 3.0, 0.0, 0.0, 0.001, true);
        assert!((t.out - 0.2).abs() < 1e-12);
    }

    #[test]
    fn feed_forward_of_setpoint_rate() {
        let g = PidParams {
            kp: 0.0,
            ki: 0.0,
            ff1: 0.004,
            ff0: 0.001,
            ..gains()
        };
        let mut pid = Pid::default();
        let t = pid.update(&g, 500.0, 250.0, 500.0, 0.001, true);
        assert!((t.out - (0.5 + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn derivative_is_filtered() {
        let g = PidParams {
            kp: 0.0,
            ki: 0.0,
            kd: 1.0,
            d_filter_hz: 10.0,
            out_max_mm_s: 1e9,
            ..gains()
        };
        let mut pid = Pid::default();
        pid.update(&g, 0.0, 0.0, 0.0, 0.001, true);
        // A unit error step: raw derivative 1000/s, filtered to a fraction.
        let t = pid.update(&g, 1.0, 0.0, 0.0, 0.001, true);
        let a = 1.0 - (-2.0 * PI * 10.0 * 0.001f64).exp();
        assert!((t.d - 1000.0 * a).abs() < 1e-9);
    }
}

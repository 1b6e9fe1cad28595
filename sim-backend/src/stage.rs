//! The VIVO's PI stage controllers, as the knee models drive a stage DoF
//! toward the program's target: a rate command with anti-windup on the
//! stage's rate limit.

use serde::{Deserialize, Serialize};

/// Parameters of one of the VIVO's PI stage controllers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StagePiParams {
    /// Proportional gain (rate per unit error, 1/s).
    pub kp: f64,
    /// Integral gain (1/s²).
    pub ki: f64,
    /// Rate limit of the stage (units/s).
    pub max_rate: f64,
}

impl Default for StagePiParams {
    /// The F-E stage: 20/s proportional, 50/s² integral, 90°/s.
    fn default() -> Self {
        StagePiParams {
            kp: 20.0,
            ki: 50.0,
            max_rate: 90.0,
        }
    }
}

/// A PI controller driving one stage DoF at a rate (hydraulic valve flow
/// maps to velocity), with anti-windup on the rate limit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StagePi {
    integrator: f64,
}

impl StagePi {
    /// The stage rate that drives `actual` toward `target` over `dt_s`.
    pub fn rate(&mut self, p: &StagePiParams, target: f64, actual: f64, dt_s: f64) -> f64 {
        let e = target - actual;
        let unclamped = p.kp * e + p.ki * (self.integrator + e * dt_s);
        let r = unclamped.clamp(-p.max_rate, p.max_rate);
        if r == unclamped {
            self.integrator += e * dt_s;
        }
        r
    }
}

//! The strap chain between the actuator carriage and the patella: uniaxial
//! load cell, clamp and quadriceps strap in series. The Kevlar itself is
//! nearly inextensible; what compliance there is lives in the webbing's crimp,
//! the clamps and the cell, lumped here into one spring-damper that only
//! pulls (a slack strap carries nothing).

use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Parameters of the strap chain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChainParams {
    /// Series stiffness of cell, clamp and strap (N/mm).
    pub stiffness_n_per_mm: f64,
    /// Series damping (N·s/mm).
    pub damping_n_s_per_mm: f64,
    /// Slack in the strap when the carriage is at zero and the knee at its
    /// starting flexion (mm).
    pub initial_slack_mm: f64,
}

impl Default for ChainParams {
    /// 250 N/mm: a webbing strap with clamps, about 4 mm of stretch at 1 kN.
    fn default() -> Self {
        ChainParams {
            stiffness_n_per_mm: 250.0,
            damping_n_s_per_mm: 0.05,
            initial_slack_mm: 2.0,
        }
    }
}

impl ChainParams {
    /// `Ok`, or the first parameter out of its range, by its `sim.*` key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let k = self.stiffness_n_per_mm;
        ParamError::require(
            "sim.chain.stiffness_n_per_mm",
            k,
            k.is_finite() && k > 0.0,
            "must be positive",
        )?;
        let c = self.damping_n_s_per_mm;
        ParamError::require(
            "sim.chain.damping_n_s_per_mm",
            c,
            c.is_finite() && c >= 0.0,
            "must be ≥ 0",
        )?;
        let s = self.initial_slack_mm;
        ParamError::require(
            "sim.chain.initial_slack_mm",
            s,
            s.is_finite() && s >= 0.0,
            "must be ≥ 0",
        )
    }

    /// Tension for a stretch `stretch_mm` changing at `rate_mm_s`; zero while
    /// slack, never compressive.
    pub fn tension_n(&self, stretch_mm: f64, rate_mm_s: f64) -> f64 {
        if stretch_mm <= 0.0 {
            return 0.0;
        }
        (self.stiffness_n_per_mm * stretch_mm + self.damping_n_s_per_mm * rate_mm_s).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulls_only() {
        let c = ChainParams::default();
        assert_eq!(c.tension_n(-1.0, 10.0), 0.0);
        assert_eq!(c.tension_n(2.0, 0.0), 500.0);
        assert_eq!(c.tension_n(0.001, -1000.0), 0.0);
    }
}

//! Tracking statistics of the force loop over the phase-locked part of a
//! run: RMSE and maximum absolute error of measured against setpoint.

use serde::Serialize;

/// Running tracking statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TrackingStats {
    /// Samples counted.
    pub samples: u64,
    sum_sq: f64,
    /// Largest absolute error (N).
    pub max_abs_error_n: f64,
}

impl TrackingStats {
    /// Count one error sample (N).
    pub fn add(&mut self, error_n: f64) {
        self.samples += 1;
        self.sum_sq += error_n * error_n;
        self.max_abs_error_n = self.max_abs_error_n.max(error_n.abs());
    }

    /// Root-mean-square error (N); 0 with no samples.
    pub fn rmse_n(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            (self.sum_sq / self.samples as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_and_max() {
        let mut s = TrackingStats::default();
        for e in [3.0, -4.0] {
            s.add(e);
        }
        assert!((s.rmse_n() - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_abs_error_n, 4.0);
        assert_eq!(TrackingStats::default().rmse_n(), 0.0);
    }
}

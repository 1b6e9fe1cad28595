//! `[safety]`: every limit, deadline and reaction parameter of the
//! supervisor, with defaults that never fault a healthy deep knee bend or
//! isolated-loading run and stay well inside the rig's physical limits.

use serde::{Deserialize, Serialize};

/// `[safety]`
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetySection {
    /// Quadriceps force above which the run is ramped down (N).
    pub quad_max_n: f64,
    /// Quadriceps force below which a loaded strap counts as slack (N).
    pub quad_min_n: f64,
    /// The slack check applies while running with a setpoint at least this (N).
    pub slack_check_above_n: f64,
    /// How long the force may stay below `quad_min_n` (ms).
    pub slack_time_ms: f64,
    /// Largest rate of change between two quadriceps samples (N/s).
    pub quad_rate_max_n_per_s: f64,
    /// Quadriceps readings beyond ± this are physically impossible (N).
    pub quad_physical_max_n: f64,
    /// P-F overload limit, M-L axis (N).
    pub pf_max_ml_n: f64,
    /// P-F overload limit, A-P axis (N).
    pub pf_max_ap_n: f64,
    /// P-F overload limit, S-I axis (N).
    pub pf_max_si_n: f64,
    /// P-F readings beyond ± this are physically impossible (N).
    pub pf_physical_max_n: f64,
    /// Lowest actuator position allowed (mm, drive feedback).
    pub travel_min_mm: f64,
    /// Highest actuator position allowed (mm).
    pub travel_max_mm: f64,
    /// Largest actuator speed allowed (mm/s, drive feedback).
    pub velocity_max_mm_s: f64,
    /// Tracking error bound while running (N).
    pub tracking_error_max_n: f64,
    /// How long the tracking error may exceed its bound (ms).
    pub tracking_error_time_ms: f64,
    /// VIVO flexion may leave the profile's range by this much (deg).
    pub flexion_margin_deg: f64,
    /// Freshness deadline of the quadriceps cell (ms).
    pub quad_deadline_ms: f64,
    /// Freshness deadline of the triaxial P-F cell (ms).
    pub pf_deadline_ms: f64,
    /// Freshness deadline of the VIVO state (ms).
    pub vivo_deadline_ms: f64,
    /// Freshness deadline of tracker frames (ms).
    pub tracker_deadline_ms: f64,
    /// Freshness deadline of drive feedback (ms).
    pub drive_deadline_ms: f64,
    /// A load cell or VIVO reading identical for this long is frozen (ms).
    pub frozen_ms: f64,
    /// A marker array may stay occluded this long (ms).
    pub occlusion_ms: f64,
    /// Most VIVO steps that may go missing at once.
    pub max_missing_steps: u32,
    /// A VIVO step overdue by this long is a step sync loss (ms); 0: the
    /// phase lock's late limit, `loop.late_step_factor` step intervals.
    pub step_deadline_ms: f64,
    /// Extra time before an input's first message is due (ms).
    pub startup_grace_ms: f64,
    /// Rate of the controlled ramp-down (N/s).
    pub ramp_down_n_per_s: f64,
    /// Safe hold force the ramp ends at (N).
    pub hold_n: f64,
    /// Time held there before the drive is disabled (s).
    pub hold_s: f64,
    /// Force within this of the hold force counts as safe (N).
    pub safe_margin_n: f64,
    /// Check the quadriceps cell against the tension from the drive's torque.
    pub drift_check: bool,
    /// Bound of the filtered cell-minus-estimate residual (N).
    pub drift_max_n: f64,
    /// How long the residual may stay beyond its bound (ms).
    pub drift_time_ms: f64,
    /// Corner of the residual's low-pass filter (Hz).
    pub drift_filter_hz: f64,
    /// A one-shot cause (a spike, a NaN sample, an EMCY) counts as present
    /// until it has not recurred for this long (ms): a reset is refused
    /// while spikes keep coming.
    pub event_clear_ms: f64,
    /// After a drift fault and a tare, the cell must read within ± this of
    /// zero (N)...
    pub tare_steady_n: f64,
    /// ...for this long (ms) before the drift counts as cleared.
    pub tare_steady_ms: f64,
}

impl Default for SafetySection {
    fn default() -> Self {
        SafetySection {
            quad_max_n: 1250.0,
            quad_min_n: 5.0,
            slack_check_above_n: 50.0,
            slack_time_ms: 50.0,
            quad_rate_max_n_per_s: 50_000.0,
            quad_physical_max_n: 5000.0,
            pf_max_ml_n: 600.0,
            pf_max_ap_n: 2000.0,
            pf_max_si_n: 800.0,
            pf_physical_max_n: 20_000.0,
            travel_min_mm: -140.0,
            travel_max_mm: 140.0,
            velocity_max_mm_s: 90.0,
            tracking_error_max_n: 100.0,
            tracking_error_time_ms: 500.0,
            flexion_margin_deg: 10.0,
            quad_deadline_ms: 20.0,
            pf_deadline_ms: 20.0,
            vivo_deadline_ms: 100.0,
            tracker_deadline_ms: 100.0,
            drive_deadline_ms: 10.0,
            frozen_ms: 250.0,
            occlusion_ms: 100.0,
            max_missing_steps: 5,
            step_deadline_ms: 0.0,
            startup_grace_ms: 500.0,
            ramp_down_n_per_s: 500.0,
            hold_n: 20.0,
            hold_s: 0.5,
            safe_margin_n: 10.0,
            drift_check: true,
            drift_max_n: 100.0,
            drift_time_ms: 500.0,
            drift_filter_hz: 2.0,
            event_clear_ms: 500.0,
            tare_steady_n: 10.0,
            tare_steady_ms: 1000.0,
        }
    }
}

impl SafetySection {
    /// Check every value; the error names the key (under `safety.`), the
    /// value and what a valid one looks like.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let positive = [
            ("quad_max_n", self.quad_max_n),
            ("slack_time_ms", self.slack_time_ms),
            ("quad_rate_max_n_per_s", self.quad_rate_max_n_per_s),
            ("quad_physical_max_n", self.quad_physical_max_n),
            ("pf_max_ml_n", self.pf_max_ml_n),
            ("pf_max_ap_n", self.pf_max_ap_n),
            ("pf_max_si_n", self.pf_max_si_n),
            ("pf_physical_max_n", self.pf_physical_max_n),
            ("velocity_max_mm_s", self.velocity_max_mm_s),
            ("tracking_error_max_n", self.tracking_error_max_n),
            ("tracking_error_time_ms", self.tracking_error_time_ms),
            ("quad_deadline_ms", self.quad_deadline_ms),
            ("pf_deadline_ms", self.pf_deadline_ms),
            ("vivo_deadline_ms", self.vivo_deadline_ms),
            ("tracker_deadline_ms", self.tracker_deadline_ms),
            ("drive_deadline_ms", self.drive_deadline_ms),
            ("frozen_ms", self.frozen_ms),
            ("occlusion_ms", self.occlusion_ms),
            ("ramp_down_n_per_s", self.ramp_down_n_per_s),
            ("drift_max_n", self.drift_max_n),
            ("drift_time_ms", self.drift_time_ms),
            ("drift_filter_hz", self.drift_filter_hz),
            ("event_clear_ms", self.event_clear_ms),
            ("tare_steady_n", self.tare_steady_n),
            ("tare_steady_ms", self.tare_steady_ms),
        ];
        let bad = |k: &str, v: f64, why: &str| Err((format!("safety.{k}"), v.to_string(), why.to_string()));
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, v, "must be a positive number");
            }
        }
        let non_negative = [
            ("quad_min_n", self.quad_min_n),
            ("slack_check_above_n", self.slack_check_above_n),
            ("flexion_margin_deg", self.flexion_margin_deg),
            ("startup_grace_ms", self.startup_grace_ms),
            ("step_deadline_ms", self.step_deadline_ms),
            ("hold_n", self.hold_n),
            ("hold_s", self.hold_s),
            ("safe_margin_n", self.safe_margin_n),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, v, "must be a number ≥ 0");
            }
        }
        if self.quad_min_n >= self.quad_max_n {
            return bad("quad_min_n", self.quad_min_n, "must be below safety.quad_max_n");
        }
        if self.quad_max_n >= self.quad_physical_max_n {
            return bad(
                "quad_max_n",
                self.quad_max_n,
                "must be below safety.quad_physical_max_n",
            );
        }
        if self.hold_n >= self.quad_max_n {
            return bad("hold_n", self.hold_n, "must be below safety.quad_max_n");
        }
        if !(self.travel_min_mm.is_finite()
            && self.travel_max_mm.is_finite()
            && self.travel_max_mm > self.travel_min_mm)
        {
            return bad("travel_max_mm", self.travel_max_mm, "must exceed safety.travel_min_mm");
        }
        Ok(())
    }
}

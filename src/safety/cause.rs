//! Fault causes, their detection, deadline and reaction: the single table
//! the supervisor, the status, the recordings and the fault matrix
//! (`docs/faults.md`) all read.

use super::config::SafetySection;
use serde::Serialize;

/// What the supervisor does about a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reaction {
    /// Nothing (a transition that is not a fault).
    #[default]
    None,
    /// Ramp the quadriceps force down at `safety.ramp_down_n_per_s` to
    /// `safety.hold_n`, hold `safety.hold_s`, then disable the drive.
    RampDown,
    /// Disable the drive at once (quick stop).
    Disable,
}

impl Reaction {
    /// Name in records and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Reaction::None => "none",
            Reaction::RampDown => "ramp_down",
            Reaction::Disable => "disable",
        }
    }
}

macro_rules! causes {
    ($($(#[$m:meta])* $v:ident = $n:literal, $name:literal, $react:ident, $detect:literal;)*) => {
        /// Why the supervisor faulted.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
        #[serde(rename_all = "snake_case")]
        #[repr(u8)]
        pub enum FaultCause {
            $($(#[$m])* $v = $n,)*
        }

        impl FaultCause {
            /// Every cause, in bit order.
            pub const ALL: &'static [FaultCause] = &[$(FaultCause::$v,)*];

            /// Name in records, status and summaries.
            pub fn name(self) -> &'static str {
                match self { $(FaultCause::$v => $name,)* }
            }

            /// The reaction to it.
            pub fn reaction(self) -> Reaction {
                match self { $(FaultCause::$v => Reaction::$react,)* }
            }

            /// How it is detected.
            pub fn detection(self) -> &'static str {
                match self { $(FaultCause::$v => $detect,)* }
            }
        }
    };
}

causes! {
    /// Quadriceps force above `safety.quad_max_n`.
    QuadOverMax = 0, "quad_over_max", RampDown, "quadriceps force > `safety.quad_max_n`";
    /// Strap slack or broken: force below `safety.quad_min_n` while loaded.
    QuadSlack = 1, "quad_slack", Disable, "running with setpoint ≥ `safety.slack_check_above_n` and force < `safety.quad_min_n`";
    /// Quadriceps force changing faster than `safety.quad_rate_max_n_per_s`.
    QuadRate = 2, "quad_rate", Disable, "ΔF/Δt between two quadriceps samples beyond ±`safety.quad_rate_max_n_per_s`";
    /// Quadriceps reading NaN, infinite or beyond the physical range.
    QuadInvalid = 3, "quad_invalid", Disable, "quadriceps sample NaN, ±inf or beyond ±`safety.quad_physical_max_n`";
    /// No quadriceps sample within its deadline.
    QuadStale = 4, "quad_stale", Disable, "no quadriceps sample for `safety.quad_deadline_ms`";
    /// Quadriceps reading identical for too long.
    QuadFrozen = 5, "quad_frozen", Disable, "quadriceps reading bit-identical for `safety.frozen_ms`";
    /// P-F force beyond its per-axis limit.
    PfOverload = 6, "pf_overload", RampDown, "M-L, A-P or S-I P-F force beyond ±`safety.pf_max_{ml,ap,si}_n`";
    /// P-F reading NaN, infinite or beyond the physical range.
    PfInvalid = 7, "pf_invalid", RampDown, "P-F sample NaN, ±inf or beyond ±`safety.pf_physical_max_n`";
    /// No P-F sample within its deadline.
    PfStale = 8, "pf_stale", RampDown, "no P-F sample for `safety.pf_deadline_ms`";
    /// P-F reading identical for too long.
    PfFrozen = 9, "pf_frozen", RampDown, "P-F reading bit-identical for `safety.frozen_ms`";
    /// Actuator outside its allowed travel.
    TravelLimit = 10, "travel_limit", Disable, "drive position outside `safety.travel_{min,max}_mm` or the drive's limit bit";
    /// Actuator faster than allowed.
    VelocityLimit = 11, "velocity_limit", Disable, "drive velocity beyond ±`safety.velocity_max_mm_s`";
    /// Drive feedback NaN or infinite.
    DriveInvalid = 12, "drive_invalid", Disable, "drive feedback position or velocity NaN or ±inf";
    /// No drive feedback within its deadline.
    DriveStale = 13, "drive_stale", Disable, "no drive feedback for `safety.drive_deadline_ms`";
    /// The drive reports a fault (EMCY or statusword fault bit).
    DriveFault = 14, "drive_fault", Disable, "drive EMCY, or statusword fault bit set";
    /// Another device or a link reports a fault.
    DeviceFault = 15, "device_fault", Disable, "fault report from the DAQ, tracker or VIVO, or a link going down (damaged frames are counted, not faults)";
    /// The backend failed (link lost, heartbeat lost).
    BackendError = 16, "backend_error", Disable, "the backend returns an error (link or heartbeat lost)";
    /// Tracking error beyond its bound for too long.
    TrackingError = 17, "tracking_error", RampDown, "running with setpoint − force beyond ±`safety.tracking_error_max_n` for `safety.tracking_error_time_ms`";
    /// VIVO flexion outside the profile's range plus margin.
    FlexionRange = 18, "flexion_range", RampDown, "VIVO flexion outside the profile's range ± `safety.flexion_margin_deg`";
    /// VIVO state NaN or infinite.
    VivoInvalid = 19, "vivo_invalid", RampDown, "VIVO state flexion or tibial load NaN or ±inf";
    /// No VIVO state within its deadline.
    VivoStale = 20, "vivo_stale", RampDown, "no VIVO state for `safety.vivo_deadline_ms`";
    /// VIVO state identical for too long.
    VivoFrozen = 21, "vivo_frozen", RampDown, "VIVO tibial load bit-identical for `safety.frozen_ms`";
    /// VIVO step sync lost: a step overdue or too many missing.
    StepSync = 22, "step_sync", RampDown, "VIVO step overdue (`safety.step_deadline_ms`, by default `loop.late_step_factor` step intervals), or more than `safety.max_missing_steps` missing";
    /// No tracker frame within its deadline.
    TrackerStale = 23, "tracker_stale", RampDown, "no new tracker frame for `safety.tracker_deadline_ms`";
    /// A marker array occluded for too long.
    TrackerOcclusion = 24, "tracker_occlusion", RampDown, "a rigid body not visible for `safety.occlusion_ms`";
    /// Tracker pose NaN or infinite, or identical for too long.
    TrackerInvalid = 25, "tracker_invalid", RampDown, "visible pose NaN/±inf, or bit-identical for `safety.frozen_ms`";
    /// The e-stop (API) was pressed.
    EStop = 26, "estop", Disable, "`POST /api/v1/estop`";
    /// The quadriceps cell disagrees with the tension the drive's torque holds.
    QuadDrift = 27, "quad_drift", Disable, "loaded, drive enabled: quadriceps cell − tension from the drive's torque feedback (drive-train statics), low-passed at `safety.drift_filter_hz`, beyond ±`safety.drift_max_n` for `safety.drift_time_ms`";
}

impl FaultCause {
    /// Its bit in a cause set.
    pub fn bit(self) -> u32 {
        1 << self as u8
    }

    /// The causes in a set, in bit order.
    pub fn in_set(set: u32) -> impl Iterator<Item = FaultCause> {
        FaultCause::ALL.iter().copied().filter(move |c| set & c.bit() != 0)
    }

    /// The first cause in a set.
    pub fn first_in(set: u32) -> Option<FaultCause> {
        FaultCause::in_set(set).next()
    }

    /// Whether it is a one-shot event (a sample, a message) rather than a
    /// condition that lasts.
    pub fn is_event(self) -> bool {
        matches!(
            self,
            FaultCause::QuadRate
                | FaultCause::QuadInvalid
                | FaultCause::PfInvalid
                | FaultCause::VivoInvalid
                | FaultCause::DriveInvalid
                | FaultCause::DeviceFault
                | FaultCause::BackendError
        )
    }

    /// When the cause counts as cleared, so that a reset is accepted, as
    /// text for the fault matrix.
    pub fn clears(self, s: &SafetySection) -> String {
        let quiet = format!("no recurrence for `safety.event_clear_ms` ({} ms)", s.event_clear_ms);
        match self {
            _ if self.is_event() => quiet,
            FaultCause::DriveFault => format!("the drive's fault bit is clear and no EMCY for {} ms", s.event_clear_ms),
            FaultCause::StepSync => format!(
                "steps arrive on time again and none went missing for {} ms",
                s.event_clear_ms
            ),
            FaultCause::TrackerInvalid => {
                format!("valid, changing poses, and no invalid one for {} ms", s.event_clear_ms)
            }
            FaultCause::QuadSlack => format!(
                "the cell reads ≥ {} N again (strap re-clamped, its slack taken up; also after a `quad_rate` fall, a break)",
                s.quad_min_n
            ),
            FaultCause::TrackingError => {
                "judged only while the run pulls: the reset is not refused on its account; the next run checks again"
                    .to_string()
            }
            FaultCause::QuadDrift => format!(
                "never by itself: `POST /api/v1/quad/tare` (drive disabled, strap unloaded, knee still), then the cell reads within ±{} N of zero for {} ms",
                s.tare_steady_n, s.tare_steady_ms
            ),
            FaultCause::EStop => "the reset itself".to_string(),
            _ => "the condition is gone".to_string(),
        }
    }

    /// Its detection deadline under `s` (ms), as text: how long after the
    /// fault's onset the supervisor must have seen it. `period_ms` is the
    /// loop period and the sample interval of 1 kHz inputs.
    pub fn deadline(self, s: &SafetySection) -> String {
        let sample = "1 sample + 1 tick".to_string();
        match self {
            FaultCause::QuadOverMax
            | FaultCause::QuadRate
            | FaultCause::QuadInvalid
            | FaultCause::PfOverload
            | FaultCause::PfInvalid
            | FaultCause::TravelLimit
            | FaultCause::VelocityLimit
            | FaultCause::DriveInvalid
            | FaultCause::DriveFault
            | FaultCause::DeviceFault
            | FaultCause::BackendError
            | FaultCause::FlexionRange
            | FaultCause::VivoInvalid => sample,
            FaultCause::QuadSlack => format!("{} ms", s.slack_time_ms),
            FaultCause::QuadStale => format!("{} ms", s.quad_deadline_ms),
            FaultCause::QuadFrozen | FaultCause::PfFrozen | FaultCause::VivoFrozen => format!("{} ms", s.frozen_ms),
            FaultCause::PfStale => format!("{} ms", s.pf_deadline_ms),
            FaultCause::DriveStale => format!("{} ms", s.drive_deadline_ms),
            FaultCause::TrackingError => format!("{} ms", s.tracking_error_time_ms),
            FaultCause::VivoStale => format!("{} ms", s.vivo_deadline_ms),
            FaultCause::StepSync if s.step_deadline_ms > 0.0 => format!("{} ms", s.step_deadline_ms),
            FaultCause::StepSync => "`loop.late_step_factor` × step interval".to_string(),
            FaultCause::TrackerStale => format!("{} ms", s.tracker_deadline_ms),
            FaultCause::TrackerOcclusion => format!("{} ms", s.occlusion_ms),
            FaultCause::TrackerInvalid => format!("1 frame, or {} ms frozen", s.frozen_ms),
            FaultCause::EStop => "1 tick".to_string(),
            FaultCause::QuadDrift => format!("{} ms beyond the bound", s.drift_time_ms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_are_distinct_and_fit() {
        let mut all = 0u32;
        for (i, c) in FaultCause::ALL.iter().enumerate() {
            assert_eq!(*c as usize, i);
            assert_eq!(all & c.bit(), 0);
            all |= c.bit();
        }
        assert_eq!(
            FaultCause::first_in(FaultCause::PfStale.bit() | FaultCause::EStop.bit()),
            Some(FaultCause::PfStale)
        );
    }
}

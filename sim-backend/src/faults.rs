//! Fault injection in the simulated rig: what goes wrong with a sensor, a
//! strap, the drive, a link or the VIVO, at a given rig time, for a given
//! duration (or to the end of the run).
//!
//! A [`FaultSpec`] names a [`FaultKind`], its start, its duration and its
//! magnitude. The rig ([`crate::SimRig`]) holds a fixed-capacity list of
//! them ([`FaultInjector`]) and consults it in its physics step and where it
//! emits device messages, so an injected fault looks to the controller
//! exactly as the physical one would: samples stop, freeze, spike or drift,
//! a marker array disappears, a strap goes slack, the drive reports an
//! EMCY and the fault bit, every link goes quiet, the VIVO stops stepping.
//! Nothing here allocates after construction.

use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Most faults a rig holds (config, command line and API together).
pub const MAX_FAULTS: usize = 32;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The uniaxial quadriceps cell stops sending samples.
    QuadDropout,
    /// The quadriceps cell repeats its last reading.
    QuadStuck,
    /// Single-sample spikes of `magnitude` N on the quadriceps cell, every 100 ms.
    QuadSpike,
    /// The quadriceps cell reads NaN.
    QuadNan,
    /// The triaxial P-F cell stops sending samples.
    PfDropout,
    /// The P-F cell's A-P reading drifts at `magnitude` N/s.
    PfDrift,
    /// A real P-F load spike of `magnitude` N along A-P, beyond the cell's limit.
    PfOverload,
    /// The patella's marker array is occluded (frames "not visible").
    TrackerOcclusion,
    /// The tracker stops sending frames.
    TrackerDropout,
    /// The quadriceps strap goes slack by `magnitude` mm (a clamp slips,
    /// over 100 ms).
    StrapSlack,
    /// The quadriceps strap breaks: it carries nothing.
    StrapBreak,
    /// The drive faults: EMCY 0x2310 and the statusword fault bit; power off.
    DriveFault,
    /// Every link goes quiet: no messages in, no commands out; the drive's
    /// own heartbeat guarding disables it after 20 ms.
    LinkLoss,
    /// The VIVO stalls: no steps, no motion.
    VivoStall,
    /// The VIVO's flexion reading drifts at `magnitude` °/s.
    FlexionDrift,
    /// The quadriceps cell's reading drifts at `magnitude` N/s (its zero
    /// wanders; the loop then follows a wrong force).
    QuadDrift,
    /// The VIVO state stream (tibial load, kinematics) stops; its steps go on.
    VivoStateStale,
}

impl FaultKind {
    /// Every kind, in documentation order.
    pub const ALL: [FaultKind; 17] = [
        FaultKind::QuadDropout,
        FaultKind::QuadStuck,
        FaultKind::QuadSpike,
        FaultKind::QuadNan,
        FaultKind::PfDropout,
        FaultKind::PfDrift,
        FaultKind::PfOverload,
        FaultKind::TrackerOcclusion,
        FaultKind::TrackerDropout,
        FaultKind::StrapSlack,
        FaultKind::StrapBreak,
        FaultKind::DriveFault,
        FaultKind::LinkLoss,
        FaultKind::VivoStall,
        FaultKind::FlexionDrift,
        FaultKind::QuadDrift,
        FaultKind::VivoStateStale,
    ];

    /// Name in configs, on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::QuadDropout => "quad_dropout",
            FaultKind::QuadStuck => "quad_stuck",
            FaultKind::QuadSpike => "quad_spike",
            FaultKind::QuadNan => "quad_nan",
            FaultKind::PfDropout => "pf_dropout",
            FaultKind::PfDrift => "pf_drift",
            FaultKind::PfOverload => "pf_overload",
            FaultKind::TrackerOcclusion => "tracker_occlusion",
            FaultKind::TrackerDropout => "tracker_dropout",
            FaultKind::StrapSlack => "strap_slack",
            FaultKind::StrapBreak => "strap_break",
            FaultKind::DriveFault => "drive_fault",
            FaultKind::LinkLoss => "link_loss",
            FaultKind::VivoStall => "vivo_stall",
            FaultKind::FlexionDrift => "flexion_drift",
            FaultKind::QuadDrift => "quad_drift",
            FaultKind::VivoStateStale => "vivo_state_stale",
        }
    }

    /// The kind of a name.
    pub fn parse(name: &str) -> Option<FaultKind> {
        FaultKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// What it does to the rig.
    pub fn description(self) -> &'static str {
        match self {
            FaultKind::QuadDropout => "quadriceps cell sends no samples",
            FaultKind::QuadStuck => "quadriceps cell repeats its last reading",
            FaultKind::QuadSpike => "single-sample spikes of +magnitude N on the quadriceps cell every 100 ms",
            FaultKind::QuadNan => "quadriceps cell reads NaN",
            FaultKind::PfDropout => "triaxial P-F cell sends no samples",
            FaultKind::PfDrift => "P-F cell A-P reading drifts at magnitude N/s",
            FaultKind::PfOverload => "real P-F load spike of +magnitude N along A-P",
            FaultKind::TrackerOcclusion => "patella marker array not visible",
            FaultKind::TrackerDropout => "tracker sends no frames",
            FaultKind::StrapSlack => "quadriceps strap clamp slips by magnitude mm over 100 ms",
            FaultKind::StrapBreak => "quadriceps strap breaks (no tension)",
            FaultKind::DriveFault => "drive EMCY 0x2310, statusword fault bit, power stage off",
            FaultKind::LinkLoss => "no messages in or commands out; drive guarding disables it after 20 ms",
            FaultKind::VivoStall => "VIVO stops stepping and moving",
            FaultKind::FlexionDrift => "VIVO flexion reading drifts at magnitude deg/s",
            FaultKind::QuadDrift => "quadriceps cell reading drifts at magnitude N/s",
            FaultKind::VivoStateStale => "VIVO state stream stops (its steps go on)",
        }
    }

    /// Magnitude used when a spec gives none, with its unit.
    pub fn default_magnitude(self) -> (f64, &'static str) {
        match self {
            FaultKind::QuadSpike => (1500.0, "N"),
            FaultKind::PfDrift => (2000.0, "N/s"),
            FaultKind::PfOverload => (2500.0, "N"),
            FaultKind::StrapSlack => (10.0, "mm"),
            FaultKind::FlexionDrift => (50.0, "deg/s"),
            FaultKind::QuadDrift => (200.0, "N/s"),
            _ => (0.0, ""),
        }
    }
}

/// One injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// What goes wrong.
    pub kind: FaultKind,
    /// Rig time it starts (s).
    pub at_s: f64,
    /// How long it lasts (s); to the end of the run when absent.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Its size (unit per kind; the kind's default when absent).
    #[serde(default)]
    pub magnitude: Option<f64>,
}

impl FaultSpec {
    /// A fault of `kind` from `at_s` to the end of the run.
    pub fn new(kind: FaultKind, at_s: f64) -> Self {
        FaultSpec {
            kind,
            at_s,
            duration_s: None,
            magnitude: None,
        }
    }

    /// Parse `KIND@SECONDS[+DURATION][*MAGNITUDE]`, e.g. `drive_fault@3`,
    /// `tracker_occlusion@2.5+0.5`, `pf_overload@3+0.05*3000`.
    pub fn parse(text: &str) -> Result<FaultSpec, String> {
        let (kind, rest) = text
            .split_once('@')
            .ok_or_else(|| format!("{text:?}: expected KIND@SECONDS[+DURATION][*MAGNITUDE]"))?;
        let kind = FaultKind::parse(kind.trim()).ok_or_else(|| {
            format!(
                "{text:?}: unknown fault kind {kind:?}; known: {}",
                FaultKind::ALL.map(|k| k.name()).join(", ")
            )
        })?;
        let (rest, magnitude) = match rest.split_once('*') {
            Some((r, m)) => (r, Some(m)),
            None => (rest, None),
        };
        let (at, duration) = match rest.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (rest, None),
        };
        let num = |what: &str, s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|e| format!("{text:?}: {what} {s:?} is not a number: {e}"))
        };
        let spec = FaultSpec {
            kind,
            at_s: num("start", at)?,
            duration_s: duration.map(|d| num("duration", d)).transpose()?,
            magnitude: magnitude.map(|m| num("magnitude", m)).transpose()?,
        };
        spec.validate().map_err(|e| format!("{text:?}: {e}"))?;
        Ok(spec)
    }

    /// Check the numbers.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::require(
            "sim.faults.at_s",
            self.at_s,
            self.at_s.is_finite() && (0.0..1e6).contains(&self.at_s),
            "must be 0 s or later",
        )?;
        if let Some(d) = self.duration_s {
            ParamError::require("sim.faults.duration_s", d, d.is_finite() && d > 0.0, "must be positive")?;
        }
        if let Some(m) = self.magnitude {
            ParamError::require("sim.faults.magnitude", m, m.is_finite(), "must be a finite number")?;
        }
        Ok(())
    }

    /// Start (µs).
    pub fn start_us(&self) -> u64 {
        (self.at_s * 1e6).round() as u64
    }

    /// End (µs), `u64::MAX` when it lasts to the end.
    pub fn end_us(&self) -> u64 {
        self.duration_s
            .map_or(u64::MAX, |d| self.start_us().saturating_add((d * 1e6).round() as u64))
    }

    /// Whether it is in force at `t_us`.
    pub fn active(&self, t_us: u64) -> bool {
        (self.start_us()..self.end_us()).contains(&t_us)
    }

    /// Its magnitude, or the kind's default.
    pub fn magnitude(&self) -> f64 {
        self.magnitude.unwrap_or(self.kind.default_magnitude().0)
    }
}

/// The faults a rig carries, with a fixed capacity.
#[derive(Debug, Clone)]
pub struct FaultInjector {
    specs: Vec<FaultSpec>,
    /// Which specs have started (their one-shot effects done).
    started: Vec<bool>,
}

impl FaultInjector {
    /// An injector holding `specs` (at most [`MAX_FAULTS`]).
    pub fn new(specs: &[FaultSpec]) -> Self {
        let mut specs_v = Vec::with_capacity(MAX_FAULTS);
        specs_v.extend(specs.iter().take(MAX_FAULTS).copied());
        let mut started = Vec::with_capacity(MAX_FAULTS);
        started.resize(specs_v.len(), false);
        FaultInjector {
            specs: specs_v,
            started,
        }
    }

    /// Add a fault; refused once [`MAX_FAULTS`] are held.
    pub fn push(&mut self, spec: FaultSpec) -> Result<(), &'static str> {
        if self.specs.len() >= MAX_FAULTS {
            return Err("the simulated rig holds no more faults");
        }
        self.specs.push(spec);
        self.started.push(false);
        Ok(())
    }

    /// The faults held.
    pub fn specs(&self) -> &[FaultSpec] {
        &self.specs
    }

    /// The first fault of `kind` in force at `t_us`, if any.
    pub fn active(&self, kind: FaultKind, t_us: u64) -> Option<&FaultSpec> {
        self.specs.iter().find(|s| s.kind == kind && s.active(t_us))
    }

    /// The next fault that starts at or before `t_us` and has not been
    /// seen to start yet, marked started; for one-shot effects (EMCY, stuck
    /// values).
    pub fn take_starting(&mut self, t_us: u64) -> Option<FaultSpec> {
        for (s, started) in self.specs.iter().zip(self.started.iter_mut()) {
            if !*started && s.start_us() <= t_us {
                *started = true;
                return Some(*s);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_command_line_form() {
        let s = FaultSpec::parse("pf_overload@3+0.05*3000").unwrap();
        assert_eq!(s.kind, FaultKind::PfOverload);
        assert_eq!(s.at_s, 3.0);
        assert_eq!(s.duration_s, Some(0.05));
        assert_eq!(s.magnitude(), 3000.0);
        assert!(s.active(3_000_000) && s.active(3_049_999) && !s.active(3_050_000));
        let d = FaultSpec::parse("drive_fault@1.5").unwrap();
        assert_eq!(d.end_us(), u64::MAX);
        assert!(FaultSpec::parse("bogus@1").unwrap_err().contains("known: quad_dropout"));
        assert!(FaultSpec::parse("drive_fault").is_err());
        assert!(FaultSpec::parse("drive_fault@-1").is_err());
        assert!(FaultSpec::parse("drive_fault@1+0").is_err());
    }

    #[test]
    fn names_round_trip() {
        for k in FaultKind::ALL {
            assert_eq!(FaultKind::parse(k.name()), Some(k));
        }
    }

    #[test]
    fn capacity_is_bounded() {
        let mut i = FaultInjector::new(&[]);
        for _ in 0..MAX_FAULTS {
            i.push(FaultSpec::new(FaultKind::QuadNan, 1.0)).unwrap();
        }
        assert!(i.push(FaultSpec::new(FaultKind::QuadNan, 1.0)).is_err());
    }
}

//! The `[tune]` section of a config: the conditions of the tuning
//! experiment (flexion, preload, force band, maximum force), the relay and
//! ultimate-gain procedures' parameters, the conservative controller that
//! ramps to the preload, and the step-response report.

use serde::{Deserialize, Serialize};

/// A tuning rule: which Ziegler–Nichols variant turns Ku and Tu into
/// gains (`[tune] rule`, `--rule`); its table is [`crate::tune::rules`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Rule {
    /// Ziegler–Nichols P.
    P,
    /// Ziegler–Nichols PI.
    Pi,
    /// Ziegler–Nichols PID (quarter-amplitude decay).
    ClassicPid,
    /// Pessen integral rule.
    Pessen,
    /// "Some overshoot" PID.
    SomeOvershoot,
    /// "No overshoot" PID (the default: the gentlest, with the most gain
    /// margin for a first run on the rig).
    #[default]
    NoOvershoot,
}

/// Which experiment finds Ku and Tu.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Åström–Hägglund relay feedback with hysteresis.
    #[default]
    Relay,
    /// Proportional gain raised stepwise until sustained oscillation.
    Ultimate,
}

impl Method {
    /// Name as on the command line and in tuning files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Relay => "relay",
            Method::Ultimate => "ultimate",
        }
    }
}

/// `[tune]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneSettings {
    /// Flexion the VIVO holds during the experiment (deg).
    pub flexion_deg: f64,
    /// Quadriceps preload the experiment oscillates around (N).
    pub preload_n: f64,
    /// Half-width of the force band: the force must stay within
    /// `preload_n ± band_n` once the preload is reached, or the experiment
    /// aborts (N).
    pub band_n: f64,
    /// The force is never driven above this (N); the band must lie below it.
    pub max_force_n: f64,
    /// Relay or ultimate-gain procedure.
    pub method: Method,
    /// Tuning rule applied to Ku and Tu.
    pub rule: Rule,
    /// Relay amplitude d: the actuator velocity command is ±d around the
    /// command that held the preload (mm/s).
    pub relay_amplitude_mm_s: f64,
    /// Relay hysteresis ε on the force error (N); above the load-cell noise.
    pub hysteresis_n: f64,
    /// Refine Ku and Tu from a second relay run with a larger hysteresis
    /// (two exact points of the frequency response around the ultimate
    /// point) instead of the describing function alone.
    pub relay_refine: bool,
    /// Limit cycles Ku and Tu are estimated from.
    pub cycles: u32,
    /// Relay cycles discarded before those (start-up transient).
    pub warmup_cycles: u32,
    /// Largest relative spread (standard deviation over mean) of the used
    /// cycles' periods and amplitudes for the estimate to be accepted.
    pub max_spread: f64,
    /// An oscillation whose amplitude grows by more than this factor per
    /// cycle, `growth_cycles` cycles in a row, aborts the experiment.
    pub growth_ratio: f64,
    /// See `growth_ratio`.
    pub growth_cycles: u32,
    /// Oscillations smaller than this are not judged for growth (N).
    pub growth_floor_n: f64,
    /// Rate of the ramps to the preload and back down (N/s).
    pub ramp_n_per_s: f64,
    /// Proportional gain of the conservative controller used for the ramps
    /// and the hold ((mm/s)/N).
    pub ramp_kp: f64,
    /// Its integral gain ((mm/s)/(N·s)).
    pub ramp_ki: f64,
    /// Time held at the preload before the experiment starts (s).
    pub settle_s: f64,
    /// Longest any phase of the experiment may take (s).
    pub timeout_s: f64,
    /// Force ramped down to before the actuator is disabled at the end (N).
    pub unload_to_n: f64,
    /// Derivative filter ratio N: corner at N/(2π·Td).
    pub d_filter_ratio: f64,
    /// Ultimate-gain procedure: first proportional gain ((mm/s)/N).
    pub ultimate_kp_start: f64,
    /// Factor the gain is raised by per step.
    pub ultimate_kp_factor: f64,
    /// Setpoint step that excites each gain step (N).
    pub ultimate_step_n: f64,
    /// How long each gain step is watched (s).
    pub ultimate_observe_s: f64,
    /// Most gain steps.
    pub ultimate_max_steps: u32,
    /// Step-response report: step size above the preload (N).
    pub step_n: f64,
    /// Step-response report: how long the response is recorded (s).
    pub step_window_s: f64,
}

impl Default for TuneSettings {
    fn default() -> Self {
        TuneSettings {
            flexion_deg: 30.0,
            preload_n: 300.0,
            band_n: 80.0,
            max_force_n: 600.0,
            method: Method::Relay,
            rule: Rule::NoOvershoot,
            relay_amplitude_mm_s: 20.0,
            hysteresis_n: 1.5,
            relay_refine: true,
            cycles: 10,
            warmup_cycles: 3,
            max_spread: 0.1,
            growth_ratio: 1.2,
            growth_cycles: 3,
            growth_floor_n: 3.0,
            ramp_n_per_s: 200.0,
            ramp_kp: 0.1,
            ramp_ki: 0.5,
            settle_s: 1.0,
            timeout_s: 30.0,
            unload_to_n: 20.0,
            d_filter_ratio: 10.0,
            ultimate_kp_start: 0.1,
            ultimate_kp_factor: 1.2,
            ultimate_step_n: 20.0,
            ultimate_observe_s: 0.5,
            ultimate_max_steps: 60,
            step_n: 100.0,
            step_window_s: 1.0,
        }
    }
}

impl TuneSettings {
    /// Check ranges; on error the key (within `[tune]`), the value and why.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let positive = [
            ("preload_n", self.preload_n),
            ("band_n", self.band_n),
            ("max_force_n", self.max_force_n),
            ("relay_amplitude_mm_s", self.relay_amplitude_mm_s),
            ("max_spread", self.max_spread),
            ("growth_floor_n", self.growth_floor_n),
            ("ramp_n_per_s", self.ramp_n_per_s),
            ("ramp_kp", self.ramp_kp),
            ("settle_s", self.settle_s),
            ("timeout_s", self.timeout_s),
            ("d_filter_ratio", self.d_filter_ratio),
            ("ultimate_kp_start", self.ultimate_kp_start),
            ("ultimate_step_n", self.ultimate_step_n),
            ("ultimate_observe_s", self.ultimate_observe_s),
            ("step_n", self.step_n),
            ("step_window_s", self.step_window_s),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, v, "must be a positive number"));
            }
        }
        if !(self.ramp_ki.is_finite() && self.ramp_ki >= 0.0) {
            return Err(("ramp_ki", self.ramp_ki, "must be a finite number ≥ 0"));
        }
        if !(-10.0..=150.0).contains(&self.flexion_deg) {
            return Err(("flexion_deg", self.flexion_deg, "must be -10–150°"));
        }
        if !(self.hysteresis_n >= 0.0 && self.hysteresis_n < self.band_n) {
            return Err(("hysteresis_n", self.hysteresis_n, "must be ≥ 0 and below tune.band_n"));
        }
        if self.preload_n - self.band_n <= 0.0 {
            return Err(("band_n", self.band_n, "must leave the band's lower edge above 0 N"));
        }
        if self.preload_n + self.band_n > self.max_force_n {
            return Err((
                "band_n",
                self.band_n,
                "the band's upper edge must not exceed tune.max_force_n",
            ));
        }
        if self.preload_n + self.step_n > self.max_force_n {
            return Err(("step_n", self.step_n, "preload + step must not exceed tune.max_force_n"));
        }
        if self.cycles < 2 {
            return Err(("cycles", self.cycles as f64, "must be at least 2"));
        }
        if !(self.growth_ratio.is_finite() && self.growth_ratio > 1.0) {
            return Err(("growth_ratio", self.growth_ratio, "must exceed 1"));
        }
        if self.growth_cycles == 0 {
            return Err(("growth_cycles", 0.0, "must be at least 1"));
        }
        if !(self.ultimate_kp_factor.is_finite() && self.ultimate_kp_factor > 1.0) {
            return Err(("ultimate_kp_factor", self.ultimate_kp_factor, "must exceed 1"));
        }
        if self.ultimate_max_steps == 0 {
            return Err(("ultimate_max_steps", 0.0, "must be at least 1"));
        }
        if !(self.unload_to_n.is_finite() && self.unload_to_n >= 0.0 && self.unload_to_n < self.preload_n) {
            return Err(("unload_to_n", self.unload_to_n, "must be ≥ 0 and below tune.preload_n"));
        }
        Ok(())
    }

    /// The band's edges (N).
    pub fn band(&self) -> (f64, f64) {
        (self.preload_n - self.band_n, self.preload_n + self.band_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        TuneSettings::default().validate().unwrap();
    }

    #[test]
    fn band_above_max_force_is_refused() {
        let s = TuneSettings {
            band_n: 400.0,
            ..Default::default()
        };
        let (k, v, _) = s.validate().unwrap_err();
        assert_eq!((k, v), ("band_n", 400.0));
        let s = TuneSettings {
            hysteresis_n: -1.0,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().0, "hysteresis_n");
    }
}

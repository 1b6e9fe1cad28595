//! The run sequencer: which state a run is in and what the setpoint is.
//!
//! Profile mode: *preload* ramps the force to the profile's starting value
//! while waiting for the VIVO's first step; *running* follows the profile at
//! the VIVO's phase; when the VIVO announces the end of its program,
//! *unloading* ramps down; then *done* (actuator disabled). Manual mode
//! follows the API's setpoint through the same ramp. A stop request (API
//! or signal) unloads under control as a normal end does: *stopping* ramps
//! the force down at the same rate to `control.unload_to_n`, actuator on
//! and supervised, then *stopped* disables it. A second stop request, a
//! backend error or the e-stop disables at once.

use super::phase::PhaseTracker;
use super::quad::QuadProfile;
use serde::Serialize;

/// Where the setpoint comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// The profile, phase-locked to the VIVO's steps.
    #[default]
    Profile,
    /// The HTTP API's `PUT /api/v1/setpoint`.
    Manual,
}

impl ControlMode {
    /// Name used in status and recordings.
    pub fn name(self) -> &'static str {
        match self {
            ControlMode::Profile => "profile",
            ControlMode::Manual => "manual",
        }
    }
}

/// State of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    /// Ramping to the profile's first value, waiting for the VIVO.
    #[default]
    Preload,
    /// Following the profile, phase-locked to the VIVO.
    Running,
    /// Ramping down after the profile.
    Unloading,
    /// Profile complete; actuator disabled.
    Done,
    /// Manual mode: following the API's setpoint.
    Manual,
    /// Stopped on request (signal or API); actuator disabled.
    Stopped,
    /// Stopped by a backend error; actuator disabled.
    Error,
    /// Stopped by the e-stop; actuator disabled.
    Estopped,
    /// A supervisor fault: the force ramps down to the safe hold.
    Holding,
    /// Stopped by a supervisor fault; actuator disabled.
    Faulted,
    /// A stop was asked: the force ramps down to `control.unload_to_n`
    /// under control, then the run ends *stopped*.
    Stopping,
}

impl RunState {
    /// Name as in status.
    pub fn name(self) -> &'static str {
        match self {
            RunState::Preload => "preload",
            RunState::Running => "running",
            RunState::Unloading => "unloading",
            RunState::Done => "done",
            RunState::Manual => "manual",
            RunState::Stopped => "stopped",
            RunState::Error => "error",
            RunState::Estopped => "estopped",
            RunState::Holding => "holding",
            RunState::Faulted => "faulted",
            RunState::Stopping => "stopping",
        }
    }

    /// Whether the actuator is powered in this state.
    pub fn actuator_enabled(self) -> bool {
        matches!(
            self,
            RunState::Preload
                | RunState::Running
                | RunState::Unloading
                | RunState::Manual
                | RunState::Holding
                | RunState::Stopping
        )
    }

    /// Whether the actuator is switched off in this state the fast way
    /// (the drive's quick stop): the loop stopped without unloading the
    /// force first — the e-stop, a supervisor's *disable* reaction, a
    /// backend error (the loop lost the rig). Every other way off has
    /// brought the force down under control already.
    pub fn stops_fast(self) -> bool {
        matches!(self, RunState::Estopped | RunState::Faulted | RunState::Error)
    }

    /// Whether the run is over.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            RunState::Done | RunState::Stopped | RunState::Error | RunState::Estopped | RunState::Faulted
        )
    }

    /// Every state, in schema order (the protobuf `Control.State` values;
    /// new states go at the end).
    pub const ALL: [RunState; 11] = [
        RunState::Preload,
        RunState::Running,
        RunState::Unloading,
        RunState::Done,
        RunState::Manual,
        RunState::Stopped,
        RunState::Error,
        RunState::Estopped,
        RunState::Holding,
        RunState::Faulted,
        RunState::Stopping,
    ];
}

/// The setpoint of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// Force (N).
    pub force_n: f64,
    /// Its rate (N/s), for feed-forward.
    pub rate_n_per_s: f64,
    /// VIVO phase it was taken at (cycles), if phase-locked.
    pub phase: Option<f64>,
}

/// Sequencer state.
#[derive(Debug, Clone)]
pub struct Sequencer {
    quad: Option<QuadProfile>,
    ramp_n_per_s: f64,
    unload_to_n: f64,
    state: RunState,
    setpoint: f64,
    manual_target: f64,
    hold_rate_n_per_s: f64,
    hold_n: f64,
}

impl Sequencer {
    /// A sequencer in `mode`; profile mode needs `quad`.
    pub fn new(mode: ControlMode, quad: Option<QuadProfile>, ramp_n_per_s: f64, unload_to_n: f64) -> Self {
        let state = match mode {
            ControlMode::Profile => RunState::Preload,
            ControlMode::Manual => RunState::Manual,
        };
        Sequencer {
            quad,
            ramp_n_per_s,
            unload_to_n,
            state,
            setpoint: 0.0,
            manual_target: 0.0,
            hold_rate_n_per_s: ramp_n_per_s,
            hold_n: 0.0,
        }
    }

    /// Current state.
    pub fn state(&self) -> RunState {
        self.state
    }

    /// The manual target (N).
    pub fn manual_target(&self) -> f64 {
        self.manual_target
    }

    /// Set the manual target; ignored outside manual mode.
    pub fn set_manual_target(&mut self, force_n: f64) -> bool {
        if self.state == RunState::Manual {
            self.manual_target = force_n;
            true
        } else {
            false
        }
    }

    /// A stop request (API or signal): unload under control first. With
    /// the actuator on, *stopping* ramps the setpoint down (never up) at
    /// the sequencer's ramp rate to `unload_to_n`, then *stopped*; a
    /// request while already stopping, or with the actuator off, stops at
    /// once. Returns whether the actuator goes off at this tick.
    pub fn request_stop(&mut self) -> bool {
        if self.state.actuator_enabled() && self.state != RunState::Stopping {
            // A supervisor hold may ramp faster than the sequencer's own
            // ramp; the stop keeps the faster of the two.
            if self.state == RunState::Holding {
                self.hold_rate_n_per_s = self.hold_rate_n_per_s.max(self.ramp_n_per_s);
            } else {
                self.hold_rate_n_per_s = self.ramp_n_per_s;
            }
            self.hold_n = self.unload_to_n.min(self.setpoint);
            self.state = RunState::Stopping;
            false
        } else {
            self.stop(false);
            true
        }
    }

    /// Stop now: the actuator goes off at this tick. A backend error also
    /// overrides a supervisor fault (the run ends in *error*).
    pub fn stop(&mut self, error: bool) {
        if !self.state.is_terminal() || (error && self.state == RunState::Faulted) {
            self.state = if error { RunState::Error } else { RunState::Stopped };
        }
    }

    /// A supervisor fault with a controlled reaction: ramp the setpoint down
    /// at `rate_n_per_s` to `hold_n` (never up) and hold it there, actuator
    /// on; ignored unless the actuator is on. While *stopping* the unload
    /// goes on (to a force no higher than the hold), at the faster rate.
    pub fn hold(&mut self, rate_n_per_s: f64, hold_n: f64) {
        if self.state == RunState::Stopping {
            self.hold_rate_n_per_s = self.hold_rate_n_per_s.max(rate_n_per_s);
            self.hold_n = self.hold_n.min(hold_n);
        } else if self.state.actuator_enabled() && self.state != RunState::Holding {
            self.hold_rate_n_per_s = rate_n_per_s;
            self.hold_n = hold_n.min(self.setpoint);
            self.state = RunState::Holding;
        }
    }

    /// A supervisor fault that disables the actuator now.
    pub fn fault(&mut self) {
        if !self.state.is_terminal() {
            self.state = RunState::Faulted;
        }
    }

    /// E-stop: the actuator goes off at this tick, whatever the state.
    pub fn estop(&mut self) {
        self.state = RunState::Estopped;
    }

    fn ramp_toward(&mut self, target: f64, dt_s: f64) -> (f64, bool) {
        let step = self.ramp_n_per_s * dt_s;
        let d = target - self.setpoint;
        if d.abs() <= step {
            self.setpoint = target;
            (0.0, true)
        } else {
            self.setpoint += step.copysign(d);
            (self.ramp_n_per_s.copysign(d), false)
        }
    }

    /// Advance one tick at rig time `t_us`; returns the setpoint and whether
    /// the state changed. `phase` is the VIVO phase lock, already fed this
    /// tick's steps.
    pub fn tick(&mut self, phase: &PhaseTracker, t_us: u64, dt_s: f64) -> (Setpoint, Option<RunState>) {
        let before = self.state;
        let mut sp = Setpoint::default();
        match self.state {
            RunState::Preload => {
                let target = self.quad.as_ref().map_or(0.0, |q| q.eval(0.0).0);
                if phase.started() {
                    self.state = RunState::Running;
                } else {
                    sp.rate_n_per_s = self.ramp_toward(target, dt_s).0;
                }
            }
            RunState::Manual => {
                sp.rate_n_per_s = self.ramp_toward(self.manual_target, dt_s).0;
            }
            RunState::Unloading => {
                let (rate, reached) = self.ramp_toward(self.unload_to_n.min(self.setpoint), dt_s);
                sp.rate_n_per_s = rate;
                if reached {
                    self.state = RunState::Done;
                }
            }
            RunState::Holding | RunState::Stopping => {
                let rate = self.ramp_n_per_s;
                self.ramp_n_per_s = self.hold_rate_n_per_s;
                let (r, reached) = self.ramp_toward(self.hold_n, dt_s);
                sp.rate_n_per_s = r;
                self.ramp_n_per_s = rate;
                if reached && self.state == RunState::Stopping {
                    self.state = RunState::Stopped;
                }
            }
            RunState::Running
            | RunState::Done
            | RunState::Stopped
            | RunState::Error
            | RunState::Estopped
            | RunState::Faulted => {}
        }
        if self.state == RunState::Running {
            if phase.finished() {
                self.state = RunState::Unloading;
            } else if let Some((ph, rate)) = phase.phase_at(t_us)
                && let Some(q) = &self.quad
            {
                let (f, df) = q.eval(ph);
                self.setpoint = f;
                sp.rate_n_per_s = df * rate;
                sp.phase = Some(ph);
            }
        }
        sp.force_n = self.setpoint;
        (sp, (self.state != before).then_some(self.state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_protocol::VivoStep;

    #[test]
    fn profile_run_goes_through_its_states() {
        let q = QuadProfile::Constant { force_n: 100.0 };
        let mut s = Sequencer::new(ControlMode::Profile, Some(q), 100.0, 10.0);
        let mut ph = PhaseTracker::new(1.0, 10, 1, 2.0);
        // Preload: 1 s to reach 100 N at 100 N/s.
        let mut t = 0;
        for _ in 0..1500 {
            t += 1000;
            s.tick(&ph, t, 1e-3);
        }
        assert_eq!(s.state(), RunState::Preload);
        assert!((s.setpoint - 100.0).abs() < 1e-9);
        let mk = |t_us, i: u32| VivoStep {
            t_us,
            cycle: i / 10,
            step: i % 10,
            steps_per_cycle: 10,
            flexion_cmd_deg: 0.0,
        };
        ph.on_step(&mk(t, 0));
        let (_, changed) = s.tick(&ph, t, 1e-3);
        assert_eq!(changed, Some(RunState::Running));
        ph.on_step(&mk(t + 1_000_000, 10));
        s.tick(&ph, t + 1_000_000, 1e-3);
        assert_eq!(s.state(), RunState::Unloading);
        for k in 0..2000 {
            s.tick(&ph, t + 1_000_000 + k * 1000, 1e-3);
        }
        assert_eq!(s.state(), RunState::Done);
        assert!((s.setpoint - 10.0).abs() < 1e-9);
        assert!(!s.state().actuator_enabled());
    }

    #[test]
    fn manual_ramps_and_profile_refuses_manual() {
        let mut s = Sequencer::new(ControlMode::Manual, None, 1000.0, 0.0);
        let ph = PhaseTracker::new(1.0, 10, 0, 2.0);
        assert!(s.set_manual_target(50.0));
        let (sp, _) = s.tick(&ph, 1000, 1e-3);
        assert!((sp.force_n - 1.0).abs() < 1e-9);
        assert_eq!(sp.rate_n_per_s, 1000.0);
        let mut p = Sequencer::new(
            ControlMode::Profile,
            Some(QuadProfile::Constant { force_n: 1.0 }),
            1.0,
            0.0,
        );
        assert!(!p.set_manual_target(50.0));
    }

    #[test]
    fn stop_disables_at_once() {
        let mut s = Sequencer::new(ControlMode::Manual, None, 1000.0, 0.0);
        s.stop(false);
        assert_eq!(s.state(), RunState::Stopped);
        assert!(!s.state().actuator_enabled());
    }

    /// Ticks `s` (1 ms) until `f` holds or `n` ticks passed; the setpoints.
    fn run_until(s: &mut Sequencer, n: usize, f: impl Fn(&Sequencer) -> bool) -> Vec<f64> {
        let ph = PhaseTracker::new(1.0, 10, 0, 2.0);
        let mut out = Vec::new();
        for k in 0..n {
            out.push(s.tick(&ph, k as u64 * 1000, 1e-3).0.force_n);
            if f(s) {
                break;
            }
        }
        out
    }

    #[test]
    fn a_stop_request_unloads_at_the_ramp_rate_before_the_actuator_goes_off() {
        // Manual at 300 N, ramp 100 N/s, unload to 20 N.
        let mut s = Sequencer::new(ControlMode::Manual, None, 100.0, 20.0);
        s.set_manual_target(300.0);
        run_until(&mut s, 10_000, |s| s.setpoint >= 300.0);
        assert!(!s.request_stop(), "the actuator stays on to unload");
        assert_eq!(s.state(), RunState::Stopping);
        assert!(s.state().actuator_enabled());
        let sp = run_until(&mut s, 10_000, |s| s.state() != RunState::Stopping);
        assert_eq!(s.state(), RunState::Stopped);
        assert!(!s.state().actuator_enabled());
        // 280 N at 100 N/s: 2.8 s, never up, 0.1 N per tick.
        // (The last step may be a rounding remainder: one tick more.)
        assert!((2800..=2801).contains(&sp.len()), "{} ticks of unload", sp.len());
        assert!(sp.windows(2).all(|w| w[1] <= w[0] && w[0] - w[1] <= 0.1 + 1e-9));
        assert!((sp.last().unwrap() - 20.0).abs() < 1e-9);
    }

    #[test]
    fn a_second_stop_request_or_a_stop_below_the_unload_force_disables_at_once() {
        let mut s = Sequencer::new(ControlMode::Manual, None, 100.0, 20.0);
        s.set_manual_target(300.0);
        run_until(&mut s, 10_000, |s| s.setpoint >= 300.0);
        assert!(!s.request_stop());
        run_until(&mut s, 100, |_| false);
        assert!(s.request_stop(), "second request");
        assert_eq!(s.state(), RunState::Stopped);
        // Below unload_to_n there is nothing to unload: stopped at the next tick.
        let mut s = Sequencer::new(ControlMode::Manual, None, 100.0, 20.0);
        s.set_manual_target(5.0);
        run_until(&mut s, 1000, |s| s.setpoint >= 5.0);
        assert!(!s.request_stop());
        assert_eq!(run_until(&mut s, 10, |s| s.state() == RunState::Stopped).len(), 1);
    }

    #[test]
    fn a_supervisor_hold_during_a_stop_keeps_stopping_at_the_faster_rate() {
        let mut s = Sequencer::new(ControlMode::Manual, None, 100.0, 20.0);
        s.set_manual_target(300.0);
        run_until(&mut s, 10_000, |s| s.setpoint >= 300.0);
        s.request_stop();
        s.hold(500.0, 50.0);
        assert_eq!(s.state(), RunState::Stopping);
        let sp = run_until(&mut s, 10_000, |s| s.state() != RunState::Stopping);
        assert_eq!(s.state(), RunState::Stopped);
        // 280 N at 500 N/s.
        assert_eq!(sp.len(), 560);
        // And a stop during a hold unloads to unload_to_n, not the hold.
        let mut s = Sequencer::new(ControlMode::Manual, None, 100.0, 20.0);
        s.set_manual_target(300.0);
        run_until(&mut s, 10_000, |s| s.setpoint >= 300.0);
        s.hold(500.0, 100.0);
        run_until(&mut s, 1000, |_| false);
        assert!((s.setpoint - 100.0).abs() < 1e-9);
        assert!(!s.request_stop());
        let sp = run_until(&mut s, 10_000, |s| s.state() != RunState::Stopping);
        assert_eq!(sp.len(), 160, "80 N at 500 N/s");
        assert_eq!(s.state(), RunState::Stopped);
    }
}

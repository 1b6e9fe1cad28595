//! The supervisor: evaluated in the loop thread every tick, allocation-free.
//! It watches every input (limits, freshness, frozen values, invalid
//! numbers), decides whether the rig may keep running, and what happens
//! when it may not.
//!
//! # States and transitions
//!
//! | from | to | when (cause) |
//! |---|---|---|
//! | idle | armed | the run enables the drive (`run_started`) |
//! | armed | running | the VIVO's first step (`vivo_started`), or a manual run |
//! | armed | running | a stop asked before the VIVO started: the unload is supervised (`stopping`) |
//! | armed, running | idle | the run ends or is stopped (`run_ended`, `stopped`) |
//! | armed, running | holding | a fault whose reaction is `ramp_down` (its cause) |
//! | armed, running, holding | faulted | a fault whose reaction is `disable` (its cause) |
//! | holding | faulted | the hold force was held `safety.hold_s` (`hold_complete`) |
//! | any | estopped | the e-stop (`estop`) |
//! | faulted, estopped | idle | an explicit reset with every cause cleared (`reset`) |
//!
//! Nothing leaves *faulted* or *estopped* by itself; a reset is refused
//! while any cause is still present. Every transition is queued as a
//! [`SupervisorRecord`] for the `/supervisor` channel (the recorder logs
//! them), and [`Supervisor::status`] is what `/api/v1/status` shows.

use super::cause::{FaultCause, Reaction};
use super::config::SafetySection;
use super::redundancy::{DriftMonitor, ForceEstimator};
pub use super::state::*;
use super::watchdog::{Watchdog, bits3};
use crate::control::sequencer::RunState;
use firmware_protocol::{
    DeviceFault, DriveFeedback, FaultSource, PfLoadSample, QuadLoadSample, TrackerFrame, VivoState, statusword,
};

/// Transitions queued between two drains.
const PENDING: usize = 8;

/// The supervisor.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SafetySection,
    setup: SupervisorSetup,
    state: SupervisorState,
    quad: Watchdog,
    pf: Watchdog,
    vivo: Watchdog,
    tracker: Watchdog,
    tracker_pose: [Watchdog; 3],
    drive: Watchdog,
    quad_last: Option<(u64, f64)>,
    quad_n: f64,
    pf_n: [f64; 3],
    flexion_deg: Option<f64>,
    drive_fb: Option<DriveFeedback>,
    tracker_frame: Option<u32>,
    occluded_since: [Option<u64>; 3],
    last_step_us: Option<u64>,
    slack_since: Option<u64>,
    track_since: Option<u64>,
    /// One-shot causes since the last tick, and their values.
    events: u32,
    event_value: f64,
    /// Causes present at the last tick.
    active: u32,
    cause: Option<FaultCause>,
    reaction: Reaction,
    detected_at: Option<u64>,
    safe_at: Option<u64>,
    at_hold_since: Option<u64>,
    log: [Option<FaultLogEntry>; FAULT_LOG],
    log_len: usize,
    pending: [Option<SupervisorRecord>; PENDING],
    pending_len: usize,
    status: SupervisorStatus,
    max_abs_error: f64,
    was_reset: bool,
    force_estimate: Option<ForceEstimator>,
    drift: DriftMonitor,
    last_levels_us: Option<u64>,
    /// Carriage acceleration from the last two drive feedbacks (mm/s²).
    drive_accel: f64,
    /// When each one-shot cause last occurred (tick time + 1; 0 = never).
    event_at_us: [u64; 32],
    /// A slack or broken strap latched the fault: it persists while the
    /// cell reads below `safety.quad_min_n`.
    slack_latched: bool,
    /// The rate event of this tick was a fall (a break), not a rise.
    rate_fall: bool,
    /// The drift check tripped: the cell's zero is not to be trusted until
    /// it has been tared and reads a steady zero.
    drift_latched: bool,
    /// The cell was tared at this time, since the drift tripped.
    tared_at_us: Option<u64>,
    /// Since when the tared cell has read within ±`safety.tare_steady_n` of 0.
    zero_ok_since_us: Option<u64>,
}

fn ms(v: f64) -> u64 {
    (v * 1000.0).round() as u64
}

impl Supervisor {
    /// A supervisor for a run of the VIVO `program` whose steps count as
    /// late after `late_step_factor` step intervals.
    pub fn for_program(cfg: SafetySection, program: &sim_backend::VivoProgram, late_step_factor: f64) -> Self {
        let interval_us = 1e6 / (program.frequency_hz * program.steps_per_cycle.max(1) as f64);
        let step_deadline_us = if cfg.step_deadline_ms > 0.0 {
            ms(cfg.step_deadline_ms)
        } else {
            (late_step_factor * interval_us) as u64
        };
        Supervisor::new(
            cfg,
            SupervisorSetup {
                flexion_range_deg: program.flexion_range_deg(),
                step_deadline_us,
            },
        )
    }

    /// A supervisor with the limits of `cfg` for a run described by `setup`.
    pub fn new(cfg: SafetySection, setup: SupervisorSetup) -> Self {
        let grace = ms(cfg.startup_grace_ms);
        let frozen = ms(cfg.frozen_ms);
        Supervisor {
            quad: Watchdog::new(ms(cfg.quad_deadline_ms), grace, frozen),
            pf: Watchdog::new(ms(cfg.pf_deadline_ms), grace, frozen),
            vivo: Watchdog::new(ms(cfg.vivo_deadline_ms), grace, frozen),
            tracker: Watchdog::new(ms(cfg.tracker_deadline_ms), grace, 0),
            tracker_pose: [Watchdog::new(u64::MAX / 4, 0, frozen); 3],
            drive: Watchdog::new(ms(cfg.drive_deadline_ms), grace, 0),
            cfg,
            setup,
            state: SupervisorState::Idle,
            quad_last: None,
            quad_n: 0.0,
            pf_n: [0.0; 3],
            flexion_deg: None,
            drive_fb: None,
            tracker_frame: None,
            occluded_since: [None; 3],
            last_step_us: None,
            slack_since: None,
            track_since: None,
            events: 0,
            event_value: 0.0,
            active: 0,
            cause: None,
            reaction: Reaction::None,
            detected_at: None,
            safe_at: None,
            at_hold_since: None,
            log: [None; FAULT_LOG],
            log_len: 0,
            pending: [None; PENDING],
            pending_len: 0,
            status: SupervisorStatus::default(),
            max_abs_error: 0.0,
            was_reset: false,
            force_estimate: None,
            drift: DriftMonitor::default(),
            last_levels_us: None,
            drive_accel: 0.0,
            event_at_us: [0; 32],
            slack_latched: false,
            rate_fall: false,
            drift_latched: false,
            tared_at_us: None,
            zero_ok_since_us: None,
        }
    }

    /// Check the quadriceps cell against `estimate`, the tension from the
    /// drive's torque feedback (`safety.drift_check`).
    pub fn with_force_estimate(mut self, estimate: ForceEstimator) -> Self {
        self.force_estimate = Some(estimate);
        self
    }

    /// The limits it applies.
    pub fn config(&self) -> &SafetySection {
        &self.cfg
    }

    /// State.
    pub fn state(&self) -> SupervisorState {
        self.state
    }

    fn event(&mut self, cause: FaultCause, value: f64) {
        if self.events == 0 {
            self.event_value = value;
        }
        self.events |= cause.bit();
    }

    /// A quadriceps sample arrived at tick time `t_us`.
    pub fn on_quad(&mut self, t_us: u64, s: &QuadLoadSample) {
        self.quad.seen(t_us, s.force_n.to_bits() as u64);
        let f = s.force_n as f64;
        if !f.is_finite() || f.abs() > self.cfg.quad_physical_max_n {
            self.event(FaultCause::QuadInvalid, f);
            return;
        }
        if let Some((t0, f0)) = self.quad_last
            && s.t_us > t0
        {
            let rate = (f - f0).abs() / ((s.t_us - t0) as f64 * 1e-6);
            if rate > self.cfg.quad_rate_max_n_per_s {
                if self.events & FaultCause::QuadRate.bit() == 0 {
                    self.rate_fall = f < f0;
                }
                self.event(FaultCause::QuadRate, rate);
            }
        }
        self.quad_last = Some((s.t_us, f));
        self.quad_n = f;
    }

    /// A P-F sample arrived.
    pub fn on_pf(&mut self, t_us: u64, s: &PfLoadSample) {
        self.pf.seen(t_us, bits3(s.ml_n, s.ap_n, s.si_n));
        let v = [s.ml_n as f64, s.ap_n as f64, s.si_n as f64];
        if let Some(bad) = v
            .iter()
            .find(|x| !x.is_finite() || x.abs() > self.cfg.pf_physical_max_n)
        {
            self.event(FaultCause::PfInvalid, *bad);
            return;
        }
        self.pf_n = v;
    }

    /// A VIVO state arrived.
    pub fn on_vivo(&mut self, t_us: u64, s: &VivoState) {
        let l = &s.tibial_load;
        self.vivo.seen(t_us, bits3(l.fx_n, l.fy_n, l.fz_n));
        let flex = s.kinematics.flexion_deg as f64;
        let all = [flex, l.fx_n as f64, l.fy_n as f64, l.fz_n as f64];
        if let Some(bad) = all.iter().find(|x| !x.is_finite()) {
            self.event(FaultCause::VivoInvalid, *bad);
            return;
        }
        self.flexion_deg = Some(flex);
    }

    /// A VIVO step arrived.
    pub fn on_step(&mut self, t_us: u64) {
        self.last_step_us = Some(t_us);
    }

    /// VIVO steps went missing.
    pub fn on_steps_missing(&mut self, count: u32) {
        if count > self.cfg.max_missing_steps {
            self.event(FaultCause::StepSync, count as f64);
        }
    }

    /// A tracker frame (one rigid body) arrived.
    pub fn on_tracker(&mut self, t_us: u64, f: &TrackerFrame) {
        if self.tracker_frame.is_none_or(|last| f.frame > last) {
            self.tracker.seen(t_us, f.frame as u64);
            self.tracker_frame = Some(f.frame);
        }
        let i = f.body.index();
        if !f.visible {
            self.occluded_since[i].get_or_insert(t_us);
            return;
        }
        self.occluded_since[i] = None;
        let p = &f.pose;
        if p.q_wxyz.iter().chain(p.t_mm.iter()).any(|x| !x.is_finite()) {
            self.event(FaultCause::TrackerInvalid, f64::NAN);
            return;
        }
        self.tracker_pose[i].seen(t_us, bits3(p.t_mm[0], p.t_mm[1], p.t_mm[2]));
    }

    /// Drive feedback arrived.
    pub fn on_drive(&mut self, t_us: u64, d: &DriveFeedback) {
        self.drive.seen(t_us, 0);
        if !(d.position_mm.is_finite() && d.velocity_mm_s.is_finite()) {
            self.event(FaultCause::DriveInvalid, f64::NAN);
            return;
        }
        if let Some(p) = self.drive_fb
            && d.t_us > p.t_us
        {
            let a = (d.velocity_mm_s as f64 - p.velocity_mm_s as f64) / ((d.t_us - p.t_us) as f64 * 1e-6);
            self.drive_accel = if a.is_finite() { a } else { 0.0 };
        }
        self.drive_fb = Some(*d);
        if matches!(self.state, SupervisorState::Faulted | SupervisorState::Estopped)
            && d.statusword & statusword::OPERATION_ENABLED == 0
            && self.safe_at.is_none()
        {
            self.mark_safe(t_us, self.disabled_by());
        }
    }

    /// A device reported a fault. A damaged frame on a link (CRC, framing,
    /// version) is counted by the backend and is no fault by itself: the
    /// run goes on, and the freshness watchdogs catch data that stops
    /// arriving; a link going down is one.
    pub fn on_device_fault(&mut self, f: &DeviceFault) {
        if f.source == FaultSource::Link && f.code & 0xFF != crate::hardware::link_fault::DOWN {
            return;
        }
        let cause = if f.source == FaultSource::Drive {
            FaultCause::DriveFault
        } else {
            FaultCause::DeviceFault
        };
        self.event(cause, f.code as f64);
    }

    /// The backend failed.
    pub fn on_backend_error(&mut self) {
        self.event(FaultCause::BackendError, 0.0);
    }

    /// The drive's feedback shows it disabled: how that confirms the safe
    /// state depends on what was lost.
    fn disabled_by(&self) -> &'static str {
        match self.cause {
            // The drive's feedback stopped (a lost link): the drive disabled
            // itself when its guarding deadline passed, which its first
            // feedback after the link's return shows.
            Some(FaultCause::DriveStale) => SAFE_BY_LINK_RETURN,
            _ => SAFE_BY_STATUSWORD,
        }
    }

    fn mark_safe(&mut self, t_us: u64, by: &'static str) {
        self.safe_at = Some(t_us);
        if let Some(Some(e)) = self.log[..self.log_len].last_mut()
            && e.safe_at_us.is_none()
        {
            e.safe_at_us = Some(t_us);
            e.safe_by = Some(by);
        }
    }

    fn push(&mut self, t_us: u64, to: SupervisorState, cause: &'static str, reaction: Reaction, value: f64) {
        let rec = SupervisorRecord {
            t_us,
            from: self.state,
            to,
            cause,
            reaction,
            value,
        };
        if self.pending_len < PENDING {
            self.pending[self.pending_len] = Some(rec);
            self.pending_len += 1;
        }
        self.state = to;
    }

    /// The next queued transition record, oldest first.
    pub fn pop_record(&mut self) -> Option<SupervisorRecord> {
        if self.pending_len == 0 {
            return None;
        }
        let r = self.pending[0].take();
        self.pending.rotate_left(1);
        self.pending_len -= 1;
        r
    }

    /// Causes present at `t_us` that are levels (not one-shot events).
    fn levels(&mut self, t_us: u64, input: &TickInput) -> (u32, f64) {
        let c = &self.cfg;
        let mut set = 0u32;
        let mut value = 0.0;
        let mut on = |cause: FaultCause, cond: bool, v: f64| {
            if cond {
                if set == 0 {
                    value = v;
                }
                set |= cause.bit();
            }
        };
        let over_ms = |w: &Watchdog| w.last_us().map_or(t_us, |l| t_us.saturating_sub(l)) as f64 * 1e-3;
        on(FaultCause::QuadStale, self.quad.stale(t_us), over_ms(&self.quad));
        on(FaultCause::QuadFrozen, self.quad.frozen(), self.quad_n);
        on(FaultCause::QuadOverMax, self.quad_n > c.quad_max_n, self.quad_n);
        on(FaultCause::PfStale, self.pf.stale(t_us), over_ms(&self.pf));
        on(FaultCause::PfFrozen, self.pf.frozen(), self.pf_n[1]);
        let lim = [c.pf_max_ml_n, c.pf_max_ap_n, c.pf_max_si_n];
        let worst = (0..3)
            .filter(|&i| self.pf_n[i].abs() > lim[i])
            .map(|i| self.pf_n[i])
            .next();
        on(FaultCause::PfOverload, worst.is_some(), worst.unwrap_or(0.0));
        on(FaultCause::VivoStale, self.vivo.stale(t_us), over_ms(&self.vivo));
        on(FaultCause::VivoFrozen, self.vivo.frozen(), 0.0);
        if let Some(f) = self.flexion_deg {
            let (lo, hi) = self.setup.flexion_range_deg;
            let m = c.flexion_margin_deg;
            on(FaultCause::FlexionRange, f < lo - m || f > hi + m, f);
        }
        on(
            FaultCause::TrackerStale,
            self.tracker.stale(t_us),
            over_ms(&self.tracker),
        );
        let occ = self
            .occluded_since
            .iter()
            .flatten()
            .map(|s| t_us.saturating_sub(*s))
            .max()
            .unwrap_or(0);
        on(
            FaultCause::TrackerOcclusion,
            occ as f64 >= c.occlusion_ms * 1000.0,
            occ as f64 * 1e-3,
        );
        on(
            FaultCause::TrackerInvalid,
            self.tracker_pose.iter().any(|w| w.frozen()),
            0.0,
        );
        on(FaultCause::DriveStale, self.drive.stale(t_us), over_ms(&self.drive));
        if let Some(d) = self.drive_fb {
            let x = d.position_mm as f64;
            let limit_bit = d.statusword & statusword::INTERNAL_LIMIT != 0;
            on(
                FaultCause::TravelLimit,
                x < c.travel_min_mm || x > c.travel_max_mm || limit_bit,
                x,
            );
            let v = d.velocity_mm_s as f64;
            on(FaultCause::VelocityLimit, v.abs() > c.velocity_max_mm_s, v);
            on(
                FaultCause::DriveFault,
                d.statusword & statusword::FAULT != 0,
                d.statusword as f64,
            );
        }
        if let Some(last) = self.last_step_us
            && !input.vivo_finished
        {
            let late = t_us.saturating_sub(last);
            on(
                FaultCause::StepSync,
                late > self.setup.step_deadline_us,
                late as f64 * 1e-3,
            );
        }
        let running = input.run_state == RunState::Running;
        if running && input.setpoint_n >= c.slack_check_above_n && self.quad_n < c.quad_min_n {
            let since = *self.slack_since.get_or_insert(t_us);
            on(FaultCause::QuadSlack, t_us - since >= ms(c.slack_time_ms), self.quad_n);
        } else {
            self.slack_since = None;
        }
        let err = input.setpoint_n - self.quad_n;
        if running && err.abs() > c.tracking_error_max_n {
            let since = *self.track_since.get_or_insert(t_us);
            on(
                FaultCause::TrackingError,
                t_us - since >= ms(c.tracking_error_time_ms),
                err,
            );
        } else {
            self.track_since = None;
        }
        if running {
            self.max_abs_error = self.max_abs_error.max(err.abs());
        }
        // Drift of the single quadriceps cell, by analytic redundancy.
        let dt_s = self
            .last_levels_us
            .map_or(0.0, |l| t_us.saturating_sub(l) as f64 * 1e-6);
        self.last_levels_us = Some(t_us);
        let loaded = matches!(input.run_state, RunState::Running | RunState::Manual)
            && input.setpoint_n >= c.slack_check_above_n;
        match (self.force_estimate, self.drive_fb) {
            (Some(est), Some(d))
                if c.drift_check
                    && loaded
                    && d.statusword & statusword::OPERATION_ENABLED != 0
                    && d.statusword & statusword::INTERNAL_LIMIT == 0
                    && !self.drive.stale(t_us) =>
            {
                let raw = self.quad_n - est.force_n(d.torque_nm as f64, d.velocity_mm_s as f64, self.drive_accel);
                let tripped = self
                    .drift
                    .update(t_us, dt_s, raw, c.drift_filter_hz, c.drift_max_n, ms(c.drift_time_ms));
                if tripped {
                    // Only a tare after the trip counts.
                    self.drift_latched = true;
                    self.tared_at_us = None;
                    self.zero_ok_since_us = None;
                }
                on(FaultCause::QuadDrift, tripped, self.drift.residual_n().unwrap_or(0.0));
            }
            _ => self.drift.reset(),
        }
        // A slack or broken strap persists, once latched, until the strap
        // carries a load again (re-clamped, its slack taken up).
        if self.slack_latched && self.state.latched() {
            on(FaultCause::QuadSlack, self.quad_n < c.quad_min_n, self.quad_n);
        }
        // Once tripped, the drift persists (the drive is off, nothing to
        // compare with) until the cell has been tared with the strap
        // unloaded and then reads a steady zero: a zero that still wanders
        // leaves the band again.
        if self.drift_latched && self.state.latched() {
            let steady = self.tared_at_us.is_some() && self.quad_n.abs() <= c.tare_steady_n;
            if steady {
                let since = *self.zero_ok_since_us.get_or_insert(t_us);
                if t_us.saturating_sub(since) >= ms(c.tare_steady_ms) {
                    self.drift_latched = false;
                }
            } else {
                self.zero_ok_since_us = None;
            }
            on(FaultCause::QuadDrift, self.drift_latched, self.quad_n);
        }
        (set, value)
    }

    /// Evaluate every limit and watchdog at tick time `t_us`; returns what
    /// the loop must do.
    pub fn tick(&mut self, t_us: u64, input: TickInput) -> Action {
        let (levels, level_value) = self.levels(t_us, &input);
        let events = std::mem::take(&mut self.events);
        let value = if events != 0 { self.event_value } else { level_value };
        // One-shot causes stay present until they have not recurred for
        // `safety.event_clear_ms`.
        let clear_us = ms(self.cfg.event_clear_ms);
        let mut held = 0u32;
        for &c in FaultCause::ALL {
            let i = c as usize;
            if events & c.bit() != 0 {
                self.event_at_us[i] = t_us + 1;
            }
            let at = self.event_at_us[i];
            if at != 0 && (t_us + 1).saturating_sub(at) < clear_us {
                held |= c.bit();
            }
        }
        self.active = levels | events | held;
        let mut action = Action::None;

        // Faults: a new one latches; a disable-class one escalates a hold.
        let run_live = input.run_state.actuator_enabled();
        let faultable = match self.state {
            SupervisorState::Armed | SupervisorState::Running => true,
            SupervisorState::Holding => true,
            SupervisorState::Idle => run_live,
            SupervisorState::Faulted | SupervisorState::Estopped => false,
        };
        if faultable && self.active != 0 {
            let disable = FaultCause::in_set(self.active).find(|c| c.reaction() == Reaction::Disable);
            let pick = disable.or_else(|| FaultCause::first_in(self.active));
            if let Some(cause) = pick {
                let reaction = cause.reaction();
                let escalate = self.state == SupervisorState::Holding && reaction == Reaction::Disable;
                if self.state != SupervisorState::Holding || escalate {
                    self.latch(t_us, cause, reaction, value);
                    action = match reaction {
                        Reaction::Disable => Action::Disable,
                        _ => Action::RampDown,
                    };
                }
            }
        }

        // A disabled drive: safe once its feedback says so.
        if matches!(self.state, SupervisorState::Faulted | SupervisorState::Estopped)
            && self.safe_at.is_none()
            && self
                .drive_fb
                .is_some_and(|d| d.statusword & statusword::OPERATION_ENABLED == 0)
            && !self.drive.stale(t_us)
        {
            self.mark_safe(t_us, self.disabled_by());
        }

        // The hold: safe once the force is near the hold force; faulted
        // once the setpoint has sat at the hold for the hold time.
        if self.state == SupervisorState::Holding {
            if self.safe_at.is_none() && self.quad_n <= self.cfg.hold_n + self.cfg.safe_margin_n {
                self.mark_safe(t_us, SAFE_BY_HOLD);
            }
            if input.setpoint_n <= self.cfg.hold_n + 1e-9 {
                let since = *self.at_hold_since.get_or_insert(t_us);
                if t_us - since >= (self.cfg.hold_s * 1e6) as u64 {
                    self.push(
                        t_us,
                        SupervisorState::Faulted,
                        "hold_complete",
                        Reaction::Disable,
                        self.quad_n,
                    );
                    action = Action::Disable;
                }
            }
            if !input.run_state.actuator_enabled() {
                // The run ended the hold itself (stop, backend error).
                self.push(t_us, SupervisorState::Faulted, "run_ended", Reaction::Disable, 0.0);
            }
        }

        // The run's own progress, while nothing is latched.
        if !self.state.latched() && !self.was_reset {
            let to = match input.run_state {
                RunState::Preload => SupervisorState::Armed,
                RunState::Running | RunState::Unloading | RunState::Manual | RunState::Stopping => {
                    SupervisorState::Running
                }
                RunState::Holding | RunState::Faulted | RunState::Error => SupervisorState::Faulted,
                RunState::Estopped => SupervisorState::Estopped,
                RunState::Done | RunState::Stopped => SupervisorState::Idle,
            };
            if to != self.state {
                let cause = match (self.state, to, input.run_state) {
                    (_, _, RunState::Stopping) => "stopping",
                    (_, SupervisorState::Armed, _) => "run_started",
                    (SupervisorState::Armed, SupervisorState::Running, _) => "vivo_started",
                    (SupervisorState::Idle, SupervisorState::Running, _) => "run_started",
                    (_, SupervisorState::Idle, RunState::Stopped) => "stopped",
                    (_, SupervisorState::Estopped, _) => "estop",
                    _ => "run_ended",
                };
                self.push(t_us, to, cause, Reaction::None, 0.0);
            }
        }
        self.refresh_status();
        action
    }

    fn latch(&mut self, t_us: u64, cause: FaultCause, reaction: Reaction, value: f64) {
        let to = match reaction {
            Reaction::Disable => SupervisorState::Faulted,
            _ => SupervisorState::Holding,
        };
        let to = if cause == FaultCause::EStop {
            SupervisorState::Estopped
        } else {
            to
        };
        self.push(t_us, to, cause.name(), reaction, value);
        // A strap that went slack, or whose load vanished at once (a break:
        // the rate limit sees it first), is not trusted until it pulls again.
        self.slack_latched |= cause == FaultCause::QuadSlack || (cause == FaultCause::QuadRate && self.rate_fall);
        self.cause = Some(cause);
        self.reaction = reaction;
        self.detected_at = Some(t_us);
        self.safe_at = None;
        self.at_hold_since = None;
        self.status.faults += 1;
        if self.log_len < FAULT_LOG {
            self.log[self.log_len] = Some(FaultLogEntry {
                cause,
                detected_at_us: t_us,
                reaction,
                safe_at_us: None,
                // Until confirmed: a lost drive link leaves the drive to
                // its own guarding.
                safe_by: (cause == FaultCause::DriveStale).then_some(SAFE_BY_UNCONFIRMED_LINK),
                value,
            });
            self.log_len += 1;
        }
    }

    /// The e-stop: latch at once.
    pub fn estop(&mut self, t_us: u64) {
        if self.state != SupervisorState::Estopped {
            self.latch(t_us, FaultCause::EStop, Reaction::Disable, 0.0);
            self.refresh_status();
        }
    }

    /// An explicit reset: back to idle if every cause has cleared; else the
    /// cause that persists.
    pub fn reset(&mut self, t_us: u64) -> Result<(), FaultCause> {
        if !self.state.latched() {
            return Ok(());
        }
        let persisting = self.active & !FaultCause::EStop.bit();
        if self.state == SupervisorState::Holding {
            // Still ramping: the reaction has not finished.
            let c = self.cause.unwrap_or(FaultCause::EStop);
            self.refuse(t_us, c);
            return Err(c);
        }
        if let Some(c) = FaultCause::first_in(persisting) {
            self.refuse(t_us, c);
            return Err(c);
        }
        self.push(t_us, SupervisorState::Idle, "reset", Reaction::None, 0.0);
        self.slack_latched = false;
        self.tared_at_us = None;
        self.cause = None;
        self.reaction = Reaction::None;
        self.status.resets += 1;
        self.was_reset = true;
        self.refresh_status();
        Ok(())
    }

    /// The quadriceps cell was tared (the drive disabled): after a drift
    /// fault, the cause clears once the cell then reads a steady zero.
    pub fn on_tare(&mut self, t_us: u64) {
        self.tared_at_us = Some(t_us);
        self.zero_ok_since_us = None;
        // The tare's step is no rate of force change.
        self.quad_last = None;
        let state = self.state;
        self.push(t_us, state, "quad_tare", Reaction::None, self.quad_n);
        self.refresh_status();
    }

    fn refuse(&mut self, t_us: u64, c: FaultCause) {
        let state = self.state;
        self.push(t_us, state, "reset_refused", Reaction::None, c as u8 as f64);
        self.status.resets_refused += 1;
        self.status.last_refusal = Some(c);
        self.refresh_status();
    }

    fn refresh_status(&mut self) {
        self.status.state = self.state;
        self.status.cause = self.cause;
        self.status.reaction = self.reaction;
        self.status.active = self.active;
        self.status.detected_at_us = self.detected_at;
        self.status.safe_at_us = self.safe_at;
    }

    /// Causes present at the last tick.
    pub fn active(&self) -> u32 {
        self.active
    }

    /// The status snapshot.
    pub fn status(&self) -> SupervisorStatus {
        self.status
    }

    /// The quadriceps cell minus the tension from the drive's torque,
    /// filtered (N), while the drift check runs.
    pub fn drift_residual_n(&self) -> Option<f64> {
        self.drift.residual_n()
    }

    /// The faults of the run so far.
    pub fn log(&self) -> impl Iterator<Item = FaultLogEntry> + '_ {
        self.log[..self.log_len].iter().flatten().copied()
    }
}

//! The tuning experiment from start to end on one [`Session`]: enable,
//! ramp to the preload under a conservative PI (the configured `ff1`
//! feed-forward of the ramp rate included), arm the force band once the
//! force is near the preload, settle, run the relay or the ultimate-gain
//! procedure, return to the conservative PI, optionally take the
//! step-response report with the tuned gains, ramp down and disable. Any
//! error on the way aborts: zero command and the actuator disabled at once.

use super::TuneError;
use super::growth::GrowthWatch;
use super::relay::{self, RelayReport};
use super::session::Session;
use super::step::{self, StepReport};
use super::ultimate::{self, UltimateReport};
use crate::backend::RigBackend;
use crate::config::tune::{Method, TuneSettings};
use crate::control::pid::{Pid, PidParams};
use crate::rt::clock::TickClock;
use serde::Serialize;

/// What the experiment measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentReport {
    /// Ultimate gain ((mm/s)/N).
    pub ku: f64,
    /// Ultimate period (s).
    pub tu_s: f64,
    /// Cycles the estimate came from.
    pub cycles_used: u32,
    /// The relay's report (relay method).
    pub relay: Option<RelayReport>,
    /// The gain steps (ultimate method).
    pub ultimate: Option<UltimateReport>,
    /// The step-response report, if one was asked for.
    pub step_response: Option<StepReport>,
    /// Command that held the preload before the experiment (mm/s).
    pub hold_command_mm_s: f64,
    /// Lowest and highest force while the band was armed (N).
    pub band_seen_n: (f64, f64),
    /// Highest force of the whole session (N).
    pub max_force_seen_n: f64,
    /// Rig time of the session (s).
    pub rig_time_s: f64,
}

/// The conservative controller of ramps and holds.
struct Hold {
    pid: Pid,
    params: PidParams,
    watch: GrowthWatch,
    ratio: f64,
}

impl Hold {
    fn tick(&mut self, sess: &mut Session, sp: f64, rate: f64) -> Result<f64, TuneError> {
        let f = sess.sense()?;
        if let Some(amps) = self.watch.push(sp - f) {
            return Err(TuneError::OscillationGrowing {
                phase: sess.phase,
                amplitudes_n: amps,
                ratio: self.ratio,
            });
        }
        let out = self.pid.update(&self.params, sp, rate, f, sess.dt, true).out;
        sess.actuate(out)
    }

    /// Ramp the setpoint from `from` to `to` at `rate` N/s.
    fn ramp(&mut self, sess: &mut Session, from: f64, to: f64, rate: f64, timeout_s: f64) -> Result<(), TuneError> {
        let step = rate * sess.dt;
        let mut sp = from;
        let max_ticks = ((to - from).abs() / rate / sess.dt + timeout_s / sess.dt).ceil() as u64;
        for _ in 0..max_ticks {
            let d = to - sp;
            let r = if d.abs() <= step {
                sp = to;
                0.0
            } else {
                sp += step.copysign(d);
                rate.copysign(d)
            };
            self.tick(sess, sp, r)?;
            if sp == to {
                return Ok(());
            }
        }
        Err(TuneError::Timeout {
            phase: sess.phase,
            timeout_s,
        })
    }

    /// Hold `sp` for `seconds`; returns the mean command over the second half.
    fn hold(&mut self, sess: &mut Session, sp: f64, seconds: f64) -> Result<f64, TuneError> {
        let n = (seconds / sess.dt).ceil().max(2.0) as u64;
        let (mut sum, mut count) = (0.0, 0u64);
        for k in 0..n {
            let u = self.tick(sess, sp, 0.0)?;
            if k >= n / 2 {
                sum += u;
                count += 1;
            }
        }
        Ok(sum / count as f64)
    }

    /// Hold `sp` until the force is within `tol` of it.
    fn reach(&mut self, sess: &mut Session, sp: f64, tol: f64, timeout_s: f64) -> Result<(), TuneError> {
        let n = (timeout_s / sess.dt).ceil() as u64;
        for _ in 0..n {
            self.tick(sess, sp, 0.0)?;
            if (sess.force_n - sp).abs() <= tol {
                return Ok(());
            }
        }
        Err(TuneError::Timeout {
            phase: sess.phase,
            timeout_s,
        })
    }
}

/// The conservative PI of ramps and holds: `tune.ramp_kp`, `tune.ramp_ki`,
/// no D, with `base`'s feed-forward and limits.
pub fn hold_params(s: &TuneSettings, base: &PidParams) -> PidParams {
    PidParams {
        kp: s.ramp_kp,
        ki: s.ramp_ki,
        kd: 0.0,
        ..*base
    }
}

/// Run the experiment on `backend`, ticking on `clock` every `period_us`.
/// `base` gives the feed-forward and limits of the loop; with
/// `step_pid = Some(f)`, `f(ku, tu)` gives the tuned PID whose step
/// response is reported.
pub fn run(
    backend: &mut dyn RigBackend,
    clock: TickClock,
    period_us: u32,
    s: &TuneSettings,
    base: &PidParams,
    step_pid: Option<&(dyn Fn(f64, f64) -> PidParams + Sync)>,
) -> Result<ExperimentReport, TuneError> {
    let mut sess = Session::new(backend, clock, period_us, s.max_force_n, base.out_max_mm_s);
    match run_on(&mut sess, s, base, step_pid) {
        Ok(r) => {
            sess.finish()?;
            Ok(r)
        }
        Err(e) => {
            sess.abort();
            Err(e)
        }
    }
}

fn run_on(
    sess: &mut Session,
    s: &TuneSettings,
    base: &PidParams,
    step_pid: Option<&(dyn Fn(f64, f64) -> PidParams + Sync)>,
) -> Result<ExperimentReport, TuneError> {
    let mut hold = Hold {
        pid: Pid::default(),
        params: hold_params(s, base),
        watch: GrowthWatch::new(s.hysteresis_n, s.growth_floor_n, s.growth_ratio, s.growth_cycles),
        ratio: s.growth_ratio,
    };
    sess.enable()?;
    sess.phase = "ramp to preload";
    hold.ramp(sess, 0.0, s.preload_n, s.ramp_n_per_s, s.timeout_s)?;
    hold.reach(sess, s.preload_n, 0.5 * s.band_n, s.timeout_s)?;
    sess.set_band(Some(s.band()));
    sess.phase = "settle at preload";
    let bias = hold.hold(sess, s.preload_n, s.settle_s)?;
    let saved = hold.pid;

    let (ku, tu_s, cycles_used, relay, ultimate) = match s.method {
        Method::Relay => {
            let r = relay::run(sess, s, bias)?;
            (r.ku, r.tu_s, r.cycles_used, Some(r), None)
        }
        Method::Ultimate => {
            let r = ultimate::run(sess, s, bias)?;
            (r.ku, r.tu_s, r.cycles_used, None, Some(r))
        }
    };
    if !(ku.is_finite() && ku > 0.0) {
        return Err(TuneError::BadEstimate {
            what: "ultimate gain Ku",
            value: ku,
        });
    }
    if !(tu_s.is_finite() && tu_s > 2.0 * sess.dt) {
        return Err(TuneError::BadEstimate {
            what: "ultimate period Tu (s)",
            value: tu_s,
        });
    }

    // Back to the conservative PI, as it was before the experiment.
    sess.phase = "return to preload";
    hold.pid = saved;
    hold.watch.reset();
    hold.hold(sess, s.preload_n, 0.5 * s.settle_s)?;
    let band_seen = sess.band_seen.unwrap_or((s.preload_n, s.preload_n));

    let mut step_response = None;
    let mut sp = s.preload_n;
    if let Some(f) = step_pid {
        let tuned = f(ku, tu_s);
        step_response = Some(step::run(sess, s, &tuned)?);
        sp = s.preload_n + s.step_n;
        hold.pid = saved;
        hold.watch.reset();
    }

    sess.phase = "unload";
    sess.set_band(None);
    hold.ramp(sess, sp, s.unload_to_n, s.ramp_n_per_s, s.timeout_s)?;
    Ok(ExperimentReport {
        ku,
        tu_s,
        cycles_used,
        relay,
        ultimate,
        step_response,
        hold_command_mm_s: bias,
        band_seen_n: band_seen,
        max_force_seen_n: sess.max_seen_n,
        rig_time_s: sess.t_s(),
    })
}

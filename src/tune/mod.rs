//! Automatic tuning of the quadriceps force loop, as the lab did it by hand:
//! an experiment on the rig finds the ultimate gain Ku and period Tu, a
//! Ziegler–Nichols rule turns them into PID gains, and a tuning file keeps
//! them with the conditions they were found under.
//!
//! The experiment runs on whichever backend the config selects, through
//! the [`RigBackend`] trait and a [`TickClock`] (lockstep on the simulated
//! rig, paced on the rig), with the knee held at a chosen flexion and the
//! force kept in a band around a chosen preload, on the loop's real
//! structure: the output is the actuator carriage velocity, the input the
//! force error, the plant (strap chain behind the drive's velocity loop) an
//! integrator with delay and lag.
//!
//! - [`crate::config::tune`]: the `[tune]` config section (read here);
//! - [`session`]: the guarded tick-by-tick session (faults, band, maximum
//!   force, abort = actuator disabled);
//! - [`growth`]: the growing-oscillation watch;
//! - [`experiment`]: ramp, settle, procedure, step report, unload;
//! - [`relay`]: the relay-feedback experiment (Åström–Hägglund);
//! - [`ultimate`]: the classic ultimate-gain procedure;
//! - [`rules`]: the Ziegler–Nichols table and variants;
//! - [`step`]: the step-response report;
//! - [`mod@file`]: the tuning file and how a config's gains are resolved;
//! - [`plant`]: analytic test plants as backends.
//!
//! [`run_tuning`] is the entry point of `kneerig tune` (and of an HTTP
//! endpoint).

pub mod estop;
pub mod experiment;
pub mod file;
pub mod growth;
pub mod plant;
pub mod relay;
pub mod rules;
pub mod session;
pub mod step;
pub mod ultimate;

use crate::backend::sim::SimBackend;
use crate::backend::{BackendError, RigBackend};
use crate::config::tune::{Method, TuneSettings};
use crate::config::{BackendKind, ClockMode, ConfigError, LoadedConfig};
use crate::control::pid::PidParams;
use crate::rt::RtRequest;
use crate::rt::clock::TickClock;
use file::{Conditions, FileGains, Provenance, TuningFile, UltimatePoint};
use firmware_protocol::FaultSource;
use relay::RelayReport;
use rules::Rule;
use serde::Serialize;
use sim_backend::{VivoProgram, VivoProgramKind};
use std::path::{Path, PathBuf};
use step::StepReport;
use ultimate::UltimateReport;

/// Why a tuning did not produce gains. Every abort disabled the actuator.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The force left the band.
    #[error("force {force_n:.1} N left the band {lo:.1}–{hi:.1} N at t = {t_s:.3} s ({phase}); actuator disabled")]
    ForceOutOfBand {
        /// The force (N).
        force_n: f64,
        /// Lower edge (N).
        lo: f64,
        /// Upper edge (N).
        hi: f64,
        /// Rig time (s).
        t_s: f64,
        /// Phase of the experiment.
        phase: &'static str,
    },
    /// The force exceeded the maximum.
    #[error("force {force_n:.1} N above tune.max_force_n = {max_n} N at t = {t_s:.3} s ({phase}); actuator disabled")]
    ForceAboveMax {
        /// The force (N).
        force_n: f64,
        /// The maximum (N).
        max_n: f64,
        /// Rig time (s).
        t_s: f64,
        /// The session's phase when it happened (`start`, `ramp to preload`,
        /// `settle at preload`, `relay`, `ultimate`, `step response`, …).
        phase: &'static str,
    },
    /// An oscillation grew instead of settling.
    #[error(
        "oscillation growing during {phase}: amplitudes {amplitudes_n:.1?} N, each more than {ratio}× the cycle before; actuator disabled"
    )]
    OscillationGrowing {
        /// The session's phase when it happened (`start`, `ramp to preload`,
        /// `settle at preload`, `relay`, `ultimate`, `step response`, …).
        phase: &'static str,
        /// The growing amplitudes (N).
        amplitudes_n: Vec<f64>,
        /// The growth limit per cycle.
        ratio: f64,
    },
    /// A device reported a fault.
    #[error("device fault from the {device:?} (code {code:#06x}) at t = {t_s:.3} s ({phase}); actuator disabled")]
    DeviceFault {
        /// Reporting device.
        device: FaultSource,
        /// Its error code.
        code: u16,
        /// Rig time (s).
        t_s: f64,
        /// The session's phase when it happened (`start`, `ramp to preload`,
        /// `settle at preload`, `relay`, `ultimate`, `step response`, …).
        phase: &'static str,
    },
    /// The paced loop stalled.
    #[error("the tuning loop stalled for {missed} periods at t = {t_s:.3} s ({phase}); actuator disabled")]
    Stalled {
        /// Periods missed in one go.
        missed: u64,
        /// Rig time (s).
        t_s: f64,
        /// The session's phase when it happened (`start`, `ramp to preload`,
        /// `settle at preload`, `relay`, `ultimate`, `step response`, …).
        phase: &'static str,
    },
    /// The backend failed.
    #[error("backend failed: {0}; actuator disabled")]
    Backend(#[from] BackendError),
    /// A phase took too long.
    #[error("{phase} did not finish within tune.timeout_s = {timeout_s} s; actuator disabled")]
    Timeout {
        /// The session's phase when it happened (`start`, `ramp to preload`,
        /// `settle at preload`, `relay`, `ultimate`, `step response`, …).
        phase: &'static str,
        /// The limit (s).
        timeout_s: f64,
    },
    /// The relay cycles disagreed.
    #[error(
        "relay cycles inconsistent: period spread {period_spread:.3}, amplitude spread {amplitude_spread:.3} (limit tune.max_spread = {limit})"
    )]
    Inconsistent {
        /// Relative spread of the periods.
        period_spread: f64,
        /// Relative spread of the amplitudes.
        amplitude_spread: f64,
        /// The limit.
        limit: f64,
    },
    /// The ultimate-gain procedure never reached sustained oscillation.
    #[error("no sustained oscillation up to kp = {kp} after {steps} gain steps (tune.ultimate_max_steps)")]
    NoOscillation {
        /// Last gain tried.
        kp: f64,
        /// Steps run.
        steps: u32,
    },
    /// An estimate that cannot be used.
    #[error("unusable estimate: {what} = {value}")]
    BadEstimate {
        /// Which estimate (`ku`, `tu_s`, …).
        what: &'static str,
        /// Not finite, or not positive.
        value: f64,
    },
    /// A setting or request value out of range.
    #[error("{key} = {value}: {reason}")]
    Invalid {
        /// Key, e.g. `tune.preload_n` or `--preload`.
        key: String,
        /// As written.
        value: String,
        /// What a valid value looks like.
        reason: String,
    },
    /// Bad config or tuning file.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The simulated rig rejected its parameters.
    #[error("{file}: {source}")]
    SimParams {
        /// The config file whose `[sim]` table was read.
        file: PathBuf,
        /// Names the `sim.*` key and its value.
        source: sim_backend::ParamError,
    },
    /// The tuning file could not be written.
    #[error("cannot write tuning file {path}: {source}")]
    Write {
        /// `--out`.
        path: PathBuf,
        /// From creating or writing the file.
        source: std::io::Error,
    },
}

/// What to tune, beyond the config's `[tune]` section.
#[derive(Debug, Clone, Default)]
pub struct TuneRequest {
    /// Held flexion (deg), overriding `tune.flexion_deg`.
    pub flexion_deg: Option<f64>,
    /// Preload (N), overriding `tune.preload_n`.
    pub preload_n: Option<f64>,
    /// Method, overriding `tune.method`.
    pub method: Option<Method>,
    /// Rule, overriding `tune.rule`.
    pub rule: Option<Rule>,
    /// Clock; by default lockstep where the backend allows it, else paced.
    pub clock: Option<ClockMode>,
    /// Noise seed of a simulated rig, overriding `rig.seed`.
    pub seed: Option<u64>,
    /// Take the step-response report (simulated rig only).
    pub step_report: bool,
    /// The daemon's e-stop latch: once set, the experiment aborts at its
    /// next tick with the actuator disabled ([`estop::EStopWatch`]); none
    /// on the command line (Ctrl-C ends the process there).
    pub estop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// The outcome of a tuning (the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct TuningResult {
    /// Ultimate gain ((mm/s)/N).
    pub ku: f64,
    /// Ultimate period (s).
    pub tu_s: f64,
    /// Proportional gain ((mm/s)/N).
    pub kp: f64,
    /// Integral gain ((mm/s)/(N·s)).
    pub ki: f64,
    /// Derivative gain ((mm/s)/(N/s)).
    pub kd: f64,
    /// Derivative filter corner (Hz).
    pub d_filter_hz: f64,
    /// The Ziegler–Nichols variant applied ([`rules::Rule::name`]).
    pub rule: &'static str,
    /// `relay` or `ultimate`.
    pub method: &'static str,
    /// Cycles the estimate came from.
    pub cycles_used: u32,
    /// `sim` or `hardware`.
    pub backend: &'static str,
    /// `paced` or `lockstep`.
    pub clock: &'static str,
    /// Held flexion (deg).
    pub flexion_deg: f64,
    /// The force the experiment oscillates around (N).
    pub preload_n: f64,
    /// Leaving it aborts the tuning, actuator disabled (N).
    pub band_n: [f64; 2],
    /// Lowest and highest force while the band was armed (N).
    pub force_range_n: [f64; 2],
    /// Highest force of the whole experiment (N).
    pub max_force_seen_n: f64,
    /// Rig time of the experiment (s).
    pub rig_time_s: f64,
    /// The relay's report.
    pub relay: Option<RelayReport>,
    /// The ultimate-gain procedure's steps.
    pub ultimate: Option<UltimateReport>,
    /// The step response of the tuned PID on the simulated rig.
    pub step_response: Option<StepReport>,
    /// The tuning file's content.
    #[serde(skip)]
    pub file: TuningFile,
    /// The PID the tuning yields (config's feed-forward and limits kept).
    #[serde(skip)]
    pub pid: PidParams,
}

impl TuningResult {
    /// Write the tuning file.
    pub fn write(&self, path: &Path) -> Result<(), TuneError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| TuneError::Write {
                path: path.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(path, self.file.to_toml()).map_err(|source| TuneError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

fn invalid(key: &str, value: impl std::fmt::Display, reason: &str) -> TuneError {
    TuneError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// The config's `[tune]` with the request's overrides, checked.
pub fn settings_for(cfg: &LoadedConfig, req: &TuneRequest) -> Result<TuneSettings, TuneError> {
    let mut s = cfg.config.tune.clone();
    if let Some(f) = req.flexion_deg {
        s.flexion_deg = f;
    }
    if let Some(p) = req.preload_n {
        s.preload_n = p;
    }
    if let Some(m) = req.method {
        s.method = m;
    }
    if let Some(r) = req.rule {
        s.rule = r;
    }
    s.validate()
        .map_err(|(k, v, why)| invalid(&format!("tune.{k}"), v, why))?;
    Ok(s)
}

/// The VIVO program of the experiment: flexion held, 200 N compression,
/// no end.
pub fn hold_program(flexion_deg: f64) -> VivoProgram {
    VivoProgram {
        motion: VivoProgramKind::Hold { flexion_deg },
        start_delay_s: 0.0,
        ..VivoProgram::hold(flexion_deg, 0.05, 0)
    }
}

/// The tuned PID for `ku`, `tu_s` by rule `rule`, keeping `base`'s
/// feed-forward and limits.
pub fn tuned_pid(rule: Rule, ku: f64, tu_s: f64, base: &PidParams, d_filter_ratio: f64, period_us: u32) -> PidParams {
    let g = rule.gains(ku, tu_s);
    g.apply(base, g.d_filter_hz(d_filter_ratio, period_us, base.d_filter_hz))
}

/// Tune per `cfg` and `req`: build the config's backend with the knee held
/// at the flexion, run the experiment, apply the rule, and return the gains
/// with the tuning file's content (not yet written; see
/// [`TuningResult::write`]). Blocks until the experiment ends: seconds of
/// wall time on the lockstep clock, its rig time on the paced clock (where
/// it runs on a thread of its own with the config's real-time requests);
/// an async caller should use `spawn_blocking`. The backend is shut down
/// (actuator disabled) on every path out.
pub fn run_tuning(cfg: &LoadedConfig, req: &TuneRequest) -> Result<TuningResult, TuneError> {
    let s = settings_for(cfg, req)?;
    let c = &cfg.config;
    let seed = req.seed.unwrap_or(c.rig.seed);
    let mut backend: Box<dyn RigBackend> = match c.rig.backend {
        BackendKind::Sim => Box::new(
            SimBackend::new(c.sim.clone(), hold_program(s.flexion_deg), seed).map_err(|source| {
                TuneError::SimParams {
                    file: cfg.path.clone(),
                    source,
                }
            })?,
        ),
        // On the rig the operator holds the VIVO at the tuning flexion.
        BackendKind::Hardware => Box::new(
            crate::hardware::backend::HardwareBackend::connect(&c.hardware, c.loop_.period_us).map_err(|e| {
                TuneError::Backend(BackendError::Link {
                    device: "hardware",
                    reason: e.to_string(),
                })
            })?,
        ),
    };
    if let Some(latch) = &req.estop {
        backend = Box::new(estop::EStopWatch::new(backend, latch.clone()));
    }
    let info = backend.info();
    let clock_mode = req.clock.unwrap_or(if info.lockstep {
        ClockMode::Lockstep
    } else {
        ClockMode::Paced
    });
    if clock_mode == ClockMode::Lockstep && !info.lockstep {
        return Err(invalid(
            "--clock",
            "lockstep",
            "this backend runs on the paced clock only",
        ));
    }
    let period_us = c.loop_.period_us;
    let clock = match clock_mode {
        ClockMode::Lockstep => TickClock::lockstep(period_us),
        ClockMode::Paced => TickClock::paced(period_us),
    };
    let base = c.control.pid;
    let rule = s.rule;
    let ratio = s.d_filter_ratio;
    let tuned = move |ku: f64, tu: f64| tuned_pid(rule, ku, tu, &base, ratio, period_us);
    // The step response is taken on the simulated rig only.
    let step: Option<&(dyn Fn(f64, f64) -> PidParams + Sync)> = (req.step_report && c.rig.backend == BackendKind::Sim)
        .then_some(&tuned as &(dyn Fn(f64, f64) -> PidParams + Sync));
    let r = if clock_mode == ClockMode::Paced {
        // On the wall clock the experiment gets a thread of its own with the
        // loop's real-time requests, as the control loop does.
        let rt_req = RtRequest {
            priority: c.loop_.priority,
            cpu: c.loop_.cpu,
            lock_memory: c.loop_.lock_memory,
        };
        let (b, s, base) = (backend.as_mut(), &s, &base);
        std::thread::scope(|scope| {
            std::thread::Builder::new()
                .name("tune-loop".into())
                .spawn_scoped(scope, move || {
                    let (rt, _rt_guard) = crate::rt::apply_with_guard(&rt_req);
                    if rt.any_refused() {
                        tracing::warn!(?rt, "real-time requests of the tuning thread were refused");
                    }
                    experiment::run(b, clock, period_us, s, base, step)
                })
                .map_err(|source| TuneError::Write {
                    path: PathBuf::from("<tuning thread>"),
                    source,
                })?
                .join()
                .unwrap_or(Err(TuneError::BadEstimate {
                    what: "tuning thread panicked",
                    value: f64::NAN,
                }))
        })
    } else {
        experiment::run(backend.as_mut(), clock, period_us, &s, &base, step)
    };
    let _ = backend.shutdown();
    let r = r?;
    let g = rule.gains(r.ku, r.tu_s);
    let pid = tuned(r.ku, r.tu_s);
    let file = TuningFile {
        rule,
        method: s.method,
        gains: FileGains {
            kp: pid.kp,
            ki: pid.ki,
            kd: pid.kd,
            d_filter_hz: pid.d_filter_hz,
            ti_s: g.ti_s,
            td_s: g.td_s,
        },
        ultimate: UltimatePoint {
            ku: r.ku,
            tu_s: r.tu_s,
            cycles_used: r.cycles_used,
            period_spread: r.relay.as_ref().map(|x| x.period_spread),
            amplitude_spread: r.relay.as_ref().map(|x| x.amplitude_spread),
        },
        experiment: Conditions {
            flexion_deg: s.flexion_deg,
            preload_n: s.preload_n,
            band_n: s.band_n,
            max_force_n: s.max_force_n,
            relay_amplitude_mm_s: s.relay_amplitude_mm_s,
            hysteresis_n: s.hysteresis_n,
            force_range_n: [r.band_seen_n.0, r.band_seen_n.1],
            ff1: base.ff1,
            period_us,
        },
        provenance: Provenance {
            date: chrono::Utc::now().format("%Y-%m-%dT%H:%M:%SZ").to_string(),
            backend: info.name.to_string(),
            clock: clock_mode.name().to_string(),
            config: cfg.path.display().to_string(),
            seed: (c.rig.backend == BackendKind::Sim).then_some(seed),
            software: concat!("kneerig ", env!("CARGO_PKG_VERSION")).to_string(),
            git_revision: crate::recording::recorder::GIT_REVISION.to_string(),
        },
        step_response: r.step_response,
    };
    let (lo, hi) = s.band();
    Ok(TuningResult {
        ku: r.ku,
        tu_s: r.tu_s,
        kp: pid.kp,
        ki: pid.ki,
        kd: pid.kd,
        d_filter_hz: pid.d_filter_hz,
        rule: rule.name(),
        method: s.method.name(),
        cycles_used: r.cycles_used,
        backend: info.name,
        clock: clock_mode.name(),
        flexion_deg: s.flexion_deg,
        preload_n: s.preload_n,
        band_n: [lo, hi],
        force_range_n: [r.band_seen_n.0, r.band_seen_n.1],
        max_force_seen_n: r.max_force_seen_n,
        rig_time_s: r.rig_time_s,
        relay: r.relay,
        ultimate: r.ultimate,
        step_response: r.step_response,
        file,
        pid,
    })
}

//! The daemon: wires a config into a backend, the loop thread, the
//! recorder and (on the paced clock) the HTTP server, runs until the run
//! ends or a signal stops it, and reports a summary. SIGINT and SIGTERM
//! stop the loop, which disables the actuator first; then the server shuts
//! down gracefully and the recording is finished.

use crate::backend::RigBackend;
use crate::backend::sim::SimBackend;
use crate::config::{BackendKind, ClockMode, ConfigError, ControlMode, LoadedConfig};
use crate::control::phase::PhaseTracker;
use crate::control::runner::{self, LoopIo, LoopReport, LoopSetup};
use crate::control::sequencer::Sequencer;
use crate::http::{self, ApiState};
use crate::profile::LoadedProfile;
use crate::recorder::{self, RecordSink, Recorder, RecorderError, RecordingSummary, RunMetadata};
use crate::rt::RtRequest;
use crate::status::{LoopStatus, StaticStatus};
use serde::Serialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// Bad config or profile.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The recorder failed.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
    /// The simulated rig rejected its parameters.
    #[error("{file}: {source}")]
    SimParams {
        /// The config file.
        file: PathBuf,
        /// Which parameter.
        source: sim_backend::ParamError,
    },
    /// The run cannot be done as asked.
    #[error("{0}")]
    Unsupported(String),
    /// The hardware could not be brought up.
    #[error("{file}: hardware bring-up failed")]
    Hardware {
        /// The config file.
        file: PathBuf,
        /// What failed.
        source: crate::hardware::HardwareError,
    },
    /// An I/O failure (listener, signals, threads).
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: std::io::Error,
    },
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> DaemonError {
    let what = what.into();
    move |source| DaemonError::Io { what, source }
}

/// Overrides from the command line.
#[derive(Debug, Clone, Default)]
pub struct RunOverrides {
    /// Clock.
    pub clock: Option<ClockMode>,
    /// HTTP address.
    pub http: Option<SocketAddr>,
    /// Recording folder.
    pub data_dir: Option<PathBuf>,
    /// Noise seed.
    pub seed: Option<u64>,
}

/// The summary of a run (the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Final run state.
    pub state: &'static str,
    /// Backend.
    pub backend: &'static str,
    /// Clock.
    pub clock: &'static str,
    /// Quadriceps force tracking RMSE over the phase-locked part (N).
    pub quad_rmse_n: f64,
    /// Largest absolute tracking error there (N).
    pub quad_max_abs_error_n: f64,
    /// Samples the tracking figures cover.
    pub tracking_samples: u64,
    /// Rig time run (s).
    pub rig_time_s: f64,
    /// Wall time the loop ran (s).
    pub wall_time_s: f64,
    /// Rig time over wall time.
    pub realtime_factor: f64,
    /// Loop ticks.
    pub ticks: u64,
    /// Overruns.
    pub overruns: u64,
    /// VIVO steps received.
    pub vivo_steps: u64,
    /// VIVO steps missing.
    pub vivo_missing_steps: u64,
    /// Late VIVO steps.
    pub vivo_late_steps: u64,
    /// Messages in the recording.
    pub recording_messages: u64,
    /// Records dropped on the way to the recorder.
    pub recording_dropped: u64,
    /// The recording.
    pub recording: Option<PathBuf>,
    /// The backend error that ended the run, if any.
    pub error: Option<String>,
    /// Link statistics at the end (hardware backend).
    pub link: Option<crate::backend::LinkStats>,
}

/// A backend per the config.
pub fn make_backend(
    cfg: &LoadedConfig,
    profile: &LoadedProfile,
    seed: u64,
) -> Result<Box<dyn RigBackend>, DaemonError> {
    match cfg.config.rig.backend {
        BackendKind::Sim => {
            let b = SimBackend::new(cfg.config.sim.clone(), profile.profile.vivo, seed).map_err(|source| {
                DaemonError::SimParams {
                    file: cfg.path.clone(),
                    source,
                }
            })?;
            Ok(Box::new(b))
        }
        BackendKind::Hardware => {
            let b =
                crate::hardware::backend::HardwareBackend::connect(&cfg.config.hardware, cfg.config.loop_.period_us)
                    .map_err(|source| DaemonError::Hardware {
                        file: cfg.path.clone(),
                        source,
                    })?;
            Ok(Box::new(b))
        }
    }
}

/// The git revision the binary was built from.
pub const GIT_REVISION: &str = env!("KNEERIG_GIT_REVISION");

fn metadata(cfg: &LoadedConfig, profile: &LoadedProfile, run_id: &str, clock: ClockMode, seed: u64) -> RunMetadata {
    let c = &cfg.config;
    let mut m = RunMetadata::default();
    let mut put = |k: &str, v: String| {
        m.fields.insert(k.to_string(), v);
    };
    put("run_id", run_id.to_string());
    put("started_at", chrono::Utc::now().to_rfc3339());
    put("software", concat!("kneerig ", env!("CARGO_PKG_VERSION")).to_string());
    put("git_revision", GIT_REVISION.to_string());
    put("backend", c.rig.backend.name().to_string());
    put("clock", clock.name().to_string());
    put("mode", c.control.mode.name().to_string());
    put("seed", seed.to_string());
    put("period_us", c.loop_.period_us.to_string());
    put("config_path", cfg.path.display().to_string());
    put("profile_path", profile.path.display().to_string());
    put("profile", profile.profile.name.clone());
    put("pid", serde_json::to_string(&c.control.pid).unwrap_or_default());
    put("gains_source", "config".to_string());
    m.attachments.push((
        "config.toml".into(),
        "application/toml".into(),
        cfg.text.clone().into_bytes(),
    ));
    m.attachments.push((
        "profile.toml".into(),
        "application/toml".into(),
        profile.text.clone().into_bytes(),
    ));
    m
}

fn recording_path(dir: &Path, run_id: &str) -> PathBuf {
    let mut p = dir.join(format!("{run_id}.mcap"));
    let mut n = 2;
    while p.exists() {
        p = dir.join(format!("{run_id}-{n}.mcap"));
        n += 1;
    }
    p
}

/// Run the daemon per `cfg` until the run ends or a signal stops it.
pub fn run(cfg: LoadedConfig, overrides: RunOverrides) -> Result<RunSummary, DaemonError> {
    let c = cfg.config.clone();
    let clock = overrides.clock.unwrap_or(c.loop_.clock);
    let seed = overrides.seed.unwrap_or(c.rig.seed);
    let profile = LoadedProfile::load(&cfg.profile_path())?;
    let quad = profile.profile.quad.clone();
    if c.control.mode == ControlMode::Profile && quad.is_none() {
        return Err(DaemonError::Unsupported(format!(
            "{}: control.mode = \"profile\" but profile {} has no [quad] section",
            cfg.path.display(),
            profile.path.display()
        )));
    }
    if clock == ClockMode::Lockstep && (c.control.mode == ControlMode::Manual || profile.profile.vivo.cycles == 0) {
        return Err(DaemonError::Unsupported(format!(
            "{}: the lockstep clock runs a profile to its end; it needs control.mode = \"profile\" and a VIVO program with cycles > 0",
            cfg.path.display()
        )));
    }
    if clock == ClockMode::Lockstep && c.rig.backend == BackendKind::Hardware && !c.hardware.lockstep {
        return Err(DaemonError::Unsupported(format!(
            "{}: the hardware backend runs on the paced clock only (its rig runs on the wall clock; hardware.lockstep = true is for the rig emulator)",
            cfg.path.display()
        )));
    }
    // The hardware backend waits for the emulator's answers only on the
    // lockstep clock.
    let mut backend_cfg = cfg.clone();
    backend_cfg.config.hardware.lockstep &= clock == ClockMode::Lockstep;
    let backend = make_backend(&backend_cfg, &profile, seed)?;
    let info = backend.info();
    if clock == ClockMode::Lockstep && !info.lockstep {
        return Err(DaemonError::Unsupported(format!(
            "the {} backend runs on the paced clock only",
            info.name
        )));
    }

    let data_dir = overrides.data_dir.clone().unwrap_or(c.recording.data_dir.clone());
    let run_id = format!(
        "{}-{}",
        profile.profile.name,
        chrono::Utc::now().format("%Y%m%dT%H%M%SZ")
    );
    let path = recording_path(&data_dir, &run_id);
    let mut meta = metadata(&cfg, &profile, &run_id, clock, seed);
    if let Some(log) = backend.startup_log() {
        meta.fields.insert("hardware_bringup".into(), log);
    }
    let (sink, recorder) = recorder::start(
        &path,
        meta,
        c.recording.queue_capacity,
        c.recording.zstd_level,
        clock == ClockMode::Lockstep,
    )?;
    tracing::info!(path = %path.display(), "recording");

    let vivo = &profile.profile.vivo;
    let setup = LoopSetup {
        period_us: c.loop_.period_us,
        clock,
        rt: RtRequest {
            priority: c.loop_.priority,
            cpu: c.loop_.cpu,
            lock_memory: c.loop_.lock_memory,
        },
        status_every: c.loop_.status_every_ticks,
        pid: c.control.pid,
        sequencer: Sequencer::new(c.control.mode, quad, c.control.ramp_n_per_s, c.control.unload_to_n),
        phase: PhaseTracker::new(
            vivo.frequency_hz,
            vivo.steps_per_cycle,
            vivo.cycles,
            c.loop_.late_step_factor,
        ),
        max_ticks: None,
        stay_after_done: clock == ClockMode::Paced,
    };
    let static_status = Arc::new(StaticStatus {
        backend: info.name,
        mode: c.control.mode.name(),
        clock: clock.name(),
        period_us: c.loop_.period_us,
        recording_path: Some(path.clone()),
        profile: profile.profile.name.clone(),
        config_path: cfg.path.clone(),
        rt: Arc::new(OnceLock::new()),
    });
    let http_addr = overrides.http.unwrap_or(c.http.addr);
    let limits = (c.limits.quad_min_n, c.limits.quad_max_n);
    run_with(
        backend,
        setup,
        sink,
        recorder,
        static_status,
        clock,
        http_addr,
        c.control.mode,
        limits,
    )
}

#[allow(clippy::too_many_arguments)]
fn run_with(
    backend: Box<dyn RigBackend>,
    setup: LoopSetup,
    sink: RecordSink,
    recorder: Recorder,
    info: Arc<StaticStatus>,
    clock: ClockMode,
    http_addr: SocketAddr,
    mode: ControlMode,
    limits: (f64, f64),
) -> Result<RunSummary, DaemonError> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(io_err("installing signal handlers"))?;
    }
    let initial = LoopStatus {
        state: setup.sequencer.state(),
        ..LoopStatus::default()
    };
    let (status_in, status_out) = triple_buffer::triple_buffer(&initial);
    let (cmd_tx, cmd_rx) = crossbeam_channel::bounded(64);
    let io = LoopIo {
        sink,
        status: status_in,
        commands: cmd_rx,
        stop: stop.clone(),
        rt_report: info.rt.clone(),
        latency_log: None,
    };
    let backend_name = info.backend;
    let counters = recorder.counters.clone();
    let joined: Result<LoopReport, DaemonError> = match clock {
        ClockMode::Lockstep => {
            let h = runner::spawn(backend, setup, io, || {}).map_err(io_err("starting the loop thread"))?;
            join_loop(h)
        }
        ClockMode::Paced => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .map_err(io_err("starting the async runtime"))?;
            let (done_tx, done_rx) = tokio::sync::oneshot::channel::<()>();
            let listener = rt
                .block_on(tokio::net::TcpListener::bind(http_addr))
                .map_err(io_err(format!("binding the HTTP API to {http_addr}")))?;
            let local = listener.local_addr().map_err(io_err("reading the listener address"))?;
            tracing::info!(addr = %local, "http api listening");
            let h = runner::spawn(backend, setup, io, move || {
                let _ = done_tx.send(());
            })
            .map_err(io_err("starting the loop thread"))?;
            let state = ApiState::new(status_out, info.clone(), cmd_tx, mode, limits, Some(counters.clone()));
            let served = rt.block_on(http::serve(listener, state, async move {
                let _ = done_rx.await;
            }));
            let report = join_loop(h);
            if let Err(e) = served {
                tracing::error!(error = %e, "http server failed");
            }
            report
        }
    };
    // The recording is finished whatever happened to the loop.
    let finished = recorder.finish();
    let report = joined?;
    let summary: RecordingSummary = finished?;
    if let Some(e) = &report.error {
        tracing::error!(error = %e, "run ended by a backend error");
    }
    tracing::info!(path = %summary.path.display(), messages = summary.messages, "recording finished");
    let rig_time_s = report.rig_time_us as f64 * 1e-6;
    Ok(RunSummary {
        state: report.state.name(),
        backend: backend_name,
        clock: clock.name(),
        quad_rmse_n: report.tracking.rmse_n(),
        quad_max_abs_error_n: report.tracking.max_abs_error_n,
        tracking_samples: report.tracking.samples,
        rig_time_s,
        wall_time_s: report.wall_s,
        realtime_factor: if report.wall_s > 0.0 {
            rig_time_s / report.wall_s
        } else {
            0.0
        },
        ticks: report.ticks,
        overruns: report.overruns,
        vivo_steps: report.steps.0,
        vivo_missing_steps: report.steps.1,
        vivo_late_steps: report.steps.2,
        recording_messages: summary.messages,
        recording_dropped: report.records.1,
        recording: Some(summary.path),
        error: report.error.map(|e| e.to_string()),
        link: report.link,
    })
}

fn join_loop(h: std::thread::JoinHandle<LoopReport>) -> Result<LoopReport, DaemonError> {
    h.join()
        .map_err(|_| DaemonError::Unsupported("the control loop thread panicked".into()))
}

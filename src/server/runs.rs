//! The run manager of a paced daemon: at most one run at a time (backend,
//! loop thread, recorder), started from the configured set of profiles,
//! stopped on request, e-stopped, and reaped into a history of recent runs
//! with their files once its loop has ended.

use crate::config::LoadedConfig;
use crate::profile::LoadedProfile;
use crate::recording::recorder::{Recorder, RecorderCounters};
use crate::run::runner::{self, LoopCommand, LoopIo, LoopReport};
use crate::run::status::{LoopStatus, StaticStatus};
use crate::run::{self, DaemonError, RunOverrides, RunSummary};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// Recent runs kept in the history.
const HISTORY: usize = 50;

/// What is known of a run.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// Run id.
    pub id: String,
    /// Profile name.
    pub profile: String,
    /// Recording file.
    pub recording: Option<String>,
    /// Wall-clock start (RFC 3339).
    pub started_at: String,
    /// Run state when last looked at.
    pub state: String,
    /// The summary, once the run has ended.
    pub summary: Option<RunSummary>,
}

/// Why a run cannot start or stop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A run is already active.
    #[error("run {0} is active; stop it first")]
    Busy(String),
    /// The e-stop is latched.
    #[error("the e-stop is latched; POST /api/v1/estop/reset first")]
    EStopLatched,
    /// No such profile in the configured set.
    #[error("no profile named {name:?}; configured: {available:?}")]
    UnknownProfile {
        /// The name asked for.
        name: String,
        /// The names on offer.
        available: Vec<String>,
    },
    /// No run is active.
    #[error("no run is active")]
    NoRun,
    /// The last run ended on a fault that has not been reset.
    #[error("the last run ended faulted ({0}); POST /api/v1/faults/reset first")]
    FaultLatched(String),
    /// A reset was refused: the fault's cause persists.
    #[error("reset refused: {cause} persists (active: {active:?})")]
    FaultPersists {
        /// The cause that persists.
        cause: &'static str,
        /// Every cause present.
        active: Vec<&'static str>,
    },
    /// A tare needs the drive disabled.
    #[error("tare refused: the drive is enabled (the strap is under load); tare after a fault or a stop")]
    DriveEnabled,
    /// Fault injection needs the simulated rig.
    #[error("fault injection needs the simulated rig (this run's backend is {0})")]
    NotSim(&'static str),
    /// The simulated rig's fault table is full.
    #[error("the simulated rig holds {max} faults already (its table's size); start a new run to inject more")]
    FaultTableFull {
        /// The table's size.
        max: usize,
    },
    /// The loop's command queue is full (it has not read the last ones).
    #[error("the loop has not taken the last commands yet (its queue is full); try again")]
    CommandsFull,
    /// The run could not be built.
    #[error(transparent)]
    Daemon(#[from] DaemonError),
}

/// The view of a run the API reads: its status snapshot and facts.
pub struct RunView {
    /// Latest status.
    pub status: Mutex<triple_buffer::Output<LoopStatus>>,
    /// Facts fixed at start.
    pub info: Arc<StaticStatus>,
    /// Recorder counters.
    pub counters: Arc<RecorderCounters>,
    /// Command channel to the loop.
    pub commands: crossbeam_channel::Sender<LoopCommand>,
    /// Faults the simulated rig holds or has been sent (the config's and
    /// those injected since), against its table of
    /// [`sim_backend::faults::MAX_FAULTS`].
    pub faults_held: std::sync::atomic::AtomicUsize,
}

impl RunView {
    /// The latest snapshot.
    pub fn snapshot(&self) -> LoopStatus {
        *self.status.lock().unwrap_or_else(|e| e.into_inner()).read()
    }
}

struct Active {
    info: RunInfo,
    view: Arc<RunView>,
    handle: JoinHandle<LoopReport>,
    recorder: Recorder,
    ended: Arc<AtomicBool>,
}

#[derive(Default)]
struct Inner {
    active: Option<Active>,
    last: Option<Arc<RunView>>,
    history: Vec<RunInfo>,
}

/// The run manager.
pub struct RunManager {
    cfg: LoadedConfig,
    overrides: RunOverrides,
    profiles: Vec<LoadedProfile>,
    stop: Arc<AtomicBool>,
    /// The e-stop latch; every run's loop watches it and e-stops at its
    /// next tick once it is set. Only [`RunManager::estop_reset`] clears it.
    estop: Arc<AtomicBool>,
    /// The active run's id, kept apart from `inner` so that an e-stop
    /// never waits on a run being started or reaped (held only to copy).
    current_id: Mutex<Option<String>>,
    tuning: AtomicBool,
    /// The cause of the last run's unreset fault.
    fault: Mutex<Option<String>>,
    inner: Mutex<Inner>,
}

/// Holds the rig for a tuning experiment; released on drop.
pub struct TuningGuard<'a>(&'a AtomicBool);

impl Drop for TuningGuard<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

impl RunManager {
    /// A manager over the profiles `cfg` offers; `stop` is the signal flag
    /// every run's loop watches.
    pub fn new(cfg: LoadedConfig, overrides: RunOverrides, stop: Arc<AtomicBool>) -> Result<Self, DaemonError> {
        let profiles = run::load_profiles(&cfg)?;
        Ok(RunManager {
            cfg,
            overrides,
            profiles,
            stop,
            estop: Arc::new(AtomicBool::new(false)),
            current_id: Mutex::new(None),
            tuning: AtomicBool::new(false),
            fault: Mutex::new(None),
            inner: Mutex::default(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The config the daemon runs.
    pub fn config(&self) -> &LoadedConfig {
        &self.cfg
    }

    /// Names of the profiles on offer.
    pub fn profile_names(&self) -> Vec<String> {
        self.profiles.iter().map(|p| p.profile.name.clone()).collect()
    }

    /// The e-stop latch itself, for work that drives the rig outside a run
    /// (a tuning experiment aborts once it is set).
    pub fn estop_latch(&self) -> Arc<AtomicBool> {
        self.estop.clone()
    }

    /// Whether the e-stop is latched.
    pub fn estop_latched(&self) -> bool {
        self.estop.load(Ordering::SeqCst)
    }

    /// Start a run of `profile` (the configured default when `None`).
    pub fn start(&self, profile: Option<&str>) -> Result<RunInfo, RunError> {
        self.reap();
        let mut inner = self.lock();
        if let Some(a) = &inner.active {
            return Err(RunError::Busy(a.info.id.clone()));
        }
        if self.estop_latched() {
            return Err(RunError::EStopLatched);
        }
        if self.tuning.load(Ordering::SeqCst) {
            return Err(RunError::Busy("tuning".into()));
        }
        if let Some(f) = self.fault_latched() {
            return Err(RunError::FaultLatched(f));
        }
        let lp = match profile {
            None => &self.profiles[0],
            Some(name) => {
                self.profiles
                    .iter()
                    .find(|p| p.profile.name == name)
                    .ok_or_else(|| RunError::UnknownProfile {
                        name: name.to_string(),
                        available: self.profile_names(),
                    })?
            }
        };
        let mut p = run::prepare(&self.cfg, lp, &self.overrides)?;
        // A faulted run stays up, drive disabled, so a reset can see its
        // cause clear.
        p.setup.stay_after_fault = true;
        let first = p.setup.sequencer.state();
        let faults_held = p.backend.injected_faults().len();
        let (mut io, status_out, cmd_tx) = LoopIo::new(p.sink, self.stop.clone(), p.info.rt.clone(), first, 64);
        // An e-stop that lands while this run is being prepared is seen by
        // its first tick.
        io.estop = self.estop.clone();
        if let Some(s) = p.shadow.take() {
            io.shadow = s.feed;
            let tx = cmd_tx.clone();
            let flags = crate::shadow::ReactionFlags {
                stop: Box::new(move || {
                    let _ = tx.try_send(LoopCommand::Stop);
                }),
                estop: self.estop.clone(),
            };
            // Detached: it ends once the loop's end of its queue is gone,
            // and the recorder waits for it.
            crate::shadow::thread::start(s.pending, flags).map_err(|source| DaemonError::Io {
                what: "starting the shadow thread".into(),
                source,
            })?;
        }
        let ended = Arc::new(AtomicBool::new(false));
        let e = ended.clone();
        let handle =
            runner::spawn(p.backend, p.setup, io, move || e.store(true, Ordering::SeqCst)).map_err(|source| {
                DaemonError::Io {
                    what: "starting the loop thread".into(),
                    source,
                }
            })?;
        let view = Arc::new(RunView {
            status: Mutex::new(status_out),
            info: p.info.clone(),
            counters: p.recorder.counters.clone(),
            commands: cmd_tx,
            faults_held: faults_held.into(),
        });
        let info = RunInfo {
            id: p.run_id,
            profile: lp.profile.name.clone(),
            recording: p.info.recording_path.as_ref().map(|x| x.display().to_string()),
            started_at: chrono::Utc::now().to_rfc3339(),
            state: first.name().to_string(),
            summary: None,
        };
        tracing::info!(run = %info.id, profile = %info.profile, "run started");
        inner.last = Some(view.clone());
        *self.current_id.lock().unwrap_or_else(|e| e.into_inner()) = Some(info.id.clone());
        inner.active = Some(Active {
            info: info.clone(),
            view,
            handle,
            recorder: p.recorder,
            ended,
        });
        Ok(info)
    }

    /// Take the rig for a tuning experiment: refused while a run is active,
    /// while another tuning runs, or while the e-stop is latched.
    pub fn begin_tuning(&self) -> Result<TuningGuard<'_>, RunError> {
        self.reap();
        let inner = self.lock();
        if let Some(a) = &inner.active {
            return Err(RunError::Busy(a.info.id.clone()));
        }
        if self.estop_latched() {
            return Err(RunError::EStopLatched);
        }
        if self.tuning.swap(true, Ordering::SeqCst) {
            return Err(RunError::Busy("tuning".into()));
        }
        Ok(TuningGuard(&self.tuning))
    }

    /// The command-line overrides the daemon runs with.
    pub fn overrides(&self) -> &RunOverrides {
        &self.overrides
    }

    /// Ask the active run to stop (actuator off at the next tick).
    pub fn stop_current(&self) -> Result<String, RunError> {
        let inner = self.lock();
        let a = inner.active.as_ref().ok_or(RunError::NoRun)?;
        let _ = a.view.commands.try_send(LoopCommand::Stop);
        Ok(a.info.id.clone())
    }

    /// Latch the e-stop; the active run's loop (if any) e-stops at its next
    /// tick, actuator off. Never blocks on the run manager's state, never
    /// fails and never ends the process: it is one atomic store, so it is
    /// idempotent and answers in every state (no run, starting, running,
    /// ending, faulted, latched, between runs). Returns the id of the run
    /// active when it was set.
    pub fn estop(&self) -> Option<String> {
        let was = self.estop.swap(true, Ordering::SeqCst);
        let run = self.current_id.lock().unwrap_or_else(|e| e.into_inner()).clone();
        if !was {
            tracing::warn!(run = ?run, "E-STOP");
        }
        run
    }

    /// Clear the e-stop latch; refused while a run is still active.
    pub fn estop_reset(&self) -> Result<(), RunError> {
        self.reap();
        let inner = self.lock();
        if let Some(a) = &inner.active {
            return Err(RunError::Busy(a.info.id.clone()));
        }
        self.estop.store(false, Ordering::SeqCst);
        tracing::info!("e-stop reset");
        Ok(())
    }

    /// The cause of the last run's unreset fault, if it ended faulted.
    pub fn fault_latched(&self) -> Option<String> {
        self.fault.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Reset a latched fault: refused while a cause persists (or the force
    /// is still ramping down); the faulted run then ends, and nothing
    /// restarts by itself. Returns whether there was anything to reset.
    pub fn faults_reset(&self) -> Result<bool, RunError> {
        use crate::safety::{FaultCause, SupervisorState};
        self.reap();
        let inner = self.lock();
        if let Some(a) = &inner.active {
            let st = a.view.snapshot().supervisor;
            if st.state.latched() {
                let active: Vec<&'static str> = FaultCause::in_set(st.active).map(|c| c.name()).collect();
                if st.state == SupervisorState::Holding {
                    return Err(RunError::FaultPersists {
                        cause: st.cause.map_or("the ramp-down", |c| c.name()),
                        active,
                    });
                }
                if let Some(c) = FaultCause::first_in(st.active & !FaultCause::EStop.bit()) {
                    return Err(RunError::FaultPersists {
                        cause: c.name(),
                        active,
                    });
                }
                let _ = a.view.commands.try_send(LoopCommand::ResetFaults);
                tracing::info!(run = %a.info.id, "fault reset");
                *self.fault.lock().unwrap_or_else(|e| e.into_inner()) = None;
                return Ok(true);
            }
        }
        let had = self.fault.lock().unwrap_or_else(|e| e.into_inner()).take().is_some();
        if had {
            tracing::info!("fault reset");
        }
        Ok(had)
    }

    /// Tare the quadriceps cell of the active run's rig (the drive must be
    /// disabled: after a fault, before its reset). Unload the strap first:
    /// a tare under load hides that load.
    pub fn quad_tare(&self) -> Result<String, RunError> {
        let inner = self.lock();
        let a = inner.active.as_ref().ok_or(RunError::NoRun)?;
        if a.view.snapshot().enabled {
            return Err(RunError::DriveEnabled);
        }
        let _ = a.view.commands.try_send(LoopCommand::TareQuad);
        tracing::warn!(run = %a.info.id, "quadriceps cell tare requested");
        Ok(a.info.id.clone())
    }

    /// Inject a fault into the active run's simulated rig.
    pub fn inject(&self, spec: sim_backend::FaultSpec) -> Result<String, RunError> {
        let inner = self.lock();
        let a = inner.active.as_ref().ok_or(RunError::NoRun)?;
        if a.view.info.backend != "sim" {
            return Err(RunError::NotSim(a.view.info.backend));
        }
        let max = sim_backend::faults::MAX_FAULTS;
        if a.view.faults_held.load(Ordering::SeqCst) >= max {
            return Err(RunError::FaultTableFull { max });
        }
        if a.view.commands.try_send(LoopCommand::Inject(spec)).is_err() {
            return Err(RunError::CommandsFull);
        }
        a.view.faults_held.fetch_add(1, Ordering::SeqCst);
        tracing::warn!(run = %a.info.id, kind = spec.kind.name(), at_s = spec.at_s, "fault injected");
        Ok(a.info.id.clone())
    }

    /// If the active run's loop has ended, finish its recording and move it
    /// to the history; returns its summary.
    pub fn reap(&self) -> Option<Result<RunSummary, DaemonError>> {
        let mut inner = self.lock();
        if !inner.active.as_ref().is_some_and(|a| a.ended.load(Ordering::SeqCst)) {
            return None;
        }
        let a = inner.active.take()?;
        *self.current_id.lock().unwrap_or_else(|e| e.into_inner()) = None;
        let joined = a.handle.join();
        let rec = a.recorder.finish();
        let result = match joined {
            Ok(report) => run::summarize(&report, rec, &a.view.info),
            Err(_) => Err(DaemonError::Unsupported("the control loop thread panicked".into())),
        };
        let mut info = a.info;
        if let Ok(s) = &result {
            if s.supervisor_state == "faulted" {
                let cause = s.faults.last().and_then(|f| f.cause).unwrap_or("fault");
                *self.fault.lock().unwrap_or_else(|e| e.into_inner()) = Some(cause.to_string());
            }
            info.state = s.state.to_string();
            info.summary = Some(s.clone());
        }
        inner.history.insert(0, info);
        inner.history.truncate(HISTORY);
        Some(result)
    }

    /// Whether a run is active.
    pub fn active(&self) -> bool {
        self.lock().active.is_some()
    }

    /// The view of the active run, or of the last one.
    pub fn view(&self) -> Option<Arc<RunView>> {
        self.lock().last.clone()
    }

    /// The active run (with its current state) and the recent ones.
    pub fn runs(&self) -> (Option<RunInfo>, Vec<RunInfo>) {
        let inner = self.lock();
        let current = inner.active.as_ref().map(|a| {
            let mut i = a.info.clone();
            i.state = a.view.snapshot().state.name().to_string();
            i
        });
        (current, inner.history.clone())
    }
}

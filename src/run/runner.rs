//! The real-time control loop: its own OS thread (never a tokio task),
//! optionally SCHED_FIFO, pinned and memory-locked, ticking on the paced or
//! the lockstep clock. Each tick it syncs the backend, takes the API's
//! commands, runs the sequencer and the PID, writes the actuator command,
//! queues records and publishes status. The body allocates nothing, takes
//! no lock, and never writes to the log (the recorder does that).

use crate::backend::{BackendError, RigBackend, RigEvent};
use crate::control::phase::{PhaseTracker, StepEvent};
use crate::control::pid::{Pid, PidParams};
use crate::control::sequencer::{RunState, Sequencer};
use crate::control::stats::TrackingStats;
use crate::control::torque::LoopOutput;
use crate::recording::record::{ClockSyncRecord, ControlRecord, EventKind, EventRecord, Record, TimingRecord};
use crate::recording::recorder::RecordSink;
use crate::rt::clock::ClockMode;
use crate::rt::clock::{TickClock, monotonic_ns};
use crate::rt::histogram::LatencyHistogram;
use crate::rt::{self, RtReport, RtRequest};
use crate::run::status::LoopStatus;
use crate::safety::{Action, FaultLogEntry, Supervisor, SupervisorState, TickInput};
use firmware_protocol::{ActuatorCommand, statusword};
use sim_backend::FaultSpec;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Instant;

/// Ticks the loop waits at the end of a run for the drive to confirm it is
/// disabled.
const END_CONFIRM_TICKS: u32 = 200;

/// Setpoints below this (N) leave the force loop without feedback: the
/// pull-only strap goes slack and the cell reads only its noise and
/// offset, which the integrator would follow, walking the carriage away
/// until the travel limit (the `travel_limit` at −140 mm of a fuzzing pass
/// that held `quad_force_n = 0`). Below it the loop holds the carriage
/// (zero command, PID reset) and closes again once the setpoint is back.
pub const SLACK_FLOOR_N: f64 = 2.0;

/// A command from the API to the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopCommand {
    /// New manual setpoint (N), already range-checked.
    SetSetpoint(f64),
    /// Stop the run: unload under control, then actuator off (a second
    /// stop: off now).
    Stop,
    /// E-stop: actuator off now, the run ends e-stopped.
    EStop,
    /// Reset a latched fault (refused while its cause persists); the run
    /// then ends.
    ResetFaults,
    /// Inject a fault into a simulated rig.
    Inject(FaultSpec),
    /// Tare the quadriceps cell (refused while the drive is enabled).
    TareQuad,
}

/// A command a lockstep run gives itself at a rig time (`kneerig run
/// --reset-at`, `--tare-at`), so a test can try a reset while a cause
/// persists and again once it has cleared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptedCommand {
    /// Rig time (µs) of the first tick at or after which the loop acts on
    /// it.
    pub at_us: u64,
    /// Handled as if it came from the API at that tick.
    pub command: LoopCommand,
}

/// How a scripted command went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScriptOutcome {
    /// The loop carried it out.
    Accepted,
    /// Refused, with the reason (a persisting cause's name, or
    /// `drive_enabled` / `unsupported` for a tare).
    Refused(&'static str),
    /// A reset with nothing latched.
    NothingToDo,
}

/// A scripted command and how it went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptedResult {
    /// Rig time of the tick that acted on it (µs).
    pub t_us: u64,
    /// As scripted.
    pub command: LoopCommand,
    /// A refused command left the run as it was.
    pub outcome: ScriptOutcome,
}

/// Everything that shapes the loop.
#[derive(Debug, Clone)]
pub struct LoopSetup {
    /// Tick period (µs), `[loop] period_us`; rig time advances by it each
    /// tick on either clock.
    pub period_us: u32,
    /// Paced (wall-clock deadlines) or lockstep (as fast as it goes).
    pub clock: ClockMode,
    /// Real-time requests for the thread.
    pub rt: RtRequest,
    /// Publish status every this many ticks.
    pub status_every: u32,
    /// PID gains (velocity output).
    pub pid: PidParams,
    /// What the loop commands: a velocity (with `pid`), or a torque with
    /// its own force-domain gains (the drive's torque modes).
    pub output: LoopOutput,
    /// Starts in the profile's preload state; the loop alone advances it.
    pub sequencer: Sequencer,
    /// Fed with every VIVO step the backend announces.
    pub phase: PhaseTracker,
    /// Stop after this many ticks (benchmarks; a bound on lockstep runs).
    pub max_ticks: Option<u64>,
    /// Keep ticking after the profile is done (a paced daemon stays up).
    pub stay_after_done: bool,
    /// Evaluated every tick before the command goes out; its action
    /// overrides the PID's.
    pub supervisor: Supervisor,
    /// Keep ticking after a fault, drive disabled, until a reset or a stop
    /// (a paced daemon: the reset needs the supervisor to see the cause
    /// clear).
    pub stay_after_fault: bool,
    /// Commands given at rig times, in time order (lockstep runs). While
    /// any is still to come, a faulted run keeps ticking.
    pub script: Vec<ScriptedCommand>,
}

/// The loop's ends of its channels.
pub struct LoopIo {
    /// Records to the recorder.
    pub sink: RecordSink,
    /// Status to the API.
    pub status: triple_buffer::Input<LoopStatus>,
    /// Commands from the API.
    pub commands: crossbeam_channel::Receiver<LoopCommand>,
    /// Set by SIGINT/SIGTERM.
    pub stop: Arc<AtomicBool>,
    /// The daemon's e-stop latch: once set, the loop e-stops at its next
    /// tick (actuator off), whatever its state. A plain atomic, so the API
    /// can e-stop without a queue that could be full or a lock that could
    /// be held; [`LoopIo::new`] starts it unset and unshared.
    pub estop: Arc<AtomicBool>,
    /// Where the loop reports its real-time outcome.
    pub rt_report: Arc<OnceLock<RtReport>>,
    /// Every tick's timing, for benchmarks; preallocated, filled up to its
    /// capacity.
    pub latency_log: Option<Vec<TickTrace>>,
    /// What the rig measured, to the shadow model (disabled unless
    /// `[shadow]` is on).
    pub shadow: crate::shadow::ShadowFeed,
}

impl LoopIo {
    /// The loop's ends of fresh channels: `sink`, a status buffer starting
    /// at `initial`, a command queue of `queue` commands, no latency log;
    /// with the API's ends (status reader, command sender).
    pub fn new(
        sink: RecordSink,
        stop: Arc<AtomicBool>,
        rt_report: Arc<OnceLock<RtReport>>,
        initial: RunState,
        queue: usize,
    ) -> (
        Self,
        triple_buffer::Output<LoopStatus>,
        crossbeam_channel::Sender<LoopCommand>,
    ) {
        let initial = LoopStatus {
            state: initial,
            ..LoopStatus::default()
        };
        let (status_in, status_out) = triple_buffer::triple_buffer(&initial);
        let (cmd_tx, cmd_rx) = crossbeam_channel::bounded(queue);
        let io = LoopIo {
            sink,
            status: status_in,
            commands: cmd_rx,
            stop,
            estop: Arc::new(AtomicBool::new(false)),
            rt_report,
            latency_log: None,
            shadow: crate::shadow::ShadowFeed::disabled(),
        };
        (io, status_out, cmd_tx)
    }
}

/// One paced tick's timing, as `bench loop` logs it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TickTrace {
    /// Wake-up latency after the deadline (ns).
    pub latency_ns: u32,
    /// Time the tick's body took (ns).
    pub busy_ns: u32,
    /// Periods skipped before this tick.
    pub missed: u32,
}

/// How a loop run went.
#[derive(Debug)]
pub struct LoopReport {
    /// Final run state.
    pub state: RunState,
    /// Ticks run, skipped periods included.
    pub ticks: u64,
    /// Rig time at the end (µs).
    pub rig_time_us: u64,
    /// Wall time the loop ran (s).
    pub wall_s: f64,
    /// Tracking statistics of the phase-locked part.
    pub tracking: TrackingStats,
    /// Paced ticks whose deadline had passed when the thread woke (0 in
    /// lockstep).
    pub overruns: u64,
    /// Wake-up latency of every paced tick.
    pub latency: LatencyHistogram,
    /// VIVO steps received, missing, late.
    pub steps: (u64, u64, u64),
    /// Records queued and dropped.
    pub records: (u64, u64),
    /// The backend error that ended the run, if one did.
    pub error: Option<BackendError>,
    /// What the loop thread was granted (priority, pinning, memory lock).
    pub rt: RtReport,
    /// Tick timing log, if one was asked for.
    pub latency_log: Option<Vec<TickTrace>>,
    /// Link statistics at the end (hardware backend).
    pub link: Option<crate::backend::LinkStats>,
    /// The supervisor's final state.
    pub supervisor_state: SupervisorState,
    /// The faults the supervisor detected.
    pub faults: Vec<FaultLogEntry>,
    /// The scripted commands and how each went.
    pub script: Vec<ScriptedResult>,
    /// The faults injected into a simulated rig.
    pub injected: Vec<FaultSpec>,
}

/// Start the loop on its own thread.
pub fn spawn(
    backend: Box<dyn RigBackend>,
    setup: LoopSetup,
    io: LoopIo,
    on_exit: impl FnOnce() + Send + 'static,
) -> std::io::Result<JoinHandle<LoopReport>> {
    std::thread::Builder::new().name("control-loop".into()).spawn(move || {
        let report = run(backend, setup, io);
        on_exit();
        report
    })
}

#[derive(Debug, Clone, Copy, Default)]
struct Latest {
    quad_n: f64,
    /// Carriage velocity from the drive's feedback (mm/s).
    carriage_mm_s: f64,
    pf: [f64; 3],
    flexion_deg: f64,
    tibial_load: [f64; 6],
}

/// Run the loop on the calling thread until the run ends.
pub fn run(mut backend: Box<dyn RigBackend>, setup: LoopSetup, mut io: LoopIo) -> LoopReport {
    let (rt, _rt_guard) = rt::apply_with_guard(&setup.rt);
    // Said once, before the loop body starts (which never logs).
    if rt.any_refused() {
        tracing::warn!(
            sched_fifo = ?rt.sched_fifo,
            priority = rt.priority,
            cpu_pinning = ?rt.cpu_pinning,
            mlockall = ?rt.mlockall,
            "real-time requests of the loop thread were REFUSED; the loop runs with what it got"
        );
    } else {
        tracing::info!(sched_fifo = ?rt.sched_fifo, priority = rt.priority, cpu_pinning = ?rt.cpu_pinning, mlockall = ?rt.mlockall, "loop thread real-time setup");
    }
    let _ = io.rt_report.set(rt.clone());
    let period_us = setup.period_us;
    let dt = period_us as f64 * 1e-6;
    let paced = setup.clock == ClockMode::Paced;
    let mut clock = match setup.clock {
        ClockMode::Paced => TickClock::paced(period_us),
        ClockMode::Lockstep => TickClock::lockstep(period_us),
    };
    let mut seq = setup.sequencer;
    let mut phase = setup.phase;
    let mut sup = setup.supervisor;
    let mut last_sp = 0.0f64;
    let mut reset_done = false;
    let script = setup.script;
    let mut script_next = 0usize;
    let mut script_log = Vec::with_capacity(script.len());
    let pid_params = setup.pid;
    let mut pid = Pid::default();
    let mut tracking = TrackingStats::default();
    let mut hist = LatencyHistogram::default();
    let mut latest = Latest::default();
    let mut status = LoopStatus::default();
    let mut overruns = 0u64;
    let mut enabled = false;
    let mut error = None;
    let mut stop_seen = false;
    let mut second_stop_seen = false;
    // An API stop (or e-stop) seen: ends even a run that would stay up
    // (done or faulted on a paced daemon).
    let mut stop_asked = false;
    let mut estop_seen = false;
    // Whether the drive reports operation enabled, and ticks spent waiting
    // for it to confirm a disable at the end of a run.
    let mut drive_enabled = false;
    let mut ending_ticks = 0u32;
    // `/clock/sync`: the device clocks' estimates once a second of rig time.
    let mut next_clock_sync_us = 0u64;
    let mut cmd_seq = 0u32;
    let mut ticks = 0u64;
    let mut t_us: u64;
    let (mut win_max, mut win_sum, mut win_n, mut win_busy, mut max_busy) = (0u64, 0u64, 0u64, 0u64, 0u64);
    let sink = &mut io.sink;
    let shadow = &mut io.shadow;
    let event = |sink: &mut RecordSink, t_us, kind, state, value| {
        sink.push(Record::Event(EventRecord {
            t_us,
            kind,
            state,
            value,
            bringup: None,
        }))
    };
    event(sink, 0, EventKind::LoopStarted, seq.state(), period_us as f64);
    status.state = seq.state();
    io.status.write(status);
    let mut last_state = seq.state();
    let wall0 = Instant::now();

    loop {
        let tick = clock.wait_next();
        let busy0 = if paced { monotonic_ns() } else { 0 };
        t_us = tick.rig_time_us;
        ticks += 1;
        if paced {
            hist.record(tick.latency_ns);
            win_max = win_max.max(tick.latency_ns);
            win_sum += tick.latency_ns;
            win_n += 1;
        }
        if tick.missed > 0 {
            overruns += tick.missed;
            event(sink, t_us, EventKind::Overrun, seq.state(), tick.missed as f64);
        }

        // 1. What the devices said.
        let state_now = seq.state();
        // Device stamps → loop time (the DAQ's clock is not the loop's).
        let clocks = backend.clock_maps();
        let result = backend.sync(t_us, &mut |ev| {
            shadow.observe(&ev);
            // The message's aligned time, recorded as its log time beside
            // the device's own stamp. The drive's feedback is stamped in
            // loop time by the backend; faults are recorded as stamped.
            let aligned = match &ev {
                RigEvent::Quad(s) => clocks.daq.to_loop_us(s.t_us),
                RigEvent::Pf(s) => clocks.daq.to_loop_us(s.t_us),
                RigEvent::Step(s) => clocks.daq.to_loop_us(s.t_us),
                RigEvent::Vivo(s) => clocks.daq.to_loop_us(s.t_us),
                RigEvent::Tracker(f) => clocks.tracker.to_loop_us(f.t_us),
                RigEvent::Drive(d) => d.t_us,
                RigEvent::Fault(f) => f.t_us,
            };
            match ev {
                RigEvent::Quad(s) => {
                    sup.on_quad(t_us, &s);
                    // The PID only ever sees finite forces.
                    if s.force_n.is_finite() {
                        latest.quad_n = s.force_n as f64;
                    }
                }
                RigEvent::Pf(s) => {
                    sup.on_pf(t_us, &s);
                    latest.pf = [s.ml_n as f64, s.ap_n as f64, s.si_n as f64];
                }
                RigEvent::Vivo(s) => {
                    sup.on_vivo(t_us, &s);
                    latest.flexion_deg = s.kinematics.flexion_deg as f64;
                    latest.tibial_load = <[f32; 6]>::from(s.tibial_load).map(f64::from);
                }
                RigEvent::Step(s) => {
                    sup.on_step(t_us);
                    let step = firmware_protocol::VivoStep { t_us: aligned, ..s };
                    let kind = match phase.on_step(&step) {
                        Some(StepEvent::Started) => Some((EventKind::VivoStarted, s.cycle as f64)),
                        Some(StepEvent::Missing { count }) => {
                            sup.on_steps_missing(count);
                            Some((EventKind::StepsMissing, count as f64))
                        }
                        Some(StepEvent::OutOfOrder) => Some((EventKind::StepOutOfOrder, s.step as f64)),
                        Some(StepEvent::Finished) => Some((EventKind::VivoFinished, s.cycle as f64)),
                        Some(StepEvent::Late) | None => None,
                    };
                    sink.push(Record::Rig(ev, aligned));
                    if let Some((k, v)) = kind {
                        event(sink, t_us, k, state_now, v);
                    }
                    return;
                }
                RigEvent::Fault(f) => {
                    sup.on_device_fault(&f);
                    event(sink, t_us, EventKind::DeviceFault, state_now, f.code as f64)
                }
                RigEvent::Drive(d) => {
                    sup.on_drive(t_us, &d);
                    latest.carriage_mm_s = d.velocity_mm_s as f64;
                    drive_enabled = d.statusword & statusword::OPERATION_ENABLED != 0
                }
                RigEvent::Tracker(f) => sup.on_tracker(t_us, &f),
            }
            sink.push(Record::Rig(ev, aligned));
        });
        if let Err(e) = result {
            sup.on_backend_error();
            seq.stop(true);
            event(sink, t_us, EventKind::BackendError, seq.state(), 0.0);
            error = Some(e);
        }
        if let Some(StepEvent::Late) = phase.poll_late(t_us) {
            event(sink, t_us, EventKind::StepLate, seq.state(), 0.0);
        }

        // 2. What the API, the script and the signals asked.
        loop {
            let (cmd, scripted) = match script.get(script_next) {
                Some(c) if c.at_us <= t_us => {
                    script_next += 1;
                    (c.command, true)
                }
                _ => match io.commands.try_recv() {
                    Ok(c) => (c, false),
                    Err(_) => break,
                },
            };
            let outcome = match cmd {
                LoopCommand::SetSetpoint(f) => {
                    if seq.set_manual_target(f) {
                        event(sink, t_us, EventKind::ManualSetpoint, seq.state(), f);
                    }
                    ScriptOutcome::Accepted
                }
                LoopCommand::Stop => {
                    stop_asked = true;
                    seq.request_stop();
                    event(sink, t_us, EventKind::StopRequested, seq.state(), 0.0);
                    ScriptOutcome::Accepted
                }
                LoopCommand::EStop => {
                    seq.estop();
                    sup.estop(t_us);
                    event(sink, t_us, EventKind::EStop, seq.state(), 0.0);
                    ScriptOutcome::Accepted
                }
                LoopCommand::ResetFaults if !sup.state().latched() => ScriptOutcome::NothingToDo,
                LoopCommand::ResetFaults => match sup.reset(t_us) {
                    Ok(()) => {
                        reset_done = true;
                        ScriptOutcome::Accepted
                    }
                    Err(c) => {
                        event(sink, t_us, EventKind::ResetRefused, seq.state(), c as u8 as f64);
                        ScriptOutcome::Refused(c.name())
                    }
                },
                LoopCommand::TareQuad => {
                    if enabled || drive_enabled {
                        event(sink, t_us, EventKind::QuadTareRefused, seq.state(), 1.0);
                        ScriptOutcome::Refused("drive_enabled")
                    } else if backend.tare_quad().is_ok() {
                        sup.on_tare(t_us);
                        event(sink, t_us, EventKind::QuadTare, seq.state(), latest.quad_n);
                        ScriptOutcome::Accepted
                    } else {
                        event(sink, t_us, EventKind::QuadTareRefused, seq.state(), 2.0);
                        ScriptOutcome::Refused("unsupported")
                    }
                }
                LoopCommand::Inject(spec) => {
                    if backend.inject_fault(&spec).is_ok() {
                        event(sink, t_us, EventKind::FaultInjected, seq.state(), spec.at_s);
                        ScriptOutcome::Accepted
                    } else {
                        ScriptOutcome::Refused("fault_table_full")
                    }
                }
            };
            if scripted && script_log.len() < script_log.capacity() {
                script_log.push(ScriptedResult {
                    t_us,
                    command: cmd,
                    outcome,
                });
            }
        }
        if !estop_seen && io.estop.load(Ordering::Relaxed) {
            estop_seen = true;
            stop_asked = true;
            seq.estop();
            sup.estop(t_us);
            event(sink, t_us, EventKind::EStop, seq.state(), 1.0);
        }
        if !stop_seen && io.stop.load(Ordering::Relaxed) {
            stop_seen = true;
            seq.request_stop();
            event(sink, t_us, EventKind::StopRequested, seq.state(), 1.0);
        }
        if stop_seen && !second_stop_seen && crate::run::second_signal() {
            second_stop_seen = true;
            seq.request_stop();
            event(sink, t_us, EventKind::StopRequested, seq.state(), 2.0);
        }

        // 3. The supervisor: may the rig keep running?
        let action = sup.tick(
            t_us,
            TickInput {
                run_state: seq.state(),
                setpoint_n: last_sp,
                vivo_finished: phase.finished(),
            },
        );
        match action {
            Action::None => {}
            Action::RampDown => {
                let c = sup.config();
                seq.hold(c.ramp_down_n_per_s, c.hold_n);
            }
            Action::Disable => seq.fault(),
        }
        while let Some(r) = sup.pop_record() {
            sink.push(Record::Supervisor(r));
        }

        // 4. Setpoint, PID, actuator.
        let (sp, _) = seq.tick(&phase, t_us, dt);
        last_sp = sp.force_n;
        let state = seq.state();
        if state != last_state {
            event(sink, t_us, EventKind::StateChanged, state, 0.0);
            last_state = state;
        }
        let want = state.actuator_enabled();
        if want != enabled {
            // Disabling goes first, before anything else can fail.
            let r = if !want && state.stops_fast() {
                backend.quick_stop()
            } else {
                backend.set_enabled(want)
            };
            if let Err(e) = r {
                error.get_or_insert(e);
                seq.stop(true);
            }
            enabled = want;
        }
        let closed = enabled && sp.force_n >= SLACK_FLOOR_N;
        let (terms, velocity, torque) = match &setup.output {
            LoopOutput::Velocity => {
                let terms = pid.update(&pid_params, sp.force_n, sp.rate_n_per_s, latest.quad_n, dt, closed);
                (terms, terms.out, 0.0)
            }
            LoopOutput::Torque(t) => {
                let terms = pid.update(&t.pid, sp.force_n, sp.rate_n_per_s, latest.quad_n, dt, closed);
                let torque = if enabled {
                    t.train.torque_nm(terms.out, latest.carriage_mm_s)
                } else {
                    0.0
                };
                (terms, 0.0, torque)
            }
        };
        cmd_seq = cmd_seq.wrapping_add(1);
        let cmd = ActuatorCommand {
            seq: cmd_seq,
            t_us,
            velocity_mm_s: velocity as f32,
            torque_nm: torque as f32,
        };
        if let Err(e) = backend.command(&cmd) {
            error.get_or_insert(e);
            seq.stop(true);
        }
        // The PID's terms are zero while it is not run; the record and the
        // tracking statistics carry the true error all the same.
        let slack_hold = enabled && !closed;
        let error_n = if closed {
            terms.error_n
        } else {
            sp.force_n - latest.quad_n
        };
        if state == RunState::Running {
            tracking.add(error_n);
        }

        // 5. Records and status.
        sink.push(Record::Control(ControlRecord {
            t_us,
            tick: tick.index,
            state,
            phase: sp.phase,
            setpoint_n: sp.force_n,
            setpoint_rate_n_s: sp.rate_n_per_s,
            measured_n: latest.quad_n,
            error_n,
            command_mm_s: velocity,
            command_torque_nm: torque,
            p: terms.p,
            i: terms.i,
            d: terms.d,
            ff: terms.ff,
            saturated: terms.saturated,
            enabled,
            slack_hold,
        }));
        shadow.push(t_us, state, sp.phase);
        if tick.index.is_multiple_of(10)
            && let Some(truth) = backend.truth()
        {
            sink.push(Record::Truth(truth));
        }
        if paced {
            let busy = monotonic_ns().saturating_sub(busy0);
            win_busy = win_busy.max(busy);
            max_busy = max_busy.max(busy);
            if let Some(log) = io.latency_log.as_mut()
                && log.len() < log.capacity()
            {
                log.push(TickTrace {
                    latency_ns: tick.latency_ns.min(u32::MAX as u64) as u32,
                    busy_ns: busy.min(u32::MAX as u64) as u32,
                    missed: tick.missed.min(u32::MAX as u64) as u32,
                });
            }
            if win_n >= 1000 {
                sink.push(Record::Timing(TimingRecord {
                    t_us,
                    period_us,
                    ticks,
                    overruns,
                    max_latency_us: win_max as f64 / 1000.0,
                    mean_latency_us: win_sum as f64 / win_n as f64 / 1000.0,
                    max_busy_us: win_busy as f64 / 1000.0,
                }));
                (win_max, win_sum, win_n, win_busy) = (0, 0, 0, 0);
            }
        }
        if t_us >= next_clock_sync_us {
            next_clock_sync_us = t_us + 1_000_000;
            if let Some(l) = backend.link_stats() {
                sink.push(Record::ClockSync(ClockSyncRecord {
                    t_us,
                    daq: l.clocks.daq,
                    tracker: l.clocks.tracker,
                }));
            }
        }
        // A run ends once the drive confirms it is disabled (or after a
        // bounded wait, if it never answers), so the recording shows it.
        let ending = match state {
            RunState::Stopped | RunState::Error | RunState::Estopped => true,
            RunState::Done => !setup.stay_after_done || stop_seen || stop_asked,
            RunState::Faulted => {
                !(setup.stay_after_fault || script_next < script.len()) || stop_seen || stop_asked || reset_done
            }
            _ => false,
        };
        if ending {
            ending_ticks += 1;
        }
        let finished = (ending && (!drive_enabled || ending_ticks >= END_CONFIRM_TICKS))
            || setup.max_ticks.is_some_and(|m| ticks >= m);
        if finished || ticks.is_multiple_of(setup.status_every as u64) {
            status = LoopStatus {
                rig_time_us: t_us,
                ticks,
                state,
                setpoint_n: sp.force_n,
                measured_n: latest.quad_n,
                command_mm_s: velocity,
                command_torque_nm: torque,
                enabled,
                manual_target_n: seq.manual_target(),
                flexion_deg: latest.flexion_deg,
                vivo_step: phase.last_step().map(|s| (s.cycle, s.step, s.steps_per_cycle)),
                phase: sp.phase,
                steps: phase.steps,
                missing_steps: phase.missing,
                late_steps: phase.late,
                pf_force_n: latest.pf,
                tibial_load: latest.tibial_load,
                overruns,
                latency: hist,
                max_busy_ns: max_busy,
                tracking,
                records_pushed: sink.pushed,
                records_dropped: sink.dropped,
                link: backend.link_stats(),
                supervisor: sup.status(),
            };
            io.status.write(status);
        }
        if finished {
            break;
        }
    }

    if enabled {
        let _ = backend.set_enabled(false);
    }
    if let Err(e) = backend.shutdown() {
        error.get_or_insert(e);
    }
    let link = backend.link_stats();
    event(sink, t_us, EventKind::LoopStopped, seq.state(), ticks as f64);
    status.state = seq.state();
    status.enabled = false;
    status.records_pushed = sink.pushed;
    status.records_dropped = sink.dropped;
    status.link = link;
    status.supervisor = sup.status();
    while let Some(r) = sup.pop_record() {
        sink.push(Record::Supervisor(r));
    }
    io.status.write(status);
    LoopReport {
        state: seq.state(),
        ticks,
        rig_time_us: t_us,
        wall_s: wall0.elapsed().as_secs_f64(),
        tracking,
        overruns,
        latency: hist,
        steps: (phase.steps, phase.missing, phase.late),
        records: (sink.pushed, sink.dropped),
        error,
        rt,
        latency_log: io.latency_log.take(),
        link,
        supervisor_state: sup.state(),
        faults: sup.log().collect(),
        script: script_log,
        injected: backend.injected_faults(),
    }
}

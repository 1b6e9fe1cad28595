//! A manual setpoint of 0 N (issue 14's `travel_limit` at −140 mm under
//! fuzzing): the strap goes slack, the cell reads only its noise, and a
//! force loop that kept integrating it walked the carriage away until the
//! travel limit faulted the run (−110 mm after 100 s in a paced run). The
//! loop now holds the carriage below `SLACK_FLOOR_N`; two minutes of rig
//! time at 0 N leave it where it was, and the run unfaulted.

use kneerig::backend::sim::SimBackend;
use kneerig::backend::{BackendError, BackendInfo, RigBackend, RigEvent};
use kneerig::config::{ClockMode, ControlMode};
use kneerig::control::phase::PhaseTracker;
use kneerig::control::sequencer::{RunState, Sequencer};
use kneerig::recording::record::Record;
use kneerig::recording::recorder::RecordSink;
use kneerig::rt::RtRequest;
use kneerig::run::runner::{self, LoopIo, LoopSetup};
use kneerig::run::status::LoopStatus;
use kneerig::safety::{SafetySection, Supervisor, SupervisorSetup};
use sim_backend::{RigParams, VivoProgram};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, OnceLock};

/// The simulated rig, noting the carriage's range (mm) from its feedback.
struct Watched {
    inner: SimBackend,
    range_mm: Arc<Mutex<(f64, f64)>>,
}

impl RigBackend for Watched {
    fn info(&self) -> BackendInfo {
        self.inner.info()
    }
    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        let range = self.range_mm.clone();
        self.inner.sync(t_us, &mut |ev| {
            if let RigEvent::Drive(d) = &ev {
                let mut r = range.lock().unwrap();
                let x = d.position_mm as f64;
                *r = (r.0.min(x), r.1.max(x));
            }
            sink(ev)
        })
    }
    fn command(&mut self, cmd: &firmware_protocol::ActuatorCommand) -> Result<(), BackendError> {
        self.inner.command(cmd)
    }
    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        self.inner.set_enabled(enabled)
    }
}

#[test]
fn a_zero_newton_setpoint_holds_the_carriage() {
    let program = VivoProgram::hold(30.0, 0.05, 0);
    let range_mm = Arc::new(Mutex::new((0.0, 0.0)));
    let cfg = kneerig::config::LoadedConfig::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sim-manual.toml"),
    )
    .unwrap();
    // The daemon's gains: the tuning file's, as `kneerig run` takes them.
    let gains = kneerig::tune::file::resolve_gains(&cfg).unwrap();
    for seed in [1, 2, 3] {
        *range_mm.lock().unwrap() = (0.0, 0.0);
        let backend = Watched {
            inner: SimBackend::new(RigParams::default(), program, seed).unwrap(),
            range_mm: range_mm.clone(),
        };
        let (status_in, _status_out) = triple_buffer::triple_buffer(&LoopStatus::default());
        let (_tx, rx) = crossbeam_channel::bounded(4);
        let safety = SafetySection::default();
        let travel = (safety.travel_min_mm, safety.travel_max_mm);
        let setup = LoopSetup {
            period_us: 1000,
            clock: ClockMode::Lockstep,
            rt: RtRequest {
                priority: 0,
                cpu: None,
                lock_memory: false,
            },
            status_every: 10,
            pid: gains.pid,
            // Manual mode: the target is 0 N until the API sets one.
            sequencer: Sequencer::new(ControlMode::Manual, None, 250.0, 20.0),
            phase: PhaseTracker::new(program.frequency_hz, program.steps_per_cycle, program.cycles, 2.0),
            max_ticks: Some(120_000),
            stay_after_done: true,
            supervisor: Supervisor::new(
                safety,
                SupervisorSetup {
                    flexion_range_deg: program.flexion_range_deg(),
                    step_deadline_us: 10_000_000,
                },
            ),
            output: Default::default(),
            stay_after_fault: false,
            script: Vec::new(),
        };
        // The first records (the queue keeps what fits and drops the rest).
        let (producer, mut consumer) = rtrb::RingBuffer::new(4096);
        let io = LoopIo {
            sink: RecordSink::to_queue(producer, false),
            status: status_in,
            commands: rx,
            stop: Arc::new(AtomicBool::new(false)),
            estop: Arc::new(AtomicBool::new(false)),
            rt_report: Arc::new(OnceLock::new()),
            latency_log: None,
            shadow: kneerig::shadow::ShadowFeed::disabled(),
        };
        let report = runner::run(Box::new(backend), setup, io);
        let (lo, hi) = *range_mm.lock().unwrap();
        assert!(
            report.faults.is_empty(),
            "seed {seed}: faults {:?}, carriage {lo}–{hi} mm",
            report.faults
        );
        assert_eq!(report.state, RunState::Manual, "seed {seed}");
        // The held ticks say so and carry the true error (the cell's noise
        // against 0 N), not the PID's reset terms.
        let mut held = 0;
        while let Ok(r) = consumer.pop() {
            if let Record::Control(c) = r
                && c.enabled
            {
                assert!(
                    c.slack_hold,
                    "seed {seed}: tick {} enabled at {} N and not held",
                    c.tick, c.setpoint_n
                );
                assert_eq!(c.error_n, c.setpoint_n - c.measured_n, "seed {seed}: tick {}", c.tick);
                assert_eq!(
                    (c.p, c.i, c.command_mm_s),
                    (0.0, 0.0, 0.0),
                    "seed {seed}: tick {}",
                    c.tick
                );
                held += 1;
            }
        }
        assert!(held > 100, "seed {seed}: only {held} enabled control records");
        // Well inside the travel (±140 mm): the carriage did not wander.
        assert!(
            lo > travel.0 / 10.0 && hi < travel.1 / 10.0,
            "seed {seed}: carriage {lo}–{hi} mm"
        );
    }
}

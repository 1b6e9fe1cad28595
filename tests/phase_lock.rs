//! The phase lock through the real loop: VIVO steps that never arrive and a
//! VIVO that stalls are detected, recorded as events, counted in the loop's
//! report, and the profile holds instead of running ahead.

mod common;

use common::*;
use kneerig::backend::sim::SimBackend;
use kneerig::backend::{BackendError, BackendInfo, RigBackend, RigEvent};
use kneerig::config::{ClockMode, ControlMode};
use kneerig::control::phase::PhaseTracker;
use kneerig::control::pid::PidParams;
use kneerig::control::sequencer::{RunState, Sequencer};
use kneerig::profile::QuadProfile;
use kneerig::recording::recorder::{self, RunMetadata};
use kneerig::rt::RtRequest;
use kneerig::run::runner::{self, LoopIo, LoopSetup};
use kneerig::run::status::LoopStatus;
use kneerig::safety::{SafetySection, Supervisor, SupervisorSetup};
use sim_backend::{RigParams, VivoProgram};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// The simulated rig with a lossy, stalling VIVO link.
struct FlakyVivo {
    inner: SimBackend,
    stalled: bool,
}

impl RigBackend for FlakyVivo {
    fn info(&self) -> BackendInfo {
        self.inner.info()
    }
    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        if t_us >= 6_000_000 && !self.stalled {
            // The VIVO stops for 1.5 s, about 15 step intervals.
            self.inner.rig_mut().stall_vivo(1_500_000);
            self.stalled = true;
        }
        self.inner.sync(t_us, &mut |ev| match ev {
            // Steps 20, 21 and 22 of the first cycle are lost on the way.
            RigEvent::Step(s) if s.cycle == 0 && (20..23).contains(&s.step) => {}
            other => sink(other),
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
fn missing_and_late_steps_are_detected_and_recorded() {
    // 0.1 Hz, 100 steps per cycle: a step every 100 ms; two cycles.
    let mut program = VivoProgram::deep_knee_bend();
    program.frequency_hz = 0.1;
    program.cycles = 2;
    program.steps_per_cycle = 100;
    program.start_delay_s = 2.0;
    let backend = FlakyVivo {
        inner: SimBackend::new(RigParams::default(), program, 3).unwrap(),
        stalled: false,
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flaky.mcap");
    let (sink, rec) = recorder::start(&path, RunMetadata::default(), Default::default()).unwrap();
    let (status_in, mut status_out) = triple_buffer::triple_buffer(&LoopStatus::default());
    let (_tx, rx) = crossbeam_channel::bounded(4);
    let setup = LoopSetup {
        period_us: 1000,
        clock: ClockMode::Lockstep,
        rt: RtRequest {
            priority: 0,
            cpu: None,
            lock_memory: false,
        },
        status_every: 10,
        pid: PidParams::default(),
        sequencer: Sequencer::new(
            ControlMode::Profile,
            Some(QuadProfile::Constant { force_n: 300.0 }),
            250.0,
            20.0,
        ),
        phase: PhaseTracker::new(program.frequency_hz, program.steps_per_cycle, program.cycles, 2.0),
        max_ticks: Some(60_000),
        stay_after_done: false,
        // This test is about the phase lock itself: the supervisor lets the
        // dropped steps and the stall pass (tests/safety_*.rs fault them),
        // and the slack strap the stall's jump back in the VIVO's program
        // causes.
        supervisor: Supervisor::new(
            SafetySection {
                max_missing_steps: 10,
                slack_check_above_n: 1e9,
                ..Default::default()
            },
            SupervisorSetup {
                flexion_range_deg: program.flexion_range_deg(),
                step_deadline_us: 10_000_000,
            },
        ),
        output: Default::default(),
        stay_after_fault: false,
        script: Vec::new(),
    };
    let io = LoopIo {
        sink,
        status: status_in,
        commands: rx,
        stop: Arc::new(AtomicBool::new(false)),
        estop: Arc::new(AtomicBool::new(false)),
        rt_report: Arc::new(OnceLock::new()),
        latency_log: None,
        shadow: kneerig::shadow::ShadowFeed::disabled(),
    };
    let report = runner::run(Box::new(backend), setup, io);
    rec.finish().unwrap();
    assert_eq!(report.state, RunState::Done);
    let (steps, missing, late) = report.steps;
    assert_eq!(missing, 3, "three steps were dropped");
    assert!(late >= 2, "the gap and the stall were not both reported late");
    assert_eq!(steps, 2 * 100 + 1 - 3);
    let st = *status_out.read();
    assert_eq!((st.missing_steps, st.late_steps), (missing, late));

    let bytes = read_file(&path);
    let events = json_of(&bytes, "/events");
    let missing_ev: Vec<_> = events.iter().filter(|e| e["kind"] == "steps_missing").collect();
    assert_eq!(missing_ev.len(), 1);
    assert_eq!(missing_ev[0]["value"], 3.0);
    // The gap left by the lost steps and the stall each make a late episode.
    let late_at: Vec<u64> = events
        .iter()
        .filter(|e| e["kind"] == "step_late")
        .map(|e| e["t_us"].as_u64().unwrap())
        .collect();
    assert_eq!(late_at.len() as u64, late);
    assert!(
        late_at.iter().any(|t| (4_000_000..4_400_000).contains(t)),
        "no late step at the gap: {late_at:?}"
    );
    assert!(
        late_at.iter().any(|t| (6_000_000..6_400_000).contains(t)),
        "no late step at the stall: {late_at:?}"
    );

    // While the VIVO stalled, the phase held: it never ran more than one
    // step past the last step received.
    let ctl = json_of(&bytes, "/control");
    let held: Vec<f64> = ctl
        .iter()
        .filter(|c| (6_300_000..7_300_000).contains(&c["t_us"].as_u64().unwrap()))
        .map(|c| c["phase"].as_f64().unwrap())
        .collect();
    let spread = held.iter().cloned().fold(f64::MIN, f64::max) - held.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 1e-9, "phase moved {spread} cycles during the stall");
}

//! The tuning experiment's abort paths: force out of band, an oscillation
//! that grows instead of settling, a device fault, a force above the
//! maximum. Each one ends with the actuator disabled, and no pulling
//! command is ever sent at or above the maximum force.

use firmware_protocol::ActuatorCommand;
use kneerig::backend::sim::SimBackend;
use kneerig::backend::{BackendError, BackendInfo, RigBackend, RigEvent};
use kneerig::config::tune::TuneSettings;
use kneerig::control::pid::PidParams;
use kneerig::rt::clock::TickClock;
use kneerig::tune::experiment::{self, ExperimentReport};
use kneerig::tune::plant::LinearPlant;
use kneerig::tune::{TuneError, hold_program};
use sim_backend::RigParams;

/// A backend wrapper that watches what the experiment does to the rig.
struct Spy<B> {
    inner: B,
    max_force_n: f64,
    force_n: f64,
    enabled: bool,
    disabled_at: Option<u64>,
    t_us: u64,
    /// Pulling commands sent while the force was at or above the maximum.
    pulls_above_max: u32,
    /// Non-zero commands sent after the actuator was disabled.
    commands_after_disable: u32,
}

impl<B: RigBackend> Spy<B> {
    fn new(inner: B, max_force_n: f64) -> Self {
        Spy {
            inner,
            max_force_n,
            force_n: 0.0,
            enabled: false,
            disabled_at: None,
            t_us: 0,
            pulls_above_max: 0,
            commands_after_disable: 0,
        }
    }
}

impl<B: RigBackend> RigBackend for Spy<B> {
    fn info(&self) -> BackendInfo {
        self.inner.info()
    }
    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        self.t_us = t_us;
        let mut f = self.force_n;
        self.inner.sync(t_us, &mut |ev| {
            if let RigEvent::Quad(q) = ev {
                f = q.force_n as f64;
            }
            sink(ev)
        })?;
        self.force_n = f;
        Ok(())
    }
    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        if cmd.velocity_mm_s > 0.0 && self.force_n >= self.max_force_n {
            self.pulls_above_max += 1;
        }
        if !self.enabled && self.disabled_at.is_some() && cmd.velocity_mm_s != 0.0 {
            self.commands_after_disable += 1;
        }
        self.inner.command(cmd)
    }
    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        self.enabled = enabled;
        if !enabled {
            self.disabled_at = Some(self.t_us);
        }
        self.inner.set_enabled(enabled)
    }
}

fn sim(params: RigParams) -> SimBackend {
    SimBackend::new(params, hold_program(30.0), 1).unwrap()
}

fn run<B: RigBackend>(spy: &mut Spy<B>, s: &TuneSettings) -> Result<ExperimentReport, TuneError> {
    experiment::run(spy, TickClock::lockstep(1000), 1000, s, &PidParams::default(), None)
}

fn assert_disabled<B>(spy: &Spy<B>) {
    assert!(!spy.enabled, "actuator left enabled");
    assert!(spy.disabled_at.is_some());
    assert_eq!(spy.commands_after_disable, 0);
    assert_eq!(spy.pulls_above_max, 0);
}

#[test]
fn force_out_of_band_aborts_and_disables() {
    // A relay of 20 mm/s swings the force by ±15 N: far outside ±5 N.
    let s = TuneSettings {
        band_n: 5.0,
        ..TuneSettings::default()
    };
    let mut spy = Spy::new(sim(RigParams::default()), s.max_force_n);
    let e = run(&mut spy, &s).unwrap_err();
    match e {
        TuneError::ForceOutOfBand { lo, hi, phase, .. } => {
            assert_eq!((lo, hi), (295.0, 305.0));
            assert_eq!(phase, "relay");
        }
        other => panic!("expected out of band, got {other}"),
    }
    assert!(e.to_string().contains("actuator disabled"));
    assert_disabled(&spy);
    // Disabled as soon as the force left the band: the sim's drive brake
    // holds the strap, which stays tensioned near the band.
    let truth = spy.inner.truth().unwrap();
    assert!(truth.quad_tension_n < 330.0, "{truth:?}");
}

#[test]
fn growing_oscillation_aborts_and_disables() {
    // The rig’s structure with 70 ms of dead time: the conservative ramp
    // controller is unstable (loop gain ≈ 1.1 at the phase crossover), and
    // the force oscillation grows cycle after cycle during the ramp.
    let p = LinearPlant::new(250.0, true, vec![], 0.07);
    let s = TuneSettings::default();
    let mut spy = Spy::new(p, s.max_force_n);
    let e = run(&mut spy, &s).unwrap_err();
    match &e {
        TuneError::OscillationGrowing {
            amplitudes_n, ratio, ..
        } => {
            assert!(amplitudes_n.len() >= 2, "{amplitudes_n:?}");
            assert!(amplitudes_n.windows(3).all(|w| w[2] > w[0]), "{amplitudes_n:?}");
            assert_eq!(*ratio, s.growth_ratio);
        }
        other => panic!("expected a growing oscillation, got {other}"),
    }
    assert_disabled(&spy);
    assert!(spy.inner.output() < s.max_force_n);
}

#[test]
fn growing_oscillation_on_the_simulated_rig_aborts() {
    // The same on the simulated rig, made unstable by a 70 ms command
    // latency (and no strap slack, so the ramp starts taut).
    let mut params = RigParams {
        command_latency_us: 70_000,
        ..RigParams::default()
    };
    params.chain.initial_slack_mm = 0.0;
    let s = TuneSettings::default();
    let mut spy = Spy::new(sim(params), s.max_force_n);
    let e = run(&mut spy, &s).unwrap_err();
    assert!(matches!(e, TuneError::OscillationGrowing { .. }), "{e}");
    assert_disabled(&spy);
    assert!(spy.inner.truth().unwrap().quad_tension_n < s.max_force_n);
}

#[test]
fn device_fault_aborts_and_disables() {
    let mut p = LinearPlant::new(250.0, true, vec![0.002], 0.002);
    p.fault_at_us = Some(2_500_000);
    let s = TuneSettings::default();
    let mut spy = Spy::new(p, s.max_force_n);
    let e = run(&mut spy, &s).unwrap_err();
    match e {
        TuneError::DeviceFault { code, t_s, .. } => {
            assert_eq!(code, 0x2310);
            assert!((t_s - 2.5).abs() < 0.01);
        }
        other => panic!("expected a device fault, got {other}"),
    }
    assert_disabled(&spy);
    assert_eq!(spy.disabled_at, Some(2_500_000));
}

#[test]
fn force_above_the_maximum_is_never_pulled_on() {
    // The strap already carries more than the maximum when the experiment
    // starts: it aborts at once and never pulls.
    let mut p = LinearPlant::new(250.0, true, vec![0.002], 0.002);
    p.offset_n = 650.0;
    let s = TuneSettings::default();
    let mut spy = Spy::new(p, s.max_force_n);
    let e = run(&mut spy, &s).unwrap_err();
    assert!(matches!(e, TuneError::ForceAboveMax { max_n: 600.0, .. }), "{e}");
    assert_disabled(&spy);
}

#[test]
fn a_successful_experiment_ends_disabled_and_unloaded() {
    let s = TuneSettings::default();
    let mut spy = Spy::new(sim(RigParams::default()), s.max_force_n);
    let r = run(&mut spy, &s).unwrap();
    assert_disabled(&spy);
    let (lo, hi) = s.band();
    assert!(r.band_seen_n.0 >= lo && r.band_seen_n.1 <= hi);
    let truth = spy.inner.truth().unwrap();
    assert!(truth.quad_tension_n < s.unload_to_n + 10.0, "{truth:?}");
    // The knee was held at the chosen flexion.
    assert!((truth.flexion_deg - 30.0).abs() < 1.0, "{truth:?}");
}

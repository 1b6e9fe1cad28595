//! Supervisor-level tests: transitions, reactions, the reset logic, and
//! property tests feeding it NaN, infinities and out-of-range values.

use super::*;
use crate::control::sequencer::RunState;
use firmware_protocol::{
    DeviceFault, DriveFeedback, FaultSource, JointCoords, PfLoadSample, Pose, QuadLoadSample, RigidBody, TrackerFrame,
    VivoState, Wrench, statusword,
};
use proptest::prelude::*;

fn sup() -> Supervisor {
    Supervisor::new(
        SafetySection::default(),
        SupervisorSetup {
            flexion_range_deg: (0.0, 80.0),
            step_deadline_us: 40_000,
        },
    )
}

/// Healthy inputs at tick `k` (1 kHz): a noisy 300 N force, P-F load,
/// VIVO state and tracker frames at 100 Hz, drive feedback.
fn healthy(s: &mut Supervisor, k: u64, quad_n: f32, drive_sw: u16) {
    let t = k * 1000;
    let wiggle = (k % 7) as f32 * 0.01;
    s.on_quad(
        t,
        &QuadLoadSample {
            seq: k as u32,
            t_us: t,
            force_n: quad_n + wiggle,
        },
    );
    s.on_pf(
        t,
        &PfLoadSample {
            seq: k as u32,
            t_us: t,
            ml_n: 10.0 + wiggle,
            ap_n: 200.0,
            si_n: -20.0,
        },
    );
    s.on_drive(
        t,
        &DriveFeedback {
            t_us: t,
            position_mm: 5.0,
            velocity_mm_s: 0.0,
            torque_nm: 0.1,
            statusword: drive_sw,
        },
    );
    if k.is_multiple_of(10) {
        s.on_vivo(t, &vivo(t, 30.0 + wiggle));
        for body in RigidBody::ALL {
            s.on_tracker(t, &frame(t, (k / 10) as u32, body, true, wiggle));
        }
        s.on_step(t);
    }
}

fn vivo(t: u64, flexion: f32) -> VivoState {
    VivoState {
        seq: 0,
        t_us: t,
        tibial_load: Wrench {
            fx_n: flexion,
            fz_n: -200.0,
            ..Default::default()
        },
        kinematics: JointCoords {
            flexion_deg: flexion,
            ..Default::default()
        },
    }
}

fn frame(t: u64, n: u32, body: RigidBody, visible: bool, x: f32) -> TrackerFrame {
    TrackerFrame {
        frame: n,
        t_us: t,
        body,
        visible,
        pose: Pose {
            q_wxyz: [1.0, 0.0, 0.0, 0.0],
            t_mm: [x, 1.0, 2.0],
        },
        rms_mm: 0.1,
    }
}

const ON: u16 = statusword::STATE_OPERATION_ENABLED;
const OFF: u16 = statusword::STATE_SWITCH_ON_DISABLED;

fn input(run_state: RunState, sp: f64) -> TickInput {
    TickInput {
        run_state,
        setpoint_n: sp,
        vivo_finished: false,
    }
}

#[test]
fn a_healthy_run_goes_idle_armed_running_idle() {
    let mut s = sup();
    for k in 1..=3000 {
        healthy(&mut s, k, 300.0, ON);
        let rs = if k < 1000 { RunState::Preload } else { RunState::Running };
        assert_eq!(
            s.tick(k * 1000, input(rs, 300.0)),
            Action::None,
            "tick {k}: {:?}",
            s.active()
        );
    }
    healthy(&mut s, 3001, 300.0, OFF);
    s.tick(3_001_000, input(RunState::Done, 20.0));
    let recs: Vec<_> = std::iter::from_fn(|| s.pop_record()).map(|r| (r.to, r.cause)).collect();
    assert_eq!(
        recs,
        [
            (SupervisorState::Armed, "run_started"),
            (SupervisorState::Running, "vivo_started"),
            (SupervisorState::Idle, "run_ended"),
        ]
    );
}

#[test]
fn ramp_fault_holds_then_faults_and_reset_waits_for_the_cause_to_clear() {
    let mut s = sup();
    for k in 1..=100 {
        healthy(&mut s, k, 300.0, ON);
        s.tick(k * 1000, input(RunState::Running, 300.0));
    }
    // P-F overload along A-P.
    let t = 101_000;
    healthy(&mut s, 101, 300.0, ON);
    s.on_pf(
        t,
        &PfLoadSample {
            seq: 0,
            t_us: t,
            ml_n: 0.0,
            ap_n: 2500.0,
            si_n: 0.0,
        },
    );
    assert_eq!(s.tick(t, input(RunState::Running, 300.0)), Action::RampDown);
    assert_eq!(s.state(), SupervisorState::Holding);
    assert_eq!(s.status().cause, Some(FaultCause::PfOverload));
    // The overload persists: holding, then faulted after the hold time once
    // the setpoint sits at the hold force; the reset is refused throughout.
    let mut k = 102;
    let mut sp = 300.0;
    let mut faulted_at = None;
    while k < 3000 {
        let t = k * 1000;
        sp = f64::max(sp - 0.5, 20.0);
        healthy(&mut s, k, sp as f32, ON);
        s.on_pf(
            t,
            &PfLoadSample {
                seq: 0,
                t_us: t,
                ml_n: 0.0,
                ap_n: 2500.0 + (k % 3) as f32,
                si_n: 0.0,
            },
        );
        if s.tick(t, input(RunState::Holding, sp)) == Action::Disable {
            faulted_at = Some(t);
            break;
        }
        k += 1;
    }
    let faulted_at = faulted_at.expect("never faulted");
    // 280 N at 0.5 N/ms is 560 ms, plus the 500 ms hold.
    assert!((1_150_000..1_170_000).contains(&faulted_at), "{faulted_at}");
    assert_eq!(s.state(), SupervisorState::Faulted);
    let t = faulted_at + 1000;
    healthy(&mut s, t / 1000, 20.0, OFF);
    s.on_pf(
        t,
        &PfLoadSample {
            seq: 0,
            t_us: t,
            ml_n: 0.0,
            ap_n: 2501.5,
            si_n: 0.0,
        },
    );
    s.tick(t, input(RunState::Faulted, 20.0));
    assert_eq!(s.reset(t), Err(FaultCause::PfOverload));
    assert_eq!(s.status().resets_refused, 1);
    // Cleared: the reset goes through, and nothing restarts by itself.
    let t = t + 1000;
    healthy(&mut s, t / 1000, 20.0, OFF);
    s.tick(t, input(RunState::Faulted, 20.0));
    assert_eq!(s.reset(t), Ok(()));
    assert_eq!(s.state(), SupervisorState::Idle);
    let t = t + 1000;
    healthy(&mut s, t / 1000, 20.0, OFF);
    s.tick(t, input(RunState::Faulted, 20.0));
    assert_eq!(s.state(), SupervisorState::Idle);
    let causes: Vec<_> = std::iter::from_fn(|| s.pop_record()).map(|r| r.cause).collect();
    assert!(
        causes.ends_with(&["pf_overload", "hold_complete", "reset_refused", "reset"]),
        "{causes:?}"
    );
    let log: Vec<_> = s.log().collect();
    assert_eq!(log.len(), 1);
    assert!(log[0].safe_at_us.is_some(), "the force reached the hold");
}

#[test]
fn disable_faults_at_once_and_escalate_a_hold() {
    let mut s = sup();
    for k in 1..=100 {
        healthy(&mut s, k, 300.0, ON);
        s.tick(k * 1000, input(RunState::Running, 300.0));
    }
    s.on_vivo(101_000, &vivo(101_000, 120.0));
    healthy(&mut s, 101, 300.0, ON);
    assert_eq!(s.tick(101_000, input(RunState::Running, 300.0)), Action::RampDown);
    s.on_device_fault(&DeviceFault {
        t_us: 102_000,
        source: FaultSource::Drive,
        code: 0x2310,
        register: 1,
    });
    healthy(&mut s, 102, 300.0, ON | statusword::FAULT);
    assert_eq!(s.tick(102_000, input(RunState::Holding, 299.5)), Action::Disable);
    assert_eq!(s.state(), SupervisorState::Faulted);
    assert_eq!(s.status().cause, Some(FaultCause::DriveFault));
    // The fault bit persists: reset refused.
    healthy(&mut s, 103, 300.0, OFF | statusword::FAULT);
    s.tick(103_000, input(RunState::Faulted, 299.5));
    assert_eq!(s.reset(103_000), Err(FaultCause::DriveFault));
    let log: Vec<_> = s.log().collect();
    assert_eq!(log.len(), 2);
    assert_eq!(log[1].safe_at_us, Some(103_000), "drive confirmed disabled");
}

#[test]
fn damaged_link_frames_are_no_fault_but_a_link_down_is() {
    let mut s = sup();
    for k in 1..=10 {
        healthy(&mut s, k, 300.0, ON);
        s.tick(k * 1000, input(RunState::Running, 300.0));
    }
    let bad_crc = DeviceFault {
        t_us: 11_000,
        source: FaultSource::Link,
        code: crate::hardware::link_fault::DAQ | crate::hardware::link_fault::BAD_CRC,
        register: 0x10,
    };
    s.on_device_fault(&bad_crc);
    healthy(&mut s, 11, 300.0, ON);
    assert_eq!(s.tick(11_000, input(RunState::Running, 300.0)), Action::None);
    s.on_device_fault(&DeviceFault {
        code: crate::hardware::link_fault::DAQ | crate::hardware::link_fault::DOWN,
        ..bad_crc
    });
    healthy(&mut s, 12, 300.0, ON);
    assert_eq!(s.tick(12_000, input(RunState::Running, 300.0)), Action::Disable);
    assert_eq!(s.status().cause, Some(FaultCause::DeviceFault));
}

#[test]
fn stale_inputs_fault_after_their_deadlines() {
    let mut s = sup();
    for k in 1..=100 {
        healthy(&mut s, k, 300.0, ON);
        s.tick(k * 1000, input(RunState::Running, 300.0));
    }
    // Only drive feedback and P-F keep coming: the quadriceps cell is stale
    // after 20 ms.
    let mut hit = None;
    for k in 101..200 {
        let t = k * 1000;
        s.on_drive(
            t,
            &DriveFeedback {
                t_us: t,
                position_mm: 5.0,
                statusword: ON,
                ..Default::default()
            },
        );
        if s.tick(t, input(RunState::Running, 300.0)) != Action::None {
            hit = Some(t);
            break;
        }
    }
    assert_eq!(hit, Some(121_000));
    assert_eq!(s.status().cause, Some(FaultCause::QuadStale));
}

#[test]
fn estop_latches_and_resets_when_clear() {
    let mut s = sup();
    healthy(&mut s, 1, 0.0, ON);
    s.tick(1000, input(RunState::Manual, 0.0));
    s.estop(2000);
    assert_eq!(s.state(), SupervisorState::Estopped);
    healthy(&mut s, 3, 0.0, OFF);
    s.tick(3000, input(RunState::Estopped, 0.0));
    assert_eq!(s.reset(3000), Ok(()));
    assert_eq!(s.state(), SupervisorState::Idle);
}

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(f32::MIN),
        Just(1e30f32),
        -1e6f32..1e6f32,
        any::<f32>(),
    ]
}

proptest! {
    /// No input can make the supervisor panic; a non-finite or physically
    /// impossible reading always ends in a fault.
    #[test]
    fn garbage_inputs_are_faults_never_panics(
        q in any_f32(), ml in any_f32(), ap in any_f32(), si in any_f32(),
        flex in any_f32(), pos in any_f32(), vel in any_f32(), tx in any_f32(),
        t_jump in 0u64..u64::MAX / 4, sw in any::<u16>(), frame_n in any::<u32>(),
    ) {
        let mut s = sup();
        for k in 1..=50 {
            healthy(&mut s, k, 300.0, ON);
            s.tick(k * 1000, input(RunState::Running, 300.0));
        }
        let t = 51_000;
        s.on_quad(t, &QuadLoadSample { seq: 0, t_us: t, force_n: q });
        s.on_pf(t, &PfLoadSample { seq: 0, t_us: t, ml_n: ml, ap_n: ap, si_n: si });
        s.on_vivo(t, &vivo(t, flex));
        s.on_tracker(t, &frame(t, frame_n, RigidBody::Femur, true, tx));
        s.on_drive(t, &DriveFeedback { t_us: t, position_mm: pos, velocity_mm_s: vel, torque_nm: 0.0, statusword: sw });
        let action = s.tick(t, input(RunState::Running, 300.0));
        let c = SafetySection::default();
        let quad_bad = !q.is_finite() || (q as f64).abs() > c.quad_physical_max_n || (q as f64) > c.quad_max_n;
        let pf_bad = [(ml, 600.0), (ap, 2000.0), (si, 800.0)].iter().any(|(v, l)| !v.is_finite() || (*v as f64).abs() > *l);
        let vivo_bad = !flex.is_finite() || !(-10.0..=90.0).contains(&(flex as f64));
        let drive_bad = !pos.is_finite() || !vel.is_finite();
        let tracker_bad = !tx.is_finite();
        if quad_bad || pf_bad || vivo_bad || drive_bad || tracker_bad {
            prop_assert!(action != Action::None, "no fault for q={q} pf=[{ml},{ap},{si}] flex={flex} pos={pos} vel={vel} tx={tx}");
            prop_assert!(s.state().latched());
        }
        // Time jumps and later ticks never panic either.
        s.tick(t.saturating_add(t_jump), input(RunState::Holding, 300.0));
        let _ = s.reset(t.saturating_add(t_jump));
    }
}

#[test]
fn quad_cell_drift_against_the_drive_torque_disables() {
    let est = redundancy::ForceEstimator::for_sim(&sim_backend::drive::DriveParams::default());
    let mut s = sup().with_force_estimate(est);
    // The tension the drive's 0.1 N·m holds at rest (healthy() feeds it).
    let agree = est.force_n(0.1, 0.0, 0.0) as f32;
    for k in 1..=1000 {
        healthy(&mut s, k, agree, ON);
        assert_eq!(s.tick(k * 1000, input(RunState::Running, 300.0)), Action::None);
    }
    assert!(s.drift_residual_n().unwrap().abs() < 1.0);
    // A tare before the drift counts for nothing (checked below).
    s.on_tare(1000 * 1000);
    // The cell's zero drifts at 200 N/s: it reads more and more than the
    // drive holds.
    let mut hit = None;
    for k in 1001..3000 {
        healthy(&mut s, k, agree + 0.2 * (k - 1000) as f32, ON);
        if s.tick(k * 1000, input(RunState::Running, 300.0)) != Action::None {
            hit = Some(k);
            break;
        }
    }
    // 100 N after 0.5 s, behind the 2 Hz filter's 1 / (2π · 2 Hz) = 80 ms
    // lag, then beyond the bound for 500 ms.
    let k = hit.expect("drift detected");
    assert!((2070..2090).contains(&k), "{k}");
    assert_eq!(s.status().cause, Some(FaultCause::QuadDrift));
    assert_eq!(s.state(), SupervisorState::Faulted);
    // With the drive off there is nothing to compare with: the drift
    // persists, and a reset is refused, until the cell is tared...
    let mut t = k + 1;
    for _ in 0..2000 {
        healthy(&mut s, t, agree + 220.0, OFF);
        s.tick(t * 1000, input(RunState::Faulted, 20.0));
        t += 1;
    }
    assert_eq!(s.reset(t * 1000), Err(FaultCause::QuadDrift));
    // A steady reading near zero without a tare since the fault does not
    // clear it either.
    for _ in 0..1500 {
        healthy(&mut s, t, 3.0, OFF);
        s.tick(t * 1000, input(RunState::Faulted, 20.0));
        t += 1;
    }
    assert_eq!(s.reset(t * 1000), Err(FaultCause::QuadDrift));
    // (The loop drains the transition queue every tick.)
    while s.pop_record().is_some() {}
    // ...and then reads a steady zero (±10 N for 1 s). A zero that keeps
    // wandering (still 200 N/s) leaves the band again: refused.
    s.on_tare(t * 1000);
    let mut zero = 0.0f32;
    for _ in 0..1000 {
        zero += 0.2;
        healthy(&mut s, t, zero, OFF);
        s.tick(t * 1000, input(RunState::Faulted, 20.0));
        t += 1;
    }
    assert_eq!(s.reset(t * 1000), Err(FaultCause::QuadDrift));
    // Tared again, and now steady: accepted once the time is up.
    s.on_tare(t * 1000);
    let t_tare = t;
    while t < t_tare + 999 {
        healthy(&mut s, t, 3.0, OFF);
        s.tick(t * 1000, input(RunState::Faulted, 20.0));
        t += 1;
    }
    assert_eq!(s.reset(t * 1000), Err(FaultCause::QuadDrift), "before tare_steady_ms");
    for _ in 0..3 {
        healthy(&mut s, t, 3.0, OFF);
        s.tick(t * 1000, input(RunState::Faulted, 20.0));
        t += 1;
    }
    assert_eq!(s.reset(t * 1000), Ok(()));
    let causes: Vec<&str> = std::iter::from_fn(|| s.pop_record()).map(|r| r.cause).collect();
    assert!(
        causes.ends_with(&["quad_tare", "reset_refused", "quad_tare", "reset_refused", "reset"]),
        "{causes:?}"
    );
}

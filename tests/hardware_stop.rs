//! The drive's cycle objects and stop reactions against the rig emulator
//! in-process: 0x1006 / 0x60C2 and the option codes written and read back
//! at bring-up; a cyclic mode refused by the (strict) emulator without
//! them; and each way out of *operation enabled* with the state it ends in
//! and the ramp the option code asks for. Nothing here asserts on
//! wall-clock times.

#[path = "emulator_inproc/mod.rs"]
mod emulator_inproc;

use emulator_inproc::emulator_with;
use firmware_protocol::cia402::State;
use firmware_protocol::{ActuatorCommand, DriveFeedback, od};
use kneerig::backend::{BackendError, RigBackend, RigEvent};
use kneerig::hardware::backend::HardwareBackend;
use kneerig::hardware::canopen::{BringUpAction, DriveSetup, Master, MasterTimeouts};
use kneerig::hardware::emulator::FaultPlan;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// One tick `k`: command `v` mm/s, give the emulator a moment, sync.
fn tick(b: &mut HardwareBackend, k: u64, v: f32, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
    b.command(&ActuatorCommand {
        seq: k as u32,
        t_us: k * 1000,
        velocity_mm_s: v,
        torque_nm: 0.0,
    })
    .unwrap();
    std::thread::sleep(Duration::from_micros(300));
    b.sync((k + 1) * 1000, sink)
}

/// Enable and drive at `v` mm/s until enabled for 100 ticks; returns the
/// next tick number.
fn enable_and_move(b: &mut HardwareBackend, v: f32) -> u64 {
    b.set_enabled(true).unwrap();
    let mut enabled = 0;
    for k in 0..20_000u64 {
        let mut st = None;
        tick(b, k, v, &mut |e| {
            if let RigEvent::Drive(d) = e {
                st = State::from_statusword(d.statusword);
            }
        })
        .unwrap();
        if st == Some(State::OperationEnabled) {
            enabled += 1;
            if enabled >= 100 {
                return k + 1;
            }
        }
    }
    panic!("never enabled");
}

/// Disable and tick until the drive leaves operation enabled and the
/// carriage is still: the feedback trace.
fn disable_and_watch(b: &mut HardwareBackend, from: u64) -> Vec<DriveFeedback> {
    b.set_enabled(false).unwrap();
    let mut trace = Vec::new();
    for k in from..from + 2000 {
        let _ = tick(b, k, 0.0, &mut |e| {
            if let RigEvent::Drive(d) = e {
                trace.push(d);
            }
        });
        let off = trace
            .last()
            .and_then(|d| State::from_statusword(d.statusword))
            .is_some_and(|s| s != State::OperationEnabled);
        if off && trace.len() > 50 {
            break;
        }
    }
    trace
}

#[test]
fn bring_up_writes_and_reads_back_the_cycle_objects_and_stop_codes() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
        hw.daq.enabled = false;
        hw.tracker.enabled = false;
    });
    let b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    let steps = b.bringup().to_vec();
    let back = |index: u16, sub: u8| {
        steps
            .iter()
            .find(|s| s.action == BringUpAction::Readback && s.index == index && s.sub == sub)
            .unwrap_or_else(|| panic!("no readback of {index:#06x}:{sub} in {steps:#?}"))
            .value
    };
    assert_eq!(back(od::COMMUNICATION_CYCLE_PERIOD, 0), 1000);
    assert_eq!(back(od::INTERPOLATION_TIME_PERIOD, 1), 1);
    assert_eq!(back(od::INTERPOLATION_TIME_PERIOD, 2), -3);
    let st = hw.drive.stop;
    assert_eq!(back(od::QUICK_STOP_OPTION_CODE, 0), st.quick_stop_option as i64);
    assert_eq!(back(od::SHUTDOWN_OPTION_CODE, 0), st.shutdown_option as i64);
    assert_eq!(
        back(od::DISABLE_OPERATION_OPTION_CODE, 0),
        st.disable_operation_option as i64
    );
    assert_eq!(back(od::FAULT_REACTION_OPTION_CODE, 0), st.fault_reaction_option as i64);
    let codes = st.codes(&hw.drive.scaling);
    assert_eq!(back(od::PROFILE_DECELERATION, 0), codes.profile_deceleration as i64);
    assert_eq!(
        back(od::QUICK_STOP_DECELERATION, 0),
        codes.quick_stop_deceleration as i64
    );
    drop(b);
    stop.store(true, Ordering::Relaxed);
    let _ = h.join();
}

#[test]
fn the_strict_emulator_refuses_a_cyclic_mode_without_the_cycle_objects() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
        hw.daq.enabled = false;
        hw.tracker.enabled = false;
    });
    // A master that brings the drive up with the wrong period (2 ms
    // written, 1 ms SYNCs): enable operation must be refused.
    let mut bus = kneerig::hardware::can::CanBus::start(
        Box::new(
            kneerig::hardware::can::cannelloni::CannelloniTcp::connect(hw.can.gateway, Duration::from_secs(5)).unwrap(),
        ),
        1024,
    )
    .unwrap();
    let mut m = Master::new(
        &bus,
        hw.drive.node,
        MasterTimeouts {
            sdo: Duration::from_secs(10),
            step: Duration::from_secs(10),
        },
    );
    m.bring_up(&DriveSetup {
        mode: hw.drive.mode,
        heartbeat_ms: 50,
        reset: true,
        guard: None,
        period_us: 2000,
        stop: None,
    })
    .expect("bring-up to switched on");
    m.sdo_write(od::CONTROLWORD, 0, firmware_protocol::sdo::SdoData::u16(0x000F))
        .unwrap();
    let (_, state) = m.read_state().unwrap();
    assert_eq!(state, Some(State::Fault));
    let code = m.sdo_read(od::ERROR_CODE, 0).unwrap().to_u32();
    assert_eq!(code, 0x6320);
    drop(m);
    bus.close();
    stop.store(true, Ordering::Relaxed);
    let r = &h.join().unwrap()[0];
    assert_eq!(r.refusals.len(), 1, "{r:?}");
    assert!(r.refusals[0].contains("0x60C2"), "{:?}", r.refusals);
}

#[test]
fn each_stop_path_ends_where_its_option_code_says() {
    // (shutdown option, what a disable leads to, whether a ramp ran)
    for (shutdown_option, ramped) in [(1, true), (0, false)] {
        let dir = tempfile::tempdir().unwrap();
        let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
            hw.daq.enabled = false;
            hw.tracker.enabled = false;
            hw.drive.stop.shutdown_option = shutdown_option;
            hw.drive.stop.slow_down_mm_s2 = 100.0;
        });
        let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
        let k = enable_and_move(&mut b, 5.0);
        let trace = disable_and_watch(&mut b, k);
        let last = trace.last().unwrap();
        assert_eq!(State::from_statusword(last.statusword), Some(State::ReadyToSwitchOn));
        assert!(last.velocity_mm_s.abs() < 0.5, "{last:?}");
        b.shutdown().unwrap();
        stop.store(true, Ordering::Relaxed);
        let r = &h.join().unwrap()[0];
        let ramps: Vec<_> = r.ramps.iter().filter(|x| x.1 == "ready to switch on").collect();
        assert_eq!(!ramps.is_empty(), ramped, "0x605B = {shutdown_option}: {:?}", r.ramps);
        if ramped {
            // 5 mm/s at 100 mm/s²: about 50 ms of ramp, still enabled.
            let (_, _, t0, t1, v0) = ramps[0];
            assert!((v0 - 5.0).abs() < 0.5, "{v0}");
            assert!((0.03..0.08).contains(&(t1 - t0)), "ramp {t0}..{t1} s");
        }
    }
}

#[test]
fn a_lost_heartbeat_quick_stops_on_the_quick_stop_ramp_then_powers_off() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator_with(
        dir.path(),
        FaultPlan {
            heartbeat_loss_at_s: Some(0.4),
            ..Default::default()
        },
        |hw| {
            hw.daq.enabled = false;
            hw.tracker.enabled = false;
            hw.drive.heartbeat_timeout_ms = 300;
        },
    );
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    b.set_enabled(true).unwrap();
    let mut failed = false;
    for k in 0..20_000u64 {
        if tick(&mut b, k, 5.0, &mut |_| {}).is_err() {
            failed = true;
        }
        if failed && k > 2000 {
            break;
        }
    }
    assert!(failed, "the heartbeat loss ended the run");
    b.shutdown().unwrap();
    stop.store(true, Ordering::Relaxed);
    let r = &h.join().unwrap()[0];
    assert!(
        r.cia402_states.iter().any(|s| s == "quick stop active"),
        "{:?}",
        r.cia402_states
    );
    let qs: Vec<_> = r.ramps.iter().filter(|x| x.0 == "quick stop active").collect();
    assert_eq!(qs.len(), 1, "{:?}", r.ramps);
    assert_eq!(qs[0].1, "switch on disabled");
}

#[test]
fn a_drive_fault_follows_the_fault_reaction_code() {
    for (reaction, ramped) in [(0, false), (2, true)] {
        let dir = tempfile::tempdir().unwrap();
        let (hw, stop, h) = emulator_with(
            dir.path(),
            FaultPlan {
                drive_fault_at_s: Some(0.3),
                ..Default::default()
            },
            |hw| {
                hw.daq.enabled = false;
                hw.tracker.enabled = false;
                hw.drive.stop.fault_reaction_option = reaction;
            },
        );
        let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
        b.set_enabled(true).unwrap();
        for k in 0..1000u64 {
            let _ = tick(&mut b, k, 5.0, &mut |_| {});
        }
        b.shutdown().unwrap();
        stop.store(true, Ordering::Relaxed);
        let r = &h.join().unwrap()[0];
        let fr: Vec<_> = r.ramps.iter().filter(|x| x.0 == "fault reaction active").collect();
        assert_eq!(!fr.is_empty(), ramped, "0x605E = {reaction}: {:?}", r.ramps);
        assert!(r.cia402_states.iter().any(|s| s == "fault"), "{:?}", r.cia402_states);
    }
}

//! The drive's modes of operation and drive-side guarding against the rig
//! emulator in-process: bring-up in each mode (0x6060 written, 0x6061 read
//! back, the PDO mapping of the mode, the drive acting on the mode's
//! target), the drive's heartbeat consumer configured and fed by the
//! daemon's own heartbeat, and the drive stopping by itself when the
//! daemon's CAN side goes away or its loop hangs. Nothing here asserts on
//! wall-clock times.

#[path = "emulator_inproc/mod.rs"]
mod emulator_inproc;

use emulator_inproc::emulator_with;
use firmware_protocol::cia402::State;
use firmware_protocol::pdo::rpdo1_target;
use firmware_protocol::{ActuatorCommand, DriveFeedback, DriveMode, od};
use kneerig::backend::{RigBackend, RigEvent};
use kneerig::hardware::backend::HardwareBackend;
use kneerig::hardware::canopen::BringUpAction;
use kneerig::hardware::emulator::FaultPlan;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Enable the drive and command `cmd` every tick until the drive reports
/// operation enabled for 200 ticks; the last feedback.
fn drive_for_a_while(b: &mut HardwareBackend, cmd: impl Fn(u64) -> ActuatorCommand) -> DriveFeedback {
    b.set_enabled(true).unwrap();
    let mut last = None;
    let mut enabled_ticks = 0;
    for k in 0..20_000u64 {
        b.command(&cmd(k)).unwrap();
        std::thread::sleep(Duration::from_micros(500));
        b.sync((k + 1) * 1000, &mut |e| {
            if let RigEvent::Drive(d) = e {
                last = Some(d);
            }
        })
        .unwrap();
        if last.and_then(|d| State::from_statusword(d.statusword)) == Some(State::OperationEnabled) {
            enabled_ticks += 1;
            if enabled_ticks >= 200 {
                break;
            }
        }
    }
    assert!(enabled_ticks >= 200, "the drive never stayed enabled: {last:?}");
    last.unwrap()
}

#[test]
fn bring_up_in_each_mode_writes_reads_back_and_maps_it() {
    for mode in [
        DriveMode::CyclicSyncVelocity,
        DriveMode::ProfileVelocity,
        DriveMode::CyclicSyncTorque,
        DriveMode::ProfileTorque,
    ] {
        let dir = tempfile::tempdir().unwrap();
        let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
            hw.drive.mode = mode;
            hw.daq.enabled = false;
            hw.tracker.enabled = false;
        });
        let mut b = HardwareBackend::connect(&hw, 1000).unwrap_or_else(|e| panic!("{mode:?}: {e}"));
        let steps = b.bringup().to_vec();
        let find = |action, index, sub| {
            steps
                .iter()
                .find(|s| s.action == action && s.index == index && s.sub == sub)
                .unwrap_or_else(|| panic!("{mode:?}: no {action:?} {index:#06x}:{sub} in {steps:#?}"))
        };
        assert_eq!(
            find(BringUpAction::SdoWrite, od::MODES_OF_OPERATION, 0).value,
            mode.code() as i64
        );
        assert_eq!(
            find(BringUpAction::ModeReadback, od::MODES_OF_OPERATION_DISPLAY, 0).value,
            mode.code() as i64
        );
        assert_eq!(
            find(BringUpAction::PdoMapping, od::RPDO_MAP, 2).value,
            rpdo1_target(mode) as i64
        );
        // The drive's view: the mode and the mapping as written.
        let fb = if mode.is_velocity() {
            drive_for_a_while(&mut b, |k| ActuatorCommand {
                seq: k as u32,
                t_us: k * 1000,
                velocity_mm_s: 2.0,
                torque_nm: 0.5,
            })
        } else {
            drive_for_a_while(&mut b, |k| ActuatorCommand {
                seq: k as u32,
                t_us: k * 1000,
                velocity_mm_s: 50.0,
                torque_nm: 0.05,
            })
        };
        if mode.is_velocity() {
            // The velocity loop holds the commanded 2 mm/s (the torque is
            // whatever that takes: no strap load while slack).
            assert!((fb.velocity_mm_s - 2.0).abs() < 0.2, "{mode:?}: {fb:?}");
        } else {
            // The torque goes to the motor as commanded (0.05 N·m in ‰ of
            // the 1 N·m rated torque); the velocity target is ignored.
            assert!((fb.torque_nm - 0.05).abs() < 1e-3, "{mode:?}: {fb:?}");
        }
        b.shutdown().unwrap();
        stop.store(true, Ordering::Relaxed);
        let r = &h.join().unwrap()[0];
        assert_eq!(r.mode, mode.code(), "{mode:?}");
        assert_eq!(
            r.pdo_maps[0],
            vec![od::mapping_entry(od::CONTROLWORD, 0, 16), rpdo1_target(mode)],
            "{mode:?}"
        );
        assert_eq!(
            r.pdo_maps[1],
            vec![
                od::mapping_entry(od::STATUSWORD, 0, 16),
                od::mapping_entry(od::POSITION_ACTUAL, 0, 32)
            ]
        );
        assert_eq!(
            r.pdo_maps[2],
            vec![
                od::mapping_entry(od::VELOCITY_ACTUAL, 0, 32),
                od::mapping_entry(od::TORQUE_ACTUAL, 0, 16)
            ]
        );
    }
}

#[test]
fn the_drive_consumes_the_daemons_heartbeat_and_stops_when_it_dies() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
        hw.daq.enabled = false;
        hw.tracker.enabled = false;
        hw.guard.master_node = 100;
        hw.guard.heartbeat_ms = 20;
        hw.guard.drive_timeout_ms = 500;
    });
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    let consumer = b
        .bringup()
        .iter()
        .find(|s| s.index == od::CONSUMER_HEARTBEAT_TIME)
        .cloned()
        .expect("0x1016 written at bring-up");
    assert_eq!((consumer.sub, consumer.value), (1, (100 << 16 | 500) as i64));
    drive_for_a_while(&mut b, |k| ActuatorCommand {
        seq: k as u32,
        t_us: k * 1000,
        velocity_mm_s: 1.0,
        torque_nm: 0.0,
    });
    let sent = b.link_stats().unwrap().can.master_heartbeats;
    assert!(sent >= 2, "{sent} master heartbeats");
    // The daemon's CAN side dies with the drive enabled (no shutdown: the
    // link just goes away, as when the process is killed).
    drop(b);
    let reports = h.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    let r = &reports[0];
    assert_eq!(r.consumer, Some((100, 500)));
    assert!(r.master_heartbeats >= 2, "{r:?}");
    let trip = r.guard_trip.expect("the drive's heartbeat consumer tripped");
    assert_eq!(trip.from_state, "operation enabled");
    assert_eq!(trip.timeout_ms, 500);
    // Only after the consumer time without a heartbeat, never before.
    assert!(trip.silent_ms > 500.0, "{trip:?}");
    assert_eq!(r.cia402_states.last().unwrap(), "fault", "{:?}", r.cia402_states);
    eprintln!(
        "drive heartbeat consumer tripped {:.0} ms after the last master heartbeat (timeout {} ms)",
        trip.silent_ms, trip.timeout_ms
    );
}

#[test]
fn a_hung_loop_stops_the_heartbeat_and_the_drive_stops_itself() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
        hw.daq.enabled = false;
        hw.tracker.enabled = false;
        hw.guard.heartbeat_ms = 20;
        hw.guard.drive_timeout_ms = 300;
    });
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    drive_for_a_while(&mut b, |k| ActuatorCommand {
        seq: k as u32,
        t_us: k * 1000,
        velocity_mm_s: 1.0,
        torque_nm: 0.0,
    });
    // The loop hangs: no more commands and SYNCs, the process (and its CAN
    // threads) alive. The heartbeat is withheld after 300 ms without a
    // SYNC, and the drive's consumer trips 300 ms later: EMCY 0x8130.
    let mut emcy = None;
    for k in 0..1000u64 {
        std::thread::sleep(Duration::from_millis(10));
        let _ = b.sync(k, &mut |e| {
            if let RigEvent::Fault(f) = e
                && f.code == 0x8130
            {
                emcy = Some(f);
            }
        });
        if emcy.is_some() {
            break;
        }
    }
    let emcy = emcy.expect("the drive's EMCY 0x8130");
    assert_eq!(emcy.source, firmware_protocol::FaultSource::Drive);
    let can = b.link_stats().unwrap().can;
    assert!(can.master_heartbeats_withheld > 0, "{can:?}");
    b.shutdown().unwrap();
    stop.store(true, Ordering::Relaxed);
    let r = &h.join().unwrap()[0];
    let trip = r.guard_trip.expect("tripped");
    assert!(trip.connected, "the link was up: a hang, not a death");
    assert_eq!(trip.from_state, "operation enabled");
    assert!(trip.silent_ms > 300.0, "{trip:?}");
    assert!(r.cia402_states.iter().any(|s| s == "fault"), "{:?}", r.cia402_states);
}

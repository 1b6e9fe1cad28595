//! The CANopen master and CiA 402 bring-up against the rig emulator
//! in-process (a loopback TCP cannelloni link, real ptys): fault reset →
//! shutdown → switch on by SDO, enable operation by RPDO1 at SYNC, SDO
//! aborts as readable errors, and the backend's calls never wait on a dead
//! link.

use firmware_protocol::DriveMode;
use firmware_protocol::cia402::State;
use firmware_protocol::sdo::SdoData;
use kneerig::backend::{RigBackend, RigEvent};
use kneerig::hardware::HardwareError;
use kneerig::hardware::backend::HardwareBackend;
use kneerig::hardware::can::CanBus;
use kneerig::hardware::can::cannelloni::CannelloniTcp;
use kneerig::hardware::canopen::{Master, MasterTimeouts};
use kneerig::hardware::emulator::FaultPlan;
use std::sync::atomic::Ordering;
use std::time::Duration;

#[path = "emulator_inproc/mod.rs"]
mod emulator_inproc;
use emulator_inproc::{emulator, emulator_with};

#[test]
fn bring_up_resets_a_faulted_drive_and_enables_it_at_sync() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator(
        dir.path(),
        FaultPlan {
            start_in_fault: true,
            ..Default::default()
        },
    );
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    let log: Vec<String> = b.bringup_log().iter().map(|s| s.what.clone()).collect();
    let pos = |needle: &str| {
        log.iter()
            .position(|l| l.contains(needle))
            .unwrap_or_else(|| panic!("{needle:?} not in {log:#?}"))
    };
    // NMT and PDO configuration first, then CiA 402 from the statusword.
    assert!(pos("NMT ResetNode") < pos("heartbeat: boot-up"));
    assert!(pos("PDO mapping and mode CyclicSyncVelocity") < pos("NMT Start"));
    assert!(pos("heartbeat: operational") < pos("cia402: fault"));
    assert!(pos("cia402: fault") < pos("controlword 0x0080"));
    assert!(pos("controlword 0x0080") < pos("cia402: switch on disabled"));
    assert!(pos("cia402: switch on disabled") < pos("controlword 0x0006"));
    assert!(pos("controlword 0x0006") < pos("cia402: ready to switch on"));
    assert!(pos("controlword 0x0007") < pos("cia402: switched on"));

    // The loop's enable: enable operation by RPDO1, confirmed by TPDO1.
    b.set_enabled(true).unwrap();
    let mut state = None;
    for k in 0..5000u64 {
        let cmd = firmware_protocol::ActuatorCommand {
            seq: k as u32,
            t_us: k * 1000,
            velocity_mm_s: 0.5,
            torque_nm: 0.0,
        };
        b.command(&cmd).unwrap();
        std::thread::sleep(Duration::from_millis(1));
        b.sync((k + 1) * 1000, &mut |e| {
            if let RigEvent::Drive(d) = e {
                state = State::from_statusword(d.statusword);
            }
        })
        .unwrap();
        if state == Some(State::OperationEnabled) && k > 50 {
            break;
        }
    }
    assert_eq!(state, Some(State::OperationEnabled));
    b.shutdown().unwrap();
    stop.store(true, Ordering::Relaxed);
    let reports = h.join().unwrap();
    let states = &reports[0].cia402_states;
    for s in [
        "fault",
        "switch on disabled",
        "ready to switch on",
        "switched on",
        "operation enabled",
    ] {
        assert!(states.iter().any(|x| x == s), "{s} not in {states:?}");
    }
    // Shut down: back to ready to switch on, power stage off.
    assert_eq!(states.last().unwrap(), "ready to switch on", "{states:?}");
}

#[test]
fn sdo_aborts_are_readable_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator(dir.path(), FaultPlan::default());
    let link = CannelloniTcp::connect(hw.can.gateway, Duration::from_secs(3)).unwrap();
    let bus = CanBus::start(Box::new(link), 256).unwrap();
    let mut m = Master::new(
        &bus,
        1,
        MasterTimeouts {
            sdo: Duration::from_secs(10),
            step: Duration::from_secs(10),
        },
    );
    let e = m.sdo_write(0x6041, 0, SdoData::u16(1)).unwrap_err();
    assert!(matches!(e, HardwareError::SdoAbort { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("0x6041:00") && text.contains("read-only"), "{text}");
    let e = m.sdo_read(0x2000, 3).unwrap_err().to_string();
    assert!(e.contains("does not exist"), "{e}");
    let e = m.sdo_write(0x6060, 0, SdoData::i8(42)).unwrap_err().to_string();
    assert!(e.contains("0x06090030"), "{e}");
    // And a good one.
    m.sdo_write(0x6060, 0, SdoData::i8(DriveMode::ProfileVelocity.code()))
        .unwrap();
    assert_eq!(m.sdo_read(0x6061, 0).unwrap().to_i32(), 3);
    drop(m);
    drop(bus);
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
}

#[test]
fn the_loop_side_never_waits_on_a_dead_link() {
    let dir = tempfile::tempdir().unwrap();
    let (hw, stop, h) = emulator(dir.path(), FaultPlan::default());
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    // Kill the emulator: the TCP link and the ptys' other ends go away.
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    // Far more commands than the queues hold, and syncs: every call returns
    // (a blocking call would hang this test), the link failure is reported
    // once, and the overflow is counted.
    let mut errors = 0;
    b.set_enabled(true).unwrap();
    for k in 0..20_000u64 {
        let cmd = firmware_protocol::ActuatorCommand {
            seq: k as u32,
            t_us: k * 1000,
            velocity_mm_s: 1.0,
            torque_nm: 0.0,
        };
        b.command(&cmd).unwrap();
        if b.sync((k + 1) * 1000, &mut |_| {}).is_err() {
            errors += 1;
        }
    }
    let stats = b.link_stats().unwrap();
    assert!(errors <= 1, "{errors} errors");
    assert!(stats.can.queue_dropped > 0 || errors == 1, "{stats:?}");
    b.shutdown().unwrap();
}

#[test]
fn tracker_frames_over_udp_are_decoded_and_counted() {
    use firmware_protocol::serial::{MAX_RAW_FRAME, MAX_WIRE_FRAME, Message, encode_frame, encode_raw};
    use firmware_protocol::{RigidBody, TrackerFrame};
    use kneerig::hardware::config::SerialSection;
    use kneerig::hardware::serial::{LinkKind, SerialLink};
    let cfg = SerialSection::default();
    let mut link = SerialLink::open_udp(
        LinkKind::Tracker,
        "127.0.0.1:0".parse().unwrap(),
        &cfg,
        Default::default(),
    )
    .unwrap();
    let to = link.udp_addr().unwrap();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let frame = |k: u32| {
        Message::Tracker(TrackerFrame {
            frame: k,
            t_us: k as u64 * 10_000,
            body: RigidBody::Patella,
            visible: true,
            ..Default::default()
        })
    };
    for k in 0..20u16 {
        let mut buf = [0u8; MAX_WIRE_FRAME];
        if k == 7 {
            // One payload bit flipped after the CRC was computed.
            let mut raw = [0u8; MAX_RAW_FRAME];
            let n = encode_raw(k, &frame(k as u32), &mut raw).unwrap();
            raw[6] ^= 0x01;
            let m = cobs::try_encode(&raw[..n], &mut buf).unwrap();
            sock.send_to(&buf[..m], to).unwrap();
            continue;
        }
        let n = encode_frame(k, &frame(k as u32), &mut buf).unwrap();
        // Half the datagrams without their delimiter (it is optional).
        let n = if k % 2 == 0 { n - 1 } else { n };
        sock.send_to(&buf[..n], to).unwrap();
    }
    let mut got = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while got.len() < 19 && std::time::Instant::now() < deadline {
        if let Ok(item) = link.rx.recv_timeout(Duration::from_millis(100))
            && let RigEvent::Tracker(f) = item.event
        {
            got.push(f.frame);
        }
    }
    let expect: Vec<u32> = (0..20).filter(|k| *k != 7).collect();
    assert_eq!(got, expect);
    let s = link.counters.snapshot();
    assert_eq!(
        (s.frames, s.crc_errors, s.seq_gaps, s.lost_frames),
        (19, 1, 1, 1),
        "{s:?}"
    );
    link.close();
}

#[test]
fn the_emulator_streams_the_tracker_over_udp() {
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (hw, stop, h) = emulator_with(dir.path(), FaultPlan::default(), |hw| {
        hw.tracker.udp = Some(format!("127.0.0.1:{port}").parse().unwrap());
    });
    let mut b = HardwareBackend::connect(&hw, 1000).expect("bring-up");
    let mut tracker = 0;
    for k in 0..300u64 {
        b.command(&firmware_protocol::ActuatorCommand {
            seq: k as u32,
            t_us: k * 1000,
            velocity_mm_s: 0.0,
            torque_nm: 0.0,
        })
        .unwrap();
        std::thread::sleep(Duration::from_millis(1));
        b.sync((k + 1) * 1000, &mut |e| {
            if matches!(e, RigEvent::Tracker(_)) {
                tracker += 1;
            }
        })
        .unwrap();
    }
    // Drain what is still in flight.
    for k in 300..1300u64 {
        if tracker >= 60 {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
        b.sync(k * 1000, &mut |e| {
            if matches!(e, RigEvent::Tracker(_)) {
                tracker += 1;
            }
        })
        .unwrap();
    }
    let s = b.link_stats().unwrap().tracker;
    assert!(tracker >= 60, "{tracker} tracker frames ({s:?})");
    assert_eq!((s.crc_errors, s.seq_gaps), (0, 0), "{s:?}");
    b.shutdown().unwrap();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
}

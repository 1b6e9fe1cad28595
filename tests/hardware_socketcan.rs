//! SocketCAN: where the kernel has AF_CAN and a `vcan0` (or `KNEERIG_CAN_IF`)
//! interface exists, frames sent through the transport come back through a
//! second socket, and the interface's bit rate is read (and checked
//! against the configured one); elsewhere the tests say why they skip. An
//! interface that cannot be set up is an error naming it and the bit rate
//! everywhere.

use firmware_protocol::can::CanFrame;
use kneerig::hardware::can::CanBus;
use kneerig::hardware::can::socketcan::{SocketCan, is_unavailable};
use std::time::Duration;

/// The interface to test on, or `None` (said) where the kernel has no
/// AF_CAN.
fn can_interface() -> Option<String> {
    if let Err(e) = SocketCan::probe() {
        if is_unavailable(&e) {
            println!("SKIPPED: no SocketCAN here: creating an AF_CAN socket failed: {e} (this kernel has no AF_CAN)");
            return None;
        }
        panic!("AF_CAN socket failed unexpectedly: {e}");
    }
    Some(std::env::var("KNEERIG_CAN_IF").unwrap_or_else(|_| "vcan0".into()))
}

#[test]
fn socketcan_round_trip_or_skip() {
    let Some(iface) = can_interface() else { return };
    let (a, b) = match (SocketCan::open(&iface), SocketCan::open(&iface)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            println!("SKIPPED: AF_CAN exists but interface {iface} cannot be opened: {e}");
            return;
        }
    };
    let tx = CanBus::start(Box::new(a), 64).unwrap();
    let rx = CanBus::start(Box::new(b), 64).unwrap();
    let f = CanFrame::new(0x181, &[1, 2, 3, 4, 5, 6]).unwrap();
    assert!(tx.send(f));
    let got = rx.recv_timeout(Duration::from_secs(5)).expect("frame back");
    assert_eq!(got.frame, f);
}

#[test]
fn socketcan_bit_rate_is_checked_or_skip() {
    use kneerig::hardware::can::bitrate;
    use kneerig::hardware::canopen::BringUpAction;
    let Some(iface) = can_interface() else { return };
    // Read only (set_bitrate = false): a vcan has no bit timing, a real
    // interface must already be at 1 Mbit/s, else the error names both.
    match bitrate::ensure(&iface, 1_000_000, false) {
        Ok(step) => {
            assert_eq!(step.action, BringUpAction::CanBitrate);
            assert!(step.what.contains(&iface), "{}", step.what);
            println!("{}", step.what);
        }
        Err(e) => {
            let t = e.to_string();
            assert!(t.contains(&iface) && t.contains("1000000"), "{t}");
            println!("SKIPPED: interface {iface}: {t}");
        }
    }
}

#[test]
fn a_socketcan_interface_that_cannot_be_set_up_names_itself_and_the_bit_rate() {
    use kneerig::hardware::backend::HardwareBackend;
    use kneerig::hardware::config::{CanTransportKind, HardwareSection};
    let mut hw = HardwareSection::default();
    hw.can.transport = CanTransportKind::Socketcan;
    hw.can.interface = "kneerignocan0".into();
    hw.can.bitrate = 500_000;
    // No such interface, with or without AF_CAN: the start-up error says
    // which interface and which bit rate.
    let e = HardwareBackend::connect(&hw, 1000).unwrap_err().to_string();
    assert!(e.contains("kneerignocan0") && e.contains("500000"), "{e}");
}

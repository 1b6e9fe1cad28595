//! SocketCAN: where the kernel has AF_CAN and a `vcan0` (or `KNEERIG_CAN_IF`)
//! interface exists, frames sent through the transport come back through a
//! second socket; elsewhere the test says why it skips.

use firmware_protocol::can::CanFrame;
use kneerig::hardware::can::CanBus;
use kneerig::hardware::can::socketcan::{SocketCan, is_unavailable};
use std::time::Duration;

#[test]
fn socketcan_round_trip_or_skip() {
    if let Err(e) = SocketCan::probe() {
        if is_unavailable(&e) {
            println!("SKIPPED: no SocketCAN here: creating an AF_CAN socket failed: {e} (this kernel has no AF_CAN)");
            return;
        }
        panic!("AF_CAN socket failed unexpectedly: {e}");
    }
    let iface = std::env::var("KNEERIG_CAN_IF").unwrap_or_else(|_| "vcan0".into());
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

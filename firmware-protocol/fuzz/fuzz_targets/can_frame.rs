//! Every CAN frame decoder (NMT, SYNC, heartbeat, PDOs, COB-ID
//! classification) on arbitrary frames, including out-of-range ids and
//! lengths: must never panic; what decodes must re-encode to a frame that
//! decodes the same.
#![no_main]

use firmware_protocol::can::{self, CanFrame};
use firmware_protocol::pdo::{DaqPdo, DriveRpdo1, DriveRpdo1Torque, DriveTpdo1, DriveTpdo2};
use libfuzzer_sys::fuzz_target;

/// Same id, kind and data bytes (bytes past `len` of a hand-built frame
/// are not part of it).
fn same_frame(a: &CanFrame, b: &CanFrame) {
    assert_eq!((a.id, a.rtr, a.data()), (b.id, b.rtr, b.data()));
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 12 {
        return;
    }
    let mut d = [0u8; 8];
    d.copy_from_slice(&data[4..12]);
    let f = CanFrame {
        id: u16::from_le_bytes([data[0], data[1]]),
        rtr: data[2] & 1 != 0,
        len: data[3],
        data: d,
    };
    let _ = can::classify(f.id);
    let _ = f.data();
    let _ = f.is_valid();
    if let Ok((cmd, node)) = can::decode_nmt(&f) {
        assert_eq!(
            can::decode_nmt(&can::nmt(cmd, node).unwrap()).unwrap(),
            (cmd, node)
        );
    }
    if let Ok(c) = can::decode_sync(&f) {
        assert_eq!(can::decode_sync(&can::sync(c)).unwrap(), c);
    }
    if let Ok((node, st)) = can::decode_heartbeat(&f) {
        assert_eq!(
            can::decode_heartbeat(&can::heartbeat(node, st).unwrap()).unwrap(),
            (node, st)
        );
    }
    if let Ok((node, p)) = DriveRpdo1::decode(&f) {
        same_frame(&p.encode(node).unwrap(), &f);
    }
    if let Ok((node, p)) = DriveRpdo1Torque::decode(&f) {
        same_frame(&p.encode(node).unwrap(), &f);
    }
    if let Ok((node, p)) = DriveTpdo1::decode(&f) {
        same_frame(&p.encode(node).unwrap(), &f);
    }
    if let Ok((node, p)) = DriveTpdo2::decode(&f) {
        same_frame(&p.encode(node).unwrap(), &f);
    }
    if let Ok((node, p)) = DaqPdo::decode(&f) {
        let again = DaqPdo::decode(&p.encode(node).unwrap()).unwrap();
        assert_eq!(again.0, node);
    }
});

//! The cannelloni UDP packet decoder on arbitrary datagrams: must never
//! panic; the frames it yields must re-encode into a packet that decodes to
//! the same frames.
#![no_main]

use firmware_protocol::can::CanFrame;
use firmware_protocol::cannelloni::{self, Item};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(p) = cannelloni::decode_packet(data) else {
        return;
    };
    let seq = p.seq;
    let mut frames: Vec<CanFrame> = Vec::new();
    for item in p {
        match item {
            Ok(Item::Frame(f)) => frames.push(f),
            Ok(Item::Skipped { .. }) => {}
            Err(_) => break,
        }
    }
    let mut out = vec![0u8; cannelloni::packet_len(&frames)];
    let n = cannelloni::encode_packet(seq, &frames, &mut out).unwrap();
    let again: Vec<_> = cannelloni::decode_packet(&out[..n]).unwrap().collect();
    let want: Vec<_> = frames.iter().map(|f| Ok(Item::Frame(*f))).collect();
    assert_eq!(again, want);
});

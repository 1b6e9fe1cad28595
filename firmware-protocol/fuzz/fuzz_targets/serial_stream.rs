//! The serial frame decoder fed arbitrary bytes in arbitrary chunks: must
//! never panic, must consume at least one byte per call, and every frame it
//! returns must re-encode to a frame that decodes to itself.
//!
//! Control byte: bits 0..6 chunk size, bit 7 structured mode, in which the
//! rest is read as records `[type, len, payload…]` that are framed with a
//! *valid* CRC and stuffing — so that the payload decoders are reached, not
//! only the CRC check — with an optional bit flip per record.
#![no_main]

use firmware_protocol::serial::{
    CRC32C, DecodeOutcome, FrameDecoder, MAX_WIRE_FRAME, PROTOCOL_MAJOR, decode_frame, encode_frame,
};
use libfuzzer_sys::fuzz_target;

fn structured(mut rest: &[u8]) -> Vec<u8> {
    let mut stream = Vec::new();
    let mut seq: u16 = 0;
    while let [t, len, tail @ ..] = rest {
        let n = usize::from(*len & 0x7F).min(tail.len());
        let (payload, after) = tail.split_at(n);
        let mut raw = vec![PROTOCOL_MAJOR, *t];
        raw.extend_from_slice(&seq.to_le_bytes());
        raw.extend_from_slice(payload);
        let crc = CRC32C.checksum(&raw);
        raw.extend_from_slice(&crc.to_le_bytes());
        if *len & 0x80 != 0 && !raw.is_empty() {
            // Flip one bit chosen by the payload length and type.
            let bit = (usize::from(*t) * 7 + n) % (raw.len() * 8);
            raw[bit / 8] ^= 1 << (bit % 8);
        }
        let mut out = vec![0u8; cobs::max_encoding_length(raw.len()) + 1];
        let k = cobs::encode(&raw, &mut out);
        out.truncate(k);
        out.push(0);
        stream.extend_from_slice(&out);
        seq = seq.wrapping_add(1);
        rest = after;
    }
    stream
}

fuzz_target!(|data: &[u8]| {
    let (ctl, rest) = match data.split_first() {
        Some((c, r)) => (*c, r),
        None => return,
    };
    let chunk = usize::from(ctl & 0x7F).max(1);
    let owned;
    let input_all: &[u8] = if ctl & 0x80 != 0 {
        owned = structured(rest);
        &owned
    } else {
        rest
    };
    let mut dec = FrameDecoder::new();
    for piece in input_all.chunks(chunk) {
        let mut input = piece;
        while !input.is_empty() {
            let fed = dec.feed(input);
            assert!(fed.consumed >= 1 && fed.consumed <= input.len());
            input = &input[fed.consumed..];
            if let DecodeOutcome::Frame(frame) = fed.outcome {
                let mut out = [0u8; MAX_WIRE_FRAME];
                let n = encode_frame(frame.seq, &frame.msg, &mut out).expect("re-encode");
                match decode_frame(&out[..n]) {
                    DecodeOutcome::Frame(again) => {
                        // Bit-exact (NaN payloads compare by bits).
                        let mut a = [0u8; MAX_WIRE_FRAME];
                        let m = encode_frame(again.seq, &again.msg, &mut a).expect("re-encode");
                        assert_eq!(&a[..m], &out[..n]);
                    }
                    other => panic!("re-encoded frame decodes to {other:?}"),
                }
            }
        }
    }
    let _ = decode_frame(rest);
});

//! The cannelloni TCP stream decoder on arbitrary bytes in arbitrary
//! chunks (with and without the handshake): must never panic, must consume
//! at least one byte per call, frames must re-encode to what decodes alike.
#![no_main]

use firmware_protocol::cannelloni::{self, Item, StreamDecoder, StreamOutcome};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let (ctl, rest) = match data.split_first() {
        Some((c, r)) => (*c, r),
        None => return,
    };
    let chunk = usize::from(ctl & 0x7F).max(1);
    let mut dec = if ctl & 0x80 != 0 {
        StreamDecoder::negotiated()
    } else {
        StreamDecoder::new()
    };
    let mut stream = Vec::new();
    if ctl & 0x80 == 0 {
        // Give the handshake a chance half of the time.
        if rest.first().is_some_and(|b| b & 1 == 0) {
            stream.extend_from_slice(cannelloni::HANDSHAKE);
        }
    }
    stream.extend_from_slice(rest);
    for piece in stream.chunks(chunk) {
        let mut input = piece;
        while !input.is_empty() {
            let fed = dec.feed(input);
            assert!(fed.consumed >= 1 && fed.consumed <= input.len());
            input = &input[fed.consumed..];
            if let StreamOutcome::Item(Item::Frame(f)) = fed.outcome {
                let mut b = [0u8; cannelloni::MAX_ENCODED_FRAME];
                let n = cannelloni::encode_frame(&f, &mut b).unwrap();
                assert_eq!(
                    cannelloni::decode_frame(&b[..n]).unwrap(),
                    (Item::Frame(f), n)
                );
            }
        }
    }
});

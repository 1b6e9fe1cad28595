//! Property tests of the serial layer: round trips, arbitrary input,
//! arbitrary chunking, bit flips, sequence tracking.

mod strategies;
use strategies::*;

use firmware_protocol::serial::*;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn every_message_round_trips(seq in any::<u16>(), msg in message()) {
        let w = wire(seq, &msg);
        prop_assert!(w.len() <= MAX_WIRE_FRAME);
        prop_assert_eq!(w.iter().filter(|&&b| b == 0).count(), 1);
        prop_assert_eq!(*w.last().unwrap(), 0);
        let mut dec = FrameDecoder::new();
        let fed = dec.feed(&w);
        prop_assert_eq!(fed.consumed, w.len());
        prop_assert_eq!(fed.outcome, DecodeOutcome::Frame(Frame { seq, msg }));
        prop_assert_eq!(decode_frame(&w), DecodeOutcome::Frame(Frame { seq, msg }));
        // The payload codec alone.
        let mut p = [0u8; MAX_PAYLOAD];
        let n = msg.encode_payload(&mut p).unwrap();
        prop_assert_eq!(n, msg.payload_len());
        prop_assert_eq!(Message::decode_payload(msg.type_id(), &p[..n]), Ok(Some(msg)));
    }

    #[test]
    fn encoder_never_overruns_a_small_buffer(seq in any::<u16>(), msg in message(), len in 0usize..80) {
        let mut out = vec![0u8; len];
        match encode_frame(seq, &msg, &mut out) {
            Ok(n) => prop_assert!(n <= len),
            Err(EncodeError::BufferTooSmall { needed }) => prop_assert!(needed > len),
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(data in prop::collection::vec(any::<u8>(), 0..2048),
                                   cuts in prop::collection::vec(any::<usize>(), 0..16)) {
        let mut dec = FrameDecoder::new();
        let outcomes = feed_chunks(&mut dec, &data, &cuts);
        // At most one outcome per delimiter.
        prop_assert!(outcomes.len() <= data.iter().filter(|&&b| b == 0).count());
        prop_assert!(dec.buffered() <= MAX_ACCEPTED_FRAME);
        let _ = decode_frame(&data);
        let _ = decode_raw(&data);
    }

    #[test]
    fn arbitrary_bytes_with_zeros_never_panic(data in prop::collection::vec(prop_oneof![Just(0u8), any::<u8>()], 0..1024)) {
        let mut dec = FrameDecoder::new();
        let _ = feed_chunks(&mut dec, &data, &[]);
    }

    #[test]
    fn split_frames_come_out_exactly(frames in prop::collection::vec((any::<u16>(), message()), 1..12),
                                     cuts in prop::collection::vec(any::<usize>(), 0..40),
                                     leading_zero in any::<bool>()) {
        let mut stream = Vec::new();
        if leading_zero {
            stream.push(0);
        }
        for (seq, msg) in &frames {
            stream.extend(wire(*seq, msg));
        }
        let mut dec = FrameDecoder::new();
        let got = feed_chunks(&mut dec, &stream, &cuts);
        let want: Vec<_> = frames.iter().map(|&(seq, msg)| DecodeOutcome::Frame(Frame { seq, msg })).collect();
        prop_assert_eq!(got, want);
        prop_assert_eq!(dec.buffered(), 0);
    }

    #[test]
    fn a_flipped_bit_never_yields_a_wrong_frame(msg in message(), bit in any::<usize>(),
                                                cuts in prop::collection::vec(any::<usize>(), 0..8)) {
        let mut bad = wire(1, &msg);
        let bit = bit % (bad.len() * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        let good1 = wire(100, &firmware_protocol::serial::Message::StartStreaming);
        let good2 = wire(101, &firmware_protocol::serial::Message::StopStreaming);
        let mut stream = bad.clone();
        stream.extend(&good1);
        stream.extend(&good2);
        let mut dec = FrameDecoder::new();
        let got = feed_chunks(&mut dec, &stream, &cuts);
        let ok1 = DecodeOutcome::Frame(Frame { seq: 100, msg: Message::StartStreaming });
        let ok2 = DecodeOutcome::Frame(Frame { seq: 101, msg: Message::StopStreaming });
        for o in &got {
            if let DecodeOutcome::Frame(_) = o {
                prop_assert!(*o == ok1 || *o == ok2, "wrong frame {:?} from flipping bit {}", o, bit);
            }
        }
        // Back in step: the last good frame always arrives.
        prop_assert_eq!(got.last(), Some(&ok2));
        // Unless the delimiter itself was hit, the first good frame too and
        // the damaged one is reported as an error, not dropped silently.
        if bit / 8 != bad.len() - 1 {
            prop_assert!(got.contains(&ok1));
            prop_assert!(!matches!(got[0], DecodeOutcome::Frame(_)));
        }
    }

    #[test]
    fn seq_tracker_counts_what_was_dropped(start in any::<u16>(), steps in prop::collection::vec(1u16..50, 1..200)) {
        let mut t = SeqTracker::frames();
        let mut seq = start;
        let mut lost = 0u64;
        prop_assert_eq!(t.observe(seq as u32), SeqEvent::First);
        for s in &steps {
            seq = seq.wrapping_add(*s);
            lost += u64::from(*s - 1);
            let e = t.observe(seq as u32);
            if *s == 1 {
                prop_assert_eq!(e, SeqEvent::InOrder);
            } else {
                prop_assert_eq!(e, SeqEvent::Gap { lost: u32::from(*s - 1) });
            }
        }
        prop_assert_eq!(t.lost, lost);
        prop_assert_eq!(t.received, steps.len() as u64 + 1);
        // A repeat is stale and does not move the expectation.
        prop_assert_eq!(t.observe(seq as u32), SeqEvent::Stale);
        prop_assert_eq!(t.observe(seq.wrapping_add(1) as u32), SeqEvent::InOrder);
    }
}

#[test]
fn seq_tracker_wraps_at_its_width() {
    let mut t = SeqTracker::frames();
    t.observe(0xFFFE);
    assert_eq!(t.observe(0xFFFF), SeqEvent::InOrder);
    assert_eq!(t.observe(0x0000), SeqEvent::InOrder);
    assert_eq!(t.observe(0x0003), SeqEvent::Gap { lost: 2 });
    let mut s = SeqTracker::samples();
    s.observe(u32::MAX);
    assert_eq!(s.observe(0), SeqEvent::InOrder);
}

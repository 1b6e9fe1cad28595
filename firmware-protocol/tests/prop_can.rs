//! Property tests of the CAN side: CiA 301 services, PDOs and CiA 402
//! round trips; decoders fed arbitrary frames never panic; cannelloni
//! packets and streams round trip under arbitrary chunking.

mod strategies;
use strategies::*;

use firmware_protocol::can::{self, CanFrame, Emcy, NmtCommand, NmtState};
use firmware_protocol::cannelloni::{self, Item, StreamDecoder, StreamOutcome};
use firmware_protocol::cia402::{self, BringUp, State};
use firmware_protocol::pdo::{DaqPdo, DriveRpdo1, DriveTpdo1, DriveTpdo2};
use firmware_protocol::sdo::{AbortCode, ObjectAddr, SdoData, SdoRequest, SdoResponse};
use proptest::prelude::*;

fn addr() -> impl Strategy<Value = ObjectAddr> {
    (any::<u16>(), any::<u8>()).prop_map(|(i, s)| ObjectAddr::new(i, s))
}

fn sdo_data() -> impl Strategy<Value = SdoData> {
    prop::collection::vec(any::<u8>(), 1..=4).prop_map(|v| SdoData::from_slice(&v).unwrap())
}

fn node() -> impl Strategy<Value = u8> {
    1u8..=127
}

fn request() -> impl Strategy<Value = SdoRequest> {
    prop_oneof![
        (addr(), sdo_data()).prop_map(|(addr, data)| SdoRequest::Download { addr, data }),
        addr().prop_map(|addr| SdoRequest::Upload { addr }),
        (addr(), any::<u32>()).prop_map(|(addr, c)| SdoRequest::Abort {
            addr,
            code: AbortCode(c)
        }),
    ]
}

fn response() -> impl Strategy<Value = SdoResponse> {
    prop_oneof![
        addr().prop_map(|addr| SdoResponse::DownloadAck { addr }),
        (addr(), sdo_data()).prop_map(|(addr, data)| SdoResponse::Upload { addr, data }),
        (addr(), any::<u32>()).prop_map(|(addr, c)| SdoResponse::Abort {
            addr,
            code: AbortCode(c)
        }),
    ]
}

fn nmt_command() -> impl Strategy<Value = NmtCommand> {
    prop::sample::select(vec![
        NmtCommand::Start,
        NmtCommand::Stop,
        NmtCommand::PreOperational,
        NmtCommand::ResetNode,
        NmtCommand::ResetCommunication,
    ])
}

fn nmt_state() -> impl Strategy<Value = NmtState> {
    prop::sample::select(vec![
        NmtState::BootUp,
        NmtState::Stopped,
        NmtState::Operational,
        NmtState::PreOperational,
    ])
}

fn daq_pdo() -> impl Strategy<Value = DaqPdo> {
    prop_oneof![
        (any::<u32>(), f()).prop_map(|(seq, force_n)| DaqPdo::Quad { seq, force_n }),
        (any::<u16>(), any::<i16>(), any::<i16>(), any::<i16>()).prop_map(|(seq, ml_dn, ap_dn, si_dn)| DaqPdo::Pf {
            seq,
            ml_dn,
            ap_dn,
            si_dn
        }),
        (any::<u16>(), any::<u16>(), any::<u16>(), any::<i16>()).prop_map(
            |(cycle, step, steps_per_cycle, flexion_cdeg)| {
                DaqPdo::Step {
                    cycle,
                    step,
                    steps_per_cycle,
                    flexion_cdeg,
                }
            }
        ),
    ]
}

fn all_decoders(f: &CanFrame) {
    let _ = can::classify(f.id);
    let _ = can::decode_nmt(f);
    let _ = can::decode_sync(f);
    let _ = can::decode_heartbeat(f);
    let _ = Emcy::decode(f);
    let _ = SdoRequest::decode(f);
    let _ = SdoResponse::decode(f);
    let _ = DriveRpdo1::decode(f);
    let _ = DriveTpdo1::decode(f);
    let _ = DriveTpdo2::decode(f);
    let _ = DaqPdo::decode(f);
    let _ = f.data();
    let _ = f.is_valid();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn sdo_round_trips(n in node(), req in request(), resp in response()) {
        let f = req.encode(n).unwrap();
        prop_assert_eq!(f.id, 0x600 + n as u16);
        prop_assert_eq!(f.len, 8);
        prop_assert_eq!(SdoRequest::decode(&f).unwrap(), (n, req));
        let f = resp.encode(n).unwrap();
        prop_assert_eq!(f.id, 0x580 + n as u16);
        prop_assert_eq!(SdoResponse::decode(&f).unwrap(), (n, resp));
        let kinds_match = matches!(
            (resp, req),
            (SdoResponse::DownloadAck { .. }, SdoRequest::Download { .. })
                | (SdoResponse::Upload { .. }, SdoRequest::Upload { .. })
                | (SdoResponse::Abort { .. }, _)
        );
        prop_assert_eq!(resp.answers(&req), resp.addr() == req.addr() && kinds_match);
    }

    #[test]
    fn cia301_round_trips(n in node(), all in 0u8..=127, cmd in nmt_command(), st in nmt_state(),
                          code in any::<u16>(), reg in any::<u8>(), m in any::<[u8; 5]>(), counter in proptest::option::of(any::<u8>())) {
        prop_assert_eq!(can::decode_nmt(&can::nmt(cmd, all).unwrap()).unwrap(), (cmd, all));
        prop_assert_eq!(can::decode_heartbeat(&can::heartbeat(n, st).unwrap()).unwrap(), (n, st));
        prop_assert_eq!(can::decode_sync(&can::sync(counter)).unwrap(), counter);
        let e = Emcy { node: n, error_code: code, error_register: reg, manufacturer: m };
        prop_assert_eq!(Emcy::decode(&e.encode().unwrap()).unwrap(), e);
        let _ = e.class();
    }

    #[test]
    fn pdo_round_trips(n in node(), cw in any::<u16>(), v in any::<i32>(), p in any::<i32>(), t in any::<i16>(), daq in daq_pdo()) {
        let r = DriveRpdo1 { controlword: cw, target_velocity: v };
        prop_assert_eq!(DriveRpdo1::decode(&r.encode(n).unwrap()).unwrap(), (n, r));
        let t1 = DriveTpdo1 { statusword: cw, position_actual: p };
        prop_assert_eq!(DriveTpdo1::decode(&t1.encode(n).unwrap()).unwrap(), (n, t1));
        let t2 = DriveTpdo2 { velocity_actual: v, torque_actual: t };
        prop_assert_eq!(DriveTpdo2::decode(&t2.encode(n).unwrap()).unwrap(), (n, t2));
        prop_assert_eq!(DaqPdo::decode(&daq.encode(n).unwrap()).unwrap(), (n, daq));
    }

    #[test]
    fn decoders_never_panic_on_any_frame(f in wild_can_frame()) {
        all_decoders(&f);
    }

    #[test]
    fn decoders_never_panic_on_valid_frames(f in can_frame()) {
        prop_assert!(f.is_valid());
        all_decoders(&f);
    }

    #[test]
    fn statusword_decoding_is_consistent(sw in any::<u16>()) {
        if let Some(st) = State::from_statusword(sw) {
            prop_assert_eq!(State::from_statusword(st.statusword()), Some(st));
            // Bits outside 0..6 do not matter.
            prop_assert_eq!(State::from_statusword((sw & 0x7F) | 0x0200), Some(st));
        }
    }

    #[test]
    fn bring_up_converges_from_any_state(sw in any::<u16>(), last in any::<u16>()) {
        let Some(mut state) = State::from_statusword(sw) else { return Ok(()) };
        let mut last = last;
        for _ in 0..12 {
            match cia402::next_controlword(state, last) {
                BringUp::Done => break,
                // The drive's own transitions: 0/1 and 13/14.
                BringUp::Wait => {
                    state = match state {
                        State::NotReadyToSwitchOn => State::SwitchOnDisabled,
                        State::FaultReactionActive => State::Fault,
                        s => s,
                    }
                }
                BringUp::Send(cw) => {
                    if let Some(next) = cia402::transition(state, last, cw) {
                        state = next;
                    }
                    last = cw;
                }
            }
        }
        prop_assert_eq!(state, State::OperationEnabled);
    }

    #[test]
    fn cannelloni_packets_round_trip(seq in any::<u8>(), frames in prop::collection::vec(can_frame(), 0..40)) {
        let mut out = vec![0u8; cannelloni::packet_len(&frames)];
        let n = cannelloni::encode_packet(seq, &frames, &mut out).unwrap();
        prop_assert_eq!(n, out.len());
        let p = cannelloni::decode_packet(&out).unwrap();
        prop_assert_eq!(p.seq, seq);
        prop_assert_eq!(p.count as usize, frames.len());
        let got: Vec<_> = p.collect();
        let want: Vec<_> = frames.iter().map(|f| Ok(Item::Frame(*f))).collect();
        prop_assert_eq!(got, want);
        // One byte short always fails, never panics.
        if n > cannelloni::PACKET_HEADER_LEN {
            let items: Vec<_> = cannelloni::decode_packet(&out[..n - 1]).unwrap().collect();
            prop_assert_eq!(items.last(), Some(&Err(cannelloni::Error::Truncated)));
        }
    }

    #[test]
    fn cannelloni_stream_round_trips(frames in prop::collection::vec(can_frame(), 0..40),
                                     cuts in prop::collection::vec(any::<usize>(), 0..30)) {
        let mut stream = cannelloni::HANDSHAKE.to_vec();
        for f in &frames {
            let mut b = [0u8; cannelloni::MAX_ENCODED_CLASSIC];
            let n = cannelloni::encode_frame(f, &mut b).unwrap();
            stream.extend_from_slice(&b[..n]);
        }
        let mut points: Vec<usize> = cuts.iter().map(|c| c % (stream.len() + 1)).collect();
        points.extend([0, stream.len()]);
        points.sort_unstable();
        let mut d = StreamDecoder::new();
        let mut got = Vec::new();
        for w in points.windows(2) {
            let mut chunk = &stream[w[0]..w[1]];
            while !chunk.is_empty() {
                let fed = d.feed(chunk);
                prop_assert!(fed.consumed >= 1 && fed.consumed <= chunk.len());
                chunk = &chunk[fed.consumed..];
                match fed.outcome {
                    StreamOutcome::Incomplete => {}
                    StreamOutcome::Item(Item::Frame(f)) => got.push(f),
                    StreamOutcome::Handshake => prop_assert!(got.is_empty()),
                    o => prop_assert!(false, "unexpected {:?}", o),
                }
            }
        }
        prop_assert_eq!(got, frames);
        prop_assert!(d.is_negotiated());
    }

    #[test]
    fn cannelloni_decoders_never_panic(data in prop::collection::vec(any::<u8>(), 0..600),
                                       negotiated in any::<bool>()) {
        let mut d = if negotiated { StreamDecoder::negotiated() } else { StreamDecoder::new() };
        let mut rest = &data[..];
        while !rest.is_empty() {
            let fed = d.feed(rest);
            prop_assert!(fed.consumed >= 1 && fed.consumed <= rest.len());
            rest = &rest[fed.consumed..];
        }
        if let Ok(p) = cannelloni::decode_packet(&data) {
            for item in p {
                let _ = item;
            }
        }
        let _ = cannelloni::decode_frame(&data);
    }
}

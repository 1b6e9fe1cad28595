//! proptest strategies for every message type (floats without NaN, so that
//! `PartialEq` is a faithful round-trip check; NaN bit patterns are carried
//! unchanged but compare unequal).
#![allow(dead_code)]

use firmware_protocol::can::CanFrame;
use firmware_protocol::serial::*;
use firmware_protocol::*;
use proptest::prelude::*;

/// Any f32 but NaN.
pub fn f() -> impl Strategy<Value = f32> {
    prop_oneof![
        prop::num::f32::NORMAL | prop::num::f32::SUBNORMAL | prop::num::f32::ZERO | prop::num::f32::INFINITE,
        (-2000.0f32..2000.0),
    ]
}

/// Any protocol version.
pub fn version() -> impl Strategy<Value = ProtocolVersion> {
    (any::<u8>(), any::<u8>()).prop_map(|(major, minor)| ProtocolVersion { major, minor })
}

/// Any firmware version.
pub fn fw() -> impl Strategy<Value = FirmwareVersion> {
    (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(major, minor, patch)| FirmwareVersion { major, minor, patch })
}

/// Any serial message (canonical enum codes).
pub fn message() -> impl Strategy<Value = Message> {
    let wrench = [f(), f(), f(), f(), f(), f()].prop_map(Wrench::from);
    let joints = [f(), f(), f(), f(), f(), f()].prop_map(JointCoords::from);
    prop_oneof![
        (version(), any::<u8>(), fw()).prop_map(|(protocol, k, firmware)| Message::Hello(Hello {
            protocol,
            kind: DeviceKind::from_code(k),
            firmware
        })),
        (version(), any::<u8>(), fw(), any::<u8>()).prop_map(|(protocol, k, firmware, s)| {
            Message::HelloAck(HelloAck {
                protocol,
                kind: DeviceKind::from_code(k),
                firmware,
                status: HandshakeStatus::from_code(s),
            })
        }),
        any::<u8>().prop_map(|channels| Message::Tare(Tare { channels })),
        Just(Message::StartStreaming),
        Just(Message::StopStreaming),
        any::<u32>().prop_map(|rate_hz| Message::SetSampleRate(SetSampleRate { rate_hz })),
        (any::<u16>(), any::<u8>(), any::<u8>()).prop_map(|(command_seq, command_type, s)| {
            Message::CommandAck(CommandAck {
                command_seq,
                command_type,
                status: CommandStatus::from_code(s),
            })
        }),
        (any::<u32>(), any::<u64>(), f()).prop_map(|(seq, t_us, force_n)| Message::QuadLoad(QuadLoadSample {
            seq,
            t_us,
            force_n
        })),
        (any::<u32>(), any::<u64>(), f(), f(), f()).prop_map(|(seq, t_us, ml_n, ap_n, si_n)| {
            Message::PfLoad(PfLoadSample {
                seq,
                t_us,
                ml_n,
                ap_n,
                si_n,
            })
        }),
        (any::<u64>(), any::<u32>(), any::<u32>(), any::<u32>(), f()).prop_map(
            |(t_us, cycle, step, steps_per_cycle, flexion_cmd_deg)| Message::VivoStep(VivoStep {
                t_us,
                cycle,
                step,
                steps_per_cycle,
                flexion_cmd_deg
            })
        ),
        (any::<u32>(), any::<u64>(), wrench, joints).prop_map(|(seq, t_us, tibial_load, kinematics)| {
            Message::VivoState(VivoState {
                seq,
                t_us,
                tibial_load,
                kinematics,
            })
        }),
        (
            any::<u32>(),
            any::<u64>(),
            0u8..3,
            any::<bool>(),
            [f(), f(), f(), f()],
            [f(), f(), f()],
            f()
        )
            .prop_map(
                |(frame, t_us, b, visible, q_wxyz, t_mm, rms_mm)| Message::Tracker(TrackerFrame {
                    frame,
                    t_us,
                    body: RigidBody::from_code(b).unwrap(),
                    visible,
                    pose: Pose { q_wxyz, t_mm },
                    rms_mm,
                })
            ),
        (any::<u64>(), 0u8..5, any::<u16>(), any::<u8>()).prop_map(|(t_us, s, code, register)| {
            Message::Fault(DeviceFault {
                t_us,
                source: fault_source(s).unwrap(),
                code,
                register,
            })
        }),
    ]
}

/// Any classic frame, valid or not as the CiA services see it.
pub fn can_frame() -> impl Strategy<Value = CanFrame> {
    (0u16..=0x7FF, any::<bool>(), 0u8..=8, any::<[u8; 8]>()).prop_map(|(id, rtr, len, data)| {
        if rtr {
            CanFrame::remote(id, len).unwrap()
        } else {
            CanFrame::new(id, &data[..len as usize]).unwrap()
        }
    })
}

/// Any frame a decoder might be handed, including out-of-range fields.
pub fn wild_can_frame() -> impl Strategy<Value = CanFrame> {
    (any::<u16>(), any::<bool>(), any::<u8>(), any::<[u8; 8]>()).prop_map(|(id, rtr, len, data)| CanFrame {
        id,
        rtr,
        len,
        data,
    })
}

/// The wire bytes of one frame.
pub fn wire(seq: u16, msg: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE_FRAME];
    let n = encode_frame(seq, msg, &mut out).unwrap();
    out[..n].to_vec()
}

/// Feeds `chunks` and returns every non-Incomplete outcome.
pub fn feed_chunks(dec: &mut FrameDecoder, data: &[u8], cuts: &[usize]) -> Vec<DecodeOutcome> {
    let mut points: Vec<usize> = cuts.iter().map(|c| c % (data.len() + 1)).collect();
    points.push(0);
    points.push(data.len());
    points.sort_unstable();
    let mut out = Vec::new();
    for w in points.windows(2) {
        let mut chunk = &data[w[0]..w[1]];
        while !chunk.is_empty() {
            let fed = dec.feed(chunk);
            assert!(fed.consumed >= 1 && fed.consumed <= chunk.len());
            chunk = &chunk[fed.consumed..];
            if !matches!(fed.outcome, DecodeOutcome::Incomplete) {
                out.push(fed.outcome);
            }
        }
    }
    out
}

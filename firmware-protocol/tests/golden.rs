//! Golden byte vectors, written by hand from `SPEC.md`: every serial
//! message, every CiA 301 / CiA 402 frame kind the daemon uses, and the
//! cannelloni forms. Serial vectors are given as the raw header + payload
//! bytes; the CRC and stuffing are applied by the independent reference
//! implementations in `common.rs` (and two vectors are fully literal).

mod common;
use common::{hex, ref_crc32c, wire_of};

use firmware_protocol::can::{self, CanFrame, CobKind, Emcy, NmtCommand, NmtState};
use firmware_protocol::cannelloni::{self, Item, SkipReason, StreamDecoder, StreamOutcome};
use firmware_protocol::cia402::{self, BringUp, Command, State};
use firmware_protocol::pdo::{
    DaqPdo, DriveRpdo1, DriveRpdo1Torque, DriveScaling, DriveTpdo1, DriveTpdo2, drive_pdo_config,
};
use firmware_protocol::sdo::{AbortCode, ObjectAddr, SdoData, SdoError, SdoRequest, SdoResponse};
use firmware_protocol::serial::*;
use firmware_protocol::*;

// ------------------------------------------------------------------ serial

fn check_serial(raw: &str, seq: u16, msg: Message) {
    let raw = hex(raw);
    let wire = wire_of(&raw);
    let mut out = [0u8; MAX_WIRE_FRAME];
    let n = encode_frame(seq, &msg, &mut out).expect("encode");
    assert_eq!(&out[..n], &wire[..], "encoding of {msg:?}");
    let mut dec = FrameDecoder::new();
    let fed = dec.feed(&wire);
    assert_eq!(fed.consumed, wire.len());
    assert_eq!(fed.outcome, DecodeOutcome::Frame(Frame { seq, msg }));
}

#[test]
fn crc_reference_matches_catalogue_check_value() {
    assert_eq!(ref_crc32c(b"123456789"), 0xE306_9283);
    assert_eq!(CRC32C.checksum(b"123456789"), 0xE306_9283);
}

#[test]
fn start_streaming_fully_literal() {
    // SPEC.md §2.2: raw 01 11 00 00, CRC 0x40C10E8B, stuffed, delimited.
    let wire = hex("03 01 11 01 05 8B 0E C1 40 00");
    let mut out = [0u8; MAX_WIRE_FRAME];
    let n = encode_frame(0, &Message::StartStreaming, &mut out).unwrap();
    assert_eq!(&out[..n], &wire[..]);
    assert_eq!(wire_of(&hex("01 11 00 00")), wire);
}

#[test]
fn hello_fully_literal() {
    // Raw 01 01 00 00 | 01 00 00 00 01 00, CRC 0x2027AEE8 (LE E8 AE 27 20).
    // Zero runs: [01 01] [] [01] [] [] [01] [E8 AE 27 20].
    let wire = hex("03 01 01 01 02 01 01 01 02 01 05 E8 AE 27 20 00");
    let msg = Message::Hello(Hello {
        protocol: ProtocolVersion { major: 1, minor: 0 },
        kind: DeviceKind::Host,
        firmware: FirmwareVersion {
            major: 0,
            minor: 1,
            patch: 0,
        },
    });
    let mut out = [0u8; MAX_WIRE_FRAME];
    let n = encode_frame(0, &msg, &mut out).unwrap();
    assert_eq!(&out[..n], &wire[..]);
    check_serial("01 01 00 00  01 00 00 00 01 00", 0, msg);
}

#[test]
fn hello_ack() {
    check_serial(
        "01 02 01 00  01 00 01 02 03 04 00",
        1,
        Message::HelloAck(HelloAck {
            protocol: ProtocolVersion { major: 1, minor: 0 },
            kind: DeviceKind::DaqBoard,
            firmware: FirmwareVersion {
                major: 2,
                minor: 3,
                patch: 4,
            },
            status: HandshakeStatus::Accepted,
        }),
    );
    check_serial(
        "01 02 02 00  02 05 02 01 00 00 01",
        2,
        Message::HelloAck(HelloAck {
            protocol: ProtocolVersion { major: 2, minor: 5 },
            kind: DeviceKind::TrackerBridge,
            firmware: FirmwareVersion {
                major: 1,
                minor: 0,
                patch: 0,
            },
            status: HandshakeStatus::IncompatibleVersion,
        }),
    );
}

#[test]
fn commands() {
    check_serial(
        "01 10 02 00  03",
        2,
        Message::Tare(Tare {
            channels: tare_channels::QUAD | tare_channels::PF,
        }),
    );
    check_serial("01 11 00 00", 0, Message::StartStreaming);
    check_serial("01 12 34 12", 0x1234, Message::StopStreaming);
    check_serial(
        "01 13 03 00  E8 03 00 00",
        3,
        Message::SetSampleRate(SetSampleRate { rate_hz: 1000 }),
    );
    check_serial(
        "01 14 00 01  03 00 13 02",
        0x0100,
        Message::CommandAck(CommandAck {
            command_seq: 3,
            command_type: msg_type::SET_SAMPLE_RATE,
            status: CommandStatus::BadArgument,
        }),
    );
}

#[test]
fn quad_load_sample() {
    // 100.0 = 0x42C80000; seq and t_us chosen to show the byte order.
    check_serial(
        "01 20 FF FF  44 33 22 11  08 07 06 05 04 03 02 01  00 00 C8 42",
        0xFFFF,
        Message::QuadLoad(QuadLoadSample {
            seq: 0x1122_3344,
            t_us: 0x0102_0304_0506_0708,
            force_n: 100.0,
        }),
    );
    // Fully literal, computed independently (see SPEC.md §2): the zero run
    // 00 00 inside the force turns into codes 01 07.
    let wire = hex("11 01 20 FF FF 44 33 22 11 08 07 06 05 04 03 02 01 01 07 C8 42 C0 5A 11 5A 00");
    assert_eq!(
        wire_of(&hex("01 20 FF FF 44 33 22 11 08 07 06 05 04 03 02 01 00 00 C8 42")),
        wire
    );
}

#[test]
fn pf_load_sample() {
    // t_us 1 000 000 = 0x0F4240; -10.0 = 0xC1200000, 1000.0 = 0x447A0000, 0.5 = 0x3F000000.
    check_serial(
        "01 21 07 00  01 00 00 00  40 42 0F 00 00 00 00 00  00 00 20 C1  00 00 7A 44  00 00 00 3F",
        7,
        Message::PfLoad(PfLoadSample {
            seq: 1,
            t_us: 1_000_000,
            ml_n: -10.0,
            ap_n: 1000.0,
            si_n: 0.5,
        }),
    );
}

#[test]
fn vivo_step() {
    // cycle 2, step 250 = 0xFA, steps 1000 = 0x3E8, 60.0 = 0x42700000.
    check_serial(
        "01 22 08 00  40 42 0F 00 00 00 00 00  02 00 00 00  FA 00 00 00  E8 03 00 00  00 00 70 42",
        8,
        Message::VivoStep(VivoStep {
            t_us: 1_000_000,
            cycle: 2,
            step: 250,
            steps_per_cycle: 1000,
            flexion_cmd_deg: 60.0,
        }),
    );
}

#[test]
fn vivo_state() {
    // 1.0 3F800000, -1.0 BF800000, -200.0 C3480000, 0.5 3F000000,
    // 0.25 3E800000, 2.0 40000000, 60.0 42700000, 1.5 3FC00000,
    // -5.0 C0A00000, 3.0 40400000, 4.0 40800000, 8.0 41000000.
    check_serial(
        "01 23 09 00  05 00 00 00  08 07 06 05 04 03 02 01 \
         00 00 80 3F  00 00 80 BF  00 00 48 C3  00 00 00 3F  00 00 80 3E  00 00 00 40 \
         00 00 70 42  00 00 C0 3F  00 00 A0 C0  00 00 40 40  00 00 80 40  00 00 00 41",
        9,
        Message::VivoState(VivoState {
            seq: 5,
            t_us: 0x0102_0304_0506_0708,
            tibial_load: Wrench {
                fx_n: 1.0,
                fy_n: -1.0,
                fz_n: -200.0,
                mx_nm: 0.5,
                my_nm: 0.25,
                mz_nm: 2.0,
            },
            kinematics: JointCoords {
                flexion_deg: 60.0,
                varus_deg: 1.5,
                internal_deg: -5.0,
                ml_mm: 3.0,
                ap_mm: 4.0,
                si_mm: 8.0,
            },
        }),
    );
}

#[test]
fn tracker_frames() {
    // frame 100, patella (2), visible, q = [1, 0, 0, 0], t = [10, -10, 0.5]
    // (10.0 = 0x41200000), rms 0.25.
    check_serial(
        "01 24 0A 00  64 00 00 00  40 42 0F 00 00 00 00 00  02  01 \
         00 00 80 3F  00 00 00 00  00 00 00 00  00 00 00 00 \
         00 00 20 41  00 00 20 C1  00 00 00 3F  00 00 80 3E",
        10,
        Message::Tracker(TrackerFrame {
            frame: 100,
            t_us: 1_000_000,
            body: RigidBody::Patella,
            visible: true,
            pose: Pose {
                q_wxyz: [1.0, 0.0, 0.0, 0.0],
                t_mm: [10.0, -10.0, 0.5],
            },
            rms_mm: 0.25,
        }),
    );
    // Undetermined femur: visible byte 0, zero pose.
    check_serial(
        &format!(
            "01 24 0B 00  65 00 00 00  40 42 0F 00 00 00 00 00  00  00 {}",
            "00 ".repeat(32)
        ),
        11,
        Message::Tracker(TrackerFrame {
            frame: 101,
            t_us: 1_000_000,
            body: RigidBody::Femur,
            visible: false,
            ..Default::default()
        }),
    );
}

#[test]
fn device_fault() {
    check_serial(
        "01 30 0B 00  40 42 0F 00 00 00 00 00  00  10 23  03",
        11,
        Message::Fault(DeviceFault {
            t_us: 1_000_000,
            source: FaultSource::Drive,
            code: 0x2310,
            register: 0x03,
        }),
    );
    check_serial(
        "01 30 0C 00  40 42 0F 00 00 00 00 00  04  30 81  11",
        12,
        Message::Fault(DeviceFault {
            t_us: 1_000_000,
            source: FaultSource::Link,
            code: 0x8130,
            register: 0x11,
        }),
    );
}

fn decode_one(wire: &[u8]) -> DecodeOutcome {
    let mut dec = FrameDecoder::new();
    let fed = dec.feed(wire);
    assert_eq!(fed.consumed, wire.len());
    fed.outcome
}

#[test]
fn serial_rejections() {
    // Bad CRC: StartStreaming with the CRC's last byte changed.
    let bad = hex("03 01 11 01 05 8B 0E C1 41 00");
    assert!(matches!(
        decode_one(&bad),
        DecodeOutcome::BadCrc {
            computed: 0x40C1_0E8B,
            received: 0x41C1_0E8B
        }
    ));
    // Another major version, valid CRC.
    assert_eq!(
        decode_one(&wire_of(&hex("02 11 00 00"))),
        DecodeOutcome::VersionMismatch { version: 2 }
    );
    // Unknown type 0x7E with a 3-byte payload, valid CRC.
    assert_eq!(
        decode_one(&wire_of(&hex("01 7E 05 00  AA BB CC"))),
        DecodeOutcome::UnknownMessage {
            msg_type: 0x7E,
            seq: 5,
            len: 3
        }
    );
    // Known type, wrong length: Tare with 2 bytes.
    assert_eq!(
        decode_one(&wire_of(&hex("01 10 06 00  03 00"))),
        DecodeOutcome::Malformed(Malformed::Payload {
            msg_type: 0x10,
            seq: 6,
            error: PayloadError::WrongLength { expected: 1, got: 2 }
        })
    );
    // Tracker body 3, visible 2, fault source 5.
    let tracker = |body: &str, vis: &str| {
        wire_of(&hex(&format!(
            "01 24 00 00  00 00 00 00  00 00 00 00 00 00 00 00  {body} {vis} {}",
            "00 ".repeat(32)
        )))
    };
    let bad_field = |offset| {
        DecodeOutcome::Malformed(Malformed::Payload {
            msg_type: 0x24,
            seq: 0,
            error: PayloadError::BadField { offset },
        })
    };
    assert_eq!(decode_one(&tracker("03", "01")), bad_field(12));
    assert_eq!(decode_one(&tracker("00", "02")), bad_field(13));
    assert_eq!(
        decode_one(&wire_of(&hex("01 30 00 00  00 00 00 00 00 00 00 00  05  00 00  00"))),
        DecodeOutcome::Malformed(Malformed::Payload {
            msg_type: 0x30,
            seq: 0,
            error: PayloadError::BadField { offset: 8 }
        })
    );
    // Too short: a 3-byte frame "AA BB CC" stuffed as 04 AA BB CC.
    assert_eq!(
        decode_one(&hex("04 AA BB CC 00")),
        DecodeOutcome::Malformed(Malformed::TooShort { len: 3 })
    );
    // Invalid COBS: code 0x05 but only 2 bytes follow.
    assert_eq!(
        decode_one(&hex("05 AA BB 00")),
        DecodeOutcome::Malformed(Malformed::Cobs)
    );
    // Too long: 300 non-zero bytes then the delimiter.
    let mut long = vec![0x01u8; 300];
    long.push(0);
    assert_eq!(decode_one(&long), DecodeOutcome::TooLong);
}

#[test]
fn resynchronises_after_garbage() {
    let good = hex("03 01 11 01 05 8B 0E C1 40 00");
    let mut stream = hex("FF 13 37 00 00");
    stream.extend_from_slice(&good);
    let mut dec = FrameDecoder::new();
    let outcomes: Vec<_> = dec.decode_all(&stream).collect();
    assert_eq!(outcomes.len(), 2);
    assert!(matches!(outcomes[0], DecodeOutcome::Malformed(_)));
    assert_eq!(
        outcomes[1],
        DecodeOutcome::Frame(Frame {
            seq: 0,
            msg: Message::StartStreaming
        })
    );
}

// ------------------------------------------------------------------ CAN

fn frame(id: u16, data: &str) -> CanFrame {
    CanFrame::new(id, &hex(data)).unwrap()
}

#[test]
fn nmt_frames() {
    let cases = [
        (NmtCommand::Start, 5, "01 05"),
        (NmtCommand::Stop, 0, "02 00"),
        (NmtCommand::PreOperational, 1, "80 01"),
        (NmtCommand::ResetNode, 127, "81 7F"),
        (NmtCommand::ResetCommunication, 0, "82 00"),
    ];
    for (cmd, node, data) in cases {
        let f = frame(0x000, data);
        assert_eq!(can::nmt(cmd, node).unwrap(), f);
        assert_eq!(can::decode_nmt(&f).unwrap(), (cmd, node));
    }
    assert!(can::decode_nmt(&frame(0x000, "03 01")).is_err());
    assert!(can::decode_nmt(&frame(0x000, "01")).is_err());
}

#[test]
fn sync_frames() {
    assert_eq!(can::sync(None), frame(0x080, ""));
    assert_eq!(can::sync(Some(1)), frame(0x080, "01"));
    assert_eq!(can::decode_sync(&frame(0x080, "")).unwrap(), None);
    assert_eq!(can::decode_sync(&frame(0x080, "F0")).unwrap(), Some(240));
    assert_eq!(can::classify(0x080), CobKind::Sync);
}

#[test]
fn heartbeat_frames() {
    let cases = [
        (1, NmtState::Operational, 0x701, "05"),
        (1, NmtState::BootUp, 0x701, "00"),
        (5, NmtState::Stopped, 0x705, "04"),
        (127, NmtState::PreOperational, 0x77F, "7F"),
    ];
    for (node, state, id, data) in cases {
        let f = frame(id, data);
        assert_eq!(can::heartbeat(node, state).unwrap(), f);
        assert_eq!(can::decode_heartbeat(&f).unwrap(), (node, state));
    }
    // Toggle bit ignored; undefined state rejected.
    assert_eq!(
        can::decode_heartbeat(&frame(0x701, "85")).unwrap(),
        (1, NmtState::Operational)
    );
    assert!(can::decode_heartbeat(&frame(0x701, "01")).is_err());
}

#[test]
fn emcy_frames() {
    // Node 1, 0x2310 continuous over-current, register current+generic.
    let f = frame(0x081, "10 23 03 00 00 00 00 00");
    let e = Emcy {
        node: 1,
        error_code: 0x2310,
        error_register: 0x03,
        manufacturer: [0; 5],
    };
    assert_eq!(e.encode().unwrap(), f);
    assert_eq!(Emcy::decode(&f).unwrap(), e);
    assert_eq!(e.class(), "current");
    let fault = e.to_fault(FaultSource::Drive, 42);
    assert_eq!(
        fault,
        DeviceFault {
            t_us: 42,
            source: FaultSource::Drive,
            code: 0x2310,
            register: 3
        }
    );
    // Node 127, heartbeat error with manufacturer bytes.
    let f = frame(0x0FF, "30 81 11 AA BB CC DD EE");
    let e = Emcy::decode(&f).unwrap();
    assert_eq!(
        e,
        Emcy {
            node: 127,
            error_code: 0x8130,
            error_register: 0x11,
            manufacturer: [0xAA, 0xBB, 0xCC, 0xDD, 0xEE]
        }
    );
    assert_eq!(e.class(), "life guard or heartbeat error");
    // Error reset.
    let e = Emcy::decode(&frame(0x081, "00 00 00 00 00 00 00 00")).unwrap();
    assert!(e.is_reset());
    // SYNC is not an EMCY.
    assert!(Emcy::decode(&frame(0x080, "00 00 00 00 00 00 00 00")).is_err());
}

fn check_req(node: u8, id: u16, data: &str, req: SdoRequest) {
    let f = frame(id, data);
    assert_eq!(req.encode(node).unwrap(), f, "{req:?}");
    assert_eq!(SdoRequest::decode(&f).unwrap(), (node, req));
}

fn check_resp(node: u8, id: u16, data: &str, resp: SdoResponse) {
    let f = frame(id, data);
    assert_eq!(resp.encode(node).unwrap(), f, "{resp:?}");
    assert_eq!(SdoResponse::decode(&f).unwrap(), (node, resp));
}

#[test]
fn sdo_requests() {
    let sw = ObjectAddr::new(0x6041, 0);
    check_req(1, 0x601, "40 41 60 00 00 00 00 00", SdoRequest::Upload { addr: sw });
    check_req(
        1,
        0x601,
        "2B 40 60 00 0F 00 00 00",
        SdoRequest::write(0x6040, 0, SdoData::u16(0x000F)),
    );
    check_req(
        1,
        0x601,
        "2F 60 60 00 09 00 00 00",
        SdoRequest::write(0x6060, 0, SdoData::i8(9)),
    );
    check_req(
        1,
        0x601,
        "23 00 16 01 10 00 40 60",
        SdoRequest::write(0x1600, 1, SdoData::u32(0x6040_0010)),
    );
    check_req(
        2,
        0x602,
        "27 00 20 05 01 02 03 00",
        SdoRequest::write(0x2000, 5, SdoData::from_slice(&[1, 2, 3]).unwrap()),
    );
    check_req(
        1,
        0x601,
        "80 41 60 00 00 00 04 05",
        SdoRequest::Abort {
            addr: sw,
            code: AbortCode::TIMEOUT,
        },
    );
    // Size not indicated: 4 bytes.
    let (_, r) = SdoRequest::decode(&frame(0x601, "22 FF 60 00 E8 03 00 00")).unwrap();
    assert_eq!(r, SdoRequest::write(0x60FF, 0, SdoData::i32(1000)));
    // Segmented download initiate is not supported.
    assert_eq!(
        SdoRequest::decode(&frame(0x601, "21 00 10 00 10 00 00 00")),
        Err(SdoError::UnsupportedCommand(0x21))
    );
}

#[test]
fn sdo_responses() {
    let sw = ObjectAddr::new(0x6041, 0);
    check_resp(
        1,
        0x581,
        "60 40 60 00 00 00 00 00",
        SdoResponse::DownloadAck {
            addr: ObjectAddr::new(0x6040, 0),
        },
    );
    check_resp(
        1,
        0x581,
        "4B 41 60 00 37 02 00 00",
        SdoResponse::Upload {
            addr: sw,
            data: SdoData::u16(0x0237),
        },
    );
    check_resp(
        1,
        0x581,
        "43 64 60 00 FF FF FF FF",
        SdoResponse::Upload {
            addr: ObjectAddr::new(0x6064, 0),
            data: SdoData::i32(-1),
        },
    );
    check_resp(
        1,
        0x581,
        "4F 01 10 00 01 00 00 00",
        SdoResponse::Upload {
            addr: ObjectAddr::new(0x1001, 0),
            data: SdoData::u8(1),
        },
    );
    check_resp(
        3,
        0x583,
        "47 18 10 04 56 34 12 00",
        SdoResponse::Upload {
            addr: ObjectAddr::new(0x1018, 4),
            data: SdoData::from_slice(&[0x56, 0x34, 0x12]).unwrap(),
        },
    );
    check_resp(
        1,
        0x581,
        "80 41 60 00 00 00 02 06",
        SdoResponse::Abort {
            addr: sw,
            code: AbortCode::NO_OBJECT,
        },
    );
    let (_, r) = SdoResponse::decode(&frame(0x581, "42 64 60 00 01 00 00 00")).unwrap();
    assert_eq!(
        r,
        SdoResponse::Upload {
            addr: ObjectAddr::new(0x6064, 0),
            data: SdoData::u32(1)
        }
    );
    assert_eq!(
        SdoResponse::decode(&frame(0x581, "41 00 10 00 10 00 00 00")),
        Err(SdoError::UnsupportedCommand(0x41))
    );
    // Values read back.
    assert_eq!(SdoData::from_slice(&[0xFF, 0xFF]).unwrap().to_i32(), -1);
    assert_eq!(SdoData::from_slice(&[0xFF, 0xFF, 0xFF]).unwrap().to_i32(), -1);
    assert_eq!(SdoData::u16(0x8000).to_u32(), 0x8000);
    // Responses match their requests.
    let req = SdoRequest::read(0x6041, 0);
    assert!(
        SdoResponse::Upload {
            addr: sw,
            data: SdoData::u16(0)
        }
        .answers(&req)
    );
    assert!(
        SdoResponse::Abort {
            addr: sw,
            code: AbortCode::GENERAL
        }
        .answers(&req)
    );
    assert!(!SdoResponse::DownloadAck { addr: sw }.answers(&req));
}

#[test]
fn sdo_abort_codes_read_as_the_standard() {
    let table: [(u32, &str); 17] = [
        (0x0503_0000, "toggle bit not alternated"),
        (0x0504_0000, "SDO protocol timed out"),
        (0x0601_0000, "unsupported access to an object"),
        (0x0601_0001, "attempt to read a write-only object"),
        (0x0601_0002, "attempt to write a read-only object"),
        (0x0602_0000, "object does not exist in the object dictionary"),
        (0x0604_0041, "object cannot be mapped to the PDO"),
        (
            0x0604_0042,
            "the number and length of the objects to be mapped would exceed the PDO length",
        ),
        (
            0x0607_0010,
            "data type does not match, length of service parameter does not match",
        ),
        (0x0609_0011, "sub-index does not exist"),
        (0x0609_0030, "value range of parameter exceeded"),
        (0x0609_0031, "value of parameter written too high"),
        (0x0609_0032, "value of parameter written too low"),
        (0x0800_0000, "general error"),
        (0x0800_0020, "data cannot be transferred or stored to the application"),
        (
            0x0800_0021,
            "data cannot be transferred or stored to the application because of local control",
        ),
        (
            0x0800_0022,
            "data cannot be transferred or stored to the application because of the present device state",
        ),
    ];
    for (code, text) in table {
        assert_eq!(AbortCode(code).description(), Some(text), "0x{code:08X}");
    }
    assert_eq!(
        AbortCode(0x0602_0000).to_string(),
        "SDO abort 0x06020000: object does not exist in the object dictionary"
    );
    assert_eq!(AbortCode(0x1234_5678).description(), None);
}

#[test]
fn drive_pdos() {
    let r = DriveRpdo1 {
        controlword: 0x000F,
        target_velocity: 1000,
    };
    let f = frame(0x201, "0F 00 E8 03 00 00");
    assert_eq!(r.encode(1).unwrap(), f);
    assert_eq!(DriveRpdo1::decode(&f).unwrap(), (1, r));
    let r = DriveRpdo1 {
        controlword: 0x0006,
        target_velocity: -1,
    };
    assert_eq!(r.encode(1).unwrap(), frame(0x201, "06 00 FF FF FF FF"));

    // statusword 0x0637, position 0x00012345.
    let t1 = DriveTpdo1 {
        statusword: 0x0637,
        position_actual: 0x0001_2345,
    };
    let f = frame(0x181, "37 06 45 23 01 00");
    assert_eq!(t1.encode(1).unwrap(), f);
    assert_eq!(DriveTpdo1::decode(&f).unwrap(), (1, t1));
    // velocity -1000 = 0xFFFFFC18, torque 500 ‰ = 0x01F4.
    let t2 = DriveTpdo2 {
        velocity_actual: -1000,
        torque_actual: 500,
    };
    let f = frame(0x281, "18 FC FF FF F4 01");
    assert_eq!(t2.encode(1).unwrap(), f);
    assert_eq!(DriveTpdo2::decode(&f).unwrap(), (1, t2));
    // Wrong length rejected.
    assert!(DriveTpdo2::decode(&frame(0x281, "18 FC FF FF F4")).is_err());

    // Scaling: 1000 units/mm, 100 units per mm/s, rated 2 N·m.
    let s = DriveScaling {
        position_units_per_mm: 1000.0,
        velocity_units_per_mm_s: 100.0,
        rated_torque_nm: 2.0,
        invert: false,
    };
    let fb = s.feedback(
        7,
        &DriveTpdo1 {
            statusword: 0x0637,
            position_actual: 12_500,
        },
        &t2,
    );
    assert_eq!(
        fb,
        DriveFeedback {
            t_us: 7,
            position_mm: 12.5,
            velocity_mm_s: -10.0,
            torque_nm: 1.0,
            statusword: 0x0637
        }
    );
    let cmd = ActuatorCommand {
        seq: 0,
        t_us: 0,
        velocity_mm_s: -2.345,
        torque_nm: 0.0,
    };
    assert_eq!(
        s.rpdo1(&cmd, 0x000F),
        DriveRpdo1 {
            controlword: 0x000F,
            target_velocity: -235
        }
    );
    let inv = DriveScaling { invert: true, ..s };
    assert_eq!(inv.velocity_units(1.0), -100);
    assert_eq!(inv.position_mm(1000), -1.0);
}

#[test]
fn drive_pdo_configuration_writes() {
    let w = drive_pdo_config(1, DriveMode::CyclicSyncVelocity).unwrap();
    let f = |i: usize| w[i].encode(1).unwrap();
    assert_eq!(f(0), frame(0x601, "2F 60 60 00 09 00 00 00")); // 0x6060 = 9
    assert_eq!(f(1), frame(0x601, "23 00 14 01 01 02 00 80")); // RPDO1 COB-ID invalid
    assert_eq!(f(2), frame(0x601, "2F 00 16 00 00 00 00 00")); // 0x1600:00 = 0
    assert_eq!(f(3), frame(0x601, "23 00 16 01 10 00 40 60")); // 0x60400010
    assert_eq!(f(4), frame(0x601, "23 00 16 02 20 00 FF 60")); // 0x60FF0020
    assert_eq!(f(5), frame(0x601, "2F 00 16 00 02 00 00 00")); // count 2
    assert_eq!(f(6), frame(0x601, "2F 00 14 02 01 00 00 00")); // sync
    assert_eq!(f(7), frame(0x601, "23 00 14 01 01 02 00 00")); // RPDO1 valid 0x201
    assert_eq!(f(10), frame(0x601, "23 00 1A 01 10 00 41 60")); // 0x60410010
    assert_eq!(f(11), frame(0x601, "23 00 1A 02 20 00 64 60")); // 0x60640020
    assert_eq!(f(14), frame(0x601, "23 00 18 01 81 01 00 00")); // TPDO1 valid 0x181
    assert_eq!(f(17), frame(0x601, "23 01 1A 01 20 00 6C 60")); // 0x606C0020
    assert_eq!(f(18), frame(0x601, "23 01 1A 02 10 00 77 60")); // 0x60770010
    assert_eq!(f(21), frame(0x601, "23 01 18 01 81 02 00 00")); // TPDO2 valid 0x281
    assert_eq!(f(22), frame(0x601, "23 01 14 01 01 03 00 80")); // RPDO2 invalid
    assert_eq!(f(26), frame(0x601, "23 03 18 01 81 04 00 80")); // TPDO4 invalid
}

#[test]
fn drive_cycle_object_writes() {
    // SPEC.md §4.9: expedited download initiate (CiA 301 §7.2.4), byte 0 =
    // 001 0 nn 1 1 with n = 4 − data bytes (0x23 u32, 0x2B i16, 0x2F u8/i8),
    // index LE, sub-index, data LE padded with 0. Written out by hand.
    let w = setup::cycle_config(1000, DriveMode::CyclicSyncVelocity).unwrap();
    let w = w.as_slice();
    assert_eq!(w.len(), 3);
    let want = [
        "23 06 10 00 E8 03 00 00", // 0x1006:00 = 1000 µs (0x000003E8)
        "2F C2 60 01 01 00 00 00", // 0x60C2:01 = 1 (ms)
        "2F C2 60 02 FD 00 00 00", // 0x60C2:02 = −3 (0xFD)
    ];
    for (req, data) in w.iter().zip(want) {
        check_req(1, 0x601, data, *req);
    }
    assert_eq!(
        w,
        [
            SdoRequest::write(0x1006, 0, SdoData::u32(1000)),
            SdoRequest::write(0x60C2, 1, SdoData::u8(1)),
            SdoRequest::write(0x60C2, 2, SdoData::i8(-3)),
        ]
    );
    // Node 5: only the COB-ID changes.
    assert_eq!(w[0].encode(5).unwrap(), frame(0x605, "23 06 10 00 E8 03 00 00"));
    // A 4 ms cyclic torque loop: 0x1006 = 4000 (0x00000FA0), 0x60C2:01 = 4.
    let t = setup::cycle_config(4000, DriveMode::CyclicSyncTorque).unwrap();
    assert_eq!(
        t.as_slice()[0].encode(1).unwrap(),
        frame(0x601, "23 06 10 00 A0 0F 00 00")
    );
    assert_eq!(
        t.as_slice()[1].encode(1).unwrap(),
        frame(0x601, "2F C2 60 01 04 00 00 00")
    );
    assert_eq!(
        t.as_slice()[2].encode(1).unwrap(),
        frame(0x601, "2F C2 60 02 FD 00 00 00")
    );
    // The profile modes: 0x1006 only, any period (1500 µs = 0x000005DC).
    let p = setup::cycle_config(1500, DriveMode::ProfileVelocity).unwrap();
    assert_eq!(p.len(), 1);
    assert_eq!(
        p.as_slice()[0].encode(1).unwrap(),
        frame(0x601, "23 06 10 00 DC 05 00 00")
    );
    // Refused in the cyclic modes.
    assert_eq!(
        setup::cycle_config(1500, DriveMode::CyclicSyncVelocity),
        Err(setup::CycleError::NotWholeMilliseconds { period_us: 1500 })
    );
    assert_eq!(
        setup::cycle_config(256_000, DriveMode::CyclicSyncTorque),
        Err(setup::CycleError::TooLong { period_us: 256_000 })
    );
    assert!(setup::cycle_config(255_000, DriveMode::CyclicSyncTorque).is_ok());
    assert_eq!(
        setup::cycle_config(0, DriveMode::ProfileTorque),
        Err(setup::CycleError::Zero)
    );
    // The read-back of 0x60C2:02 and the drive's answer (1 byte, 0x4F).
    check_req(1, 0x601, "40 C2 60 02 00 00 00 00", SdoRequest::read(0x60C2, 2));
    let back = SdoResponse::Upload {
        addr: ObjectAddr::new(0x60C2, 2),
        data: SdoData::i8(-3),
    };
    check_resp(1, 0x581, "4F C2 60 02 FD 00 00 00", back);
    let SdoResponse::Upload { data, .. } = back else {
        unreachable!()
    };
    assert_eq!(data.to_i32(), -3);
}

#[test]
fn drive_stop_code_writes() {
    // The `[hardware.drive.stop]` defaults (0x605A 2, 0x605B 1, 0x605C 1,
    // 0x605E 0, 500 and 5000 mm/s²) with the default scaling (419430.4
    // velocity units per mm/s): 500 × 419430.4 = 209715200 = 0x0C800000,
    // 5000 × 419430.4 = 2097152000 = 0x7D000000.
    let codes = setup::StopCodes {
        quick_stop: 2,
        shutdown: 1,
        disable_operation: 1,
        fault_reaction: 0,
        profile_deceleration: 209_715_200,
        quick_stop_deceleration: 2_097_152_000,
    };
    assert_eq!(codes.check(), Ok(()));
    let s = DriveScaling::default();
    assert_eq!((500.0 * s.velocity_units_per_mm_s).round() as u32, 209_715_200);
    assert_eq!((5000.0 * s.velocity_units_per_mm_s).round() as u32, 2_097_152_000);
    let want = [
        "2B 5A 60 00 02 00 00 00", // 0x605A:00 = 2
        "2B 5B 60 00 01 00 00 00", // 0x605B:00 = 1
        "2B 5C 60 00 01 00 00 00", // 0x605C:00 = 1
        "2B 5E 60 00 00 00 00 00", // 0x605E:00 = 0
        "23 84 60 00 00 00 80 0C", // 0x6084:00 = 0x0C800000
        "23 85 60 00 00 00 00 7D", // 0x6085:00 = 0x7D000000
    ];
    let w = codes.writes();
    for (req, data) in w.iter().zip(want) {
        check_req(1, 0x601, data, *req);
    }
    // Option codes are INTEGER16: a negative one is two's complement.
    let neg = setup::StopCodes {
        quick_stop: -1,
        ..codes
    };
    assert_eq!(
        neg.writes()[0].encode(1).unwrap(),
        frame(0x601, "2B 5A 60 00 FF FF 00 00")
    );
    assert_eq!(neg.check(), Err((0x605A, -1)));
    // Codes the daemon does not use, and zero ramps, are named.
    let bad = |c: setup::StopCodes| c.check().unwrap_err();
    assert_eq!(bad(setup::StopCodes { quick_stop: 4, ..codes }), (0x605A, 4));
    assert_eq!(bad(setup::StopCodes { quick_stop: 8, ..codes }), (0x605A, 8));
    assert_eq!(bad(setup::StopCodes { shutdown: 2, ..codes }), (0x605B, 2));
    assert_eq!(
        bad(setup::StopCodes {
            disable_operation: 2,
            ..codes
        }),
        (0x605C, 2)
    );
    assert_eq!(
        bad(setup::StopCodes {
            fault_reaction: 3,
            ..codes
        }),
        (0x605E, 3)
    );
    assert_eq!(
        bad(setup::StopCodes {
            profile_deceleration: 0,
            ..codes
        }),
        (0x6084, 0)
    );
    assert_eq!(
        bad(setup::StopCodes {
            quick_stop_deceleration: 0,
            ..codes
        }),
        (0x6085, 0)
    );
    for qs in [0, 1, 3, 5, 6, 7] {
        assert_eq!(
            setup::StopCodes {
                quick_stop: qs,
                ..codes
            }
            .check(),
            Ok(())
        );
    }
}

#[test]
fn drive_pdo_configuration_in_a_torque_mode() {
    let w = drive_pdo_config(1, DriveMode::CyclicSyncTorque).unwrap();
    let v = drive_pdo_config(1, DriveMode::CyclicSyncVelocity).unwrap();
    let f = |i: usize| w[i].encode(1).unwrap();
    assert_eq!(f(0), frame(0x601, "2F 60 60 00 0A 00 00 00")); // 0x6060 = 10
    assert_eq!(f(4), frame(0x601, "23 00 16 02 10 00 71 60")); // 0x60710010
    // Everything else as in the velocity modes.
    for i in (1..w.len()).filter(|&i| i != 4) {
        assert_eq!(w[i], v[i], "write {i}");
    }
    let p = drive_pdo_config(1, DriveMode::ProfileTorque).unwrap();
    assert_eq!(p[0].encode(1).unwrap(), frame(0x601, "2F 60 60 00 04 00 00 00"));
    assert_eq!(p[4], w[4]);
}

#[test]
fn drive_rpdo1_in_a_torque_mode() {
    // Controlword 0x000F, target torque 250 ‰ = 0x00FA; -250 = 0xFF06.
    let r = DriveRpdo1Torque {
        controlword: 0x000F,
        target_torque: 250,
    };
    let f = r.encode(1).unwrap();
    assert_eq!(f, frame(0x201, "0F 00 FA 00"));
    assert_eq!(DriveRpdo1Torque::decode(&f).unwrap(), (1, r));
    let r = DriveRpdo1Torque {
        controlword: 0x0006,
        target_torque: -250,
    };
    assert_eq!(r.encode(1).unwrap(), frame(0x201, "06 00 06 FF"));
    // A velocity RPDO1 (6 bytes) is not a torque one.
    let vel = DriveRpdo1 {
        controlword: 0x000F,
        target_velocity: 1000,
    }
    .encode(1)
    .unwrap();
    assert!(DriveRpdo1Torque::decode(&vel).is_err());
}

#[test]
fn daq_pdos() {
    let cases = [
        (
            0x190,
            "00 00 C8 42 07 00 00 00",
            DaqPdo::Quad { seq: 7, force_n: 100.0 },
        ),
        // -10.0 N = -100 dN = 0xFF9C; 1000 N = 10000 = 0x2710; 0.5 N = 5.
        (
            0x290,
            "9C FF 10 27 05 00 34 12",
            DaqPdo::Pf {
                seq: 0x1234,
                ml_dn: -100,
                ap_dn: 10000,
                si_dn: 5,
            },
        ),
        // 60.00° = 6000 = 0x1770.
        (
            0x390,
            "02 00 FA 00 E8 03 70 17",
            DaqPdo::Step {
                cycle: 2,
                step: 250,
                steps_per_cycle: 1000,
                flexion_cdeg: 6000,
            },
        ),
    ];
    for (id, data, pdo) in cases {
        let f = frame(id, data);
        assert_eq!(pdo.encode(0x10).unwrap(), f);
        assert_eq!(DaqPdo::decode(&f).unwrap(), (0x10, pdo));
    }
    let pf = PfLoadSample {
        seq: 0x0001_1234,
        t_us: 0,
        ml_n: -10.0,
        ap_n: 1000.0,
        si_n: 0.5,
    };
    assert_eq!(DaqPdo::from_pf(&pf), cases[1].2);
    let step = VivoStep {
        t_us: 0,
        cycle: 2,
        step: 250,
        steps_per_cycle: 1000,
        flexion_cmd_deg: 60.0,
    };
    assert_eq!(DaqPdo::from_step(&step), cases[2].2);
    assert_eq!(cases[2].2.step(5).unwrap(), VivoStep { t_us: 5, ..step });
}

#[test]
fn cob_ids_classify() {
    assert_eq!(can::classify(0x000), CobKind::Nmt);
    assert_eq!(can::classify(0x081), CobKind::Emcy(1));
    assert_eq!(can::classify(0x181), CobKind::Tpdo(1, 1));
    assert_eq!(can::classify(0x4FF), CobKind::Tpdo(4, 127));
    assert_eq!(can::classify(0x201), CobKind::Rpdo(1, 1));
    assert_eq!(can::classify(0x581), CobKind::SdoTx(1));
    assert_eq!(can::classify(0x601), CobKind::SdoRx(1));
    assert_eq!(can::classify(0x77F), CobKind::Heartbeat(127));
    assert_eq!(can::classify(0x700), CobKind::Other(0x700));
}

// ------------------------------------------------------------------ CiA 402

#[test]
fn statusword_patterns() {
    let cases = [
        (0x0000, State::NotReadyToSwitchOn),
        (0x0250, State::SwitchOnDisabled),
        (0x0231, State::ReadyToSwitchOn),
        (0x0233, State::SwitchedOn),
        (0x0237, State::OperationEnabled),
        (0x0217, State::QuickStopActive),
        (0x021F, State::FaultReactionActive),
        (0x0218, State::Fault),
        (statusword::STATE_OPERATION_ENABLED, State::OperationEnabled),
        (statusword::STATE_SWITCH_ON_DISABLED, State::SwitchOnDisabled),
    ];
    for (sw, st) in cases {
        assert_eq!(State::from_statusword(sw), Some(st), "0x{sw:04X}");
        assert_eq!(State::from_statusword(st.statusword()), Some(st));
    }
    // x01x 0101 is not a defined pattern.
    assert_eq!(State::from_statusword(0x0025), None);
}

#[test]
fn controlword_commands() {
    assert_eq!(Command::Shutdown.controlword(), 0x06);
    assert_eq!(Command::SwitchOn.controlword(), 0x07);
    assert_eq!(Command::EnableOperation.controlword(), 0x0F);
    assert_eq!(Command::DisableVoltage.controlword(), 0x00);
    assert_eq!(Command::QuickStop.controlword(), 0x02);
    assert_eq!(Command::DisableOperation.controlword(), 0x07);
    assert_eq!(Command::FaultReset.controlword(), 0x80);
}

#[test]
fn bring_up_from_fault_reaches_operation_enabled() {
    // Drive the pure state machine with what next_controlword says.
    let mut state = State::Fault;
    let mut last = 0x0080; // a reset already sent: needs a falling edge first
    let mut sent = Vec::new();
    for _ in 0..10 {
        match cia402::next_controlword(state, last) {
            BringUp::Done => break,
            BringUp::Wait => panic!("no automatic transitions here"),
            BringUp::Send(cw) => {
                sent.push(cw);
                if let Some(next) = cia402::transition(state, last, cw) {
                    state = next;
                }
                last = cw;
            }
        }
    }
    assert_eq!(state, State::OperationEnabled);
    assert_eq!(sent, vec![0x0000, 0x0080, 0x0006, 0x0007, 0x000F]);
    assert_eq!(
        cia402::next_controlword(State::QuickStopActive, 0x02),
        BringUp::Send(0x0000)
    );
    assert_eq!(cia402::next_controlword(State::NotReadyToSwitchOn, 0), BringUp::Wait);
    assert_eq!(DriveMode::from_code(9), Some(DriveMode::CyclicSyncVelocity));
    assert_eq!(DriveMode::ProfileTorque.code(), 4);
}

#[test]
fn transitions_follow_the_standards_table() {
    use State::*;
    // (state, controlword, 0x605A, expected): every commanded transition
    // of cia402::TRANSITIONS, and 3 + 4 and 16.
    let cases = [
        (SwitchOnDisabled, 0x0006, 2, Some(ReadyToSwitchOn)),  // 2
        (ReadyToSwitchOn, 0x0007, 2, Some(SwitchedOn)),        // 3
        (ReadyToSwitchOn, 0x000F, 2, Some(OperationEnabled)),  // 3 + 4
        (SwitchedOn, 0x000F, 2, Some(OperationEnabled)),       // 4
        (OperationEnabled, 0x0007, 2, Some(SwitchedOn)),       // 5
        (SwitchedOn, 0x0006, 2, Some(ReadyToSwitchOn)),        // 6
        (ReadyToSwitchOn, 0x0000, 2, Some(SwitchOnDisabled)),  // 7
        (ReadyToSwitchOn, 0x0002, 2, Some(SwitchOnDisabled)),  // 7
        (OperationEnabled, 0x0006, 2, Some(ReadyToSwitchOn)),  // 8
        (OperationEnabled, 0x0000, 2, Some(SwitchOnDisabled)), // 9
        (SwitchedOn, 0x0000, 2, Some(SwitchOnDisabled)),       // 10
        (SwitchedOn, 0x0002, 2, Some(SwitchOnDisabled)),       // 10
        (OperationEnabled, 0x0002, 2, Some(QuickStopActive)),  // 11
        (QuickStopActive, 0x0000, 2, Some(SwitchOnDisabled)),  // 12
        (Fault, 0x0080, 2, Some(SwitchOnDisabled)),            // 15
        (QuickStopActive, 0x000F, 6, Some(OperationEnabled)),  // 16
        (QuickStopActive, 0x000F, 2, None),                    // no 16 with 0x605A 0..3
        (SwitchOnDisabled, 0x000F, 2, None),
        (NotReadyToSwitchOn, 0x0006, 2, None),
    ];
    for (state, cw, qs, want) in cases {
        assert_eq!(
            cia402::transition_with(state, 0, cw, qs),
            want,
            "{state} with 0x{cw:04X}, 0x605A = {qs}"
        );
        // Each expected change is a row of the table.
        if let Some(to) = want {
            assert!(
                cia402::TRANSITIONS
                    .iter()
                    .any(|&(_, f, t, _)| f == Some(state) && t == to
                        || (state == ReadyToSwitchOn && to == OperationEnabled)),
                "{state} → {to} is in TRANSITIONS"
            );
        }
    }
    let numbers: Vec<u8> = cia402::TRANSITIONS.iter().map(|t| t.0).collect();
    assert_eq!(numbers, (0..=16).collect::<Vec<u8>>());
    assert!(cia402::quick_stop_holds(5) && !cia402::quick_stop_holds(2));
}

// ------------------------------------------------------------------ cannelloni

#[test]
fn cannelloni_frames() {
    let mut out = [0u8; cannelloni::MAX_ENCODED_FRAME];
    // SDO read of 0x6041:00 to node 1.
    let f = frame(0x601, "40 41 60 00 00 00 00 00");
    let bytes = hex("00 00 06 01  08  40 41 60 00 00 00 00 00");
    let n = cannelloni::encode_frame(&f, &mut out).unwrap();
    assert_eq!(&out[..n], &bytes[..]);
    assert_eq!(cannelloni::decode_frame(&bytes).unwrap(), (Item::Frame(f), 13));
    // RTR to 0x701 with DLC 1: no data section, RTR flag in can_id.
    let rtr = CanFrame::remote(0x701, 1).unwrap();
    let bytes = hex("40 00 07 01  01");
    let n = cannelloni::encode_frame(&rtr, &mut out).unwrap();
    assert_eq!(&out[..n], &bytes[..]);
    assert_eq!(cannelloni::decode_frame(&bytes).unwrap(), (Item::Frame(rtr), 5));
    // Extended, CAN FD and error frames are skipped whole.
    assert_eq!(
        cannelloni::decode_frame(&hex("80 00 12 34  02  AA BB")).unwrap(),
        (
            Item::Skipped {
                can_id: 0x8000_1234,
                len: 2,
                reason: SkipReason::Extended
            },
            7
        )
    );
    assert_eq!(
        cannelloni::decode_frame(&hex("00 00 01 23  82  01  AA BB")).unwrap(),
        (
            Item::Skipped {
                can_id: 0x123,
                len: 2,
                reason: SkipReason::Fd
            },
            8
        )
    );
    assert_eq!(
        cannelloni::decode_frame(&hex("20 00 00 04  08  00 00 00 00 00 00 00 00")).unwrap(),
        (
            Item::Skipped {
                can_id: 0x2000_0004,
                len: 8,
                reason: SkipReason::ErrorFrame
            },
            13
        )
    );
    assert_eq!(
        cannelloni::decode_frame(&hex("00 00 01 23  09")),
        Err(cannelloni::Error::BadLength(9))
    );
}

#[test]
fn cannelloni_udp_packet() {
    // seq 7, two frames: NMT start node 5, SYNC.
    let bytes = hex("02 00 07 00 02  00 00 00 00 02 01 05  00 00 00 80 00");
    let frames = [can::nmt(NmtCommand::Start, 5).unwrap(), can::sync(None)];
    let mut out = [0u8; 64];
    let n = cannelloni::encode_packet(7, &frames, &mut out).unwrap();
    assert_eq!(&out[..n], &bytes[..]);
    assert_eq!(cannelloni::packet_len(&frames), bytes.len());
    let p = cannelloni::decode_packet(&bytes).unwrap();
    assert_eq!((p.seq, p.count), (7, 2));
    let items: Vec<_> = p.collect();
    assert_eq!(items, vec![Ok(Item::Frame(frames[0])), Ok(Item::Frame(frames[1]))]);
    // Rejections.
    assert_eq!(
        cannelloni::decode_packet(&hex("01 00 00 00 00")).err(),
        Some(cannelloni::Error::BadVersion(1))
    );
    assert_eq!(
        cannelloni::decode_packet(&hex("02 01 00 00 00")).err(),
        Some(cannelloni::Error::BadOpCode(1))
    );
    let truncated: Vec<_> = cannelloni::decode_packet(&hex("02 00 00 00 02  00 00 00 80 00  00 00"))
        .unwrap()
        .collect();
    assert_eq!(
        truncated,
        vec![Ok(Item::Frame(can::sync(None))), Err(cannelloni::Error::Truncated)]
    );
}

#[test]
fn cannelloni_tcp_stream() {
    let mut stream = b"CANNELLONIv1".to_vec();
    stream.extend(hex("00 00 07 01  01  05")); // heartbeat node 1 operational
    stream.extend(hex("00 00 00 80  00")); // SYNC
    let mut d = StreamDecoder::new();
    let mut rest = &stream[..];
    let mut got = Vec::new();
    while !rest.is_empty() {
        let fed = d.feed(rest);
        rest = &rest[fed.consumed..];
        got.push(fed.outcome);
    }
    assert_eq!(
        got,
        vec![
            StreamOutcome::Handshake,
            StreamOutcome::Item(Item::Frame(frame(0x701, "05"))),
            StreamOutcome::Item(Item::Frame(can::sync(None))),
        ]
    );
    assert_eq!(cannelloni::HANDSHAKE, b"CANNELLONIv1");
    // A wrong handshake fails at once and for good.
    let mut d = StreamDecoder::new();
    assert_eq!(
        d.feed(b"CANX").outcome,
        StreamOutcome::Error(cannelloni::Error::BadHandshake)
    );
    assert_eq!(d.feed(b"anything").outcome, StreamOutcome::Failed);
    d.reset();
    assert_eq!(d.feed(b"CANNELLONIv1").outcome, StreamOutcome::Handshake);
}

//! The serial message set (DAQ board link and tracker bridge): the handshake
//! and command types this link adds to [`crate::messages`], the [`Message`]
//! enum with its type ids, and each payload's fixed little-endian layout
//! (documented in `SPEC.md` §3).

use crate::messages::{
    DeviceFault, FaultSource, JointCoords, PfLoadSample, Pose, QuadLoadSample, RigidBody, TrackerFrame, VivoState,
    VivoStep, Wrench,
};
use crate::wire::{OutOfBounds, Reader, Writer};

/// Protocol major version: carried in every frame header; a receiver drops
/// frames of another major version. Bumped by breaking changes (`SPEC.md` §6).
pub const PROTOCOL_MAJOR: u8 = 1;
/// Protocol minor version: carried in the handshake only. Bumped by
/// compatible changes (new message types, new enum codes).
pub const PROTOCOL_MINOR: u8 = 1;

/// A protocol version, `major.minor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ProtocolVersion {
    /// Breaking-change counter.
    pub major: u8,
    /// Compatible-change counter.
    pub minor: u8,
}

impl ProtocolVersion {
    /// The version this crate speaks.
    pub const CURRENT: ProtocolVersion = ProtocolVersion {
        major: PROTOCOL_MAJOR,
        minor: PROTOCOL_MINOR,
    };

    /// Whether a peer speaking `other` can talk to one speaking `self`
    /// (same major; minors may differ, see `SPEC.md` §6).
    pub const fn is_compatible_with(self, other: ProtocolVersion) -> bool {
        self.major == other.major
    }
}

/// What kind of device is at the other end of a serial link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DeviceKind {
    /// The daemon (code 0).
    #[default]
    Host,
    /// The DAQ board: load cells and VIVO step/sync signals (code 1).
    DaqBoard,
    /// The optical tracker bridge (code 2).
    TrackerBridge,
    /// A code this version does not know (added by a later minor version).
    Unknown(u8),
}

impl DeviceKind {
    /// Wire code.
    pub const fn code(self) -> u8 {
        match self {
            DeviceKind::Host => 0,
            DeviceKind::DaqBoard => 1,
            DeviceKind::TrackerBridge => 2,
            DeviceKind::Unknown(c) => c,
        }
    }

    /// The kind with wire code `code` (never fails: unknown codes give
    /// [`DeviceKind::Unknown`]).
    pub const fn from_code(code: u8) -> DeviceKind {
        match code {
            0 => DeviceKind::Host,
            1 => DeviceKind::DaqBoard,
            2 => DeviceKind::TrackerBridge,
            c => DeviceKind::Unknown(c),
        }
    }
}

/// A firmware (or daemon) version, `major.minor.patch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FirmwareVersion {
    /// Major.
    pub major: u8,
    /// Minor.
    pub minor: u8,
    /// Patch.
    pub patch: u8,
}

/// Handshake opener, sent by the host when it opens the link (and again
/// whenever it wants to re-check the peer). Type id 0x01.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Hello {
    /// Protocol version of the sender.
    pub protocol: ProtocolVersion,
    /// Kind of the sender.
    pub kind: DeviceKind,
    /// Software version of the sender.
    pub firmware: FirmwareVersion,
}

/// Outcome of a handshake as the responder judged it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum HandshakeStatus {
    /// Majors match; the link is up (code 0).
    #[default]
    Accepted,
    /// Majors differ; the responder will not stream (code 1).
    IncompatibleVersion,
    /// A code this version does not know.
    Unknown(u8),
}

impl HandshakeStatus {
    /// Wire code.
    pub const fn code(self) -> u8 {
        match self {
            HandshakeStatus::Accepted => 0,
            HandshakeStatus::IncompatibleVersion => 1,
            HandshakeStatus::Unknown(c) => c,
        }
    }
    /// From a wire code.
    pub const fn from_code(code: u8) -> HandshakeStatus {
        match code {
            0 => HandshakeStatus::Accepted,
            1 => HandshakeStatus::IncompatibleVersion,
            c => HandshakeStatus::Unknown(c),
        }
    }
}

/// Handshake answer from the device. Type id 0x02.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct HelloAck {
    /// Protocol version of the responder.
    pub protocol: ProtocolVersion,
    /// Kind of the responder.
    pub kind: DeviceKind,
    /// Firmware version of the responder.
    pub firmware: FirmwareVersion,
    /// Whether the responder accepted the opener's version.
    pub status: HandshakeStatus,
}

/// Channels a [`Tare`] zeroes (bit mask).
pub mod tare_channels {
    /// The uniaxial (quadriceps) load cell.
    pub const QUAD: u8 = 1 << 0;
    /// The triaxial P-F cell.
    pub const PF: u8 = 1 << 1;
    /// Every channel.
    pub const ALL: u8 = 0xFF;
}

/// Zero the offsets of the load cells in `channels` (host → DAQ). Type id 0x10.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Tare {
    /// Bit mask of [`tare_channels`].
    pub channels: u8,
}

/// Set the streaming sample rate (host → device). Type id 0x13.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SetSampleRate {
    /// Samples per second of each streamed channel.
    pub rate_hz: u32,
}

/// Result of a host command, as the device reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CommandStatus {
    /// Done (code 0).
    #[default]
    Ok,
    /// The device does not support this command (code 1).
    Unsupported,
    /// A parameter is out of range, e.g. a sample rate (code 2).
    BadArgument,
    /// The device cannot do it in its present state (code 3).
    Busy,
    /// A code this version does not know.
    Unknown(u8),
}

impl CommandStatus {
    /// Wire code.
    pub const fn code(self) -> u8 {
        match self {
            CommandStatus::Ok => 0,
            CommandStatus::Unsupported => 1,
            CommandStatus::BadArgument => 2,
            CommandStatus::Busy => 3,
            CommandStatus::Unknown(c) => c,
        }
    }
    /// From a wire code.
    pub const fn from_code(code: u8) -> CommandStatus {
        match code {
            0 => CommandStatus::Ok,
            1 => CommandStatus::Unsupported,
            2 => CommandStatus::BadArgument,
            3 => CommandStatus::Busy,
            c => CommandStatus::Unknown(c),
        }
    }
}

/// The device's answer to one host command (device → host). Type id 0x14.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CommandAck {
    /// Frame sequence number of the command being answered.
    pub command_seq: u16,
    /// Type id of the command being answered.
    pub command_type: u8,
    /// Result.
    pub status: CommandStatus,
}

/// Everything that travels over a serial link, one variant per type id.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Message {
    /// 0x01, host → device.
    Hello(Hello),
    /// 0x02, device → host.
    HelloAck(HelloAck),
    /// 0x10, host → DAQ.
    Tare(Tare),
    /// 0x11, host → device: start streaming samples.
    StartStreaming,
    /// 0x12, host → device: stop streaming samples.
    StopStreaming,
    /// 0x13, host → device.
    SetSampleRate(SetSampleRate),
    /// 0x14, device → host.
    CommandAck(CommandAck),
    /// 0x20, DAQ → host.
    QuadLoad(QuadLoadSample),
    /// 0x21, DAQ → host.
    PfLoad(PfLoadSample),
    /// 0x22, DAQ → host.
    VivoStep(VivoStep),
    /// 0x23, DAQ → host.
    VivoState(VivoState),
    /// 0x24, tracker bridge → host: one rigid body of one tracker frame.
    Tracker(TrackerFrame),
    /// 0x30, device → host.
    Fault(DeviceFault),
}

/// Type ids of the serial messages (byte 1 of the frame header).
pub mod msg_type {
    /// [`super::Message::Hello`].
    pub const HELLO: u8 = 0x01;
    /// [`super::Message::HelloAck`].
    pub const HELLO_ACK: u8 = 0x02;
    /// [`super::Message::Tare`].
    pub const TARE: u8 = 0x10;
    /// [`super::Message::StartStreaming`].
    pub const START_STREAMING: u8 = 0x11;
    /// [`super::Message::StopStreaming`].
    pub const STOP_STREAMING: u8 = 0x12;
    /// [`super::Message::SetSampleRate`].
    pub const SET_SAMPLE_RATE: u8 = 0x13;
    /// [`super::Message::CommandAck`].
    pub const COMMAND_ACK: u8 = 0x14;
    /// [`super::Message::QuadLoad`].
    pub const QUAD_LOAD: u8 = 0x20;
    /// [`super::Message::PfLoad`].
    pub const PF_LOAD: u8 = 0x21;
    /// [`super::Message::VivoStep`].
    pub const VIVO_STEP: u8 = 0x22;
    /// [`super::Message::VivoState`].
    pub const VIVO_STATE: u8 = 0x23;
    /// [`super::Message::Tracker`].
    pub const TRACKER: u8 = 0x24;
    /// [`super::Message::Fault`].
    pub const FAULT: u8 = 0x30;
}

/// Largest payload of any message (VivoState).
pub const MAX_PAYLOAD: usize = 60;

/// Payload length of the message with type id `t`, `None` for an unknown id.
pub const fn payload_len(t: u8) -> Option<usize> {
    Some(match t {
        msg_type::HELLO => 6,
        msg_type::HELLO_ACK => 7,
        msg_type::TARE => 1,
        msg_type::START_STREAMING | msg_type::STOP_STREAMING => 0,
        msg_type::SET_SAMPLE_RATE => 4,
        msg_type::COMMAND_ACK => 4,
        msg_type::QUAD_LOAD => 16,
        msg_type::PF_LOAD => 24,
        msg_type::VIVO_STEP => 24,
        msg_type::VIVO_STATE => 60,
        msg_type::TRACKER => 46,
        msg_type::FAULT => 12,
        _ => return None,
    })
}

/// Why a payload of a known type could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum PayloadError {
    /// The payload is not the documented length for its type.
    WrongLength {
        /// Documented length.
        expected: u8,
        /// Length received.
        got: u8,
    },
    /// A field holds a value outside its documented set (e.g. a rigid-body
    /// code or a boolean other than 0/1).
    BadField {
        /// Byte offset of the field in the payload.
        offset: u8,
    },
}

impl core::fmt::Display for PayloadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PayloadError::WrongLength { expected, got } => {
                write!(f, "payload is {got} bytes, its type needs {expected}")
            }
            PayloadError::BadField { offset } => {
                write!(f, "payload field at offset {offset} holds an undefined value")
            }
        }
    }
}

impl core::error::Error for PayloadError {}

impl Message {
    /// This message's type id.
    pub const fn type_id(&self) -> u8 {
        match self {
            Message::Hello(_) => msg_type::HELLO,
            Message::HelloAck(_) => msg_type::HELLO_ACK,
            Message::Tare(_) => msg_type::TARE,
            Message::StartStreaming => msg_type::START_STREAMING,
            Message::StopStreaming => msg_type::STOP_STREAMING,
            Message::SetSampleRate(_) => msg_type::SET_SAMPLE_RATE,
            Message::CommandAck(_) => msg_type::COMMAND_ACK,
            Message::QuadLoad(_) => msg_type::QUAD_LOAD,
            Message::PfLoad(_) => msg_type::PF_LOAD,
            Message::VivoStep(_) => msg_type::VIVO_STEP,
            Message::VivoState(_) => msg_type::VIVO_STATE,
            Message::Tracker(_) => msg_type::TRACKER,
            Message::Fault(_) => msg_type::FAULT,
        }
    }

    /// Length of this message's payload.
    pub const fn payload_len(&self) -> usize {
        match payload_len(self.type_id()) {
            Some(n) => n,
            None => 0,
        }
    }

    /// Writes the payload into `out`; returns the number of bytes written,
    /// or `None` when `out` is shorter than [`Message::payload_len`].
    pub fn encode_payload(&self, out: &mut [u8]) -> Option<usize> {
        let mut w = Writer::new(out);
        self.write(&mut w).ok()?;
        Some(w.len())
    }

    fn write(&self, w: &mut Writer<'_>) -> Result<(), OutOfBounds> {
        match self {
            Message::Hello(h) => {
                write_version(w, h.protocol)?;
                w.u8(h.kind.code())?;
                write_fw(w, h.firmware)?;
            }
            Message::HelloAck(h) => {
                write_version(w, h.protocol)?;
                w.u8(h.kind.code())?;
                write_fw(w, h.firmware)?;
                w.u8(h.status.code())?;
            }
            Message::Tare(t) => w.u8(t.channels)?,
            Message::StartStreaming | Message::StopStreaming => {}
            Message::SetSampleRate(r) => w.u32_le(r.rate_hz)?,
            Message::CommandAck(a) => {
                w.u16_le(a.command_seq)?;
                w.u8(a.command_type)?;
                w.u8(a.status.code())?;
            }
            Message::QuadLoad(s) => {
                w.u32_le(s.seq)?;
                w.u64_le(s.t_us)?;
                w.f32_le(s.force_n)?;
            }
            Message::PfLoad(s) => {
                w.u32_le(s.seq)?;
                w.u64_le(s.t_us)?;
                w.f32_le(s.ml_n)?;
                w.f32_le(s.ap_n)?;
                w.f32_le(s.si_n)?;
            }
            Message::VivoStep(s) => {
                w.u64_le(s.t_us)?;
                w.u32_le(s.cycle)?;
                w.u32_le(s.step)?;
                w.u32_le(s.steps_per_cycle)?;
                w.f32_le(s.flexion_cmd_deg)?;
            }
            Message::VivoState(s) => {
                w.u32_le(s.seq)?;
                w.u64_le(s.t_us)?;
                let l = &s.tibial_load;
                for v in [l.fx_n, l.fy_n, l.fz_n, l.mx_nm, l.my_nm, l.mz_nm] {
                    w.f32_le(v)?;
                }
                let k = &s.kinematics;
                for v in [k.flexion_deg, k.varus_deg, k.internal_deg, k.ml_mm, k.ap_mm, k.si_mm] {
                    w.f32_le(v)?;
                }
            }
            Message::Tracker(t) => {
                w.u32_le(t.frame)?;
                w.u64_le(t.t_us)?;
                w.u8(t.body as u8)?;
                w.u8(u8::from(t.visible))?;
                for v in t.pose.q_wxyz {
                    w.f32_le(v)?;
                }
                for v in t.pose.t_mm {
                    w.f32_le(v)?;
                }
                w.f32_le(t.rms_mm)?;
            }
            Message::Fault(d) => {
                w.u64_le(d.t_us)?;
                w.u8(d.source as u8)?;
                w.u16_le(d.code)?;
                w.u8(d.register)?;
            }
        }
        Ok(())
    }

    /// Decodes the payload of a message of known type `t`; `Ok(None)` when
    /// `t` is not a type id of this version.
    pub fn decode_payload(t: u8, payload: &[u8]) -> Result<Option<Message>, PayloadError> {
        let Some(expected) = payload_len(t) else {
            return Ok(None);
        };
        if payload.len() != expected {
            return Err(PayloadError::WrongLength {
                expected: expected as u8,
                got: payload.len().min(255) as u8,
            });
        }
        let mut r = Reader::new(payload);
        // Lengths were checked above, so every read is in bounds; a failed
        // read still maps to an error rather than a panic.
        let short = |_| PayloadError::WrongLength {
            expected: expected as u8,
            got: 0,
        };
        read_message(t, &mut r).map_err(|e| match e {
            ReadError::Short(o) => short(o),
            ReadError::Field(offset) => PayloadError::BadField { offset },
        })
    }
}

enum ReadError {
    Short(OutOfBounds),
    Field(u8),
}

impl From<OutOfBounds> for ReadError {
    fn from(e: OutOfBounds) -> Self {
        ReadError::Short(e)
    }
}

fn read_message(t: u8, r: &mut Reader<'_>) -> Result<Option<Message>, ReadError> {
    let m = match t {
        msg_type::HELLO => Message::Hello(Hello {
            protocol: read_version(r)?,
            kind: DeviceKind::from_code(r.u8()?),
            firmware: read_fw(r)?,
        }),
        msg_type::HELLO_ACK => Message::HelloAck(HelloAck {
            protocol: read_version(r)?,
            kind: DeviceKind::from_code(r.u8()?),
            firmware: read_fw(r)?,
            status: HandshakeStatus::from_code(r.u8()?),
        }),
        msg_type::TARE => Message::Tare(Tare { channels: r.u8()? }),
        msg_type::START_STREAMING => Message::StartStreaming,
        msg_type::STOP_STREAMING => Message::StopStreaming,
        msg_type::SET_SAMPLE_RATE => Message::SetSampleRate(SetSampleRate { rate_hz: r.u32_le()? }),
        msg_type::COMMAND_ACK => Message::CommandAck(CommandAck {
            command_seq: r.u16_le()?,
            command_type: r.u8()?,
            status: CommandStatus::from_code(r.u8()?),
        }),
        msg_type::QUAD_LOAD => Message::QuadLoad(QuadLoadSample {
            seq: r.u32_le()?,
            t_us: r.u64_le()?,
            force_n: r.f32_le()?,
        }),
        msg_type::PF_LOAD => Message::PfLoad(PfLoadSample {
            seq: r.u32_le()?,
            t_us: r.u64_le()?,
            ml_n: r.f32_le()?,
            ap_n: r.f32_le()?,
            si_n: r.f32_le()?,
        }),
        msg_type::VIVO_STEP => Message::VivoStep(VivoStep {
            t_us: r.u64_le()?,
            cycle: r.u32_le()?,
            step: r.u32_le()?,
            steps_per_cycle: r.u32_le()?,
            flexion_cmd_deg: r.f32_le()?,
        }),
        msg_type::VIVO_STATE => Message::VivoState(VivoState {
            seq: r.u32_le()?,
            t_us: r.u64_le()?,
            tibial_load: Wrench {
                fx_n: r.f32_le()?,
                fy_n: r.f32_le()?,
                fz_n: r.f32_le()?,
                mx_nm: r.f32_le()?,
                my_nm: r.f32_le()?,
                mz_nm: r.f32_le()?,
            },
            kinematics: JointCoords {
                flexion_deg: r.f32_le()?,
                varus_deg: r.f32_le()?,
                internal_deg: r.f32_le()?,
                ml_mm: r.f32_le()?,
                ap_mm: r.f32_le()?,
                si_mm: r.f32_le()?,
            },
        }),
        msg_type::TRACKER => {
            let frame = r.u32_le()?;
            let t_us = r.u64_le()?;
            let body = RigidBody::from_code(r.u8()?).ok_or(ReadError::Field(12))?;
            let visible = match r.u8()? {
                0 => false,
                1 => true,
                _ => return Err(ReadError::Field(13)),
            };
            let mut q_wxyz = [0.0; 4];
            for q in &mut q_wxyz {
                *q = r.f32_le()?;
            }
            let mut t_mm = [0.0; 3];
            for t in &mut t_mm {
                *t = r.f32_le()?;
            }
            Message::Tracker(TrackerFrame {
                frame,
                t_us,
                body,
                visible,
                pose: Pose { q_wxyz, t_mm },
                rms_mm: r.f32_le()?,
            })
        }
        msg_type::FAULT => Message::Fault(DeviceFault {
            t_us: r.u64_le()?,
            source: fault_source(r.u8()?).ok_or(ReadError::Field(8))?,
            code: r.u16_le()?,
            register: r.u8()?,
        }),
        _ => return Ok(None),
    };
    Ok(Some(m))
}

/// The fault source with wire code `code` (the `repr(u8)` value).
pub const fn fault_source(code: u8) -> Option<FaultSource> {
    Some(match code {
        0 => FaultSource::Drive,
        1 => FaultSource::Daq,
        2 => FaultSource::Tracker,
        3 => FaultSource::Vivo,
        4 => FaultSource::Link,
        _ => return None,
    })
}

fn write_version(w: &mut Writer<'_>, v: ProtocolVersion) -> Result<(), OutOfBounds> {
    w.u8(v.major)?;
    w.u8(v.minor)
}

fn write_fw(w: &mut Writer<'_>, v: FirmwareVersion) -> Result<(), OutOfBounds> {
    w.u8(v.major)?;
    w.u8(v.minor)?;
    w.u8(v.patch)
}

fn read_version(r: &mut Reader<'_>) -> Result<ProtocolVersion, OutOfBounds> {
    Ok(ProtocolVersion {
        major: r.u8()?,
        minor: r.u8()?,
    })
}

fn read_fw(r: &mut Reader<'_>) -> Result<FirmwareVersion, OutOfBounds> {
    Ok(FirmwareVersion {
        major: r.u8()?,
        minor: r.u8()?,
        patch: r.u8()?,
    })
}

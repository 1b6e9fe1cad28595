//! One serial frame: header (protocol major, type id, sequence number),
//! payload, CRC-32C; then COBS byte stuffing and the 0x00 delimiter
//! (`SPEC.md` §2). Encoding into a caller's buffer and decoding of one
//! complete frame; the byte-at-a-time side is [`super::FrameDecoder`].

use super::msg::{MAX_PAYLOAD, Message, PROTOCOL_MAJOR, PayloadError};

/// Bytes of header before the payload: version, type id, sequence (u16 LE).
pub const HEADER_LEN: usize = 4;
/// Bytes of CRC after the payload (CRC-32C, u32 LE).
pub const CRC_LEN: usize = 4;
/// Largest unstuffed frame this version produces (header + largest payload
/// + CRC).
pub const MAX_RAW_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
/// Largest frame on the wire this version produces: COBS-stuffed
/// [`MAX_RAW_FRAME`] plus the 0x00 delimiter. An encode buffer of this size
/// always suffices.
pub const MAX_WIRE_FRAME: usize = cobs::max_encoding_length(MAX_RAW_FRAME) + 1;
/// Largest stuffed frame (without delimiter) a decoder accepts. Larger than
/// [`MAX_WIRE_FRAME`] so that longer messages of a later minor version are
/// reported as unknown, not as too long.
pub const MAX_ACCEPTED_FRAME: usize = 256;

/// The CRC of serial frames: CRC-32C (Castagnoli, "CRC-32/ISCSI": poly
/// 0x1EDC6F41, reflected, init and xorout 0xFFFFFFFF, check value
/// 0xE3069283).
pub const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// A decoded frame: the sender's sequence number and the message.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Frame {
    /// Sender's frame counter, +1 (wrapping) per frame sent on the link.
    pub seq: u16,
    /// The message.
    pub msg: Message,
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EncodeError {
    /// The output buffer is too small; [`MAX_WIRE_FRAME`] bytes always do.
    BufferTooSmall {
        /// Bytes the frame needs.
        needed: usize,
    },
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::BufferTooSmall { needed } => {
                write!(f, "output buffer too small, the frame needs {needed} bytes")
            }
        }
    }
}

impl core::error::Error for EncodeError {}

/// Writes the unstuffed frame (header, payload, CRC) of `msg` into `out`;
/// returns its length.
pub fn encode_raw(seq: u16, msg: &Message, out: &mut [u8]) -> Result<usize, EncodeError> {
    let n = msg.payload_len();
    let total = HEADER_LEN + n + CRC_LEN;
    if out.len() < total {
        return Err(EncodeError::BufferTooSmall { needed: total });
    }
    let (head, rest) = out.split_at_mut(HEADER_LEN);
    head[0] = PROTOCOL_MAJOR;
    head[1] = msg.type_id();
    head[2..4].copy_from_slice(&seq.to_le_bytes());
    let written = msg
        .encode_payload(&mut rest[..n])
        .ok_or(EncodeError::BufferTooSmall { needed: total })?;
    debug_assert_eq!(written, n);
    let crc = CRC32C.checksum(&out[..HEADER_LEN + n]);
    out[HEADER_LEN + n..total].copy_from_slice(&crc.to_le_bytes());
    Ok(total)
}

/// Encodes `msg` as one wire frame (COBS-stuffed, terminated by 0x00) into
/// `out`; returns the number of bytes written. [`MAX_WIRE_FRAME`] bytes of
/// `out` always suffice.
pub fn encode_frame(seq: u16, msg: &Message, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut raw = [0u8; MAX_RAW_FRAME];
    let n = encode_raw(seq, msg, &mut raw)?;
    let needed = cobs::max_encoding_length(n) + 1;
    if out.len() < needed {
        return Err(EncodeError::BufferTooSmall { needed });
    }
    let stuffed =
        cobs::try_encode(&raw[..n], &mut out[..needed - 1]).map_err(|_| EncodeError::BufferTooSmall { needed })?;
    out[stuffed] = 0;
    Ok(stuffed + 1)
}

/// What a decoder made of some input.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DecodeOutcome {
    /// No complete frame yet: all input was consumed into the decoder's
    /// buffer. Feed more.
    Incomplete,
    /// A valid frame.
    Frame(Frame),
    /// The CRC does not match: the frame was corrupted on the line.
    BadCrc {
        /// CRC computed over the received header and payload.
        computed: u32,
        /// CRC the frame carried.
        received: u32,
    },
    /// A frame with a valid CRC and a type id this version does not know
    /// (sent by a peer of a later minor version): skip it.
    UnknownMessage {
        /// The unknown type id.
        msg_type: u8,
        /// Its sequence number (count it for gap detection).
        seq: u16,
        /// Its payload length.
        len: usize,
    },
    /// A frame with a valid CRC from a peer of another protocol major
    /// version: the link is incompatible.
    VersionMismatch {
        /// The major version the frame carried.
        version: u8,
    },
    /// The bytes between two delimiters are not a frame.
    Malformed(Malformed),
    /// More than [`MAX_ACCEPTED_FRAME`] bytes without a delimiter; they were
    /// discarded up to and including the next 0x00.
    TooLong,
}

/// The ways a delimited frame can be malformed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Malformed {
    /// The COBS stuffing is invalid (a code byte points past the frame end).
    Cobs,
    /// Fewer bytes than a header and a CRC.
    TooShort {
        /// Unstuffed length.
        len: usize,
    },
    /// Valid CRC, known type, but the payload does not fit its layout.
    Payload {
        /// Type id.
        msg_type: u8,
        /// Sequence number.
        seq: u16,
        /// What is wrong.
        error: PayloadError,
    },
}

impl core::fmt::Display for Malformed {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Malformed::Cobs => write!(f, "invalid COBS stuffing"),
            Malformed::TooShort { len } => {
                write!(f, "frame of {len} bytes is shorter than header and CRC")
            }
            Malformed::Payload { msg_type, seq, error } => {
                write!(f, "message type 0x{msg_type:02x} (seq {seq}): {error}")
            }
        }
    }
}

/// Decodes one unstuffed frame (header, payload, CRC).
pub fn decode_raw(raw: &[u8]) -> DecodeOutcome {
    if raw.len() < HEADER_LEN + CRC_LEN {
        return DecodeOutcome::Malformed(Malformed::TooShort { len: raw.len() });
    }
    let body_len = raw.len() - CRC_LEN;
    let (body, crc_bytes) = raw.split_at(body_len);
    let mut received = [0u8; 4];
    received.copy_from_slice(crc_bytes);
    let received = u32::from_le_bytes(received);
    let computed = CRC32C.checksum(body);
    if computed != received {
        return DecodeOutcome::BadCrc { computed, received };
    }
    let version = body[0];
    if version != PROTOCOL_MAJOR {
        return DecodeOutcome::VersionMismatch { version };
    }
    let msg_type = body[1];
    let seq = u16::from_le_bytes([body[2], body[3]]);
    let payload = &body[HEADER_LEN..];
    match Message::decode_payload(msg_type, payload) {
        Ok(Some(msg)) => DecodeOutcome::Frame(Frame { seq, msg }),
        Ok(None) => DecodeOutcome::UnknownMessage {
            msg_type,
            seq,
            len: payload.len(),
        },
        Err(error) => DecodeOutcome::Malformed(Malformed::Payload { msg_type, seq, error }),
    }
}

/// Decodes one COBS-stuffed frame, without its 0x00 delimiter, in place
/// (`stuffed` is overwritten). A trailing delimiter, if present, ends the
/// frame.
pub fn decode_stuffed_in_place(stuffed: &mut [u8]) -> DecodeOutcome {
    if stuffed.len() > MAX_ACCEPTED_FRAME {
        return DecodeOutcome::TooLong;
    }
    match cobs::decode_in_place_report(stuffed) {
        Ok(report) => match stuffed.get(..report.frame_size()) {
            Some(raw) => decode_raw(raw),
            None => DecodeOutcome::Malformed(Malformed::Cobs),
        },
        Err(_) => DecodeOutcome::Malformed(Malformed::Cobs),
    }
}

/// Decodes one COBS-stuffed frame (e.g. one UDP datagram from the tracker
/// bridge), with or without its 0x00 delimiter, without modifying `wire`.
pub fn decode_frame(wire: &[u8]) -> DecodeOutcome {
    let end = wire.iter().position(|&b| b == 0).unwrap_or(wire.len());
    let mut buf = [0u8; MAX_ACCEPTED_FRAME];
    match buf.get_mut(..end) {
        Some(dst) => match wire.get(..end) {
            Some(src) => {
                dst.copy_from_slice(src);
                decode_stuffed_in_place(dst)
            }
            None => DecodeOutcome::TooLong,
        },
        None => DecodeOutcome::TooLong,
    }
}

//! CAN over UDP and TCP in the format of the `cannelloni` tool
//! (github.com/mguentner/cannelloni, `doc/udp_format.md`,
//! `doc/tcp_protocol.md`, `parser.cpp`, `decoder.cpp`): the UDP packet
//! (version 2) encode/decode, and the TCP stream form (handshake
//! `CANNELLONIv1`, then bare frames) with a non-panicking streaming decoder
//! (`SPEC.md` §7). Everything on this wire is big-endian.

use crate::can::CanFrame;
use crate::wire::{Reader, Writer};

/// UDP packet format version (`CANNELLONI_FRAME_VERSION`).
pub const VERSION: u8 = 2;
/// UDP op code: data.
pub const OP_DATA: u8 = 0;
/// UDP op code: ack (defined by the tool, not sent by it).
pub const OP_ACK: u8 = 1;
/// UDP op code: nack (defined by the tool, not sent by it).
pub const OP_NACK: u8 = 2;
/// Bytes of the UDP packet header: version, op code, seq, count (u16 BE).
pub const PACKET_HEADER_LEN: usize = 5;
/// The TCP handshake, sent by each peer on connect, without terminator.
pub const HANDSHAKE: &[u8; 12] = b"CANNELLONIv1";

/// Linux `can_id` flag: extended (29-bit) frame format.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Linux `can_id` flag: remote transmission request.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Linux `can_id` flag: error frame.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Linux `CAN_SFF_MASK`.
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
/// Flag in the `len` byte marking a CAN FD frame (then a flags byte follows).
pub const CANFD_FRAME: u8 = 0x80;
/// Largest CAN FD payload.
pub const CANFD_MAX_DLEN: usize = 64;
/// Largest encoding of one frame (CAN FD: id, len, flags, 64 bytes).
pub const MAX_ENCODED_FRAME: usize = 4 + 1 + 1 + CANFD_MAX_DLEN;
/// Largest encoding of one classic frame (id, len, 8 bytes).
pub const MAX_ENCODED_CLASSIC: usize = 4 + 1 + 8;

/// Why a frame on the link is passed over rather than returned as a
/// [`CanFrame`] (the daemon's bus is classic CAN with 11-bit ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SkipReason {
    /// Extended (29-bit) identifier.
    Extended,
    /// Error frame (`CAN_ERR_FLAG`).
    ErrorFrame,
    /// CAN FD frame.
    Fd,
}

/// One frame read from a cannelloni link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Item {
    /// A classic 11-bit data or remote frame.
    Frame(CanFrame),
    /// A well-formed frame of a kind this crate does not carry; its bytes
    /// were consumed.
    Skipped {
        /// The raw Linux `can_id` with its flags.
        can_id: u32,
        /// The `len` byte without the FD flag.
        len: u8,
        /// Why.
        reason: SkipReason,
    },
}

/// Errors of the cannelloni codecs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Error {
    /// The output buffer is too small.
    BufferTooSmall,
    /// A UDP packet of another version.
    BadVersion(u8),
    /// A UDP packet with an op code other than DATA.
    BadOpCode(u8),
    /// The packet ends inside a frame (or the header).
    Truncated,
    /// A classic frame with more than 8 data bytes, or an FD frame with more
    /// than 64.
    BadLength(u8),
    /// The TCP peer's handshake is not `CANNELLONIv1`.
    BadHandshake,
    /// More than 65535 frames for one packet.
    TooManyFrames,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::BufferTooSmall => write!(f, "output buffer too small"),
            Error::BadVersion(v) => write!(f, "cannelloni packet version {v}, expected {VERSION}"),
            Error::BadOpCode(o) => write!(f, "cannelloni op code {o} is not DATA"),
            Error::Truncated => write!(f, "cannelloni data ends inside a frame"),
            Error::BadLength(l) => write!(f, "cannelloni frame length byte 0x{l:02x} is invalid"),
            Error::BadHandshake => write!(f, "peer did not send the CANNELLONIv1 handshake"),
            Error::TooManyFrames => write!(f, "more than 65535 frames in one packet"),
        }
    }
}

impl core::error::Error for Error {}

/// The Linux `can_id` of a classic frame.
pub const fn can_id(f: &CanFrame) -> u32 {
    let id = f.id as u32 & CAN_SFF_MASK;
    if f.rtr { id | CAN_RTR_FLAG } else { id }
}

/// Encoded length of `f`: 5, plus the data for a data frame.
pub const fn encoded_len(f: &CanFrame) -> usize {
    if f.rtr {
        5
    } else {
        5 + if f.len > 8 { 8 } else { f.len as usize }
    }
}

/// Writes one frame (can_id u32 BE, len u8, data unless RTR) into `out`;
/// returns the bytes written. Used for both the TCP stream and UDP packets.
pub fn encode_frame(f: &CanFrame, out: &mut [u8]) -> Result<usize, Error> {
    let mut w = Writer::new(out);
    let len = f.len.min(8);
    w.u32_be(can_id(f)).map_err(|_| Error::BufferTooSmall)?;
    w.u8(len).map_err(|_| Error::BufferTooSmall)?;
    if !f.rtr {
        w.bytes(&f.data[..len as usize]).map_err(|_| Error::BufferTooSmall)?;
    }
    Ok(w.len())
}

/// Total encoded length of the frame starting with `head`, once enough of
/// it is known: `Ok(None)` needs more bytes.
fn frame_total(head: &[u8]) -> Result<Option<usize>, Error> {
    let (Some(id), Some(&len)) = (head.get(..4), head.get(4)) else {
        return Ok(None);
    };
    let can_id = u32::from_be_bytes([id[0], id[1], id[2], id[3]]);
    let rtr = can_id & CAN_RTR_FLAG != 0;
    if len & CANFD_FRAME != 0 {
        let n = (len & !CANFD_FRAME) as usize;
        if n > CANFD_MAX_DLEN {
            return Err(Error::BadLength(len));
        }
        return Ok(Some(6 + if rtr { 0 } else { n }));
    }
    if len > 8 {
        return Err(Error::BadLength(len));
    }
    Ok(Some(5 + if rtr { 0 } else { len as usize }))
}

/// Parses one complete frame of exactly `frame_total` bytes.
fn parse_frame(b: &[u8]) -> Result<Item, Error> {
    let mut r = Reader::new(b);
    let can_id = r.u32_be().map_err(|_| Error::Truncated)?;
    let len_byte = r.u8().map_err(|_| Error::Truncated)?;
    let fd = len_byte & CANFD_FRAME != 0;
    let len = len_byte & !CANFD_FRAME;
    let rtr = can_id & CAN_RTR_FLAG != 0;
    if fd {
        r.u8().map_err(|_| Error::Truncated)?; // FD flags
    }
    let data = if rtr {
        &[][..]
    } else {
        r.slice(len as usize).map_err(|_| Error::Truncated)?
    };
    let reason = if can_id & CAN_ERR_FLAG != 0 {
        Some(SkipReason::ErrorFrame)
    } else if can_id & CAN_EFF_FLAG != 0 {
        Some(SkipReason::Extended)
    } else if fd {
        Some(SkipReason::Fd)
    } else {
        None
    };
    if let Some(reason) = reason {
        return Ok(Item::Skipped { can_id, len, reason });
    }
    let id = (can_id & CAN_SFF_MASK) as u16;
    let frame = if rtr {
        CanFrame::remote(id, len)
    } else {
        CanFrame::new(id, data)
    };
    frame.map(Item::Frame).map_err(|_| Error::BadLength(len_byte))
}

/// Decodes the frame at the start of `b`; returns it and the bytes used.
pub fn decode_frame(b: &[u8]) -> Result<(Item, usize), Error> {
    let total = frame_total(b)?.ok_or(Error::Truncated)?;
    let bytes = b.get(..total).ok_or(Error::Truncated)?;
    Ok((parse_frame(bytes)?, total))
}

// ---------------------------------------------------------------- UDP

/// Length of the UDP packet carrying `frames`.
pub fn packet_len(frames: &[CanFrame]) -> usize {
    PACKET_HEADER_LEN + frames.iter().map(encoded_len).sum::<usize>()
}

/// Writes a DATA packet with sequence number `seq` carrying all of `frames`
/// into `out`; returns its length. Keep it under the path MTU (the tool's
/// default buffer is 1472 bytes).
pub fn encode_packet(seq: u8, frames: &[CanFrame], out: &mut [u8]) -> Result<usize, Error> {
    let count = u16::try_from(frames.len()).map_err(|_| Error::TooManyFrames)?;
    let mut w = Writer::new(out);
    w.u8(VERSION).map_err(|_| Error::BufferTooSmall)?;
    w.u8(OP_DATA).map_err(|_| Error::BufferTooSmall)?;
    w.u8(seq).map_err(|_| Error::BufferTooSmall)?;
    w.u16_be(count).map_err(|_| Error::BufferTooSmall)?;
    let mut pos = w.len();
    for f in frames {
        let rest = out.get_mut(pos..).ok_or(Error::BufferTooSmall)?;
        pos += encode_frame(f, rest)?;
    }
    Ok(pos)
}

/// A decoded UDP packet header and an iterator over its frames.
#[derive(Debug, Clone)]
pub struct Packet<'a> {
    /// Sender's packet counter (wrapping u8).
    pub seq: u8,
    /// Number of frames the header announces.
    pub count: u16,
    rest: &'a [u8],
    left: u16,
}

/// Checks a UDP packet's header; iterate the result for its frames.
pub fn decode_packet(b: &[u8]) -> Result<Packet<'_>, Error> {
    let mut r = Reader::new(b);
    let version = r.u8().map_err(|_| Error::Truncated)?;
    if version != VERSION {
        return Err(Error::BadVersion(version));
    }
    let op = r.u8().map_err(|_| Error::Truncated)?;
    if op != OP_DATA {
        return Err(Error::BadOpCode(op));
    }
    let seq = r.u8().map_err(|_| Error::Truncated)?;
    let count = r.u16_be().map_err(|_| Error::Truncated)?;
    let rest = b.get(PACKET_HEADER_LEN..).unwrap_or(&[]);
    Ok(Packet {
        seq,
        count,
        rest,
        left: count,
    })
}

impl Packet<'_> {
    /// Bytes after the announced frames (after iterating; the tool ignores
    /// them).
    pub fn trailing(&self) -> usize {
        if self.left == 0 { self.rest.len() } else { 0 }
    }
}

impl Iterator for Packet<'_> {
    type Item = Result<Item, Error>;

    /// The next frame; after an error the iterator ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.left == 0 {
            return None;
        }
        match decode_frame(self.rest) {
            Ok((item, used)) => {
                self.rest = self.rest.get(used..).unwrap_or(&[]);
                self.left -= 1;
                Some(Ok(item))
            }
            Err(e) => {
                self.left = 0;
                self.rest = &[];
                Some(Err(e))
            }
        }
    }
}

// ---------------------------------------------------------------- TCP

/// What one [`StreamDecoder::feed`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StreamOutcome {
    /// All input consumed, nothing complete yet.
    Incomplete,
    /// The peer's `CANNELLONIv1` handshake arrived; frames follow.
    Handshake,
    /// A frame.
    Item(Item),
    /// The stream is broken (bad handshake, impossible length byte): there
    /// is no delimiter to resynchronise on, so drop the connection, as the
    /// tool does, and [`StreamDecoder::reset`] for the next one. Further
    /// input is consumed and answered with [`StreamOutcome::Failed`].
    Error(Error),
    /// The decoder failed earlier and ignores input until reset.
    Failed,
}

/// What one [`StreamDecoder::feed`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StreamFed {
    /// What was found.
    pub outcome: StreamOutcome,
    /// Bytes consumed; feed the rest again.
    pub consumed: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Handshake,
    Frames,
    Failed,
}

/// Streaming decoder of the cannelloni TCP form: the peer's handshake, then
/// frames back to back. Fixed buffer, never panics.
#[derive(Debug, Clone)]
pub struct StreamDecoder {
    phase: Phase,
    buf: [u8; MAX_ENCODED_FRAME],
    have: usize,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamDecoder {
    /// A decoder expecting the peer's handshake first.
    pub const fn new() -> Self {
        StreamDecoder {
            phase: Phase::Handshake,
            buf: [0; MAX_ENCODED_FRAME],
            have: 0,
        }
    }

    /// A decoder past the handshake (frames only).
    pub const fn negotiated() -> Self {
        StreamDecoder {
            phase: Phase::Frames,
            buf: [0; MAX_ENCODED_FRAME],
            have: 0,
        }
    }

    /// Back to expecting a handshake (for a new connection).
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Whether the handshake has been received.
    pub fn is_negotiated(&self) -> bool {
        self.phase == Phase::Frames
    }

    /// Whether the stream has failed.
    pub fn is_failed(&self) -> bool {
        self.phase == Phase::Failed
    }

    /// Moves bytes from `input[*pos..]` into the buffer until it holds
    /// `target` bytes; whether it does.
    fn fill(&mut self, input: &[u8], pos: &mut usize, target: usize) -> bool {
        let want = target.saturating_sub(self.have);
        let avail = input.len().saturating_sub(*pos);
        let n = want.min(avail);
        if let (Some(dst), Some(src)) = (self.buf.get_mut(self.have..self.have + n), input.get(*pos..*pos + n)) {
            dst.copy_from_slice(src);
            self.have += n;
            *pos += n;
        }
        self.have >= target
    }

    fn fail(&mut self, e: Error, consumed: usize) -> StreamFed {
        self.phase = Phase::Failed;
        self.have = 0;
        StreamFed {
            outcome: StreamOutcome::Error(e),
            consumed,
        }
    }

    /// Consumes `input` up to the end of the first complete item (handshake
    /// or frame) and returns it, or consumes everything and returns
    /// [`StreamOutcome::Incomplete`].
    pub fn feed(&mut self, input: &[u8]) -> StreamFed {
        let mut pos = 0;
        match self.phase {
            Phase::Failed => {
                return StreamFed {
                    outcome: StreamOutcome::Failed,
                    consumed: input.len(),
                };
            }
            Phase::Handshake => {
                if !self.fill(input, &mut pos, HANDSHAKE.len()) {
                    // Reject early on the first wrong byte.
                    if self.buf.get(..self.have) != HANDSHAKE.get(..self.have) {
                        return self.fail(Error::BadHandshake, pos);
                    }
                    return StreamFed {
                        outcome: StreamOutcome::Incomplete,
                        consumed: pos,
                    };
                }
                let ok = self.buf.get(..HANDSHAKE.len()) == Some(&HANDSHAKE[..]);
                self.have = 0;
                if !ok {
                    return self.fail(Error::BadHandshake, pos);
                }
                self.phase = Phase::Frames;
                return StreamFed {
                    outcome: StreamOutcome::Handshake,
                    consumed: pos,
                };
            }
            Phase::Frames => {}
        }
        loop {
            let head = self.buf.get(..self.have).unwrap_or(&[]);
            match frame_total(head) {
                Err(e) => return self.fail(e, pos),
                Ok(None) => {
                    // Need the id and the len byte first.
                    if !self.fill(input, &mut pos, 5) {
                        return StreamFed {
                            outcome: StreamOutcome::Incomplete,
                            consumed: pos,
                        };
                    }
                }
                Ok(Some(total)) => {
                    if !self.fill(input, &mut pos, total) {
                        return StreamFed {
                            outcome: StreamOutcome::Incomplete,
                            consumed: pos,
                        };
                    }
                    let result = parse_frame(self.buf.get(..total).unwrap_or(&[]));
                    self.have = 0;
                    return match result {
                        Ok(item) => StreamFed {
                            outcome: StreamOutcome::Item(item),
                            consumed: pos,
                        },
                        Err(e) => self.fail(e, pos),
                    };
                }
            }
        }
    }
}

//! The serial links (DAQ board over USB-CDC or RS-422, tracker bridge):
//! message set, frame format (COBS + CRC-32C), streaming decoder and
//! sequence-gap tracking. Layouts are in `SPEC.md` §2–§3.
//!
//! ```
//! use firmware_protocol::serial::*;
//!
//! // Device side: encode into a fixed buffer.
//! let mut wire = [0u8; MAX_WIRE_FRAME];
//! let n = encode_frame(7, &Message::StartStreaming, &mut wire).unwrap();
//!
//! // Host side: feed whatever the port returned, byte slices of any size.
//! let mut dec = FrameDecoder::new();
//! let mut gaps = SeqTracker::frames();
//! let mut input = &wire[..n];
//! while !input.is_empty() {
//!     let fed = dec.feed(input);
//!     input = &input[fed.consumed..];
//!     match fed.outcome {
//!         DecodeOutcome::Incomplete => {}
//!         DecodeOutcome::Frame(f) => {
//!             gaps.observe(f.seq.into());
//!             assert_eq!(f.msg, Message::StartStreaming);
//!         }
//!         other => panic!("link error: {other:?}"), // count it in link statistics
//!     }
//! }
//! ```

mod decoder;
mod frame;
mod msg;
mod seq;

pub use decoder::{Fed, FrameDecoder, Outcomes};
pub use frame::{
    CRC_LEN, CRC32C, DecodeOutcome, EncodeError, Frame, HEADER_LEN, MAX_ACCEPTED_FRAME, MAX_RAW_FRAME, MAX_WIRE_FRAME,
    Malformed, decode_frame, decode_raw, decode_stuffed_in_place, encode_frame, encode_raw,
};
pub use msg::{
    CommandAck, CommandStatus, DeviceKind, FirmwareVersion, HandshakeStatus, Hello, HelloAck, MAX_PAYLOAD, Message,
    PROTOCOL_MAJOR, PROTOCOL_MINOR, PayloadError, ProtocolVersion, SetSampleRate, Tare, fault_source, msg_type,
    payload_len, tare_channels,
};
pub use seq::{SeqEvent, SeqTracker};

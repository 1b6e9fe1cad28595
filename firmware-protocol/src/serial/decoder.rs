//! The streaming serial decoder: bytes in, at most one [`DecodeOutcome`] per
//! call out, with a fixed internal buffer, resynchronising at every 0x00.

use super::frame::{DecodeOutcome, MAX_ACCEPTED_FRAME, decode_stuffed_in_place};

/// What one [`FrameDecoder::feed`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fed {
    /// What was found.
    pub outcome: DecodeOutcome,
    /// Bytes of the input consumed; feed the rest (`&input[consumed..]`)
    /// again. Always ≥ 1 for a non-empty input.
    pub consumed: usize,
}

/// Byte-stream decoder of serial frames.
///
/// Feed it whatever the port returns; it buffers a partial frame between
/// calls. Every 0x00 ends a frame, so after any garbage it is back in step at
/// the next delimiter. Empty frames (consecutive 0x00) are skipped. It never
/// panics and never allocates.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_ACCEPTED_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        FrameDecoder {
            buf: [0; MAX_ACCEPTED_FRAME],
            len: 0,
            overflowed: false,
        }
    }

    /// Forgets any partial frame (e.g. after reopening the port).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
    }

    /// Bytes of a partial frame held.
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Consumes `input` up to and including the first delimiter that ends a
    /// non-empty frame and returns that frame's outcome, or consumes all of
    /// it and returns [`DecodeOutcome::Incomplete`].
    pub fn feed(&mut self, input: &[u8]) -> Fed {
        for (i, &b) in input.iter().enumerate() {
            if b == 0 {
                if self.overflowed {
                    self.reset();
                    return Fed {
                        outcome: DecodeOutcome::TooLong,
                        consumed: i + 1,
                    };
                }
                if self.len == 0 {
                    continue;
                }
                let n = self.len;
                self.len = 0;
                let outcome = match self.buf.get_mut(..n) {
                    Some(frame) => decode_stuffed_in_place(frame),
                    None => DecodeOutcome::TooLong,
                };
                return Fed {
                    outcome,
                    consumed: i + 1,
                };
            }
            if self.overflowed {
                continue;
            }
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = b;
                    self.len += 1;
                }
                None => self.overflowed = true,
            }
        }
        Fed {
            outcome: DecodeOutcome::Incomplete,
            consumed: input.len(),
        }
    }

    /// Every outcome in `input` except [`DecodeOutcome::Incomplete`], in
    /// order; a trailing partial frame stays buffered for the next call.
    pub fn decode_all<'a>(&'a mut self, input: &'a [u8]) -> Outcomes<'a> {
        Outcomes { decoder: self, input }
    }
}

/// Iterator returned by [`FrameDecoder::decode_all`].
#[derive(Debug)]
pub struct Outcomes<'a> {
    decoder: &'a mut FrameDecoder,
    input: &'a [u8],
}

impl Iterator for Outcomes<'_> {
    type Item = DecodeOutcome;

    fn next(&mut self) -> Option<DecodeOutcome> {
        while !self.input.is_empty() {
            let fed = self.decoder.feed(self.input);
            self.input = self.input.get(fed.consumed..).unwrap_or(&[]);
            if !matches!(fed.outcome, DecodeOutcome::Incomplete) {
                return Some(fed.outcome);
            }
        }
        None
    }
}

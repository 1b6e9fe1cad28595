//! Sequence-gap tracking: turns a stream of wrapping sequence numbers (frame
//! counters, sample counters) into counts of lost and out-of-order items.

/// What one observed sequence number meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SeqEvent {
    /// The first number seen: nothing to compare with.
    First,
    /// The expected next number.
    InOrder,
    /// `lost` numbers were skipped before this one.
    Gap {
        /// How many were skipped.
        lost: u32,
    },
    /// A number at or behind the last one (duplicate, reordered, or the
    /// peer restarted its counter); the expectation is not moved back.
    Stale,
}

/// Link statistics from sequence numbers of a given width (16 bits for
/// serial frame headers, 32 for sample counters).
///
/// A jump forward of less than half the counter range is a gap; anything
/// else is stale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SeqTracker {
    mask: u32,
    expected: Option<u32>,
    /// Numbers received.
    pub received: u64,
    /// Gap events (each one or more lost numbers).
    pub gaps: u64,
    /// Numbers lost in all gaps.
    pub lost: u64,
    /// Stale numbers received.
    pub stale: u64,
}

impl SeqTracker {
    /// A tracker of `bits`-wide counters (1..=32; other values are clamped).
    pub const fn new(bits: u32) -> Self {
        let bits = if bits == 0 {
            1
        } else if bits > 32 {
            32
        } else {
            bits
        };
        let mask = if bits == 32 { u32::MAX } else { (1u32 << bits) - 1 };
        SeqTracker {
            mask,
            expected: None,
            received: 0,
            gaps: 0,
            lost: 0,
            stale: 0,
        }
    }

    /// For the 16-bit serial frame sequence numbers.
    pub const fn frames() -> Self {
        Self::new(16)
    }

    /// For the 32-bit sample counters of the messages.
    pub const fn samples() -> Self {
        Self::new(32)
    }

    /// The number expected next, if any was seen.
    pub const fn expected(&self) -> Option<u32> {
        self.expected
    }

    /// Forget the expectation (e.g. after a re-handshake); counts are kept.
    pub fn resync(&mut self) {
        self.expected = None;
    }

    /// Records `seq` (only its low `bits` are used).
    pub fn observe(&mut self, seq: u32) -> SeqEvent {
        let seq = seq & self.mask;
        self.received += 1;
        let next = seq.wrapping_add(1) & self.mask;
        let Some(expected) = self.expected else {
            self.expected = Some(next);
            return SeqEvent::First;
        };
        let ahead = seq.wrapping_sub(expected) & self.mask;
        let half = (self.mask >> 1) + 1;
        if ahead == 0 {
            self.expected = Some(next);
            SeqEvent::InOrder
        } else if ahead < half {
            self.expected = Some(next);
            self.gaps += 1;
            self.lost += u64::from(ahead);
            SeqEvent::Gap { lost: ahead }
        } else {
            self.stale += 1;
            SeqEvent::Stale
        }
    }
}

impl Default for SeqTracker {
    fn default() -> Self {
        Self::frames()
    }
}

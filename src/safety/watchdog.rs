//! Freshness and frozen-value watchdogs: one per input. An input is stale
//! when nothing arrived for longer than its deadline (its first message gets
//! the start-up grace on top), frozen when its value stayed bit-identical
//! for longer than the frozen limit. Times are the loop's rig time (µs).

/// One input's watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Watchdog {
    deadline_us: u64,
    grace_us: u64,
    frozen_us: u64,
    last_us: Option<u64>,
    bits: u64,
    same_since_us: u64,
}

impl Watchdog {
    /// A watchdog with a freshness `deadline_us`, start-up `grace_us`, and a
    /// frozen limit `frozen_us` (0: frozen values are not checked).
    pub fn new(deadline_us: u64, grace_us: u64, frozen_us: u64) -> Self {
        Watchdog {
            deadline_us,
            grace_us,
            frozen_us,
            ..Default::default()
        }
    }

    /// A message arrived at `t_us` carrying a value whose bits are `bits`.
    pub fn seen(&mut self, t_us: u64, bits: u64) {
        if self.last_us.is_none() || bits != self.bits {
            self.same_since_us = t_us;
        }
        self.bits = bits;
        self.last_us = Some(t_us);
    }

    /// When the last message arrived.
    pub fn last_us(&self) -> Option<u64> {
        self.last_us
    }

    /// Whether the input is overdue at `t_us`.
    pub fn stale(&self, t_us: u64) -> bool {
        match self.last_us {
            None => t_us > self.deadline_us + self.grace_us,
            Some(l) => t_us.saturating_sub(l) > self.deadline_us,
        }
    }

    /// Whether the value has stayed identical for longer than the limit.
    pub fn frozen(&self) -> bool {
        self.frozen_us > 0
            && self
                .last_us
                .is_some_and(|l| l.saturating_sub(self.same_since_us) >= self.frozen_us)
    }
}

/// Bits of up to three `f32` values, for the frozen check.
pub fn bits3(a: f32, b: f32, c: f32) -> u64 {
    ((a.to_bits() as u64) << 32 | b.to_bits() as u64) ^ (c.to_bits() as u64).rotate_left(17)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_and_frozen() {
        let mut w = Watchdog::new(10, 100, 50);
        assert!(!w.stale(110));
        assert!(w.stale(111));
        w.seen(5, 1);
        assert!(!w.stale(15) && w.stale(16));
        w.seen(30, 1);
        assert!(!w.frozen());
        w.seen(55, 1);
        assert!(w.frozen());
        w.seen(56, 2);
        assert!(!w.frozen());
    }
}

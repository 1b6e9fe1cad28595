//! A fixed-latency delay line: what the CAN bus and the drive's input stage
//! do to a command between the daemon sending it and the drive acting on it.

use std::collections::VecDeque;

/// Values enter at a time and come out `latency_us` later, in order.
#[derive(Debug, Clone)]
pub struct DelayLine<T> {
    latency_us: u64,
    queue: VecDeque<(u64, T)>,
}

impl<T: Copy> DelayLine<T> {
    /// A delay line of `latency_us`, with room for `capacity` values in flight
    /// before it allocates.
    pub fn new(latency_us: u64, capacity: usize) -> Self {
        DelayLine {
            latency_us,
            queue: VecDeque::with_capacity(capacity),
        }
    }

    /// Put `value` on the line at time `t_us`.
    pub fn push(&mut self, t_us: u64, value: T) {
        self.queue.push_back((t_us + self.latency_us, value));
    }

    /// The latest value whose delivery time is at or before `t_us`, removing
    /// it and every earlier one; `None` when nothing is due.
    pub fn pop_due(&mut self, t_us: u64) -> Option<T> {
        let mut out = None;
        while let Some(&(due, v)) = self.queue.front() {
            if due > t_us {
                break;
            }
            out = Some(v);
            self.queue.pop_front();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delivers_after_latency_in_order() {
        let mut d = DelayLine::new(1000, 4);
        d.push(0, 1);
        d.push(500, 2);
        assert_eq!(d.pop_due(999), None);
        assert_eq!(d.pop_due(1000), Some(1));
        assert_eq!(d.pop_due(1400), None);
        d.push(600, 3);
        assert_eq!(d.pop_due(2000), Some(3));
        assert_eq!(d.pop_due(5000), None);
    }
}

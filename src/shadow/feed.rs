//! What the loop hands the shadow: one `Copy` [`ShadowInput`] per tick,
//! pushed into a bounded wait-free queue. On the paced clock a full queue
//! drops the tick and counts it (the loop never waits for the model); on
//! the lockstep clock rig time is the loop's to set, so it waits for room
//! and the shadow sees every tick.

use super::monitor::ShadowMonitor;
use crate::backend::RigEvent;
use crate::control::sequencer::RunState;
use firmware_protocol::{TrackerFrame, VivoState};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// What the rig measured, as of one loop tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShadowInput {
    /// Loop rig time of the tick (µs).
    pub t_us: u64,
    /// The run state after the tick.
    pub state: RunState,
    /// VIVO phase (cycles since its program started), once phase-locked.
    pub phase: Option<f64>,
    /// Measured quadriceps force (N): the model's strap tension.
    pub quad_n: f64,
    /// Whether a P-F sample has arrived yet.
    pub pf_seen: bool,
    /// Latest P-F cell sample [ml, ap, si] (N).
    pub pf_n: [f64; 3],
    /// Latest VIVO state (stage kinematics, tibial load cell), if any.
    pub vivo: Option<VivoState>,
    /// Latest tracker frame of each body (femur, tibia, patella), if any.
    pub tracker: [Option<TrackerFrame>; 3],
}

/// The loop's end of the shadow queue; a disabled feed does nothing.
pub struct ShadowFeed {
    producer: Option<rtrb::Producer<ShadowInput>>,
    blocking: bool,
    latest: ShadowInput,
    monitor: Option<Arc<ShadowMonitor>>,
    /// Ticks handed to the shadow.
    pub pushed: u64,
    /// Ticks dropped because the queue was full (paced clock).
    pub dropped: u64,
}

impl std::fmt::Debug for ShadowFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShadowFeed")
            .field("enabled", &self.producer.is_some())
            .field("pushed", &self.pushed)
            .field("dropped", &self.dropped)
            .finish()
    }
}

/// How long a blocking (lockstep) feed sleeps on a full queue.
const FULL_QUEUE_WAIT: Duration = Duration::from_micros(200);

impl ShadowFeed {
    /// A feed that feeds nothing (no shadow).
    pub fn disabled() -> Self {
        ShadowFeed {
            producer: None,
            blocking: false,
            latest: ShadowInput::default(),
            monitor: None,
            pushed: 0,
            dropped: 0,
        }
    }

    /// A fresh queue of `capacity` ticks: the loop's end and the shadow's;
    /// drops are counted in `monitor` too.
    pub fn queue(
        capacity: usize,
        blocking: bool,
        monitor: Option<Arc<ShadowMonitor>>,
    ) -> (Self, rtrb::Consumer<ShadowInput>) {
        let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
        let feed = ShadowFeed {
            producer: Some(producer),
            blocking,
            monitor,
            ..ShadowFeed::disabled()
        };
        (feed, consumer)
    }

    /// Whether a shadow is fed.
    pub fn enabled(&self) -> bool {
        self.producer.is_some()
    }

    /// Note a device message (called for each one the backend hands over).
    #[inline]
    pub fn observe(&mut self, ev: &RigEvent) {
        if self.producer.is_none() {
            return;
        }
        match ev {
            RigEvent::Quad(s) if s.force_n.is_finite() => self.latest.quad_n = s.force_n as f64,
            RigEvent::Pf(s) => {
                self.latest.pf_seen = true;
                self.latest.pf_n = [s.ml_n as f64, s.ap_n as f64, s.si_n as f64];
            }
            RigEvent::Vivo(s) => self.latest.vivo = Some(*s),
            RigEvent::Tracker(f) => self.latest.tracker[f.body.index()] = Some(*f),
            _ => {}
        }
    }

    /// Hand the tick's measurements to the shadow; never allocates. On a
    /// full queue, waits if blocking (lockstep), else drops and counts.
    #[inline]
    pub fn push(&mut self, t_us: u64, state: RunState, phase: Option<f64>) {
        let Some(p) = self.producer.as_mut() else { return };
        self.latest.t_us = t_us;
        self.latest.state = state;
        self.latest.phase = phase;
        let input = self.latest;
        loop {
            match p.push(input) {
                Ok(()) => {
                    self.pushed += 1;
                    return;
                }
                Err(rtrb::PushError::Full(_)) => {
                    if !self.blocking || p.is_abandoned() {
                        self.dropped += 1;
                        if let Some(m) = &self.monitor {
                            m.loop_dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        return;
                    }
                    std::thread::sleep(FULL_QUEUE_WAIT);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_protocol::{PfLoadSample, QuadLoadSample};

    #[test]
    fn a_full_paced_queue_drops_and_counts() {
        let (mut feed, mut rx) = ShadowFeed::queue(2, false, None);
        feed.observe(&RigEvent::Quad(QuadLoadSample {
            seq: 1,
            t_us: 1,
            force_n: 12.0,
        }));
        feed.observe(&RigEvent::Pf(PfLoadSample {
            ap_n: 3.0,
            ..Default::default()
        }));
        for t in 0..5 {
            feed.push(t, RunState::Running, None);
        }
        assert_eq!((feed.pushed, feed.dropped), (2, 3));
        let first = rx.pop().unwrap();
        assert_eq!((first.t_us, first.quad_n, first.pf_n[1]), (0, 12.0, 3.0));
    }

    #[test]
    fn a_disabled_feed_does_nothing() {
        let mut feed = ShadowFeed::disabled();
        feed.push(1, RunState::Running, None);
        assert_eq!((feed.pushed, feed.dropped, feed.enabled()), (0, 0, false));
    }
}

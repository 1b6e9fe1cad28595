//! Phase lock to the VIVO: turns the simulator's stepping commands into a
//! continuous phase at the loop rate. Between steps the phase advances at
//! the rate the steps have been arriving, never past the next step's phase,
//! so a late step holds the profile rather than running ahead. Late and
//! missing steps are counted and reported.

use firmware_protocol::VivoStep;

/// What a step or a tick revealed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEvent {
    /// The first step: the VIVO's program has started.
    Started,
    /// Steps between the last one and this one never arrived.
    Missing {
        /// How many.
        count: u32,
    },
    /// No step for longer than the late limit.
    Late,
    /// A step arrived that does not follow the last one in time order.
    OutOfOrder,
    /// The VIVO announced the end of its program.
    Finished,
}

/// Phase tracker.
#[derive(Debug, Clone, Copy)]
pub struct PhaseTracker {
    nominal_interval_us: f64,
    late_factor: f64,
    total_cycles: u32,
    last: Option<(VivoStep, f64)>,
    interval_us: f64,
    late_reported: bool,
    finished: bool,
    /// Steps received.
    pub steps: u64,
    /// Steps found missing.
    pub missing: u64,
    /// Late-step episodes.
    pub late: u64,
}

impl PhaseTracker {
    /// A tracker for a program of `frequency_hz` and `steps_per_cycle`
    /// running `total_cycles` (0 = endless); a gap beyond `late_factor`
    /// nominal intervals is late.
    pub fn new(frequency_hz: f64, steps_per_cycle: u32, total_cycles: u32, late_factor: f64) -> Self {
        let nominal = 1e6 / (frequency_hz * steps_per_cycle.max(1) as f64);
        PhaseTracker {
            nominal_interval_us: nominal,
            late_factor,
            total_cycles,
            last: None,
            interval_us: nominal,
            late_reported: false,
            finished: false,
            steps: 0,
            missing: 0,
            late: 0,
        }
    }

    /// Whether a step has arrived yet.
    pub fn started(&self) -> bool {
        self.last.is_some()
    }

    /// Whether the VIVO has finished its program.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The last step received.
    pub fn last_step(&self) -> Option<VivoStep> {
        self.last.map(|(s, _)| s)
    }

    /// Take a step; returns what it revealed.
    ///
    /// Order is judged by the step's index (its phase) alone: `t_us` is the
    /// step's *aligned* time, and an alignment that was corrected between
    /// two steps (a new clock fit, a device clock that stepped) may put a
    /// step that follows its predecessor at or before it. Such a step is
    /// taken 1 µs after its predecessor: the phase holds rather than runs
    /// back, and no step is counted missing or out of order for it.
    pub fn on_step(&mut self, step: &VivoStep) -> Option<StepEvent> {
        let phase = step.phase()?;
        self.steps += 1;
        self.late_reported = false;
        let mut step = *step;
        let event = match self.last {
            None => Some(StepEvent::Started),
            Some((prev, prev_phase)) => {
                if phase <= prev_phase {
                    return Some(StepEvent::OutOfOrder);
                }
                let corrected = step.t_us <= prev.t_us;
                step.t_us = step.t_us.max(prev.t_us + 1);
                let n = step.steps_per_cycle.max(1) as f64;
                let gap = ((phase - prev_phase) * n).round() as i64 - 1;
                let dt = (step.t_us - prev.t_us) as f64;
                if gap == 0 {
                    // Smooth the observed interval; it sets the interpolation
                    // rate (not from a corrected stamp: its interval is not
                    // the VIVO's).
                    if !corrected {
                        self.interval_us += 0.2 * (dt - self.interval_us);
                    }
                    None
                } else {
                    self.missing += gap as u64;
                    Some(StepEvent::Missing {
                        count: gap.clamp(0, u32::MAX as i64) as u32,
                    })
                }
            }
        };
        self.last = Some((step, phase));
        if self.total_cycles > 0 && step.cycle >= self.total_cycles {
            self.finished = true;
            return Some(StepEvent::Finished);
        }
        event
    }

    /// Report, once per gap, that the next step is late at rig time `t_us`.
    pub fn poll_late(&mut self, t_us: u64) -> Option<StepEvent> {
        let (step, _) = self.last?;
        if self.finished || self.late_reported {
            return None;
        }
        let since = t_us.saturating_sub(step.t_us) as f64;
        if since > self.late_factor * self.nominal_interval_us {
            self.late_reported = true;
            self.late += 1;
            return Some(StepEvent::Late);
        }
        None
    }

    /// Phase at rig time `t_us` and its rate (cycles/s); `None` before the
    /// first step.
    pub fn phase_at(&self, t_us: u64) -> Option<(f64, f64)> {
        let (step, phase) = self.last?;
        if self.finished {
            return Some((phase, 0.0));
        }
        let n = step.steps_per_cycle.max(1) as f64;
        let since = t_us.saturating_sub(step.t_us) as f64;
        let frac = since / self.interval_us;
        if frac >= 1.0 {
            // Hold at the next step's phase until it arrives.
            Some((phase + 1.0 / n, 0.0))
        } else {
            Some((phase + frac / n, 1e6 / (self.interval_us * n)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t_us: u64, index: u32) -> VivoStep {
        VivoStep {
            t_us,
            cycle: index / 10,
            step: index % 10,
            steps_per_cycle: 10,
            flexion_cmd_deg: 0.0,
        }
    }

    #[test]
    fn interpolates_between_steps() {
        // 1 Hz, 10 steps: 100 ms per step.
        let mut p = PhaseTracker::new(1.0, 10, 0, 2.0);
        assert_eq!(p.phase_at(0), None);
        assert_eq!(p.on_step(&step(1_000_000, 0)), Some(StepEvent::Started));
        let (phase, rate) = p.phase_at(1_050_000).unwrap();
        assert!((phase - 0.05).abs() < 1e-9);
        assert!((rate - 1.0).abs() < 1e-9);
        assert_eq!(p.on_step(&step(1_100_000, 1)), None);
        assert!((p.phase_at(1_125_000).unwrap().0 - 0.125).abs() < 1e-9);
    }

    #[test]
    fn late_step_holds_and_is_reported_once() {
        let mut p = PhaseTracker::new(1.0, 10, 0, 2.0);
        p.on_step(&step(0, 0));
        assert_eq!(p.phase_at(150_000), Some((0.1, 0.0)));
        assert_eq!(p.poll_late(150_000), None);
        assert_eq!(p.poll_late(250_000), Some(StepEvent::Late));
        assert_eq!(p.poll_late(300_000), None);
        assert_eq!(p.late, 1);
    }

    #[test]
    fn missing_steps_are_counted() {
        let mut p = PhaseTracker::new(1.0, 10, 0, 2.0);
        p.on_step(&step(0, 0));
        assert_eq!(p.on_step(&step(400_000, 4)), Some(StepEvent::Missing { count: 3 }));
        assert_eq!(p.missing, 3);
        assert_eq!(p.on_step(&step(300_000, 3)), Some(StepEvent::OutOfOrder));
    }

    #[test]
    fn an_aligned_time_corrected_backwards_is_neither_out_of_order_nor_missing() {
        // A new clock fit moved the aligned times back by 2 ms between the
        // steps 1 and 2 (at 100 ms intervals): the steps still follow in
        // index order.
        let mut p = PhaseTracker::new(1.0, 10, 0, 2.0);
        p.on_step(&step(1_000_000, 0));
        assert_eq!(p.on_step(&step(1_100_000, 1)), None);
        assert_eq!(p.on_step(&step(1_099_000, 2)), None);
        assert_eq!(p.on_step(&step(1_198_000, 3)), None);
        assert_eq!((p.missing, p.steps), (0, 4));
        // The phase did not run back.
        assert!(p.phase_at(1_100_002).unwrap().0 >= 0.2);
        // A step whose index goes back is still out of order.
        assert_eq!(p.on_step(&step(1_300_000, 2)), Some(StepEvent::OutOfOrder));
    }

    #[test]
    fn end_of_program() {
        let mut p = PhaseTracker::new(1.0, 10, 1, 2.0);
        for i in 0..10 {
            p.on_step(&step(i as u64 * 100_000, i));
        }
        assert!(!p.finished());
        assert_eq!(p.on_step(&step(1_000_000, 10)), Some(StepEvent::Finished));
        assert_eq!(p.phase_at(2_000_000), Some((1.0, 0.0)));
    }
}

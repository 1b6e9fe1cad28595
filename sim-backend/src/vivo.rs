//! The VIVO's program and stepping: what motion and loads the simulator
//! runs, the stepping commands it announces as it goes, and the PI stage
//! controller it closes on each degree of freedom.

use crate::error::ParamError;
use crate::knee::VivoTargets;
use firmware_protocol::VivoStep;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The flexion motion of a VIVO program.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum VivoProgramKind {
    /// Flexion follows a cosine from `min_deg` (phase 0) to `max_deg`
    /// (phase ½) and back, as in the deep knee bend.
    Cosine {
        /// Flexion at the start and end of each cycle.
        min_deg: f64,
        /// Flexion at mid-cycle.
        max_deg: f64,
    },
    /// Flexion held fixed, as in isolated quadriceps loading.
    Hold {
        /// The held flexion.
        flexion_deg: f64,
    },
}

/// A VIVO program: motion, timing, stepping and the loads it holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VivoProgram {
    /// The flexion motion.
    pub motion: VivoProgramKind,
    /// Cycles per second of the program.
    pub frequency_hz: f64,
    /// Number of cycles; 0 runs until stopped.
    #[serde(default)]
    pub cycles: u32,
    /// Stepping commands announced per cycle.
    #[serde(default = "default_steps")]
    pub steps_per_cycle: u32,
    /// Tibial compression held in load control on S-I (N).
    #[serde(default = "default_compression")]
    pub compression_n: f64,
    /// Whether I-E is held at 0° in displacement control (the DKB) rather
    /// than at zero torque.
    #[serde(default)]
    pub ie_locked: bool,
    /// Time from the rig starting to the VIVO starting its program (s), as
    /// when the operator starts the simulator after the daemon.
    #[serde(default = "default_start_delay")]
    pub start_delay_s: f64,
}

fn default_steps() -> u32 {
    1000
}
fn default_compression() -> f64 {
    200.0
}
fn default_start_delay() -> f64 {
    3.0
}

impl VivoProgram {
    /// The study's deep knee bend: cosine 0–80° at 0.015 Hz, five cycles,
    /// 200 N compression, I-E locked.
    pub fn deep_knee_bend() -> Self {
        VivoProgram {
            motion: VivoProgramKind::Cosine {
                min_deg: 0.0,
                max_deg: 80.0,
            },
            frequency_hz: 0.015,
            cycles: 5,
            steps_per_cycle: default_steps(),
            compression_n: default_compression(),
            ie_locked: true,
            start_delay_s: default_start_delay(),
        }
    }

    /// Flexion held at `flexion_deg` for `cycles` cycles of `frequency_hz`.
    pub fn hold(flexion_deg: f64, frequency_hz: f64, cycles: u32) -> Self {
        VivoProgram {
            motion: VivoProgramKind::Hold { flexion_deg },
            frequency_hz,
            cycles,
            steps_per_cycle: default_steps(),
            compression_n: default_compression(),
            ie_locked: false,
            start_delay_s: default_start_delay(),
        }
    }

    /// Check ranges; keys are named as in a profile's `[vivo]` table.
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = self.frequency_hz;
        ParamError::require(
            "vivo.frequency_hz",
            f,
            f.is_finite() && f > 0.0 && f <= 10.0,
            "must be in (0, 10] Hz",
        )?;
        let n = self.steps_per_cycle;
        ParamError::require(
            "vivo.steps_per_cycle",
            n as f64,
            (1..=100_000).contains(&n),
            "must be 1–100000",
        )?;
        let d = self.start_delay_s;
        ParamError::require(
            "vivo.start_delay_s",
            d,
            d.is_finite() && (0.0..=3600.0).contains(&d),
            "must be 0–3600 s",
        )?;
        let c = self.compression_n;
        ParamError::require(
            "vivo.compression_n",
            c,
            c.is_finite() && (0.0..=5000.0).contains(&c),
            "must be 0–5000 N",
        )?;
        let (lo, hi) = self.flexion_range_deg();
        ParamError::require("vivo.motion", lo, lo.is_finite() && lo >= -10.0, "flexion below -10°")?;
        ParamError::require("vivo.motion", hi, hi.is_finite() && hi <= 150.0, "flexion above 150°")?;
        Ok(())
    }

    /// Commanded flexion at `phase` (cycles since the program started).
    pub fn flexion_deg(&self, phase: f64) -> f64 {
        match self.motion {
            VivoProgramKind::Cosine { min_deg, max_deg } => {
                min_deg + (max_deg - min_deg) * 0.5 * (1.0 - (2.0 * PI * phase).cos())
            }
            VivoProgramKind::Hold { flexion_deg } => flexion_deg,
        }
    }

    /// Lowest and highest commanded flexion.
    pub fn flexion_range_deg(&self) -> (f64, f64) {
        match self.motion {
            VivoProgramKind::Cosine { min_deg, max_deg } => (min_deg.min(max_deg), min_deg.max(max_deg)),
            VivoProgramKind::Hold { flexion_deg } => (flexion_deg, flexion_deg),
        }
    }

    /// Length of the whole program from the rig's start (s); `None` if endless.
    pub fn duration_s(&self) -> Option<f64> {
        (self.cycles > 0).then(|| self.start_delay_s + self.cycles as f64 / self.frequency_hz)
    }

    /// The VIVO's targets at `phase`.
    pub fn targets(&self, phase: f64) -> VivoTargets {
        VivoTargets::study(self.flexion_deg(phase), self.compression_n, self.ie_locked)
    }
}

/// The VIVO's sequencer: runs a program against rig time and announces
/// its steps.
#[derive(Debug, Clone)]
pub struct VivoRunner {
    program: VivoProgram,
    /// Index of the next step to announce, counted from the program start.
    next_step: u64,
    /// Whether the end-of-program step was announced.
    finished: bool,
    /// Extra time the program has lost (a stalled VIVO), µs.
    stalled_us: u64,
}

impl VivoRunner {
    /// A sequencer for `program`, not yet started.
    pub fn new(program: VivoProgram) -> Self {
        VivoRunner {
            program,
            next_step: 0,
            finished: false,
            stalled_us: 0,
        }
    }

    /// The program it runs.
    pub fn program(&self) -> &VivoProgram {
        &self.program
    }

    /// Whether the program has run to its end.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Phase (cycles since the program start) at rig time `t_us`, clamped to
    /// `[0, cycles]`; the VIVO holds its start pose before it starts.
    pub fn phase(&self, t_us: u64) -> f64 {
        let t = t_us.saturating_sub(self.stalled_us) as f64 * 1e-6 - self.program.start_delay_s;
        let phase = (t * self.program.frequency_hz).max(0.0);
        if self.program.cycles > 0 {
            phase.min(self.program.cycles as f64)
        } else {
            phase
        }
    }

    /// Delay the program by `dt_us` (a stall: the VIVO stops stepping).
    pub fn stall(&mut self, dt_us: u64) {
        self.stalled_us += dt_us;
    }

    /// The step due at or before `t_us`, if one is. Steps are announced one
    /// at a time, in order; a step whose time has passed by more than a step
    /// is skipped, as the VIVO would move on.
    pub fn poll_step(&mut self, t_us: u64) -> Option<VivoStep> {
        if self.finished {
            return None;
        }
        let n = self.program.steps_per_cycle as u64;
        let t = t_us.saturating_sub(self.stalled_us) as f64 * 1e-6 - self.program.start_delay_s;
        if t < 0.0 {
            return None;
        }
        // A step is due when its time has come; the small epsilon keeps
        // float rounding (1.3 s × 10 steps/s = 12.999…) from delaying a step
        // by a tick.
        let due = (t * self.program.frequency_hz * n as f64 + 1e-6).floor() as u64;
        if due < self.next_step {
            return None;
        }
        let index = due;
        self.next_step = index + 1;
        let cycles = self.program.cycles as u64;
        let (cycle, step) = if cycles > 0 && index >= cycles * n {
            self.finished = true;
            (cycles, 0)
        } else {
            (index / n, index % n)
        };
        let phase = cycle as f64 + step as f64 / n as f64;
        Some(VivoStep {
            t_us,
            cycle: cycle as u32,
            step: step as u32,
            steps_per_cycle: n as u32,
            flexion_cmd_deg: self.program.flexion_deg(phase) as f32,
        })
    }
}

pub use crate::stage::{StagePi, StagePiParams};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dkb_program_matches_the_study() {
        let p = VivoProgram::deep_knee_bend();
        assert_eq!(p.flexion_deg(0.0), 0.0);
        assert!((p.flexion_deg(0.5) - 80.0).abs() < 1e-12);
        assert!((p.duration_s().unwrap() - (3.0 + 5.0 / 0.015)).abs() < 1e-9);
    }

    #[test]
    fn steps_are_announced_in_order_and_end() {
        let mut p = VivoProgram::hold(30.0, 1.0, 2);
        p.steps_per_cycle = 10;
        p.start_delay_s = 0.5;
        let mut r = VivoRunner::new(p);
        let mut steps = Vec::new();
        let mut t = 0;
        while t <= 3_000_000 {
            if let Some(s) = r.poll_step(t) {
                steps.push(s);
            }
            t += 1000;
        }
        assert_eq!(steps.len(), 21);
        assert_eq!(steps[0].t_us, 500_000);
        assert_eq!((steps[0].cycle, steps[0].step), (0, 0));
        assert_eq!((steps[13].cycle, steps[13].step), (1, 3));
        assert_eq!(steps[13].t_us, 1_800_000);
        let last = steps.last().unwrap();
        assert_eq!((last.cycle, last.step), (2, 0));
        assert!(r.finished());
    }

    #[test]
    fn stall_delays_stepping() {
        let mut p = VivoProgram::hold(30.0, 1.0, 0);
        p.steps_per_cycle = 10;
        p.start_delay_s = 0.0;
        let mut r = VivoRunner::new(p);
        assert!(r.poll_step(0).is_some());
        r.stall(1_000_000);
        assert!(r.poll_step(1_050_000).is_none());
        assert_eq!(r.poll_step(1_100_000).map(|s| s.step), Some(1));
    }

    #[test]
    fn stage_pi_tracks_a_ramp() {
        let p = StagePiParams::default();
        let mut pi = StagePi::default();
        let mut x = 0.0;
        let dt = 1e-3;
        for k in 0..5000 {
            let target = 4.0 * k as f64 * dt;
            x += pi.rate(&p, target, x, dt) * dt;
        }
        assert!((x - 20.0).abs() < 0.05, "{x}");
    }

    #[test]
    fn rejects_bad_frequency() {
        let mut p = VivoProgram::deep_knee_bend();
        p.frequency_hz = 0.0;
        assert!(p.validate().unwrap_err().to_string().contains("vivo.frequency_hz"));
    }
}

//! Oscillation growth watch: splits a signal (the force error) into half
//! cycles at crossings of ±h and flags an oscillation whose amplitude grows
//! by more than a ratio per cycle for several cycles in a row, above a
//! floor (so load-cell noise is never judged).

/// The watch.
#[derive(Debug, Clone)]
pub struct GrowthWatch {
    h: f64,
    floor: f64,
    ratio: f64,
    needed: u32,
    sign: i8,
    peak: f64,
    amps: Vec<f64>,
    streak: u32,
}

impl GrowthWatch {
    /// Half cycles split at ±`h`; growth is more than `ratio` per cycle for
    /// `cycles` cycles, every amplitude above `floor`.
    pub fn new(h: f64, floor: f64, ratio: f64, cycles: u32) -> Self {
        GrowthWatch {
            h,
            floor,
            ratio,
            needed: 2 * cycles,
            sign: 0,
            peak: 0.0,
            amps: Vec::with_capacity(64),
            streak: 0,
        }
    }

    /// Forget the history (a new phase of the experiment).
    pub fn reset(&mut self) {
        self.sign = 0;
        self.peak = 0.0;
        self.amps.clear();
        self.streak = 0;
    }

    /// Feed one sample; returns the recent half-cycle amplitudes when the
    /// oscillation is growing.
    pub fn push(&mut self, x: f64) -> Option<Vec<f64>> {
        let flipped = match self.sign {
            0 => {
                if x.abs() > self.h {
                    self.sign = if x > 0.0 { 1 } else { -1 };
                    self.peak = x.abs();
                }
                false
            }
            s => {
                let s = s as f64;
                self.peak = self.peak.max(s * x);
                s * x < -self.h
            }
        };
        if !flipped {
            return None;
        }
        let amp = self.peak;
        self.sign = -self.sign;
        self.peak = x.abs();
        if self.amps.len() == self.amps.capacity() {
            self.amps.remove(0);
        }
        self.amps.push(amp);
        let n = self.amps.len();
        // Compare with the half cycle of the same sign one cycle earlier.
        if n >= 3 && amp > self.floor && amp > self.ratio * self.amps[n - 3] {
            self.streak += 1;
        } else {
            self.streak = 0;
        }
        (self.streak >= self.needed).then(|| self.amps[n.saturating_sub(self.needed as usize + 2)..].to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn run(growth_per_cycle: f64, amp0: f64) -> Option<Vec<f64>> {
        let mut w = GrowthWatch::new(1.0, 3.0, 1.2, 3);
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            let x = amp0 * growth_per_cycle.powf(t / 0.1) * (2.0 * PI * t / 0.1).sin();
            if let Some(a) = w.push(x) {
                return Some(a);
            }
        }
        None
    }

    #[test]
    fn flags_growth_not_steady_or_decaying_oscillation() {
        assert!(run(1.5, 4.0).is_some());
        assert!(run(1.0, 20.0).is_none());
        assert!(run(0.8, 40.0).is_none());
        // Growing but below the floor all along: noise, not judged.
        assert!(run(1.05, 1.5).is_none());
    }
}

//! Tick clocks. *Paced*: absolute-deadline sleeps on CLOCK_MONOTONIC
//! (`clock_nanosleep(TIMER_ABSTIME)`), so lateness never accumulates; a tick
//! that finds its deadline already passed is an overrun and the missed
//! periods are skipped. *Lockstep*: no sleeping; each tick is one period of
//! rig time. Both give rig time as `index × period`, so the same loop code
//! runs on either.

/// How the loop's ticks are timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Wall clock: absolute-deadline sleeps on CLOCK_MONOTONIC.
    #[default]
    Paced,
    /// Simulated rig only: each tick advances rig time by one period, as
    /// fast as the machine allows; the run ends with the profile.
    Lockstep,
}

impl ClockMode {
    /// Name used in status and recordings.
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Paced => "paced",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// One tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tick {
    /// Tick number since the loop started (skipped periods count).
    pub index: u64,
    /// Rig time of the tick (µs).
    pub rig_time_us: u64,
    /// How late the thread woke after its deadline (ns); 0 in lockstep.
    pub latency_ns: u64,
    /// Periods missed before this tick (overruns).
    pub missed: u64,
}

/// Nanoseconds of CLOCK_MONOTONIC.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: ts is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; a null remainder is allowed with TIMER_ABSTIME.
        let rc =
            unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if rc != libc::EINTR {
            break;
        }
    }
}

/// The loop's clock.
#[derive(Debug, Clone, Copy)]
pub enum TickClock {
    /// Wall-clock paced.
    Paced {
        /// Period (ns).
        period_ns: u64,
        /// Monotonic time of tick 0 (ns): one period after the first call.
        start_ns: Option<u64>,
        /// Index of the next tick.
        next_index: u64,
    },
    /// Lockstep.
    Lockstep {
        /// Period (ns).
        period_ns: u64,
        /// Index of the next tick.
        next_index: u64,
    },
}

impl TickClock {
    /// A paced clock of `period_us`.
    pub fn paced(period_us: u32) -> Self {
        TickClock::Paced {
            period_ns: period_us as u64 * 1000,
            start_ns: None,
            next_index: 0,
        }
    }

    /// A lockstep clock of `period_us`.
    pub fn lockstep(period_us: u32) -> Self {
        TickClock::Lockstep {
            period_ns: period_us as u64 * 1000,
            next_index: 0,
        }
    }

    /// Wait for the next tick (paced) or take it at once (lockstep).
    pub fn wait_next(&mut self) -> Tick {
        match self {
            TickClock::Lockstep { period_ns, next_index } => {
                let index = *next_index;
                *next_index += 1;
                Tick {
                    index,
                    rig_time_us: index * *period_ns / 1000,
                    latency_ns: 0,
                    missed: 0,
                }
            }
            TickClock::Paced {
                period_ns,
                start_ns,
                next_index,
            } => {
                let period = *period_ns;
                // Tick 0 is one period after the first call.
                let start = *start_ns.get_or_insert_with(|| monotonic_ns() + period);
                let mut index = *next_index;
                let mut deadline = start + index * period;
                let now = monotonic_ns();
                let mut missed = 0;
                if now >= deadline {
                    // This deadline passed before the thread could sleep for
                    // it (the previous tick woke or ran late): skip to the
                    // next deadline still ahead, counting every skipped
                    // period as an overrun. As cyclictest does, a tick is
                    // never run late on a deadline already gone, so ticks
                    // stay one period apart and the latency measured is the
                    // wake-up's alone.
                    missed = (now - deadline) / period + 1;
                    index += missed;
                    deadline = start + index * period;
                }
                sleep_until_ns(deadline);
                let woke = monotonic_ns();
                *next_index = index + 1;
                Tick {
                    index,
                    rig_time_us: index * period / 1000,
                    latency_ns: woke.saturating_sub(deadline),
                    missed,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_advances_one_period_per_tick() {
        let mut c = TickClock::lockstep(1000);
        let a = c.wait_next();
        let b = c.wait_next();
        assert_eq!((a.index, a.rig_time_us), (0, 0));
        assert_eq!((b.index, b.rig_time_us), (1, 1000));
    }

    #[test]
    fn paced_skips_missed_periods() {
        let mut c = TickClock::paced(1000);
        let first = c.wait_next();
        assert_eq!(first.index, 0);
        // Stall well past several deadlines: the next tick reports them missed
        // and rig time follows the wall clock.
        std::thread::sleep(std::time::Duration::from_millis(20));
        let t = c.wait_next();
        assert!(t.missed >= 15, "{t:?}");
        assert_eq!(t.rig_time_us, t.index * 1000);
        // The tick ran on a deadline ahead of the stall, not a passed one.
        assert!(t.index > t.missed, "{t:?}");
    }

    #[test]
    fn paced_never_runs_a_tick_on_a_passed_deadline() {
        let mut c = TickClock::paced(1000);
        let first = c.wait_next();
        assert_eq!(first.index, first.missed);
        // Late for the next deadline by less than a period: that deadline is
        // skipped too (a VM stall here can only make it skip more).
        let TickClock::Paced {
            start_ns: Some(start), ..
        } = c
        else {
            panic!("paced clock without a start");
        };
        while monotonic_ns() < start + (first.index + 1) * 1_000_000 + 300_000 {
            std::hint::spin_loop();
        }
        let t = c.wait_next();
        assert!(t.missed >= 1, "{t:?}");
        assert_eq!(t.index, first.index + 1 + t.missed, "{t:?}");
    }
}

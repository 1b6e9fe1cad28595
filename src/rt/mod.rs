//! Real-time plumbing of the loop thread: scheduling class and priority,
//! CPU pinning and memory locking (each reported as granted, refused with
//! the reason, or not requested), the tick clocks, the device clocks against
//! the loop ([`clocksync`]), and the latency histogram.
//!
//! The only `unsafe` of the daemon lives here and in [`clock`], as thin
//! wrappers around libc calls.
#![allow(unsafe_code)]

pub mod clock;
pub mod clocksync;
pub mod histogram;

use serde::Serialize;

/// What happened to one real-time request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "outcome", content = "detail", rename_all = "snake_case")]
pub enum RtOutcome {
    /// Not asked for in the config.
    NotRequested,
    /// Granted.
    Granted,
    /// Asked for and refused by the system.
    Refused(String),
}

impl RtOutcome {
    fn from_errno(rc: i32) -> Self {
        if rc == 0 {
            RtOutcome::Granted
        } else {
            RtOutcome::Refused(std::io::Error::from_raw_os_error(rc).to_string())
        }
    }
}

/// What the loop thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtRequest {
    /// SCHED_FIFO priority; 0 keeps SCHED_OTHER.
    pub priority: i32,
    /// CPU to pin to.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
}

/// What the loop thread got.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtReport {
    /// SCHED_FIFO at the requested priority.
    pub sched_fifo: RtOutcome,
    /// The requested priority.
    pub priority: i32,
    /// CPU pinning.
    pub cpu_pinning: RtOutcome,
    /// The requested CPU.
    pub cpu: Option<usize>,
    /// Memory locking.
    pub mlockall: RtOutcome,
    /// CPU idle-state limit through `/dev/cpu_dma_latency` = 0 µs (as
    /// cyclictest sets it), held while the loop runs; asked for with
    /// SCHED_FIFO.
    pub cpu_dma_latency: RtOutcome,
}

/// Holds what must stay open while the loop runs (the
/// `/dev/cpu_dma_latency` request lasts as long as its file is open).
#[derive(Debug, Default)]
pub struct RtGuard {
    _dma_latency: Option<std::fs::File>,
}

impl RtReport {
    /// Whether anything requested was refused.
    pub fn any_refused(&self) -> bool {
        [&self.sched_fifo, &self.cpu_pinning, &self.mlockall]
            .iter()
            .any(|o| matches!(o, RtOutcome::Refused(_)))
    }
}

/// Keep the calling thread, and every thread it spawns from now on, off
/// `loop_cpu`: its affinity becomes the CPUs it may use now minus that one.
/// Called before the daemon starts its other threads (async runtime,
/// recorder, I/O), so the loop pinned to `loop_cpu` has it to itself; the
/// loop thread then pins itself there. Refused (and nothing changed) when
/// no other CPU would be left.
pub fn confine_others(loop_cpu: usize) -> RtOutcome {
    if loop_cpu >= libc::CPU_SETSIZE as usize {
        return RtOutcome::Refused(format!("cpu {loop_cpu} out of range"));
    }
    // SAFETY: cpu_set_t is plain data; the CPU_* macros are bounds-checked
    // above; pthread_self is always valid for the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let size = std::mem::size_of::<libc::cpu_set_t>();
        let rc = libc::pthread_getaffinity_np(libc::pthread_self(), size, &mut set);
        if rc != 0 {
            return RtOutcome::from_errno(rc);
        }
        libc::CPU_CLR(loop_cpu, &mut set);
        if libc::CPU_COUNT(&set) == 0 {
            return RtOutcome::Refused(format!("cpu {loop_cpu} is the only CPU this process may use"));
        }
        RtOutcome::from_errno(libc::pthread_setaffinity_np(libc::pthread_self(), size, &set))
    }
}

/// The CPUs the calling thread may run on.
pub fn current_cpus() -> Vec<usize> {
    // SAFETY: as in `confine_others`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::pthread_getaffinity_np(libc::pthread_self(), std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Apply `req` to the calling thread (and, for memory, the process); keep
/// the returned guard for as long as the loop runs.
pub fn apply_with_guard(req: &RtRequest) -> (RtReport, RtGuard) {
    let mut report = apply_to_current_thread(req);
    let mut guard = RtGuard::default();
    if req.priority > 0 {
        use std::io::Write;
        let opened = std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency");
        report.cpu_dma_latency = match opened.and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f)) {
            Ok(f) => {
                guard._dma_latency = Some(f);
                RtOutcome::Granted
            }
            Err(e) => RtOutcome::Refused(format!("/dev/cpu_dma_latency: {e}")),
        };
    }
    (report, guard)
}

/// Apply `req` to the calling thread (and, for memory, the process).
pub fn apply_to_current_thread(req: &RtRequest) -> RtReport {
    let mlockall = if req.lock_memory {
        // SAFETY: mlockall takes flags only and affects no Rust-visible state.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            RtOutcome::Granted
        } else {
            RtOutcome::Refused(std::io::Error::last_os_error().to_string())
        }
    } else {
        RtOutcome::NotRequested
    };
    let cpu_pinning = match req.cpu {
        None => RtOutcome::NotRequested,
        Some(cpu) if cpu >= libc::CPU_SETSIZE as usize => RtOutcome::Refused(format!("cpu {cpu} out of range")),
        Some(cpu) => {
            // SAFETY: cpu_set_t is plain data; CPU_SET is bounds-checked above;
            // pthread_self is always valid for the calling thread.
            let rc = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::pthread_setaffinity_np(libc::pthread_self(), std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            RtOutcome::from_errno(rc)
        }
    };
    let sched_fifo = if req.priority > 0 {
        let param = libc::sched_param {
            sched_priority: req.priority,
        };
        // SAFETY: param is a valid sched_param for the calling thread.
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        RtOutcome::from_errno(rc)
    } else {
        RtOutcome::NotRequested
    };
    RtReport {
        sched_fifo,
        priority: req.priority,
        cpu_pinning,
        cpu: req.cpu,
        mlockall,
        cpu_dma_latency: RtOutcome::NotRequested,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confining_others_leaves_the_loop_cpu_free() {
        // On a thread of its own, so the test harness's threads keep theirs.
        std::thread::spawn(|| {
            let before = current_cpus();
            assert!(!before.is_empty());
            let cpu = before[0];
            match confine_others(cpu) {
                RtOutcome::Granted => {
                    let after = current_cpus();
                    assert!(!after.contains(&cpu), "{after:?}");
                    assert_eq!(after.len(), before.len() - 1);
                    // Threads spawned now inherit the mask.
                    let child = std::thread::spawn(current_cpus).join().unwrap();
                    assert_eq!(child, after);
                }
                RtOutcome::Refused(why) => assert_eq!(before.len(), 1, "{why}"),
                RtOutcome::NotRequested => unreachable!(),
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn refusals_are_reported_not_hidden() {
        // Run in a scratch thread so the test runner's threads keep their
        // scheduling.
        let r = std::thread::spawn(|| {
            apply_to_current_thread(&RtRequest {
                priority: 0,
                cpu: Some(100_000),
                lock_memory: false,
            })
        })
        .join()
        .unwrap();
        assert!(
            matches!(&r.cpu_pinning, RtOutcome::Refused(why) if why.contains("100000")),
            "{r:?}"
        );
        assert_eq!(r.sched_fifo, RtOutcome::NotRequested);
        assert_eq!(r.mlockall, RtOutcome::NotRequested);
        assert!(r.any_refused());
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["cpu_pinning"]["outcome"], "refused");
    }

    #[test]
    fn fifo_request_is_answered_either_way() {
        let r = std::thread::spawn(|| {
            apply_to_current_thread(&RtRequest {
                priority: 10,
                cpu: Some(0),
                lock_memory: false,
            })
        })
        .join()
        .unwrap();
        assert_ne!(r.sched_fifo, RtOutcome::NotRequested);
        assert_ne!(r.cpu_pinning, RtOutcome::NotRequested);
    }
}

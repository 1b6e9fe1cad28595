//! Independent runs of one study command on a pool of threads (`--jobs`):
//! each run is a lockstep run of its own, deterministic whatever else runs
//! beside it, so the results, gathered in the order the runs were asked
//! for, are those of running them one after another.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Threads a command uses when `--jobs` is not given: one per CPU.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `f(0), …, f(n − 1)` on up to `jobs` threads (the calling one among
/// them), each index taken once, in order of start; the results in index
/// order.
pub fn map_in_order<T: Send>(n: usize, jobs: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let jobs = jobs.clamp(1, n.max(1));
    if jobs == 1 {
        return (0..n).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    let work = || {
        loop {
            let k = next.fetch_add(1, Ordering::Relaxed);
            if k >= n {
                return;
            }
            let r = f(k);
            if let Ok(mut o) = out.lock() {
                o[k] = Some(r);
            }
        }
    };
    std::thread::scope(|s| {
        for _ in 1..jobs {
            s.spawn(work);
        }
        work();
    });
    // A worker that panicked re-raised its panic at the scope's end, so
    // every slot is filled here.
    out.into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .flatten()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_index_order_whatever_finishes_first() {
        for jobs in [1, 2, 5, 64] {
            let r = map_in_order(7, jobs, |k| {
                // later indices finish first
                std::thread::sleep(std::time::Duration::from_millis((7 - k as u64) * 2));
                k * 10
            });
            assert_eq!(r, vec![0, 10, 20, 30, 40, 50, 60], "{jobs} jobs");
        }
        assert!(map_in_order(0, 4, |k| k).is_empty());
    }
}

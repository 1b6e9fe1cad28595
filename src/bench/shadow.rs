//! `kneerig bench shadow`: does the shadow model disturb the loop, and what
//! does it cost? One paced run of a config with the shadow on, alternating
//! windows with the model paused (its thread draining the queue without
//! stepping: the loop's push stays) and running. Each window's overrun
//! rate and p99 wake-up latency come from the difference of two loop
//! status snapshots (ticks, overruns, latency histogram), so each window
//! is measured on its own; the verdict compares the windows with the model
//! against the range of those without, as `bench pages` does. The model's
//! own cost per tick is timed on its thread.

use super::pages::{Scrape, Window, compare, window_p99_us};
pub use crate::cli::BenchShadowArgs;
use crate::config::{ClockMode, LoadedConfig};
use crate::control::sequencer::RunState;
use crate::run::runner::{self, LoopIo};
use crate::run::status::LoopStatus;
use crate::run::{self, DaemonError, RunOverrides};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// What the comparison measured.
#[derive(Debug, Clone, Serialize)]
pub struct ShadowBench {
    /// The windows (`pages` = 1: the model running, 0: paused) and their
    /// verdict.
    pub timing: super::pages::PagesBench,
    /// Mean and largest model cost of one tick on the shadow's thread (µs).
    pub step_cost_us: (f64, f64),
    /// Ticks the model took.
    pub inputs: u64,
    /// Ticks it skipped to catch up.
    pub skipped: u64,
    /// Ticks the loop dropped on a full shadow queue.
    pub loop_dropped: u64,
    /// Rig time the model covered per second of its thread's time while
    /// running (the real-time factor of the model alone).
    pub model_realtime_factor: f64,
}

fn scrape(s: &LoopStatus) -> Scrape {
    let mut cum = 0u64;
    let buckets = s
        .latency
        .buckets()
        .map(|(edge_us, c)| {
            cum += c as u64;
            (edge_us * 1e-6, cum)
        })
        .collect();
    Scrape {
        ticks: s.ticks,
        overruns: s.overruns,
        buckets,
    }
}

/// Run the comparison.
pub fn bench_shadow(args: &BenchShadowArgs) -> Result<ShadowBench, DaemonError> {
    // As the daemon does: every thread but the loop (the shadow's, the
    // recorder's) keeps off the loop's CPU.
    if let Some(cpu) = args.cpu
        && let crate::rt::RtOutcome::Refused(why) = crate::rt::confine_others(cpu)
    {
        tracing::warn!(
            cpu,
            why,
            "the shadow and recorder threads could not keep off the loop's CPU"
        );
    }
    let mut cfg = LoadedConfig::load(&args.config)?;
    let dir = std::env::temp_dir().join(format!("kneerig-bench-shadow-{}", std::process::id()));
    let overrides = RunOverrides {
        clock: Some(ClockMode::Paced),
        data_dir: Some(dir.clone()),
        priority: args.priority,
        cpu: args.cpu,
        shadow: true,
        ..RunOverrides::default()
    };
    run::apply_overrides(&mut cfg, &overrides)?;
    let profiles = run::load_profiles(&cfg)?;
    let mut p = run::prepare(&cfg, &profiles[0], &overrides)?;
    p.setup.stay_after_done = true;
    let shadow = p
        .shadow
        .take()
        .ok_or_else(|| DaemonError::Unsupported("the run has no shadow".into()))?;
    let monitor = shadow.monitor.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let first = p.setup.sequencer.state();
    let (mut io, mut status, _tx) = LoopIo::new(p.sink, stop.clone(), p.info.rt.clone(), first, 4);
    io.shadow = shadow.feed;
    let flags = crate::shadow::ReactionFlags {
        stop: Box::new(|| {}),
        estop: Arc::new(AtomicBool::new(false)),
    };
    let io_err = |what: &str| {
        let what = what.to_string();
        move |source| DaemonError::Io { what, source }
    };
    let sh = crate::shadow::thread::start(shadow.pending, flags).map_err(io_err("starting the shadow thread"))?;
    let h = runner::spawn(p.backend, p.setup, io, || {}).map_err(io_err("starting the loop thread"))?;
    // The windows start once the profile runs (the preload is a transient).
    let t0 = Instant::now();
    while status.read().state != RunState::Running && t0.elapsed() < Duration::from_secs(60) && !h.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut windows = Vec::new();
    let mut a = scrape(status.read());
    for k in 0..2 * args.windows {
        let on = k % 2 == 1;
        monitor.paused.store(!on, Ordering::Relaxed);
        std::thread::sleep(Duration::from_secs_f64(args.seconds));
        let b = scrape(status.read());
        let ticks = b.ticks.saturating_sub(a.ticks);
        let overruns = b.overruns.saturating_sub(a.overruns);
        windows.push(Window {
            pages: on as usize,
            ticks,
            overruns,
            overrun_per_mille: if ticks > 0 {
                overruns as f64 * 1000.0 / ticks as f64
            } else {
                0.0
            },
            p99_us: window_p99_us(&a, &b),
            stream_events: 0,
            request_errors: 0,
        });
        a = b;
    }
    stop.store(true, Ordering::SeqCst);
    let _ = h.join();
    let report = sh
        .join()
        .map_err(|_| DaemonError::Unsupported("the shadow thread panicked".into()))?;
    let _ = p.recorder.finish();
    let _ = std::fs::remove_dir_all(&dir);
    let cost_s = report.step_cost_us.0 * 1e-6 * report.inputs as f64;
    let period_s = cfg.config.loop_.period_us as f64 * 1e-6;
    Ok(ShadowBench {
        timing: compare(windows),
        step_cost_us: report.step_cost_us,
        inputs: report.inputs,
        skipped: report.skipped,
        loop_dropped: monitor.loop_dropped.load(Ordering::Relaxed),
        model_realtime_factor: if cost_s > 0.0 {
            report.inputs as f64 * period_s / cost_s
        } else {
            0.0
        },
    })
}

//! The benchmarks: `kneerig bench loop` (here) and `kneerig bench http`
//! ([`http`]); `kneerig bench dkb` is the study's ([`crate::study::bench`]).
//!
//! `kneerig bench loop`: the real loop thread, paced, against the simulated
//! rig in manual mode, with every tick's wake-up latency logged; then the
//! lockstep DKB's real-time factor through the full daemon.

pub mod compare;
pub mod http;
pub mod pages;
pub mod shadow;

use crate::backend::sim::SimBackend;
use crate::config::{ClockMode, ControlMode, LoadedConfig};
use crate::control::phase::PhaseTracker;
use crate::control::pid::PidParams;
use crate::control::sequencer::Sequencer;
use crate::recording::recorder::RecordSink;
use crate::rt::{RtReport, RtRequest};
use crate::run::runner::{self, LoopCommand, LoopIo, LoopSetup};
use crate::run::status::LoopStatus;
use crate::run::{self, DaemonError, RunOverrides};
use serde::Serialize;
use sim_backend::{RigParams, VivoProgram};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// What `bench loop` measured.
#[derive(Debug, Clone, Serialize)]
pub struct LoopBench {
    /// Period (µs).
    pub period_us: u32,
    /// Ticks measured.
    pub ticks: u64,
    /// Median wake-up latency (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// 99.9th percentile (µs).
    pub p999_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
    /// Ticks that woke after their deadline had passed.
    pub overruns: u64,
    /// What the thread got of its real-time requests.
    pub realtime: RtReport,
    /// Lockstep DKB: rig time over wall time, if measured.
    pub lockstep_dkb_realtime_factor: Option<f64>,
    /// Lockstep DKB wall time (s), if measured.
    pub lockstep_dkb_wall_s: Option<f64>,
}

/// Exact percentile of sorted nanosecond samples, in µs.
fn percentile_us(sorted: &[u32], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i] as f64 / 1000.0
}

/// Write the per-tick trace as CSV: tick, latency, busy time, missed periods.
fn write_trace(path: &std::path::Path, trace: &[runner::TickTrace]) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "tick,latency_ns,busy_ns,missed")?;
    for (i, t) in trace.iter().enumerate() {
        writeln!(w, "{i},{},{},{}", t.latency_ns, t.busy_ns, t.missed)?;
    }
    w.flush()
}

/// Run the benchmark.
pub fn bench_loop(args: &crate::cli::BenchLoopArgs) -> Result<LoopBench, DaemonError> {
    let ticks = (args.seconds * 1e6 / args.period_us.max(1) as f64).ceil().max(1.0) as u64;
    let backend = SimBackend::new(RigParams::default(), VivoProgram::hold(30.0, 0.05, 0), 1).map_err(|source| {
        DaemonError::SimParams {
            file: "<built-in bench rig>".into(),
            source,
        }
    })?;
    let mut sequencer = Sequencer::new(ControlMode::Manual, None, 250.0, 0.0);
    sequencer.set_manual_target(200.0);
    let setup = LoopSetup {
        period_us: args.period_us,
        clock: ClockMode::Paced,
        rt: RtRequest {
            priority: args.priority,
            cpu: args.cpu,
            lock_memory: true,
        },
        status_every: 10,
        pid: PidParams::default(),
        sequencer,
        phase: PhaseTracker::new(0.05, 1000, 0, 2.0),
        max_ticks: Some(ticks),
        stay_after_done: true,
        supervisor: crate::safety::Supervisor::for_program(
            crate::safety::SafetySection::default(),
            &VivoProgram::hold(30.0, 0.05, 0),
            2.0,
        ),
        output: Default::default(),
        stay_after_fault: true,
        script: Vec::new(),
    };
    let (status_in, _status_out) = triple_buffer::triple_buffer(&LoopStatus::default());
    let (_tx, rx) = crossbeam_channel::bounded::<LoopCommand>(1);
    let io = LoopIo {
        sink: RecordSink::disabled(),
        status: status_in,
        commands: rx,
        stop: Arc::new(AtomicBool::new(false)),
        estop: Arc::new(AtomicBool::new(false)),
        rt_report: Arc::new(OnceLock::new()),
        latency_log: Some(Vec::with_capacity(ticks as usize)),
        shadow: crate::shadow::ShadowFeed::disabled(),
    };
    let h = runner::spawn(Box::new(backend), setup, io, || {}).map_err(|source| DaemonError::Io {
        what: "starting the loop thread".into(),
        source,
    })?;
    let report = h
        .join()
        .map_err(|_| DaemonError::Unsupported("the loop thread panicked".into()))?;
    let trace = report.latency_log.unwrap_or_default();
    if let Some(path) = &args.trace {
        write_trace(path, &trace).map_err(|source| DaemonError::Io {
            what: format!("writing the tick trace {}", path.display()),
            source,
        })?;
    }
    let mut log: Vec<u32> = trace.iter().map(|t| t.latency_ns).collect();
    log.sort_unstable();
    let mut out = LoopBench {
        period_us: args.period_us,
        ticks: log.len() as u64,
        p50_us: percentile_us(&log, 0.5),
        p99_us: percentile_us(&log, 0.99),
        p999_us: percentile_us(&log, 0.999),
        max_us: log.last().map_or(0.0, |&v| v as f64 / 1000.0),
        overruns: report.overruns,
        realtime: report.rt,
        lockstep_dkb_realtime_factor: None,
        lockstep_dkb_wall_s: None,
    };
    if !args.skip_dkb {
        let mut cfg = LoadedConfig::load(&args.dkb_config)?;
        let dir = std::env::temp_dir().join(format!("kneerig-bench-{}", std::process::id()));
        let overrides = RunOverrides {
            clock: Some(ClockMode::Lockstep),
            data_dir: Some(dir.clone()),
            ..Default::default()
        };
        run::apply_overrides(&mut cfg, &overrides)?;
        let summary = run::run_lockstep(&cfg, &overrides)?;
        out.lockstep_dkb_realtime_factor = Some(summary.realtime_factor);
        out.lockstep_dkb_wall_s = Some(summary.wall_time_s);
        let _ = std::fs::remove_dir_all(dir);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_exact_order_statistics() {
        let v: Vec<u32> = (1..=1000).map(|x| x * 1000).collect();
        assert_eq!(percentile_us(&v, 0.5), 500.0);
        assert_eq!(percentile_us(&v, 0.99), 990.0);
        assert_eq!(percentile_us(&v, 0.999), 999.0);
        assert_eq!(percentile_us(&[], 0.5), 0.0);
    }
}

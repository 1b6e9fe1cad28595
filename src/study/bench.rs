//! `kneerig bench dkb`: the closed-loop deep knee bend with the full knee
//! through the daemon's loop at its period, and where the time goes. Four
//! measurements, one after the other on the calling process:
//!
//! 1. the knee model alone over the same DKB (`protocols::deep_knee_bend`,
//!    tension imposed, one step per tick): the knee step;
//! 2. the daemon's loop against the simulated rig with the reduced knee,
//!    nothing recorded: the loop, PID, supervisor and the rest of the rig;
//! 3. the same with the full knee, nothing recorded;
//! 4. the same with the recorder: the study's run as `sim dkb` makes it.
//!
//! With `--pairs N`, 3 and 4 run N times in turn (3, 4, 3, 4, …) and the
//! figures are those of the pair whose recorded-over-unrecorded CPU ratio
//! is the median; every pair is listed, and the fastest recorded run's CPU
//! time over the fastest unrecorded run's is given too (on a shared VM a
//! run is only ever slowed by its neighbours, so the fastest of several
//! runs is the steadiest estimate of each run's own cost).
//!
//! CPU time is the process's user + system time (`/proc/self/stat`, all
//! threads, 10 ms resolution), so rig time over CPU time is the real-time
//! factor on one core whatever the scheduler does; wall time is the loop's.

use super::StudyError;
use super::execute::completed;
use super::setup::{self, Patella, StudyRig};
use crate::recording::recorder::RecordSink;
use crate::run::{self, RunOverrides};
use serde::Serialize;
use sim_backend::knee::full::protocols::{DkbConfig, deep_knee_bend};
use sim_backend::knee::full::{FullKneeParams, KneeGeometry};
use sim_backend::params::KneeKind;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// The target: rig time over CPU time of the recorded closed loop.
pub const TARGET_FACTOR: f64 = 100.0;

/// CPU time of this process so far (s): user + system of every thread,
/// dead or alive, from `/proc/self/stat` (USER_HZ = 100).
pub fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name's closing parenthesis; utime and stime
    // are fields 14 and 15 of the whole line.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (tick(11) + tick(12)) / 100.0
}

/// One measurement.
#[derive(Debug, Clone, Serialize)]
pub struct Measured {
    /// What ran.
    pub what: &'static str,
    /// Ticks (loop periods or knee steps).
    pub ticks: u64,
    /// Rig time covered (s).
    pub rig_time_s: f64,
    /// Wall time (s).
    pub wall_s: f64,
    /// CPU time, all threads (s).
    pub cpu_s: f64,
    /// Rig time over wall time.
    pub realtime_factor_wall: f64,
    /// Rig time over CPU time: the factor on one core.
    pub realtime_factor_cpu: f64,
    /// CPU time per tick (µs).
    pub cpu_us_per_tick: f64,
}

impl Measured {
    fn new(what: &'static str, ticks: u64, rig_time_s: f64, wall_s: f64, cpu_s: f64) -> Self {
        Measured {
            what,
            ticks,
            rig_time_s,
            wall_s,
            cpu_s,
            realtime_factor_wall: rig_time_s / wall_s,
            realtime_factor_cpu: rig_time_s / cpu_s,
            cpu_us_per_tick: cpu_s / ticks.max(1) as f64 * 1e6,
        }
    }
}

/// One pair of full-knee runs, unrecorded then recorded.
#[derive(Debug, Clone, Serialize)]
pub struct Pair {
    /// CPU time per tick of the unrecorded run (µs).
    pub unrecorded_us_per_tick: f64,
    /// CPU time per tick of the recorded run (µs).
    pub recorded_us_per_tick: f64,
    /// Recorded over unrecorded CPU time.
    pub ratio: f64,
    /// The recorded run's real-time factor on one core (rig over CPU time).
    pub recorded_realtime_factor: f64,
}

/// Where the recorded closed loop's CPU time goes, per tick (µs).
#[derive(Debug, Clone, Serialize)]
pub struct Breakdown {
    /// The full knee's step (measurement 1).
    pub knee_step_us: f64,
    /// Loop, PID, supervisor, drive, chain, sensors, reduced knee
    /// (measurement 2).
    pub loop_and_rig_us: f64,
    /// What the full knee adds inside the loop (3 − 2).
    pub full_knee_in_loop_us: f64,
    /// The recorder thread: encoding, derived channels, zstd, file (4 − 3).
    pub recorder_us: f64,
}

/// What `bench dkb` measured.
#[derive(Debug, Clone, Serialize)]
pub struct DkbBench {
    /// Cycles of the DKB.
    pub cycles: u32,
    /// Patella height.
    pub patella: Patella,
    /// Loop period (µs).
    pub period_us: u32,
    /// Building the parametric implant geometry and distance fields (s,
    /// wall; once per bench, shared by its runs, not in the figures).
    pub geometry_build_s: f64,
    /// The four measurements, in order.
    pub measured: Vec<Measured>,
    /// Per-tick split of the recorded run.
    pub breakdown: Breakdown,
    /// Rig time over CPU time of the recorded closed loop.
    pub realtime_factor_one_core: f64,
    /// Whether it reaches [`TARGET_FACTOR`].
    pub meets_target: bool,
    /// The recorded run's quadriceps RMSE (N).
    pub quad_rmse_n: f64,
    /// The recorded run's recording.
    pub recording: Option<PathBuf>,
    /// Its size (bytes).
    pub recording_bytes: Option<u64>,
    /// CPU time of the recorded full-knee run over the unrecorded one (of
    /// the median pair).
    pub recorded_over_unrecorded_cpu: f64,
    /// Every pair of full-knee runs (unrecorded, then recorded), in order.
    pub pairs: Vec<Pair>,
    /// CPU time of the fastest recorded full-knee run over the fastest
    /// unrecorded one (over every pair; the median pair's ratio with one).
    pub fastest_recorded_over_fastest_unrecorded_cpu: f64,
    /// The CPU every thread of the bench was pinned to, if any: then wall
    /// time is one core's too.
    pub pinned_cpu: Option<usize>,
}

fn closed_loop(
    cfg: &crate::config::LoadedConfig,
    profile: &crate::profile::LoadedProfile,
    data_dir: &std::path::Path,
    record: bool,
    what: &'static str,
    knee_geometry: Option<Arc<KneeGeometry>>,
) -> Result<(Measured, run::RunSummary), StudyError> {
    let overrides = RunOverrides {
        clock: Some(crate::config::ClockMode::Lockstep),
        data_dir: Some(data_dir.to_path_buf()),
        knee_geometry,
        ..RunOverrides::default()
    };
    let mut p = run::prepare(cfg, profile, &overrides)?;
    let unrecorded = if record {
        None
    } else {
        // The recorder's own end of the queue goes away: it finishes an
        // empty file at once, and the loop pushes into nothing.
        p.sink = RecordSink::disabled();
        Some(p.recorder.path().to_path_buf())
    };
    let stop = Arc::new(AtomicBool::new(false));
    let cpu0 = process_cpu_s();
    let s = run::run_to_end(p, stop)?;
    let cpu = process_cpu_s() - cpu0;
    if let Some(path) = unrecorded {
        let _ = std::fs::remove_file(path);
    }
    if !completed(&s) {
        tracing::warn!(
            what,
            state = s.state,
            supervisor = s.supervisor_state,
            "bench run did not complete cleanly"
        );
    }
    Ok((Measured::new(what, s.ticks, s.rig_time_s, s.wall_time_s, cpu), s))
}

/// Run the benchmark on a thread of its own, pinned with every thread it
/// starts (loop, recorder) to `cpu` if given: one core, whatever else the
/// machine runs.
pub fn bench_dkb_on(
    rig: &StudyRig,
    patella: Patella,
    cycles: u32,
    data_dir: &std::path::Path,
    cpu: Option<usize>,
    pairs: u32,
) -> Result<DkbBench, StudyError> {
    std::thread::scope(|s| {
        let h = s.spawn(|| {
            let mut pinned = None;
            if let Some(c) = cpu {
                let r = crate::rt::apply_to_current_thread(&crate::rt::RtRequest {
                    priority: 0,
                    cpu: Some(c),
                    lock_memory: false,
                });
                if r.any_refused() {
                    return Err(StudyError::Option {
                        option: "--cpu",
                        value: c.to_string(),
                        reason: "the bench could not be pinned to this CPU",
                    });
                }
                pinned = Some(c);
            }
            let mut b = bench_dkb(rig, patella, cycles, data_dir, pairs)?;
            b.pinned_cpu = pinned;
            Ok(b)
        });
        h.join().unwrap_or_else(|_| {
            Err(StudyError::Option {
                option: "bench dkb",
                value: String::new(),
                reason: "the bench thread panicked",
            })
        })
    })
}

/// Run the benchmark: `cycles` of the DKB, `patella`, recordings under
/// `data_dir`, the full knee's two runs `pairs` times (at least once), on
/// the calling thread (and the threads it starts).
pub fn bench_dkb(
    rig: &StudyRig,
    patella: Patella,
    cycles: u32,
    data_dir: &std::path::Path,
    pairs: u32,
) -> Result<DkbBench, StudyError> {
    setup::check_common(cycles, setup::DKB_FREQUENCY_HZ)?;
    let cfg = rig.config_for(patella)?;
    let period_us = cfg.config.loop_.period_us;
    let profile = setup::dkb_profile(80.0, cycles, setup::DKB_FREQUENCY_HZ, patella);

    // 1. The knee alone.
    let params: FullKneeParams = cfg.config.sim.full_knee.clone();
    let t = Instant::now();
    let geo = Arc::new(KneeGeometry::parametric(&params).map_err(|e| StudyError::Rig {
        file: cfg.path.clone(),
        key: "sim.full_knee",
        value: e.to_string(),
        reason: "the knee's geometry could not be built",
    })?);
    let geometry_build_s = t.elapsed().as_secs_f64();
    let dkb = DkbConfig {
        cycles: cycles as usize,
        dt_s: period_us as f64 * 1e-6,
        ..DkbConfig::default()
    };
    let steps = (cycles as f64 / dkb.frequency_hz / dkb.dt_s).round() as u64 + 1;
    let (t, cpu0) = (Instant::now(), process_cpu_s());
    deep_knee_bend(&params, Some(geo.clone()), &dkb).map_err(|e| StudyError::Rig {
        file: cfg.path.clone(),
        key: "sim.full_knee",
        value: e.to_string(),
        reason: "the knee model could not run",
    })?;
    let knee = Measured::new(
        "knee model alone",
        steps,
        steps as f64 * dkb.dt_s,
        t.elapsed().as_secs_f64(),
        process_cpu_s() - cpu0,
    );

    // 2. Loop and rig with the reduced knee, unrecorded.
    let mut reduced = cfg.clone();
    reduced.config.sim.knee_model = KneeKind::Reduced;
    let (loop_rig, _) = closed_loop(
        &reduced,
        &profile,
        data_dir,
        false,
        "loop + rig, reduced knee, unrecorded",
        None,
    )?;
    // 3. and 4. The full knee, unrecorded and recorded, on the geometry
    // built once above (as the study commands share theirs).
    let mut runs = Vec::new();
    for k in 0..pairs.max(1) {
        let (full, _) = closed_loop(
            &cfg,
            &profile,
            data_dir,
            false,
            "loop + rig, full knee, unrecorded",
            Some(geo.clone()),
        )?;
        let (rec, s) = closed_loop(
            &cfg,
            &profile,
            data_dir,
            true,
            "loop + rig, full knee, recorded",
            Some(geo.clone()),
        )?;
        // One recording is kept: the last pair's (the others are the same
        // run again).
        if k + 1 < pairs.max(1)
            && let Some(path) = &s.recording
        {
            let _ = std::fs::remove_file(path);
        }
        runs.push((full, rec, s));
    }
    let pair_list: Vec<Pair> = runs
        .iter()
        .map(|(full, rec, _)| Pair {
            unrecorded_us_per_tick: full.cpu_us_per_tick,
            recorded_us_per_tick: rec.cpu_us_per_tick,
            ratio: rec.cpu_s / full.cpu_s,
            recorded_realtime_factor: rec.realtime_factor_cpu,
        })
        .collect();
    let fastest_ratio = fastest_ratio(&pair_list);
    // The pair of the median ratio (the lower middle one of an even count).
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&a, &b| pair_list[a].ratio.total_cmp(&pair_list[b].ratio));
    let median = order[(order.len() - 1) / 2];
    let recording = runs.last().and_then(|(_, _, s)| s.recording.clone());
    let (full, rec, s) = runs.swap_remove(median);

    let breakdown = Breakdown {
        knee_step_us: knee.cpu_us_per_tick,
        loop_and_rig_us: loop_rig.cpu_us_per_tick,
        full_knee_in_loop_us: full.cpu_us_per_tick - loop_rig.cpu_us_per_tick,
        recorder_us: rec.cpu_us_per_tick - full.cpu_us_per_tick,
    };
    let factor = rec.realtime_factor_cpu;
    let (rec, full) = (&rec, &full);
    Ok(DkbBench {
        cycles,
        patella,
        period_us,
        geometry_build_s,
        measured: vec![knee, loop_rig, full.clone(), rec.clone()],
        breakdown,
        realtime_factor_one_core: factor,
        meets_target: factor >= TARGET_FACTOR,
        quad_rmse_n: s.quad_rmse_n,
        recording_bytes: recording
            .as_ref()
            .and_then(|p| std::fs::metadata(p).ok())
            .map(|m| m.len()),
        recorded_over_unrecorded_cpu: rec.cpu_s / full.cpu_s,
        recording,
        pairs: pair_list,
        fastest_recorded_over_fastest_unrecorded_cpu: fastest_ratio,
        pinned_cpu: None,
    })
}

/// CPU time of the fastest recorded run over the fastest unrecorded one,
/// whichever pairs they are in.
pub fn fastest_ratio(pairs: &[Pair]) -> f64 {
    let fastest = |f: fn(&Pair) -> f64| pairs.iter().map(f).fold(f64::INFINITY, f64::min);
    fastest(|p| p.recorded_us_per_tick) / fastest(|p| p.unrecorded_us_per_tick)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fastest_ratio_takes_each_runs_fastest_from_any_pair() {
        let pair = |u: f64, r: f64| Pair {
            unrecorded_us_per_tick: u,
            recorded_us_per_tick: r,
            ratio: r / u,
            recorded_realtime_factor: 1e3 / r,
        };
        // The pairs' ratios are 1.4, 0.83 and 1.79 (the second pair's
        // unrecorded run and the third's recorded run were slowed); the
        // fastest runs, 4.0 and 5.0 µs a tick, are in different pairs.
        let pairs = [pair(4.0, 5.6), pair(6.0, 5.0), pair(4.2, 7.5)];
        assert!(
            (fastest_ratio(&pairs) - 1.25).abs() < 1e-12,
            "{}",
            fastest_ratio(&pairs)
        );
        assert!((fastest_ratio(&pairs[..1]) - 1.4).abs() < 1e-12);
    }

    #[test]
    fn cpu_time_is_read_and_grows_while_spinning() {
        let a = process_cpu_s();
        assert!(a.is_finite() && a >= 0.0, "{a}");
        // Spin until 20 ms of CPU time have been counted (two USER_HZ
        // ticks), however loaded the machine; give up after 30 s of wall.
        let t = Instant::now();
        let mut x = 0u64;
        while process_cpu_s() < a + 0.02 && t.elapsed().as_secs() < 30 {
            for i in 0..100_000u64 {
                x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
            }
        }
        let b = process_cpu_s();
        assert!(
            b >= a + 0.02,
            "CPU time {a} s → {b} s after {:?} of spinning",
            t.elapsed()
        );
    }
}

//! `kneerig bench sweep`: the whole sweep of a problem (default the
//! study's 100 trials to 120°) from an empty folder at each job count in
//! turn: wall time, CPU time per trial (process user + system), and the
//! speed-up over one job.

use super::SweepError;
use super::run::{SweepOptions, run_sweep};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The target: the study's sweep within this wall time (s) on the 2-core
/// development machine.
pub const TARGET_WALL_S: f64 = 60.0;

/// One job count.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    /// Jobs.
    pub jobs: usize,
    /// Trials run.
    pub trials: usize,
    /// Failed.
    pub failed: usize,
    /// Wall time of the trials (s; the geometry build excluded).
    pub wall_s: f64,
    /// Wall time per trial (s).
    pub wall_per_trial_s: f64,
    /// CPU time (s).
    pub cpu_s: f64,
    /// CPU time per trial (s).
    pub cpu_per_trial_s: f64,
    /// Wall time with one job over this wall time (1.0 when 1 job was not
    /// measured first).
    pub speedup: f64,
}

/// What `bench sweep` measured.
#[derive(Debug, Clone, Serialize)]
pub struct SweepBench {
    /// One entry per job count.
    pub runs: Vec<BenchRun>,
    /// Building the implant geometry (s, once per sweep).
    pub geometry_build_s: f64,
    /// Whether the run with the most jobs, geometry included, is within
    /// [`TARGET_WALL_S`].
    pub meets_target: bool,
}

/// Run the sweep of `problem` once per entry of `jobs` under `data_dir`.
pub fn bench_sweep(problem: &Path, jobs: &[usize], data_dir: &Path) -> Result<SweepBench, SweepError> {
    let mut runs: Vec<BenchRun> = Vec::new();
    let mut geometry_build_s = 0.0;
    let mut best_total = f64::INFINITY;
    for &j in jobs {
        let out = data_dir.join(format!("jobs-{j}"));
        let _ = std::fs::remove_dir_all(&out);
        let opts = SweepOptions {
            problem: problem.to_path_buf(),
            out: out.clone(),
            jobs: Some(j),
            progress: false,
            ..SweepOptions::default()
        };
        let r = run_sweep(&opts, Arc::new(AtomicBool::new(false)))?;
        geometry_build_s = r.geometry_build_s;
        let one = runs.iter().find(|b| b.jobs == 1).map(|b| b.wall_s);
        best_total = best_total.min(r.wall_s + r.geometry_build_s);
        runs.push(BenchRun {
            jobs: j,
            trials: r.ran,
            failed: r.failed,
            wall_s: r.wall_s,
            wall_per_trial_s: r.wall_s / r.ran.max(1) as f64,
            cpu_s: r.cpu_s,
            cpu_per_trial_s: r.cpu_per_trial_s,
            speedup: one.map_or(1.0, |w| w / r.wall_s),
        });
    }
    Ok(SweepBench {
        runs,
        geometry_build_s,
        meets_target: best_total <= TARGET_WALL_S,
    })
}

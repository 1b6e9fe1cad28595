//! The trials of a sweep (or of its shard) on `--jobs` threads, each trial
//! one lockstep run; a progress bar (trials done, failed, time left) on a
//! terminal; each result stored as it finishes; the analysis once the
//! unsharded sweep is complete. Stopped by SIGINT/SIGTERM, the trials that
//! were running are not stored, so the next run on the folder runs them.

use super::SweepError;
use super::design::{design_csv, latin_hypercube, read_design};
use super::problem::{Problem, sweep_hash};
use super::results::write_results;
use super::store::{self, Manifest, ProblemSummary, Shard};
use super::trial::{SharedKnee, TrialEnv, run_trial};
use crate::study::bench::process_cpu_s;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// The problem file.
    pub problem: PathBuf,
    /// The sweep's folder.
    pub out: PathBuf,
    /// Trials at once (default: the CPUs available).
    pub jobs: Option<usize>,
    /// Only this shard's trials.
    pub shard: Option<Shard>,
    /// A design made elsewhere, instead of the Latin hypercube.
    pub design: Option<PathBuf>,
    /// Record every trial to MCAP.
    pub record: bool,
    /// Write the manifest and design only; run nothing.
    pub dry_run: bool,
    /// Draw the progress bar (on a terminal).
    pub progress: bool,
}

/// What a sweep did.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    /// Problem name.
    pub name: String,
    /// Sweep hash.
    pub hash: String,
    /// The folder.
    pub dir: PathBuf,
    /// The shard, if any.
    pub shard: Option<Shard>,
    /// Trials of this folder.
    pub trials: usize,
    /// Already finished before this run (resumed).
    pub kept: usize,
    /// Run now.
    pub ran: usize,
    /// Failed (of all this folder holds).
    pub failed: usize,
    /// Trials at once.
    pub jobs: usize,
    /// Building the implant geometry (s, once).
    pub geometry_build_s: f64,
    /// Wall time of the trials (s).
    pub wall_s: f64,
    /// CPU time of the process over the trials (s, all threads).
    pub cpu_s: f64,
    /// CPU time per trial run now (s).
    pub cpu_per_trial_s: f64,
    /// The analysis folder, when the sweep is complete and unsharded.
    pub results: Option<PathBuf>,
}

/// The problem and its design per `opts`.
pub fn problem_and_design(opts: &SweepOptions) -> Result<(Problem, Vec<Vec<f64>>, String), SweepError> {
    let mut problem = Problem::load(&opts.problem)?;
    let (design, source) = match &opts.design {
        Some(d) => {
            let m = read_design(d, problem.parameters.len())?;
            problem.trials = m.len();
            (m, d.display().to_string())
        }
        None => (latin_hypercube(&problem), "latin-hypercube".to_string()),
    };
    Ok((problem, design, source))
}

/// Run the sweep per `opts`; `stop` ends it early.
pub fn run_sweep(opts: &SweepOptions, stop: Arc<AtomicBool>) -> Result<SweepReport, SweepError> {
    let (problem, design, source) = problem_and_design(opts)?;
    let hash = sweep_hash(&problem, &design);
    let keys = problem.keys();
    let manifest = Manifest {
        hash: hash.clone(),
        design_source: source,
        problem: ProblemSummary::of(&problem),
        shard: opts.shard,
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    let existing = store::open(&opts.out, &manifest, &design_csv(&keys, &design))?;
    let mine = manifest.indices();
    let todo: Vec<usize> = mine.iter().copied().filter(|i| !existing.contains_key(i)).collect();
    let jobs = opts
        .jobs
        .unwrap_or_else(crate::study::parallel::default_jobs)
        .clamp(1, 256);
    let mut report = SweepReport {
        name: problem.name.clone(),
        hash: hash.clone(),
        dir: opts.out.clone(),
        shard: opts.shard,
        trials: mine.len(),
        kept: existing.len(),
        ran: 0,
        failed: existing.values().filter(|t| !t.ok()).count(),
        jobs,
        geometry_build_s: 0.0,
        wall_s: 0.0,
        cpu_s: 0.0,
        cpu_per_trial_s: 0.0,
        results: None,
    };
    if opts.dry_run {
        return Ok(report);
    }
    if !todo.is_empty() {
        let rig = problem.rig.as_ref().ok_or_else(|| SweepError::Problem {
            path: opts.problem.clone(),
            reason: "no rig".into(),
        })?;
        let nominal = rig.config_for(problem.patella)?;
        let t = Instant::now();
        let knee = SharedKnee::build(&nominal)?;
        report.geometry_build_s = t.elapsed().as_secs_f64();
        let sub = if opts.record { "recordings" } else { ".scratch" };
        let env = TrialEnv {
            nominal,
            knee,
            data_dir: opts.out.join(sub),
            record: opts.record,
            stop: stop.clone(),
        };
        let bar = if opts.progress {
            ProgressBar::with_draw_target(Some(mine.len() as u64), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} trials, {msg}, {elapsed} wall, eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(problem.name.clone());
        bar.set_position(existing.len() as u64);
        bar.set_message(format!("{} failed", report.failed));
        bar.reset_eta();
        let next = AtomicUsize::new(0);
        let failed = AtomicUsize::new(report.failed);
        let ran = AtomicUsize::new(0);
        let first_error: Mutex<Option<SweepError>> = Mutex::new(None);
        let (t0, cpu0) = (Instant::now(), process_cpu_s());
        std::thread::scope(|s| {
            for _ in 0..jobs.min(todo.len()) {
                s.spawn(|| {
                    loop {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&i) = todo.get(k) else { return };
                        let r = run_trial(&problem, &env, i, &design[i]);
                        if stop.load(Ordering::Relaxed) {
                            // Stopped mid-run: not a result; run again next time.
                            return;
                        }
                        if !r.ok() {
                            failed.fetch_add(1, Ordering::Relaxed);
                            tracing::warn!(trial = i, reason = r.reason.as_deref().unwrap_or(""), "trial failed");
                        }
                        if let Err(e) = store::write_trial(&opts.out, &r) {
                            if let Ok(mut g) = first_error.lock() {
                                g.get_or_insert(e);
                            }
                            stop.store(true, Ordering::Relaxed);
                            return;
                        }
                        ran.fetch_add(1, Ordering::Relaxed);
                        bar.inc(1);
                        bar.set_message(format!("{} failed", failed.load(Ordering::Relaxed)));
                    }
                });
            }
        });
        bar.finish_and_clear();
        let _ = std::fs::remove_dir(opts.out.join(".scratch"));
        if let Some(e) = first_error.into_inner().ok().flatten() {
            return Err(e);
        }
        report.wall_s = t0.elapsed().as_secs_f64();
        report.cpu_s = process_cpu_s() - cpu0;
        report.ran = ran.load(Ordering::Relaxed);
        report.failed = failed.load(Ordering::Relaxed);
        report.cpu_per_trial_s = report.cpu_s / report.ran.max(1) as f64;
    }
    let all = store::load_trials(&opts.out, &manifest)?;
    if opts.shard.is_none() && all.len() == manifest.problem.trials {
        let dir = opts.out.join("results");
        let trials: Vec<_> = all.into_values().collect();
        write_results(&dir, &manifest.problem, &hash, &trials)?;
        report.results = Some(dir);
    }
    Ok(report)
}

/// `kneerig sweep merge`: check the shards and analyse them into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<super::analysis::Analysis, SweepError> {
    let (m, trials) = store::merge(dirs, out)?;
    write_results(&out.join("results"), &m.problem, &m.hash, &trials)
}

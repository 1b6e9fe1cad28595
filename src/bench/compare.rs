//! `kneerig bench compare`: how long `kneerig compare` takes on two DKB
//! recordings (one per side, every channel), on one core. Without files,
//! two 5-cycle DKBs of the study's rig (`kneerig sim dkb`, neutral, noise
//! seeds 1 and 2) are made first; their making is not timed. Each
//! comparison reads both recordings, aligns, computes the tables and
//! figures and writes them all, as the command does.

use crate::compare::CompareError;
use crate::compare::Input;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// What to compare.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The experiment's recording; made if absent.
    pub experiment: Option<PathBuf>,
    /// The model's recording; made if absent.
    pub model: Option<PathBuf>,
    /// Where recordings made and outputs go.
    pub data_dir: PathBuf,
    /// Comparisons timed.
    pub repeat: u32,
    /// CPU to pin the comparison to.
    pub cpu: Option<usize>,
}

/// The target (s, one core).
pub const TARGET_S: f64 = 5.0;

/// What `bench compare` measured.
#[derive(Debug, Clone, Serialize)]
pub struct BenchCompare {
    /// The experiment's recording.
    pub experiment: PathBuf,
    /// The model's recording.
    pub model: PathBuf,
    /// Bytes of both recordings.
    pub bytes: u64,
    /// Samples read (both sides).
    pub samples: usize,
    /// Wall time of each comparison (s).
    pub wall_s: Vec<f64>,
    /// CPU time of each comparison (s, the process's user + system).
    pub cpu_s: Vec<f64>,
    /// Fastest wall time (s).
    pub best_wall_s: f64,
    /// Median CPU time (s).
    pub median_cpu_s: f64,
    /// Whether the median CPU time is under [`TARGET_S`].
    pub meets_target: bool,
    /// The CPU it was pinned to.
    pub pinned_cpu: Option<usize>,
}

impl BenchCompare {
    /// A line for a terminal.
    pub fn text(&self) -> String {
        format!(
            "compare {} vs {} ({:.1} MB, {} samples): best {:.2} s wall, median {:.2} s CPU{} (target < {TARGET_S} s on one core: {})\n",
            self.experiment.display(),
            self.model.display(),
            self.bytes as f64 / 1e6,
            self.samples,
            self.best_wall_s,
            self.median_cpu_s,
            self.pinned_cpu
                .map(|c| format!(", pinned to CPU {c}"))
                .unwrap_or_default(),
            if self.meets_target { "met" } else { "NOT met" }
        )
    }
}

fn make(seed: u64, dir: &std::path::Path) -> Result<PathBuf, CompareError> {
    use crate::study::{StudyRig, dkb, execute::RunContext};
    let fail = |reason: String| CompareError::Input {
        input: format!("bench compare: sim dkb, seed {seed}"),
        reason,
    };
    let mut rig = StudyRig::builtin().map_err(|e| fail(e.to_string()))?;
    rig.base.config.rig.seed = seed;
    let ctx = RunContext {
        data_dir: Some(dir.to_path_buf()),
        ..RunContext::default()
    };
    let r = dkb::run_dkb(&rig, &dkb::DkbOptions::default(), &ctx).map_err(|e| fail(e.to_string()))?;
    r.runs
        .first()
        .and_then(|r| r.recording.clone())
        .ok_or_else(|| fail("the run made no recording".into()))
}

/// Run the benchmark.
pub fn bench_compare(o: &BenchOptions) -> Result<BenchCompare, CompareError> {
    let dir = &o.data_dir;
    std::fs::create_dir_all(dir).map_err(|e| CompareError::io(dir, e))?;
    let experiment = match &o.experiment {
        Some(p) => p.clone(),
        None => make(1, dir)?,
    };
    let model = match &o.model {
        Some(p) => p.clone(),
        None => make(2, dir)?,
    };
    if let Some(c) = o.cpu {
        let r = crate::rt::apply_to_current_thread(&crate::rt::RtRequest {
            priority: 0,
            cpu: Some(c),
            lock_memory: false,
        });
        if r.any_refused() {
            return Err(CompareError::Input {
                input: format!("--cpu {c}"),
                reason: "the bench could not be pinned to this CPU".into(),
            });
        }
    }
    let bytes = [&experiment, &model]
        .iter()
        .map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0))
        .sum();
    let (ei, mi) = (
        [Input {
            condition: None,
            path: experiment.clone(),
        }],
        [Input {
            condition: None,
            path: model.clone(),
        }],
    );
    let out = dir.join("compare");
    let (mut wall_s, mut cpu_s) = (Vec::new(), Vec::new());
    let mut samples = 0;
    for _ in 0..o.repeat.max(1) {
        let (t, c0) = (Instant::now(), crate::study::bench::process_cpu_s());
        let e = crate::compare::load::read_inputs(&ei, false)?;
        let m = crate::compare::load::read_inputs(&mi, false)?;
        crate::compare::compare_runs(&e, &m, &out)?;
        cpu_s.push(crate::study::bench::process_cpu_s() - c0);
        wall_s.push(t.elapsed().as_secs_f64());
        samples = e.iter().chain(&m).map(|r| r.samples.len()).sum();
    }
    let mut sorted = cpu_s.clone();
    sorted.sort_by(f64::total_cmp);
    let median_cpu_s = sorted[sorted.len() / 2];
    Ok(BenchCompare {
        experiment,
        model,
        bytes,
        samples,
        best_wall_s: wall_s.iter().copied().fold(f64::INFINITY, f64::min),
        wall_s,
        cpu_s,
        median_cpu_s,
        meets_target: median_cpu_s < TARGET_S,
        pinned_cpu: o.cpu,
    })
}

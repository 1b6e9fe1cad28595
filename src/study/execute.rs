//! One run of a protocol: the daemon's `prepare` and loop on the lockstep
//! clock, exactly as `kneerig run --clock lockstep` does, with a progress
//! bar over rig time (drawn only on a terminal) and log lines.

use super::StudyError;
use crate::config::{ClockMode, LoadedConfig};
use crate::profile::LoadedProfile;
use crate::run::{self, RunOverrides, RunSummary};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use sim_backend::knee::full::KneeGeometry;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// How the runs of a study command are made.
#[derive(Debug, Clone)]
pub struct RunContext {
    /// Recording folder, overriding the config's `recording.data_dir`.
    pub data_dir: Option<PathBuf>,
    /// Draw a progress bar on stderr (when it is a terminal).
    pub progress: bool,
    /// Raised by SIGINT/SIGTERM: the current run stops, actuator first.
    pub stop: Arc<AtomicBool>,
    /// Runs of one command made at once (`--jobs`); `None`: one per CPU.
    pub jobs: Option<usize>,
    /// Where the progress bars of runs made at once are drawn together.
    pub bars: MultiProgress,
}

impl RunContext {
    /// Runs made at once: `jobs`, else one per CPU.
    pub fn jobs(&self) -> usize {
        self.jobs.unwrap_or_else(super::parallel::default_jobs).max(1)
    }
}

impl Default for RunContext {
    fn default() -> Self {
        RunContext {
            data_dir: None,
            progress: false,
            stop: Arc::new(AtomicBool::new(false)),
            jobs: None,
            bars: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
        }
    }
}

/// Rig time a profile's run takes to its end (s): start delay, the
/// program, and about a second of unloading.
pub fn expected_rig_time_s(profile: &LoadedProfile) -> f64 {
    let v = &profile.profile.vivo;
    v.start_delay_s + v.cycles as f64 / v.frequency_hz + 1.0
}

/// Run `profile` on `cfg` to its end on the lockstep clock, the full knee
/// on `knee_geometry` (built for `cfg`: [`super::StudyRig::geometry_for`]);
/// the summary names the recording.
pub fn run_lockstep(
    cfg: &LoadedConfig,
    profile: &LoadedProfile,
    knee_geometry: Arc<KneeGeometry>,
    ctx: &RunContext,
) -> Result<RunSummary, StudyError> {
    let overrides = RunOverrides {
        clock: Some(ClockMode::Lockstep),
        data_dir: ctx.data_dir.clone(),
        knee_geometry: Some(knee_geometry),
        ..RunOverrides::default()
    };
    let name = profile.profile.name.clone();
    let total_s = expected_rig_time_s(profile);
    tracing::info!(run = %name, rig_time_s = total_s, "study run starting");
    let prepared = run::prepare(cfg, profile, &overrides)?;
    let bar = if ctx.progress {
        ctx.bars.add(ProgressBar::new((total_s * 10.0) as u64))
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:28} [{bar:40}] {pos:>5}/{len} ds rig time, {elapsed} wall, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(name.clone());
    let summary = run::run_to_end_with(prepared, ctx.stop.clone(), &mut |s| {
        bar.set_position((s.rig_time_us as f64 * 1e-5) as u64);
    })?;
    bar.finish_and_clear();
    if ctx.progress {
        ctx.bars.remove(&bar);
    }
    tracing::info!(
        run = %name,
        state = summary.state,
        supervisor = summary.supervisor_state,
        quad_rmse_n = summary.quad_rmse_n,
        rig_time_s = summary.rig_time_s,
        wall_time_s = summary.wall_time_s,
        recording = %summary.recording.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
        "study run finished"
    );
    Ok(summary)
}

/// Whether a run went to its end cleanly (its results can be trusted).
pub fn completed(s: &RunSummary) -> bool {
    s.state == "done" && s.error.is_none() && s.supervisor_state != "faulted"
}

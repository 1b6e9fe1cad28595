//! The command line of `kneerig sweep` (run, `merge`, `scatter`) and of
//! `kneerig bench sweep`, and what they print.

use super::SweepError;
use super::analysis::pairs;
use super::run::{SweepOptions, merge, run_sweep};
use super::store::{self, Shard};
use clap::{Args, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// `kneerig sweep`
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    /// `merge` or `scatter`; without one, run the sweep.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The problem file (docs/sweep.md), e.g. configs/sweeps/study.toml.
    #[arg(long, required = true)]
    pub problem: Option<PathBuf>,
    /// The sweep's folder: trials are stored there as they finish, and a
    /// second run on it resumes.
    #[arg(long, required = true, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Trials at once (default: every CPU).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard K of N (trials i with i mod N = K − 1).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// A design made elsewhere (one row per trial, columns in the problem's
    /// order; e.g. `salib sample latin`'s output).
    #[arg(long, value_name = "FILE")]
    pub design: Option<PathBuf>,
    /// Record each trial to MCAP (under DIR/recordings).
    #[arg(long)]
    pub record: bool,
    /// Write the manifest and the design only.
    #[arg(long)]
    pub dry_run: bool,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig sweep …`
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Check that the shards' folders are complete and of one sweep, and
    /// analyse them into OUT.
    Merge {
        /// The shards' folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The merged sweep's folder.
        #[arg(long, value_name = "OUT")]
        out: PathBuf,
        /// Print the analysis as JSON.
        #[arg(long)]
        json: bool,
    },
    /// A scatter plot (SVG) of one input against one output at one angle.
    Scatter {
        /// A complete (or merged) sweep's folder.
        dir: PathBuf,
        /// Input key.
        #[arg(long)]
        input: String,
        /// Output name.
        #[arg(long)]
        output: String,
        /// Flexion (degrees).
        #[arg(long)]
        angle: f64,
        /// `flexing` or `extending`.
        #[arg(long, default_value = "flexing")]
        direction: String,
        /// The SVG file.
        #[arg(long, value_name = "FILE")]
        svg: PathBuf,
    },
}

/// `kneerig bench sweep`
#[derive(Debug, Args)]
pub struct BenchSweepArgs {
    /// The problem file.
    #[arg(long, default_value = "configs/sweeps/study.toml")]
    pub problem: PathBuf,
    /// Job counts to measure, in turn.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub jobs: Vec<usize>,
    /// Folder for the benchmark's sweeps (emptied first).
    #[arg(long, value_name = "DIR", default_value = "data/bench-sweep")]
    pub data_dir: PathBuf,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn missing(option: &'static str) -> SweepError {
    SweepError::Option {
        option,
        value: String::new(),
        reason: "is required".into(),
    }
}

/// Run `kneerig sweep`. Exit 0 when every trial is in (failed ones
/// included), 3 when stopped early.
pub fn sweep_command(a: SweepArgs) -> Result<ExitCode, SweepError> {
    match a.command {
        Some(SweepCommand::Merge { dirs, out, json }) => {
            let an = merge(&dirs, &out)?;
            if json {
                println!("{}", serde_json::to_string(&an).unwrap_or_default());
            } else {
                println!(
                    "merged {} shard folder(s): sweep {} `{}`, {} trials, {} in the statistics; results in {}",
                    dirs.len(),
                    an.hash,
                    an.name,
                    an.trials,
                    an.ok,
                    out.join("results").display()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Some(SweepCommand::Scatter {
            dir,
            input,
            output,
            angle,
            direction,
            svg,
        }) => {
            let m = store::read_manifest(&dir)?;
            let col = m
                .problem
                .keys
                .iter()
                .position(|k| *k == input)
                .ok_or_else(|| SweepError::Option {
                    option: "--input",
                    value: input.clone(),
                    reason: format!("not an input of this sweep ({})", m.problem.keys.join(", ")),
                })?;
            let trials: Vec<_> = store::load_trials(&dir, &m)?.into_values().collect();
            let (x, y) = pairs(&trials, col, &direction, angle, &output);
            if x.is_empty() {
                return Err(SweepError::Option {
                    option: "--output",
                    value: output,
                    reason: format!("no trial has it at {angle}° ({direction})"),
                });
            }
            let title = format!("{output} at {angle}° ({direction})");
            let text = super::figures::scatter(&title, &input, &output, &x, &y);
            std::fs::write(&svg, text).map_err(super::error::io("writing", &svg))?;
            println!("{}: {} trials", svg.display(), x.len());
            Ok(ExitCode::SUCCESS)
        }
        None => {
            let opts = SweepOptions {
                problem: a.problem.ok_or(missing("--problem"))?,
                out: a.out.ok_or(missing("--out"))?,
                jobs: a.jobs,
                shard: a.shard.as_deref().map(Shard::parse).transpose()?,
                design: a.design,
                record: a.record,
                dry_run: a.dry_run,
                progress: std::io::stderr().is_terminal(),
            };
            let stop = crate::run::signal_flag().map_err(|e| SweepError::Option {
                option: "sweep",
                value: String::new(),
                reason: e.to_string(),
            })?;
            let r = run_sweep(&opts, stop.clone())?;
            if a.json {
                println!("{}", serde_json::to_string(&r).unwrap_or_default());
            } else {
                println!(
                    "sweep {} `{}`{}: {} trials ({} kept, {} run now, {} failed) on {} job(s) in {:.1} s wall, {:.2} s CPU per trial{}",
                    r.hash,
                    r.name,
                    r.shard.map(|s| format!(" shard {}/{}", s.k, s.n)).unwrap_or_default(),
                    r.trials,
                    r.kept,
                    r.ran,
                    r.failed,
                    r.jobs,
                    r.wall_s,
                    r.cpu_per_trial_s,
                    r.results
                        .as_ref()
                        .map(|p| format!("; results in {}", p.display()))
                        .unwrap_or_default()
                );
            }
            Ok(if stop.load(std::sync::atomic::Ordering::Relaxed) {
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            })
        }
    }
}

/// Run `kneerig bench sweep`.
pub fn bench_command(a: BenchSweepArgs) -> Result<ExitCode, SweepError> {
    let b = super::bench::bench_sweep(&a.problem, &a.jobs, &a.data_dir)?;
    if a.json {
        println!("{}", serde_json::to_string(&b).unwrap_or_default());
    } else {
        for r in &b.runs {
            println!(
                "{} trials on {} job(s): {:.1} s wall ({:.2} s per trial), {:.1} s CPU ({:.3} s CPU per trial), {} failed, speed-up {:.2}x over 1 job",
                r.trials, r.jobs, r.wall_s, r.wall_per_trial_s, r.cpu_s, r.cpu_per_trial_s, r.failed, r.speedup
            );
        }
        println!(
            "geometry build {:.2} s (once per sweep); target ≤ {:.0} s wall: {}",
            b.geometry_build_s,
            super::bench::TARGET_WALL_S,
            if b.meets_target { "met" } else { "NOT met" }
        );
    }
    Ok(ExitCode::SUCCESS)
}

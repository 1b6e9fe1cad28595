//! The command line (clap): `run`, `tune`, `bench loop`, `check`.

use crate::config::ClockMode;
use clap::{Args, Parser, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;

/// kneerig: quadriceps force controller for the knee rig.
#[derive(Debug, Parser)]
#[command(name = "kneerig", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the daemon: backend, control loop, recording and HTTP API.
    Run(RunArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Tune the force loop (Ziegler–Nichols from a relay or ultimate-gain
    /// experiment) on the config's backend and write a tuning file.
    Tune(TuneArgs),
    /// Check a config and its profile without running anything.
    Check {
        /// Config file.
        #[arg(long)]
        config: PathBuf,
    },
}

/// `kneerig run`
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Config file (TOML), e.g. configs/sim-dkb.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Clock: `paced` (wall clock) or `lockstep` (simulated rig, as fast as
    /// possible, exits when the profile ends).
    #[arg(long, value_enum)]
    pub clock: Option<ClockMode>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// HTTP API address, overriding the config's `http.addr`.
    #[arg(long, value_name = "ADDR:PORT")]
    pub http: Option<SocketAddr>,
    /// Recording folder, overriding the config's `recording.data_dir`.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Noise seed of the simulated rig, overriding `rig.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `kneerig tune`
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// Config file (TOML); its `[tune]` section holds the defaults.
    #[arg(long)]
    pub config: PathBuf,
    /// Tuning file to write.
    #[arg(long, value_name = "TUNING.toml")]
    pub out: PathBuf,
    /// Print the result as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Flexion the knee is held at (deg), overriding `tune.flexion_deg`.
    #[arg(long, value_name = "DEG")]
    pub flexion: Option<f64>,
    /// Preload (N), overriding `tune.preload_n`.
    #[arg(long, value_name = "N")]
    pub preload: Option<f64>,
    /// Experiment, overriding `tune.method`.
    #[arg(long, value_enum)]
    pub method: Option<crate::tune::settings::Method>,
    /// Tuning rule, overriding `tune.rule`.
    #[arg(long, value_enum)]
    pub rule: Option<crate::tune::rules::Rule>,
    /// Clock; lockstep by default on the simulated rig, paced on the rig.
    #[arg(long, value_enum)]
    pub clock: Option<ClockMode>,
    /// Noise seed of the simulated rig, overriding `rig.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Skip the step-response report.
    #[arg(long)]
    pub no_step_report: bool,
}

/// `kneerig bench …`
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Wake-up latency of the real loop thread against the simulated rig at
    /// a fixed period, and the lockstep real-time factor of the DKB.
    Loop(BenchLoopArgs),
}

/// `kneerig bench loop`
#[derive(Debug, Args)]
pub struct BenchLoopArgs {
    /// How long to run the paced loop (s).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Loop period (µs).
    #[arg(long, default_value_t = 1000)]
    pub period_us: u32,
    /// SCHED_FIFO priority (0 = normal scheduling).
    #[arg(long, default_value_t = 0)]
    pub priority: i32,
    /// CPU to pin the loop to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Config of the lockstep DKB whose real-time factor is measured.
    #[arg(long, default_value = "configs/sim-dkb.toml")]
    pub dkb_config: PathBuf,
    /// Skip the lockstep DKB measurement.
    #[arg(long)]
    pub skip_dkb: bool,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

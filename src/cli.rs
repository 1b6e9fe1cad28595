//! The command line (clap): `run`, `sim`, `tune`, `emulate`, `faults`,
//! `bench`, `inspect`, `export`, `recover`, `check`, `compare`.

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
    /// The study's protocols on the full knee model, through the daemon's
    /// own control loop on the lockstep clock: recordings and results.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The sensitivity study: Latin-hypercube trials of a DKB, correlations
    /// and slopes between inputs and outputs (`docs/sweep.md`); sharded for
    /// Slurm, merged.
    Sweep(crate::sweep::cli::SweepArgs),
    /// The rig emulator: the simulated rig behind the real wire protocols
    /// (cannelloni drive node, DAQ board and tracker bridge on ptys).
    Emulate(EmulateArgs),
    /// Tune the force loop (Ziegler–Nichols from a relay or ultimate-gain
    /// experiment) on the config's backend and write a tuning file.
    Tune(TuneArgs),
    /// List the faults the simulated rig can inject, or print the whole
    /// fault matrix (`docs/faults.md`).
    Faults {
        /// Print the fault matrix as Markdown (the content of docs/faults.md).
        #[arg(long)]
        markdown: bool,
    },
    /// Check a config and its profile without running anything.
    Check {
        /// Config file.
        #[arg(long)]
        config: PathBuf,
    },
    /// Print a recording's channels, message counts, time range and metadata.
    Inspect {
        /// The MCAP file.
        file: PathBuf,
        /// As one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write one CSV file per channel of a recording (`--csv DIR`), or its
    /// phase-locked samples in the tidy CSV format `kneerig compare` reads
    /// (`--tidy FILE`, docs/tidy-csv.md).
    Export {
        /// The MCAP file.
        file: PathBuf,
        /// Folder for the CSV files.
        #[arg(long, value_name = "DIR", required_unless_present = "tidy")]
        csv: Option<PathBuf>,
        /// The tidy CSV file to write.
        #[arg(long, value_name = "FILE")]
        tidy: Option<PathBuf>,
        /// (`--tidy`) The condition, if the recording's profile names none.
        #[arg(long)]
        condition: Option<String>,
    },
    /// Compare the model against the experiment: the study's four tables
    /// (Markdown, CSV, JSON), its figures (SVG) and a self-contained report.
    Compare(CompareArgs),
    /// Rebuild a recording cut short by a crash or power loss, up to its last
    /// complete chunk.
    Recover {
        /// The damaged MCAP file.
        file: PathBuf,
        /// Where to write the rebuilt file (default: FILE with `.recovered.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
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
    /// Inject a fault into the simulated rig: `KIND@SECONDS[+DURATION][*MAGNITUDE]`
    /// (repeatable; `kneerig faults` lists the kinds).
    #[arg(long, value_name = "KIND@SECONDS", value_parser = sim_backend::FaultSpec::parse)]
    pub inject: Vec<sim_backend::FaultSpec>,
    /// Lockstep runs: try a fault reset at this rig time (s), as `POST
    /// /api/v1/faults/reset` would (repeatable). Refused while a cause
    /// persists; the summary's `resets` says how each went.
    #[arg(long, value_name = "SECONDS", value_parser = rig_time)]
    pub reset_at: Vec<f64>,
    /// Lockstep runs: tare the quadriceps cell at this rig time (s), as
    /// `POST /api/v1/quad/tare` would (repeatable; refused while the drive
    /// is enabled).
    #[arg(long, value_name = "SECONDS", value_parser = rig_time)]
    pub tare_at: Vec<f64>,
    /// Lockstep runs: ask a stop at this rig time (s), as `POST
    /// /api/v1/runs/current/stop` or SIGINT would (the force unloads under
    /// control first; a second one disables at once).
    #[arg(long, value_name = "SECONDS", value_parser = rig_time)]
    pub stop_at: Vec<f64>,
    /// Lockstep runs: e-stop at this rig time (s), as `POST /api/v1/estop`
    /// would.
    #[arg(long, value_name = "SECONDS", value_parser = rig_time)]
    pub estop_at: Vec<f64>,
    /// SCHED_FIFO priority of the loop thread (1–99, 0 = normal), overriding
    /// `loop.priority`.
    #[arg(long)]
    pub priority: Option<i32>,
    /// CPU to pin the loop thread to, overriding `loop.cpu`; the daemon's
    /// other threads then keep off it.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Run the shadow knee model beside the rig this run (`[shadow]`,
    /// docs/shadow.md), whatever `shadow.enabled` says.
    #[arg(long)]
    pub shadow: bool,
}

/// `kneerig compare`
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The experiment's recordings (MCAP, any backend) or tidy CSV files,
    /// each `FILE` or `CONDITION=FILE` (e.g. `alta=run.mcap`).
    #[arg(long, num_args = 1.., required_unless_present = "shadowed", value_name = "EXP")]
    pub experiment: Vec<String>,
    /// The model's recordings or tidy CSV files, as `--experiment`.
    #[arg(long, num_args = 1.., required_unless_present = "shadowed", value_name = "MODEL")]
    pub model: Vec<String>,
    /// One shadowed recording (`kneerig run --shadow`), `FILE` or
    /// `CONDITION=FILE`: its measured channels are the experiment, its
    /// `/shadow/*` channels the model.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["experiment", "model"])]
    pub shadowed: Option<String>,
    /// Output folder: tables, figures, `report.html`, `tables.json`.
    #[arg(long, value_name = "DIR", default_value = "data/compare")]
    pub out: PathBuf,
    /// Print the tables as one JSON object instead of Markdown.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig emulate`
#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// Config file (TOML) naming the gateway address, node, ports and the
    /// profile, e.g. configs/emulated-rig.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Serve one daemon session, then exit.
    #[arg(long)]
    pub once: bool,
    /// Noise seed, overriding `rig.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Inject a drive fault (EMCY 0x2310 + statusword fault) at this rig time (s).
    #[arg(long, value_name = "S")]
    pub drive_fault_at: Option<f64>,
    /// Stop the drive's heartbeats from this rig time (s).
    #[arg(long, value_name = "S")]
    pub heartbeat_loss_at: Option<f64>,
    /// Corrupt DAQ frames (CRC mismatch) from this rig time (s).
    #[arg(long, value_name = "S")]
    pub corrupt_daq_at: Option<f64>,
    /// How many DAQ frames to corrupt (one in ten from `--corrupt-daq-at`).
    #[arg(long, default_value_t = 5)]
    pub corrupt_daq_frames: u32,
    /// The drive powers up in fault and needs a fault reset.
    #[arg(long)]
    pub start_in_fault: bool,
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
    pub method: Option<crate::config::tune::Method>,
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

/// `kneerig sim …`
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Isolated quadriceps loading: flexion held at each angle in turn,
    /// quadriceps cosine 100 → 1000 N, 200 N compression, the other DoFs at
    /// zero load; the P-F force at the quadriceps peaks, averaged over cycles.
    Isolated(SimIsolatedArgs),
    /// The simple deep knee bend: 500 N quadriceps while the VIVO flexes
    /// 0 → max → 0° along a cosine at 0.015 Hz, 200 N compression, I-E held
    /// at 0°; every degree and direction averaged over the cycles.
    Dkb(SimDkbArgs),
}

/// Options every `kneerig sim` command takes.
#[derive(Debug, Args)]
pub struct SimCommonArgs {
    /// Config (TOML) of the study's rig; default the built-in
    /// `configs/study/full-knee.toml` (simulated rig, full knee, lockstep).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Recording folder, overriding the config's `recording.data_dir`.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Noise seed of the simulated rig, overriding the config's `rig.seed`
    /// (every run of the command takes it).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Independent runs made at once (`isolated`: one per flexion);
    /// default one per CPU. The results are those of one at a time.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub jobs: Option<usize>,
}

/// `kneerig sim isolated`
#[derive(Debug, Args)]
pub struct SimIsolatedArgs {
    /// Flexions held in turn (degrees, comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "15,30,45,60")]
    pub flexions: Vec<f64>,
    /// Patella height (Blackburne–Peel 0.5 / 0.8 / 1.0; the tendon from `sim.full_knee.patella_heights`).
    #[arg(long, value_enum, default_value = "neutral")]
    pub patella: crate::study::Patella,
    /// Quadriceps cycles per flexion.
    #[arg(long, default_value_t = 3)]
    pub cycles: u32,
    /// Quadriceps cycles per second (default one 20 s cycle).
    #[arg(long, default_value_t = crate::study::setup::ISOLATED_FREQUENCY_HZ)]
    pub frequency_hz: f64,
    /// Then compare the runs with these experiment recordings or tidy CSV
    /// files (`FILE` or `CONDITION=FILE`), as `kneerig compare` does.
    #[arg(long, num_args = 1.., value_name = "EXP")]
    pub compare_to: Vec<String>,
    /// (`--compare-to`) Output folder of the comparison.
    #[arg(long, value_name = "DIR", default_value = "data/compare")]
    pub compare_out: PathBuf,
    /// Common options.
    #[command(flatten)]
    pub common: SimCommonArgs,
}

/// `kneerig sim dkb`
#[derive(Debug, Args)]
pub struct SimDkbArgs {
    /// Patella height (Blackburne–Peel 0.5 / 0.8 / 1.0; the tendon from `sim.full_knee.patella_heights`).
    #[arg(long, value_enum)]
    pub patella: crate::study::Patella,
    /// Peak flexion (degrees): 80 in the study, 120 in the sensitivity runs.
    #[arg(long, default_value_t = 80.0)]
    pub max_flexion: f64,
    /// Cycles.
    #[arg(long, default_value_t = 5)]
    pub cycles: u32,
    /// Flexion cycles per second (the study: 0.015 Hz).
    #[arg(long, default_value_t = crate::study::setup::DKB_FREQUENCY_HZ)]
    pub frequency_hz: f64,
    /// Table rows every this many degrees (the CSV and JSON have every degree).
    #[arg(long, default_value_t = 5)]
    pub table_step: usize,
    /// Then compare the run with these experiment recordings or tidy CSV
    /// files (`FILE` or `CONDITION=FILE`), as `kneerig compare` does.
    #[arg(long, num_args = 1.., value_name = "EXP")]
    pub compare_to: Vec<String>,
    /// (`--compare-to`) Output folder of the comparison.
    #[arg(long, value_name = "DIR", default_value = "data/compare")]
    pub compare_out: PathBuf,
    /// Common options.
    #[command(flatten)]
    pub common: SimCommonArgs,
}

/// `kneerig bench dkb`
#[derive(Debug, Args)]
pub struct BenchDkbArgs {
    /// Config of the study's rig; default the built-in one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Patella height.
    #[arg(long, value_enum, default_value = "neutral")]
    pub patella: crate::study::Patella,
    /// DKB cycles.
    #[arg(long, default_value_t = 5)]
    pub cycles: u32,
    /// Folder for the recorded run.
    #[arg(long, value_name = "DIR", default_value = "data/bench")]
    pub data_dir: PathBuf,
    /// Pin the bench and every thread it starts (loop, recorder) to this
    /// CPU: wall time on one core.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Run the full knee's unrecorded and recorded runs this many times,
    /// one after the other in pairs: the figures are the pair with the
    /// median CPU ratio, every pair's figures are listed (a shared
    /// machine's slow spells then fall on both runs of a pair), and the
    /// fastest recorded run's CPU time over the fastest unrecorded run's.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=50))]
    pub pairs: u32,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig bench …`
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Wake-up latency of the real loop thread against the simulated rig at
    /// a fixed period, and the lockstep real-time factor of the DKB.
    Loop(BenchLoopArgs),
    /// Load test of the API on loopback (bounded in count and time): GET
    /// /status and GET /stream while a paced simulated run goes on.
    Http(BenchHttpArgs),
    /// The closed-loop DKB with the full knee through the daemon's loop in
    /// lockstep: real-time factor on one core and where the time goes
    /// (knee step, loop and rig, recorder).
    Dkb(BenchDkbArgs),
    /// Does the operator's page disturb the loop? Alternating windows with
    /// no page and with N pages open (each making the page's requests):
    /// overrun rate and p99 wake-up latency per window.
    Pages(BenchPagesArgs),
    /// `kneerig compare` of two DKB recordings (one per side), timed on one
    /// core; without files, two 5-cycle DKBs of the study's rig are made
    /// first (noise seeds 1 and 2).
    Compare(BenchCompareArgs),
    /// The sensitivity sweep (default the study's 100 trials to 120°) at 1
    /// and more jobs: wall time, CPU time per trial, scaling.
    Sweep(crate::sweep::cli::BenchSweepArgs),
    /// The loop's timing with the shadow model running against it paused,
    /// alternating windows in one paced run, and the model's cost per tick.
    Shadow(BenchShadowArgs),
}

/// `kneerig bench shadow`
#[derive(Debug, Args)]
pub struct BenchShadowArgs {
    /// Config of the paced run (its `[shadow]` is turned on).
    #[arg(long, default_value = "configs/sim-dkb.toml")]
    pub config: PathBuf,
    /// Windows of each kind (model paused, model running), alternating.
    #[arg(long, default_value_t = 5)]
    pub windows: usize,
    /// Length of each window (s).
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// SCHED_FIFO priority of the loop (overrides the config's).
    #[arg(long)]
    pub priority: Option<i32>,
    /// CPU of the loop (overrides the config's).
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig bench pages`
#[derive(Debug, Args)]
pub struct BenchPagesArgs {
    /// Config of the paced run the daemon serves during the test.
    #[arg(long, default_value = "configs/sim-dkb.toml")]
    pub config: PathBuf,
    /// Pages open in the windows with pages.
    #[arg(long, default_value_t = 3)]
    pub pages: usize,
    /// Windows of each kind (without pages, with pages), alternating.
    #[arg(long, default_value_t = 5)]
    pub windows: usize,
    /// Length of each window (s).
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// SCHED_FIFO priority of the daemon's loop (overrides the config's).
    #[arg(long)]
    pub priority: Option<i32>,
    /// CPU of the daemon's loop (overrides the config's); the page clients
    /// and the daemon's other threads keep off it.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig bench compare`
#[derive(Debug, Args)]
pub struct BenchCompareArgs {
    /// The experiment's recording (default: made with seed 1).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// The model's recording (default: made with seed 2).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Folder for the recordings made and the comparison's outputs.
    #[arg(long, value_name = "DIR", default_value = "data/bench-compare")]
    pub data_dir: PathBuf,
    /// Comparisons to time (the figures are the fastest and the median).
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Pin the comparison to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `kneerig bench http`
#[derive(Debug, Args)]
pub struct BenchHttpArgs {
    /// Config of the paced run the daemon serves during the test.
    #[arg(long, default_value = "configs/sim-dkb.toml")]
    pub config: PathBuf,
    /// How long to load the API (s).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Concurrent GET /status clients.
    #[arg(long, default_value_t = 4)]
    pub clients: usize,
    /// Concurrent GET /stream clients (decimation 1: 100 events/s each).
    #[arg(long, default_value_t = 2)]
    pub streams: usize,
    /// Stop after this many status requests in all.
    #[arg(long, default_value_t = 200_000)]
    pub max_requests: u64,
    /// SCHED_FIFO priority of the daemon's loop (overrides the config's).
    #[arg(long)]
    pub priority: Option<i32>,
    /// CPU of the daemon's loop (overrides the config's); the load clients
    /// and the daemon's other threads keep off it, as on a lab PC.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Seconds of the same run measured without load first, as the
    /// machine's own baseline of overruns.
    #[arg(long, default_value_t = 10.0)]
    pub baseline_seconds: f64,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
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
    /// Write every tick's latency, busy time and missed periods to this CSV.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// A rig time on the command line (s): a finite number ≥ 0.
fn rig_time(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("{text:?} is not a number of seconds: {e}"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{text:?}: a rig time must be a finite number of seconds ≥ 0"))
    }
}

/// `kneerig run`: on the lockstep clock, the config's profile to its end
/// on this thread's behalf ([`crate::run`]); on the paced clock, the served
/// process, its HTTP API and run manager, until SIGINT/SIGTERM
/// ([`crate::server`]). Returns the summary of the last run.
pub fn run_daemon(
    mut cfg: crate::config::LoadedConfig,
    overrides: crate::run::RunOverrides,
) -> Result<crate::run::RunSummary, crate::run::DaemonError> {
    match crate::run::apply_overrides(&mut cfg, &overrides)? {
        ClockMode::Lockstep => crate::run::run_lockstep(&cfg, &overrides),
        ClockMode::Paced => crate::server::serve_daemon(cfg, overrides),
    }
}

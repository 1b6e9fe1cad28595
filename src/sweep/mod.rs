//! `kneerig sweep`: the study's sensitivity analysis (RIG.md "Sensitivity
//! study") — extensor-mechanism parameters perturbed by a Latin hypercube,
//! one DKB per trial through the daemon's own loop on the lockstep clock,
//! Pearson r and least-squares slopes between inputs and outputs — on one
//! machine, or split into shards (`--shard K/N`) run as a Slurm job array
//! and merged (`kneerig sweep merge`).
//!
//! - [`problem`]: the problem file (parameters, distributions, protocol, outputs).
//! - [`design`]: Latin-hypercube sampling, inverse CDFs, designs made elsewhere (SALib).
//! - [`trial`]: one trial: the rig config with the sample set, the run, its outputs.
//! - [`outputs`]: the outputs of a trial's series at the problem's angles.
//! - [`store`]: the sweep's folder: manifest, one file per trial, resume, shards, merge.
//! - [`analysis`]: correlations and slopes, tables.
//! - [`results`]: the results folder written (tables, heatmaps).
//! - [`figures`]: the heatmap and scatter plots (SVG).
//! - [`run`]: the trials on all cores, with progress.
//! - [`cli`]: the `kneerig sweep` and `kneerig bench sweep` commands.
//! - [`mod@bench`]: the sweep's speed at 1 and more jobs.
//!
//! It depends only on the study, control, backend and sim-backend layers,
//! never on the HTTP server.

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod design;
pub mod error;
pub mod figures;
pub mod outputs;
pub mod problem;
pub mod results;
pub mod run;
pub mod store;
pub mod trial;

pub use error::SweepError;
pub use problem::Problem;

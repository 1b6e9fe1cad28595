//! The study's two protocols on the full knee model, run through the
//! daemon's own control loop on the lockstep clock (`kneerig sim isolated`,
//! `kneerig sim dkb`, `kneerig bench dkb`).
//!
//! Each run is an ordinary daemon run: the config (built-in
//! `configs/study/full-knee.toml` or `--config`) with the full knee, a
//! profile built from the protocol's boundary conditions (RIG.md), the
//! daemon's `prepare`, PID, phase lock and recorder, one MCAP recording.
//! The results are then read back from the recording (the P-F cell, the
//! uniaxial cell, the VIVO state, the tracker-derived kinematics and the
//! model-truth channel), binned and averaged.
//!
//! - [`setup`]: the study's rig config, patella height, profiles of the protocols.
//! - [`execute`]: one lockstep run with progress.
//! - [`parallel`]: a command's independent runs on several threads (`--jobs`).
//! - [`series`]: a recording read back as a 100 Hz series.
//! - [`isolated`], [`dkb`]: the two protocols and their analyses.
//! - [`report`]: the JSON shapes shared by both.
//! - [`table`]: the human-readable tables and the CSV files.
//! - [`mod@bench`]: where the time of the closed-loop DKB goes.

pub mod bench;
pub mod dkb;
pub mod error;
pub mod execute;
pub mod isolated;
pub mod parallel;
pub mod report;
pub mod series;
pub mod setup;
pub mod table;

pub use error::StudyError;
pub use setup::{Patella, StudyRig};

//! Shadow mode (`[shadow]`, `kneerig run --shadow`, docs/shadow.md): the
//! full knee model runs beside the rig, live, driven by what the rig
//! measured, and says when the rig and the model part ways.
//!
//! The loop's part is one non-blocking push per tick ([`feed`]); the model
//! runs on its own thread ([`thread`]), predicts what the cells and the
//! tracker should read ([`predict`]), records the predictions as
//! `/shadow/*` channels in the measured channels' schemas, and compares
//! them with the measurements ([`divergence`]) against the bounds of
//! [`config`]; the API shows its [`monitor`].

pub mod config;
pub mod divergence;
pub mod feed;
pub mod monitor;
pub mod predict;
pub mod thread;

pub use config::ShadowSection;
pub use feed::ShadowFeed;
pub use monitor::ShadowMonitor;
pub use thread::{PendingShadow, ReactionFlags, ShadowReport};

use crate::kinematics::CondyleParams;
use crate::recording::recorder::RecordSink;
use sim_backend::VivoProgram;
use sim_backend::knee::full::FullKneeParams;
use std::sync::Arc;

/// Why the shadow could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ShadowError {
    /// The shadow's knee could not be built (its geometry).
    #[error("the shadow's knee model (shadow.knee or sim.full_knee): {0}")]
    Knee(#[from] sim_backend::knee::full::GeometryError),
}

/// A shadow ready for its run: the loop's feed, the thread's end, and the
/// monitor the API reads.
#[derive(Debug)]
pub struct Shadow {
    /// For [`crate::run::runner::LoopIo::shadow`].
    pub feed: ShadowFeed,
    /// Start it with [`thread::start`] once the run's flags exist.
    pub pending: PendingShadow,
    /// Shared with the API.
    pub monitor: Arc<ShadowMonitor>,
}

/// Build the shadow of a run of `program`: the knee of `section.knee` (else
/// `default_knee`), lowest points on `condyles`, predictions into `records`.
pub fn build(
    section: &ShadowSection,
    default_knee: &FullKneeParams,
    program: VivoProgram,
    condyles: CondyleParams,
    lockstep: bool,
    records: Option<RecordSink>,
) -> Result<Shadow, ShadowError> {
    let knee = section.knee.clone().unwrap_or_else(|| default_knee.clone());
    let model = predict::ShadowModel::new(knee, program, condyles.clone())?;
    let monitor = Arc::new(ShadowMonitor::default());
    let (feed, input) = ShadowFeed::queue(section.queue_capacity, lockstep, Some(monitor.clone()));
    Ok(Shadow {
        feed,
        pending: PendingShadow {
            input,
            records,
            model,
            section: section.clone(),
            condyles,
            lockstep,
            monitor: monitor.clone(),
        },
        monitor,
    })
}

//! The physics of the knee rig, in-process: the quadriceps actuator's drive
//! train, the strap chain, the VIVO's stepping program and stages, the knee
//! under test and the sensors that measure it, all speaking the message
//! types of `firmware-protocol`.
//!
//! Every physics step is explicit: it takes its parameters and `dt` and
//! keeps its state in plain structs, so a rig built from the same parameters
//! and seed produces the same samples. Nothing here knows about the daemon.

pub mod chain;
pub mod delay;
pub mod drive;
pub mod error;
pub mod exact;
pub mod faults;
pub mod knee;
pub mod mesh;
pub mod noise;
pub mod params;
pub mod rig;
pub mod sensors;
pub mod stage;
pub mod vivo;

pub use error::ParamError;
pub use faults::{FaultKind, FaultSpec};
pub use params::RigParams;
pub use rig::{SimRig, SimSamples};
pub use vivo::{VivoProgram, VivoProgramKind};

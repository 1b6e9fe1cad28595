//! The knee rig's vocabulary: the typed messages that devices and the daemon
//! exchange (load samples, tracker frames, VIVO steps and state, actuator
//! commands, drive feedback, faults), and their wire encodings.
//!
//! This crate is `no_std` and never allocates, so that device firmware can
//! share it. Every byte layout is documented in `SPEC.md` beside this crate:
//!
//! - [`serial`]: COBS + CRC-32C frames of the DAQ board and tracker bridge,
//!   with a streaming decoder.
//! - [`can`]: classic CAN frames and the CiA 301 services (NMT, SYNC, EMCY,
//!   heartbeat); [`sdo`] expedited SDO with abort codes; [`pdo`] the drive's
//!   and the DAQ's PDO mappings and scaling.
//! - [`od`]: the object dictionary indices used.
//! - [`cia402`]: the drive state machine as pure logic.
//! - [`setup`]: the drive's cycle objects and stop option codes.
//! - [`cannelloni`]: CAN over UDP/TCP in the format of the cannelloni tool.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod can;
pub mod cannelloni;
pub mod cia402;
pub mod messages;
pub mod od;
pub mod pdo;
pub mod sdo;
pub mod serial;
pub mod setup;
mod wire;

pub use messages::*;

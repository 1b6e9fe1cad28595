//! The safety supervisor: limits, watchdogs and reactions, evaluated in the
//! loop thread every tick without allocating.
//!
//! - [`config`]: the `[safety]` section (limits, deadlines, ramp-down).
//! - [`cause`]: every fault cause with its detection, deadline and reaction.
//! - [`watchdog`]: freshness and frozen-value watchdogs.
//! - [`redundancy`]: the quadriceps cell against the tension from the
//!   drive's torque (drift of the single cell).
//! - [`state`]: states, transition records, fault log, status snapshot.
//! - [`supervisor`]: the state machine (idle, armed, running, holding,
//!   faulted, e-stopped) and its transitions.
//! - [`matrix`]: the fault matrix of `docs/faults.md`, generated from the code.

pub mod cause;
pub mod config;
pub mod matrix;
pub mod redundancy;
pub mod state;
pub mod supervisor;
pub mod watchdog;

pub use cause::{FaultCause, Reaction};
pub use config::SafetySection;
pub use supervisor::{
    Action, FaultLogEntry, Supervisor, SupervisorRecord, SupervisorSetup, SupervisorState, SupervisorStatus, TickInput,
};

#[cfg(test)]
mod tests;

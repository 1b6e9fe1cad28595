//! The control side of a run: the force PID, the phase lock to the VIVO,
//! the quadriceps profile and the run sequencer that turns it into a
//! setpoint, the tracking statistics, and the force-to-torque output of the
//! drive's torque modes. The real-time loop that ties them to a backend is
//! [`crate::run::runner`].

pub mod phase;
pub mod pid;
pub mod quad;
pub mod sequencer;
pub mod stats;
pub mod torque;

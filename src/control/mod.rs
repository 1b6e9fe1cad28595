//! The control side of the daemon: the force PID, the phase lock to the
//! VIVO, the run sequencer that turns a profile into a setpoint, the
//! tracking statistics, the force-to-torque output of the drive's torque
//! modes, and the real-time loop that ties them to a backend.

pub mod phase;
pub mod pid;
pub mod sequencer;
pub mod stats;
pub mod torque;

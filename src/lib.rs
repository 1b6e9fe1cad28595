//! kneerig: the hardware-in-the-loop controller daemon of a whole-knee test
//! rig (an AMTI VIVO joint simulator with a quadriceps ball-screw actuator).
//!
//! `kneerig run` ([`cli::run_daemon`]) either runs one config to its end on
//! the lockstep clock ([`run`]) or starts the served process ([`server`]:
//! run manager, HTTP API) on the paced clock. A run puts the physical rig
//! ([`hardware`]) or the simulated one behind one [`backend`] trait, closes
//! the quadriceps force loop ([`control`]) under the [`safety`] supervisor
//! and writes an MCAP [`recording`]. Each module uses only modules that do
//! not use it back (`tests/module_cycles.rs` checks every folder level). On
//! top of runs sit the study's commands ([`study`], [`sweep`], [`compare`]),
//! tuning ([`tune`]) and the benchmarks ([`mod@bench`]); [`shadow`] runs the
//! knee model beside the rig, live.

pub mod backend;
pub mod bench;
pub mod cli;
pub mod compare;
pub mod config;
pub mod control;
pub mod hardware;
pub mod kinematics;
pub mod profile;
pub mod recording;
pub mod rt;
pub mod run;
pub mod safety;
pub mod server;
pub mod shadow;
pub mod study;
pub mod sweep;
pub mod tune;

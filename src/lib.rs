//! kneerig: the hardware-in-the-loop controller daemon of a whole-knee test
//! rig (an AMTI VIVO joint simulator with a quadriceps ball-screw actuator).
//!
//! The daemon closes the quadriceps force loop phase-locked to the VIVO's
//! stepping commands, records everything to MCAP and serves an HTTP API. A
//! backend trait puts the physical rig or the in-process simulated rig
//! behind the same control code, chosen by config at run time.
//!
//! Layout: [`config`] and [`profile`] (what to run), [`backend`] (the rig),
//! [`control`] (PID, phase lock, sequencer, the real-time loop), [`rt`]
//! (scheduling, clocks, latency), [`hardware`] (the physical rig's links
//! and the rig emulator), [`record`] and [`recorder`] (MCAP),
//! [`safety`] (the supervisor: limits, watchdogs, reactions),
//! [`status`] and [`http`] (the API), [`daemon`] (wiring), [`mod@bench`],
//! [`study`] (the study's protocols on the full knee, `kneerig sim`),
//! [`sweep`] (the sensitivity study, `kneerig sweep`), [`tune`]
//! (Ziegler–Nichols tuning of the force loop), and [`cli`].

pub mod backend;
pub mod bench;
pub mod bench_http;
pub mod cli;
pub mod config;
pub mod control;
pub mod daemon;
pub mod derived;
pub mod hardware;
pub mod http;
pub mod kinematics;
pub mod mcaptools;
pub mod openapi;
pub mod profile;
pub mod record;
pub mod recorder;
pub mod rt;
pub mod runs;
pub mod safety;
pub mod serve;
pub mod status;
pub mod study;
pub mod sweep;
pub mod tune;

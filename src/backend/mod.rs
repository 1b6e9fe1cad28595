//! The rig backend interface: the one trait the control loop talks to,
//! whatever is behind it (the physical rig or the in-process simulation),
//! in the manner of probe-rs's `DebugProbe`: core methods required, optional
//! capabilities as default methods.
//!
//! The backend owns the rig's clock: [`RigBackend::sync`] brings the rig to
//! a given rig time and hands over what the devices said since the last
//! call. A simulated backend runs its physics up to that time (so in
//! lockstep the loop's tick is what advances simulated time); a hardware
//! backend drains what its I/O threads received.

pub mod bringup;
pub mod link;
pub mod sim;

pub use crate::rt::clocksync::ClockMaps;
pub use link::LinkStats;

use firmware_protocol::{
    ActuatorCommand, DeviceFault, DriveFeedback, PfLoadSample, QuadLoadSample, TrackerFrame, VivoState, VivoStep,
};
use serde::Serialize;

/// One message from the rig's devices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigEvent {
    /// Uniaxial (quadriceps) load cell sample.
    Quad(QuadLoadSample),
    /// Triaxial P-F cell sample.
    Pf(PfLoadSample),
    /// VIVO stepping command.
    Step(VivoStep),
    /// VIVO state: tibial 6-axis load and stage kinematics.
    Vivo(VivoState),
    /// One rigid body of a tracker frame.
    Tracker(TrackerFrame),
    /// Drive feedback.
    Drive(DriveFeedback),
    /// A device fault.
    Fault(DeviceFault),
}

/// What kind of backend it is and what it can do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct BackendInfo {
    /// Name in status and recordings.
    pub name: &'static str,
    /// Whether the backend can run on a lockstep clock (simulation only).
    pub lockstep: bool,
}

/// Model-only truths a simulated backend can report for recording.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Truth {
    /// Rig time of the truth (µs).
    pub t_us: u64,
    /// True quadriceps strap tension (N).
    pub quad_tension_n: f64,
    /// Strap chain stretch (mm).
    pub chain_stretch_mm: f64,
    /// True P-F force, patella frame [ml, ap, si] (N).
    pub pf_force_n: [f64; 3],
    /// Patellar tendon tension (N).
    pub patellar_tendon_n: f64,
    /// Quadriceps path length (mm).
    pub quad_path_mm: f64,
    /// Strap wrap contact force (N).
    pub wrap_force_n: f64,
    /// T-F contact force, [medial, lateral] (N).
    pub tf_contact_n: [f64; 2],
    /// True flexion (deg).
    pub flexion_deg: f64,
    /// Carriage position (mm).
    pub carriage_mm: f64,
    /// T-F compressive load: the T-F contact force along the tibia's −z (N;
    /// the full knee only, else `null`).
    pub tf_compression_n: Option<f64>,
}

/// A backend failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The backend cannot do what was asked.
    #[error("the {backend} backend does not support {what}")]
    Unsupported {
        /// Backend name.
        backend: &'static str,
        /// The capability.
        what: &'static str,
    },
    /// A device link failed.
    #[error("link to {device} failed: {reason}")]
    Link {
        /// The device.
        device: &'static str,
        /// Why.
        reason: String,
    },
}

/// The rig as the control loop sees it.
pub trait RigBackend: Send {
    /// What it is.
    fn info(&self) -> BackendInfo;

    /// Bring the rig to rig time `t_us` (µs since the loop started) and hand
    /// every message the devices produced since the last call to `sink`, in
    /// order. Must not block beyond the I/O it owns, nor allocate per call.
    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError>;

    /// Send the actuator command for this tick.
    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError>;

    /// Enable or disable the actuator's power stage.
    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError>;

    /// Disable the fast way, for the e-stop and the supervisor's *disable*
    /// reactions: a drive's quick stop (its quick-stop ramp, then power off
    /// as its 0x605A option code says). By default the same as
    /// `set_enabled(false)`; `set_enabled(true)` ends it.
    fn quick_stop(&mut self) -> Result<(), BackendError> {
        self.set_enabled(false)
    }

    /// Model-only truths, for a simulated backend.
    fn truth(&self) -> Option<Truth> {
        None
    }

    /// What the backend did to bring its devices up (one step per line),
    /// stored in the recording's metadata.
    fn startup_log(&self) -> Option<String> {
        None
    }

    /// The bring-up steps, for a backend that brings devices up (recorded
    /// as `bring_up` events and shown in the status).
    fn bringup(&self) -> &[bringup::BringUpStep] {
        &[]
    }

    /// Device stamp → aligned loop time per serial device, as of the last
    /// `sync` (identity where the devices share the loop's clock, as on
    /// the simulated rig).
    fn clock_maps(&self) -> ClockMaps {
        ClockMaps::default()
    }

    /// Link statistics, for a backend with device links.
    fn link_stats(&self) -> Option<LinkStats> {
        None
    }

    /// Inject a fault (simulated backends only).
    fn inject_fault(&mut self, spec: &sim_backend::FaultSpec) -> Result<(), BackendError> {
        let _ = spec;
        Err(BackendError::Unsupported {
            backend: self.info().name,
            what: "fault injection",
        })
    }

    /// Tare the quadriceps cell (zero its amplifier at the present
    /// reading). The loop only asks with the drive disabled.
    fn tare_quad(&mut self) -> Result<(), BackendError> {
        Err(BackendError::Unsupported {
            backend: self.info().name,
            what: "taring the quadriceps cell",
        })
    }

    /// The faults injected so far (simulated backends); called once a run
    /// has ended, so it may allocate.
    fn injected_faults(&self) -> Vec<sim_backend::FaultSpec> {
        Vec::new()
    }

    /// Stop the rig's devices (drive disabled, streams stopped).
    fn shutdown(&mut self) -> Result<(), BackendError> {
        self.set_enabled(false)
    }
}

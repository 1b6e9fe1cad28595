//! The simulated rig as a backend: `sim-backend`'s [`SimRig`] behind the
//! [`RigBackend`] trait, selected at run time by the config. Its physics
//! advance to whatever rig time the loop asks for, so it runs on both clocks.

use super::{BackendError, BackendInfo, RigBackend, RigEvent, Truth};
use firmware_protocol::ActuatorCommand;
use sim_backend::rig::SimMessage;
use sim_backend::{FaultSpec, ParamError, RigParams, SimRig, VivoProgram};

/// The simulated backend.
#[derive(Debug)]
pub struct SimBackend {
    rig: SimRig,
}

impl SimBackend {
    /// A simulated rig running `program` with noise seed `seed`.
    pub fn new(params: RigParams, program: VivoProgram, seed: u64) -> Result<Self, ParamError> {
        Ok(SimBackend {
            rig: SimRig::new(params, program, seed)?,
        })
    }

    /// A simulated rig whose full knee runs on prebuilt, shared geometry.
    pub fn with_knee_geometry(
        params: RigParams,
        program: VivoProgram,
        seed: u64,
        geo: std::sync::Arc<sim_backend::knee::full::KneeGeometry>,
    ) -> Result<Self, ParamError> {
        Ok(SimBackend {
            rig: SimRig::with_full_knee_geometry(params, program, seed, geo)?,
        })
    }

    /// The rig inside.
    pub fn rig(&self) -> &SimRig {
        &self.rig
    }

    /// The rig inside, for tests and fault injection.
    pub fn rig_mut(&mut self) -> &mut SimRig {
        &mut self.rig
    }
}

impl From<SimMessage> for RigEvent {
    fn from(m: SimMessage) -> Self {
        match m {
            SimMessage::Quad(s) => RigEvent::Quad(s),
            SimMessage::Pf(s) => RigEvent::Pf(s),
            SimMessage::Step(s) => RigEvent::Step(s),
            SimMessage::Vivo(s) => RigEvent::Vivo(s),
            SimMessage::Tracker(s) => RigEvent::Tracker(s),
            SimMessage::Drive(s) => RigEvent::Drive(s),
        }
    }
}

impl RigBackend for SimBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            name: "sim",
            lockstep: true,
        }
    }

    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        self.rig.advance_to(t_us, &mut |m| sink(m.into()));
        if let Some(f) = self.rig.take_device_fault() {
            sink(RigEvent::Fault(f));
        }
        Ok(())
    }

    fn inject_fault(&mut self, spec: &FaultSpec) -> Result<(), BackendError> {
        self.rig.inject(*spec).map_err(|reason| BackendError::Link {
            device: "sim",
            reason: reason.to_string(),
        })
    }

    fn tare_quad(&mut self) -> Result<(), BackendError> {
        self.rig.tare_quad();
        Ok(())
    }

    fn injected_faults(&self) -> Vec<FaultSpec> {
        self.rig.faults().to_vec()
    }

    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        self.rig.command(cmd);
        Ok(())
    }

    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        self.rig.set_enabled(enabled);
        Ok(())
    }

    fn truth(&self) -> Option<Truth> {
        let t = self.rig.truth();
        let k = t.knee;
        Some(Truth {
            t_us: self.rig.time_us(),
            quad_tension_n: t.quad_tension_n,
            chain_stretch_mm: t.chain_stretch_mm,
            pf_force_n: k.pf_force_n,
            patellar_tendon_n: k.patellar_tendon_n,
            quad_path_mm: k.quad_path_mm,
            wrap_force_n: k.wrap_force_n,
            tf_contact_n: k.tf_contact_n,
            flexion_deg: k.tf_kinematics[0],
            carriage_mm: t.drive.position_mm(&self.rig.params().drive),
            tf_compression_n: t.tf_compression_n,
        })
    }
}

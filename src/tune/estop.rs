//! The daemon's e-stop during a tuning experiment: a backend wrapper that
//! reads the e-stop latch before every tick's sync and, once it is set,
//! disables the actuator and fails the tick, so the experiment aborts
//! (its abort path disables the actuator again) within one period. Every
//! other call goes straight to the wrapped backend.

use crate::backend::{BackendError, BackendInfo, LinkStats, RigBackend, RigEvent, Truth};
use firmware_protocol::ActuatorCommand;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A backend that stops at the e-stop latch (see the module doc).
pub struct EStopWatch {
    inner: Box<dyn RigBackend>,
    /// The daemon's e-stop latch, set by `POST /api/v1/estop`.
    latch: Arc<AtomicBool>,
}

impl EStopWatch {
    /// `inner`, stopped once `latch` is set.
    pub fn new(inner: Box<dyn RigBackend>, latch: Arc<AtomicBool>) -> Self {
        EStopWatch { inner, latch }
    }
}

impl RigBackend for EStopWatch {
    fn info(&self) -> BackendInfo {
        self.inner.info()
    }
    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        if self.latch.load(Ordering::SeqCst) {
            let _ = self.inner.set_enabled(false);
            return Err(BackendError::Link {
                device: "e-stop",
                reason: "the e-stop was pressed; the actuator is disabled".into(),
            });
        }
        self.inner.sync(t_us, sink)
    }
    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        self.inner.command(cmd)
    }
    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        if enabled && self.latch.load(Ordering::SeqCst) {
            return self.inner.set_enabled(false);
        }
        self.inner.set_enabled(enabled)
    }
    fn truth(&self) -> Option<Truth> {
        self.inner.truth()
    }
    fn startup_log(&self) -> Option<String> {
        self.inner.startup_log()
    }
    fn bringup(&self) -> &[crate::backend::bringup::BringUpStep] {
        self.inner.bringup()
    }
    fn link_stats(&self) -> Option<LinkStats> {
        self.inner.link_stats()
    }
    fn inject_fault(&mut self, spec: &sim_backend::FaultSpec) -> Result<(), BackendError> {
        self.inner.inject_fault(spec)
    }
    fn tare_quad(&mut self) -> Result<(), BackendError> {
        self.inner.tare_quad()
    }
    fn injected_faults(&self) -> Vec<sim_backend::FaultSpec> {
        self.inner.injected_faults()
    }
    fn shutdown(&mut self) -> Result<(), BackendError> {
        self.inner.shutdown()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::sim::SimBackend;

    #[test]
    fn the_latch_fails_the_next_tick_and_keeps_the_actuator_off() {
        let sim = SimBackend::new(Default::default(), sim_backend::VivoProgram::hold(30.0, 0.05, 0), 1).unwrap();
        let latch = Arc::new(AtomicBool::new(false));
        let mut b = EStopWatch::new(Box::new(sim), latch.clone());
        b.set_enabled(true).unwrap();
        b.sync(1000, &mut |_| {}).unwrap();
        latch.store(true, Ordering::SeqCst);
        assert!(b.sync(2000, &mut |_| {}).is_err());
        b.set_enabled(true).unwrap();
        let mut enabled = None;
        // The drive reports its state each tick; past the latch it is off.
        b.latch.store(false, Ordering::SeqCst);
        for t in 3..60u64 {
            b.sync(t * 1000, &mut |ev| {
                if let RigEvent::Drive(d) = ev {
                    enabled = Some(d.statusword & firmware_protocol::statusword::OPERATION_ENABLED != 0);
                }
            })
            .unwrap();
        }
        assert_eq!(enabled, Some(false));
    }
}

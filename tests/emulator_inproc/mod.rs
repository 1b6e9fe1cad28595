//! The rig emulator in-process for the hardware tests: a `[hardware]`
//! section with generous timeouts, the emulator serving one session on a
//! thread (loopback TCP, ptys in a temporary folder).
#![allow(dead_code)]

use kneerig::hardware::config::HardwareSection;
use kneerig::hardware::emulator::{Emulator, EmulatorSetup, FaultPlan, SessionReport};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread::JoinHandle;

/// Timeouts for a loaded CI machine (nothing here asserts on durations).
pub fn generous(hw: &mut HardwareSection) {
    hw.drive.sdo_timeout_ms = 10_000;
    hw.drive.step_timeout_ms = 10_000;
    hw.drive.heartbeat_timeout_ms = 10_000;
    hw.daq.timeout_ms = 10_000;
    hw.tracker.timeout_ms = 10_000;
    hw.guard.heartbeat_ms = 50;
    hw.guard.drive_timeout_ms = 10_000;
}

/// The emulator on a thread, with `hw` edited by `edit` first (its
/// gateway then set to the bound port): the section to connect with, the
/// stop flag and the thread giving the session reports.
pub fn emulator_with(
    dir: &std::path::Path,
    faults: FaultPlan,
    edit: impl FnOnce(&mut HardwareSection),
) -> (HardwareSection, Arc<AtomicBool>, JoinHandle<Vec<SessionReport>>) {
    let mut hw = HardwareSection::default();
    generous(&mut hw);
    hw.can.gateway = "127.0.0.1:0".parse().unwrap();
    hw.daq.port = dir.join("daq");
    hw.tracker.port = dir.join("tracker");
    edit(&mut hw);
    let setup = EmulatorSetup {
        hardware: hw.clone(),
        sim: sim_backend::RigParams::default(),
        program: sim_backend::VivoProgram::hold(30.0, 0.1, 1),
        seed: 1,
        period_us: 1000,
        faults,
        once: true,
    };
    let mut emu = Emulator::bind(setup).unwrap();
    hw.can.gateway = emu.gateway().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let h = std::thread::spawn(move || emu.serve(&s2).unwrap());
    (hw, stop, h)
}

/// [`emulator_with`] the defaults.
pub fn emulator(
    dir: &std::path::Path,
    faults: FaultPlan,
) -> (HardwareSection, Arc<AtomicBool>, JoinHandle<Vec<SessionReport>>) {
    emulator_with(dir, faults, |_| {})
}

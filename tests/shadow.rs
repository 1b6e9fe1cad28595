//! Shadow mode against the rig emulator in-process (the hardware backend
//! over loopback CAN and ptys, on the lockstep clock so that nothing
//! depends on the host's load): the emulator carries the full knee, the
//! shadow runs its own beside the loop. With the same knee on both sides
//! the divergence stays within its bounds through a whole (short) DKB;
//! with a different knee on the emulator (patella alta against the
//! shadow's neutral), or a drifting P-F cell, the warning names the
//! channel within one VIVO cycle, by recorded rig time. A shadowed
//! recording alone gives `kneerig compare` its four tables.

#[path = "emulator_inproc/mod.rs"]
mod emulator_inproc;

use kneerig::config::LoadedConfig;
use kneerig::hardware::emulator::{Emulator, EmulatorSetup, FaultPlan};
use kneerig::run::{RunOverrides, RunSummary};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// One cycle of the DKB's cosine 0–80° at 0.1 Hz (10 s) under 500 N.
const PROFILE: &str = "name = \"shadow-dkb-short\"\ndescription = \"DKB 0–80°, 0.1 Hz, 1 cycle, 500 N\"\n\
[vivo]\nmotion = { kind = \"cosine\", min_deg = 0.0, max_deg = 80.0 }\nfrequency_hz = 0.1\ncycles = 1\n\
steps_per_cycle = 1000\ncompression_n = 200.0\nie_locked = true\nstart_delay_s = 3.0\n\
[quad]\nkind = \"constant\"\nforce_n = 500.0\n";

/// VIVO cycle of [`PROFILE`] (s).
const CYCLE_S: f64 = 10.0;
/// Rig time at which [`PROFILE`]'s VIVO starts its program (s).
const START_DELAY_S: f64 = 3.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// configs/emulated-rig.toml in `dir` on the lockstep clock with the full
/// knee on the emulator (its patellar tendon `emu_tendon_mm`) and the
/// shadow on with a neutral patella (60 mm).
fn config(dir: &Path, emu_tendon_mm: f64) -> LoadedConfig {
    let profile = dir.join("profile.toml");
    std::fs::write(&profile, PROFILE).unwrap();
    let text = std::fs::read_to_string(root().join("configs/emulated-rig.toml")).unwrap();
    let text = text
        .replace("profiles/dkb-500-short.toml", &profile.display().to_string())
        .replace("clock = \"paced\"", "clock = \"lockstep\"")
        .replace("127.0.0.1:20000", "127.0.0.1:0")
        .replace("127.0.0.1:8080", "127.0.0.1:0")
        .replace(
            "data_dir = \"data\"",
            &format!("data_dir = \"{}\"", dir.join("data").display()),
        )
        .replace("/tmp/kneerig-daq", &dir.join("daq").display().to_string())
        .replace("/tmp/kneerig-tracker", &dir.join("tracker").display().to_string())
        .replace("heartbeat_timeout_ms = 2000", "heartbeat_timeout_ms = 20000")
        .replace("drive_timeout_ms = 1000", "drive_timeout_ms = 20000")
        .replace("lockstep_timeout_ms = 10000", "lockstep_timeout_ms = 60000");
    let text = format!(
        "{text}\n[sim]\nknee_model = \"full\"\n\n[sim.full_knee]\npatellar_tendon_mm = {emu_tendon_mm}\n\n\
         [shadow]\nenabled = true\n\n[shadow.knee]\npatellar_tendon_mm = 60.0\n"
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    LoadedConfig::load(&path).unwrap()
}

/// The emulator serving one session on a thread (its simulated rig with
/// `faults` injected), the config's gateway set to the port it bound; then
/// the daemon's lockstep run of the config.
fn run(mut cfg: LoadedConfig, faults: &[&str]) -> RunSummary {
    let profile = kneerig::profile::LoadedProfile::load(&cfg.profile_path()).unwrap();
    let mut hw = cfg.config.hardware.clone();
    emulator_inproc::generous(&mut hw);
    let mut sim = cfg.config.sim.clone();
    sim.faults = faults
        .iter()
        .map(|f| sim_backend::FaultSpec::parse(f).unwrap())
        .collect();
    let setup = EmulatorSetup {
        hardware: hw.clone(),
        sim,
        program: profile.profile.vivo,
        seed: 3,
        period_us: cfg.config.loop_.period_us,
        faults: FaultPlan::default(),
        once: true,
    };
    let mut emu = Emulator::bind(setup).unwrap();
    hw.can.gateway = emu.gateway().unwrap();
    cfg.config.hardware = hw;
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    let h = std::thread::spawn(move || emu.serve(&s2).unwrap());
    let summary = kneerig::run::run_lockstep(&cfg, &RunOverrides::default()).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    h.join().unwrap();
    eprintln!("shadow: {:?}", summary.shadow);
    summary
}

#[test]
fn same_knee_stays_within_bounds_through_a_dkb_and_compares_from_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), 60.0);
    let s = run(cfg, &[]);
    assert_eq!(s.state, "done", "{s:?}");
    let sh = s.shadow.as_ref().expect("a shadow report");
    // The whole phase-locked cycle was compared, at 100 Hz.
    assert!(sh.evaluations as f64 >= 0.9 * CYCLE_S * 100.0, "{sh:?}");
    assert_eq!(sh.skipped, 0);
    assert!(
        sh.warnings.is_empty(),
        "same knee, yet warnings: {:#?}\n{:?}",
        sh.warnings,
        sh.max_rmse
    );
    // Experiment and model from the one recording: the four tables.
    let out = dir.path().join("compare");
    let input = kneerig::compare::Input {
        condition: Some("neutral".into()),
        path: s.recording.clone().unwrap(),
    };
    let r = kneerig::compare::run_shadowed(&input, &out).unwrap();
    assert_eq!(
        r.tables.len(),
        4,
        "{:?}",
        r.tables.iter().map(|t| &t.id).collect::<Vec<_>>()
    );
    assert_eq!(r.model[0].backend.as_deref(), Some("shadow"));
    assert_eq!(r.experiment[0].backend.as_deref(), Some("hardware"));
}

#[test]
fn a_different_knee_warns_within_the_first_cycle_naming_a_patellofemoral_channel() {
    let dir = tempfile::tempdir().unwrap();
    // The emulator's knee: patella alta (at RIG.md's Blackburne–Peel
    // height, the calibrated set's 67.4 mm tendon: docs/knee-model.md §4
    // "Fifth pass"; with the listed 80 mm that set faults the supervisor's
    // force-rate limit as the strap takes up its slack, 134 kN/s at
    // 0.96 s); the shadow's: neutral.
    let cfg = config(dir.path(), 67.4);
    let s = run(cfg, &[]);
    let sh = s.shadow.as_ref().expect("a shadow report");
    let first = sh
        .warnings
        .first()
        .unwrap_or_else(|| panic!("no warning: {:?}", sh.max_rmse));
    assert!(
        first.channel.starts_with("pf"),
        "the first warning names {}, not a P-F channel: {:#?}",
        first.channel,
        sh.warnings
    );
    assert_eq!(first.cycle, Some(0), "{first:?}");
    assert!(first.rig_time_s - START_DELAY_S < CYCLE_S, "{first:?}");
}

#[test]
fn a_drifting_pf_cell_warns_within_a_cycle_naming_its_axis() {
    let dir = tempfile::tempdir().unwrap();
    // The P-F cell's A-P axis drifts by 100 N/s from 8 s of rig time.
    let at_s = 8.0;
    let cfg = config(dir.path(), 60.0);
    let s = run(cfg, &["pf_drift@8*100"]);
    let sh = s.shadow.as_ref().expect("a shadow report");
    let first = sh
        .warnings
        .first()
        .unwrap_or_else(|| panic!("no warning: {:?}", sh.max_rmse));
    assert_eq!(first.channel, "pf.ap_n", "{:#?}", sh.warnings);
    assert!(first.rig_time_s >= at_s, "{first:?}");
    assert!(first.rig_time_s - at_s < CYCLE_S, "{first:?}");
    assert!(first.diff > 0.0, "{first:?}");
}

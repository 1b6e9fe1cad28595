//! End to end: the study's protocols on the emulated rig (the hardware
//! backend against `kneerig emulate`, real ptys and loopback CAN, on the
//! lockstep clock so the result does not depend on the host's load) as the
//! experiment, and the same protocols on the simulated rig (another noise
//! seed) as the model. Both sides carry the same knee model, so `kneerig
//! compare` must produce all four tables with every cell finite and small
//! kinematics RMSEs. The protocols are shortened: a 2-cycle DKB at 0.1 Hz
//! and isolated loading at 15 and 30° with 2 cycles at 0.25 Hz.

#[path = "hardware_common/mod.rs"]
mod hardware_common;

#[path = "compare_common/mod.rs"]
mod compare_common;

use serde_json::Value;
use std::path::{Path, PathBuf};

fn dkb_profile() -> String {
    "name = \"e2e-dkb-neutral\"\ndescription = \"DKB 0–80°, 0.1 Hz, 2 cycles, 500 N\"\n\
     [vivo]\nmotion = { kind = \"cosine\", min_deg = 0.0, max_deg = 80.0 }\nfrequency_hz = 0.1\ncycles = 2\n\
     steps_per_cycle = 1000\ncompression_n = 200.0\nie_locked = true\nstart_delay_s = 3.0\n\
     [quad]\nkind = \"constant\"\nforce_n = 500.0\n"
        .into()
}

fn isolated_profile(flexion: u32) -> String {
    format!(
        "name = \"e2e-isolated-{flexion}\"\ndescription = \"isolated loading at {flexion}°, 0.25 Hz, 2 cycles\"\n\
         [vivo]\nmotion = {{ kind = \"hold\", flexion_deg = {flexion}.0 }}\nfrequency_hz = 0.25\ncycles = 2\n\
         steps_per_cycle = 1000\ncompression_n = 200.0\nie_locked = false\nstart_delay_s = 3.0\n\
         [quad]\nkind = \"cosine\"\nmin_n = 100.0\nmax_n = 1000.0\n"
    )
}

/// One run of `profile` on `backend` in a folder of its own: the recording.
fn run(dir: &Path, name: &str, profile: &str, backend: &str) -> PathBuf {
    let d = dir.join(format!("{name}-{backend}"));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("profile.toml");
    std::fs::write(&p, profile).unwrap();
    let short = hardware_common::root().join("configs/profiles/dkb-500-short.toml");
    // The drive's and the master's guarding deadlines made generous: the
    // test shares a loaded CPU, and lockstep makes the result independent of
    // stalls as long as no guard fires.
    let s = hardware_common::setup_with(&d, backend, |t| {
        t.replace(&short.display().to_string(), &p.display().to_string())
            .replace("heartbeat_timeout_ms = 2000", "heartbeat_timeout_ms = 20000")
            .replace("drive_timeout_ms = 1000", "drive_timeout_ms = 20000")
    });
    let summary: Value = if backend == "hardware" {
        // The emulator's rig carries the noise: seed 3.
        let _emu = hardware_common::start_emulator(&s, &["--seed", "3"]);
        hardware_common::run_daemon_lockstep(&s, &d).summary
    } else {
        let out = compare_common::kneerig(&[
            "run",
            "--clock",
            "lockstep",
            "--json",
            "--seed",
            "2",
            "--config",
            s.config.to_str().unwrap(),
            "--data-dir",
            d.to_str().unwrap(),
        ]);
        serde_json::from_str(&out).unwrap()
    };
    assert_eq!(summary["state"], "done", "{name} on {backend}: {summary}");
    assert_eq!(summary["backend"], backend);
    PathBuf::from(summary["recording"].as_str().unwrap())
}

#[test]
fn emulated_rig_against_simulated_rig_gives_four_finite_tables_and_small_kinematics_rmses() {
    let dir = tempfile::tempdir().unwrap();
    let mut exp = Vec::new();
    let mut model = Vec::new();
    let runs = [
        ("dkb", dkb_profile()),
        ("iso15", isolated_profile(15)),
        ("iso30", isolated_profile(30)),
    ];
    for (name, profile) in &runs {
        exp.push(run(dir.path(), name, profile, "hardware"));
        model.push(run(dir.path(), name, profile, "sim"));
    }
    let r = compare_common::compare(
        &compare_common::args(&exp),
        &compare_common::args(&model),
        &dir.path().join("out"),
    );
    for id in ["table1", "table2", "table3", "table4"] {
        let t = compare_common::table(&r, id);
        let rows = t["rows"].as_array().unwrap();
        assert!(!rows.is_empty(), "{id} is empty");
        let columns: Vec<&str> = t["columns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap())
            .collect();
        let col = |name: &str| columns.iter().position(|c| *c == name).unwrap();
        let (nrmse, normaliser) = (col("nRMSE (%)"), col("normaliser"));
        for row in rows {
            let cells = row.as_array().unwrap();
            for (k, cell) in cells.iter().enumerate() {
                if cell.is_string() {
                    continue;
                }
                // The P-F cell's M-L and S-I at the isolated quadriceps peaks
                // are the cells' noise about 0 N; with seeded noise the
                // experiment's means at 15° and 30° can be the same number,
                // and then nRMSE (over their range) is undefined: null, with
                // the normaliser shown as 0. Every other cell is a number.
                if k == nrmse && cell.is_null() && cells[normaliser].as_f64() == Some(0.0) {
                    continue;
                }
                let v = cell.as_f64().unwrap_or(f64::NAN);
                assert!(v.is_finite(), "{id} {row} column {}: {cell}", t["columns"][k]);
            }
        }
    }
    assert_eq!(r["experiment"][0]["backend"], "hardware");
    assert_eq!(r["model"][0]["backend"], "sim");
    // The kinematics: the same knee on both sides, so the differences are
    // the tracker's noise (two seeds) averaged over cycles and bins, and the
    // two loops' small tracking differences.
    let t2 = compare_common::table(&r, "table2");
    let (rmse, unit) = (compare_common::col(t2, "RMSE"), compare_common::col(t2, "unit"));
    for row in t2["rows"].as_array().unwrap() {
        let v = row[rmse].as_f64().unwrap();
        let limit = 0.5;
        eprintln!("{} {}: RMSE {v:.4} {}", row[0], row[1], row[unit]);
        assert!(v < limit, "{row}: RMSE {v} ≥ {limit}");
    }
}

//! `kneerig tune` on the simulated rig at 30° and 60° flexion, unattended
//! on the lockstep clock: it stays in its force band, writes a tuning file,
//! and the PID it yields meets the study's tracking targets (judged from
//! the recordings of lockstep runs whose configs refer to that file).

mod common;

use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn tune(config: &Path, out: &Path, extra: &[&str]) -> Value {
    let o = kneerig()
        .arg("tune")
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .arg("--json")
        .args(extra)
        .output()
        .expect("kneerig runs");
    assert!(
        o.status.success(),
        "tune failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

/// A copy of `configs/NAME` in `dir` that uses `tuning` and the shipped
/// profile, with `extra_pid` lines added to `[control.pid]`.
fn config_with_tuning(dir: &Path, name: &str, tuning: &Path, extra_pid: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs").join(name)).unwrap();
    let profiles = root().join("configs/profiles");
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("tuning =") {
                format!("tuning = {:?}", tuning.display().to_string())
            } else if let Some(p) = l.strip_prefix("profile = \"profiles/") {
                format!(
                    "profile = {:?}",
                    profiles.join(p.trim_end_matches('"')).display().to_string()
                )
            } else if l == "[control.pid]" {
                format!("{l}\n{extra_pid}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn metadata(bytes: &[u8]) -> std::collections::BTreeMap<String, String> {
    let s = mcap::Summary::read(bytes).unwrap().expect("summary");
    mcap::read::metadata(bytes, &s.metadata_indexes[0]).unwrap().metadata
}

fn check_tuning(r: &Value, flexion: f64) {
    for k in ["ku", "tu_s", "kp", "ki", "kd", "rule", "cycles_used"] {
        assert!(!r[k].is_null(), "--json lacks {k}: {r}");
    }
    assert_eq!(r["flexion_deg"], flexion);
    assert_eq!(r["backend"], "sim");
    assert_eq!(r["clock"], "lockstep");
    assert_eq!(r["rule"], "no-overshoot");
    assert_eq!(r["cycles_used"], 10);
    // Stayed inside preload ± band the whole experiment.
    let (lo, hi) = (r["band_n"][0].as_f64().unwrap(), r["band_n"][1].as_f64().unwrap());
    let (fmin, fmax) = (
        r["force_range_n"][0].as_f64().unwrap(),
        r["force_range_n"][1].as_f64().unwrap(),
    );
    assert!(
        lo <= fmin && fmax <= hi,
        "force {fmin}..{fmax} outside the band {lo}..{hi}"
    );
    assert!(r["max_force_seen_n"].as_f64().unwrap() <= 600.0);
    // A sane ultimate point for a 250 N/mm chain behind an 80 Hz drive
    // loop with ~1 ms latency: Tu of a few tens of ms, Ku of order 1.
    let (ku, tu) = (r["ku"].as_f64().unwrap(), r["tu_s"].as_f64().unwrap());
    assert!((0.5..5.0).contains(&ku), "Ku {ku}");
    assert!((0.005..0.05).contains(&tu), "Tu {tu}");
    assert!(r["relay"]["consistent"].as_bool().unwrap());
    let step = &r["step_response"];
    assert!(step["rise_time_s"].as_f64().unwrap() < 0.1, "{step}");
    assert!(step["steady_state_error_n"].as_f64().unwrap().abs() < 2.0, "{step}");
    assert!(!step["settling_time_s"].is_null(), "{step}");
}

fn tracks(config: &Path, data: &Path, limit_n: f64) -> (f64, std::collections::BTreeMap<String, String>) {
    let summary = run_lockstep(config, data, &[]);
    assert_eq!(summary["state"], "done");
    let bytes = read_file(Path::new(summary["recording"].as_str().unwrap()));
    let (rmse, ..) = tracking(&bytes);
    assert!(rmse <= limit_n, "{}: RMSE {rmse:.3} N > {limit_n} N", config.display());
    (rmse, metadata(&bytes))
}

#[test]
fn tuning_at_30_degrees_meets_the_dkb_and_isolated_targets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim-30.toml");
    let r = tune(&root().join("configs/sim-isolated-30.toml"), &out, &["--flexion", "30"]);
    check_tuning(&r, 30.0);
    let file = std::fs::read_to_string(&out).unwrap();
    assert!(file.contains("[gains]") && file.contains("[ultimate]") && file.contains("[provenance]"));

    let dkb = config_with_tuning(dir.path(), "sim-dkb.toml", &out, "");
    let (rmse, meta) = tracks(&dkb, dir.path(), 5.0);
    eprintln!("DKB with the 30° tuning: RMSE {rmse:.3} N");
    assert_eq!(meta["gains_source"], "tuning");
    assert_eq!(meta["tuning_file"], out.display().to_string());
    let pid: Value = serde_json::from_str(&meta["pid"]).unwrap();
    assert_eq!(pid["kp"].as_f64(), r["kp"].as_f64());
    assert_eq!(pid["ff1"], 0.004, "ff1 stays as configured");

    let iso = config_with_tuning(dir.path(), "sim-isolated-30.toml", &out, "");
    let (rmse, _) = tracks(&iso, dir.path(), 10.0);
    eprintln!("isolated 30° with the 30° tuning: RMSE {rmse:.3} N");
}

#[test]
fn tuning_at_60_degrees_meets_the_isolated_target_with_a_hand_override() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim-60.toml");
    let r = tune(&root().join("configs/sim-isolated-60.toml"), &out, &[]);
    check_tuning(&r, 60.0);
    // kd set by hand overrides the file's; the recording says so.
    let iso = config_with_tuning(dir.path(), "sim-isolated-60.toml", &out, "kd = 0.0");
    let (rmse, meta) = tracks(&iso, dir.path(), 10.0);
    eprintln!("isolated 60° with the 60° tuning, kd = 0 by hand: RMSE {rmse:.3} N");
    assert_eq!(meta["gains_source"], "tuning+hand");
    assert_eq!(meta["gains_overridden"], "kd");
    let pid: Value = serde_json::from_str(&meta["pid"]).unwrap();
    assert_eq!(pid["kd"], 0.0);
    assert_eq!(pid["ki"].as_f64(), r["ki"].as_f64());
}

#[test]
fn ultimate_gain_method_and_rules_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("u.toml");
    let r = tune(
        &root().join("configs/sim-isolated-30.toml"),
        &out,
        &[
            "--method",
            "ultimate",
            "--rule",
            "classic-pid",
            "--preload",
            "250",
            "--no-step-report",
        ],
    );
    assert_eq!(r["method"], "ultimate");
    assert_eq!(r["rule"], "classic-pid");
    assert_eq!(r["preload_n"], 250.0);
    let (ku, tu) = (r["ku"].as_f64().unwrap(), r["tu_s"].as_f64().unwrap());
    assert!((r["kp"].as_f64().unwrap() - 0.6 * ku).abs() < 1e-9);
    assert!((r["ki"].as_f64().unwrap() - 0.6 * ku / (tu / 2.0)).abs() < 1e-6);
    assert!((0.5..5.0).contains(&ku) && (0.005..0.05).contains(&tu), "{r}");
    let (lo, hi) = (r["band_n"][0].as_f64().unwrap(), r["band_n"][1].as_f64().unwrap());
    assert!(r["force_range_n"][0].as_f64().unwrap() >= lo && r["force_range_n"][1].as_f64().unwrap() <= hi);
    assert!(r["step_response"].is_null());
}

#[test]
fn bad_tune_settings_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let o = kneerig()
        .args(["tune", "--config"])
        .arg(root().join("configs/sim-isolated-30.toml"))
        .arg("--out")
        .arg(dir.path().join("x.toml"))
        .args(["--preload", "580"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("tune.band_n") && e.contains("max_force_n"), "{e}");
    assert!(!dir.path().join("x.toml").exists());
}

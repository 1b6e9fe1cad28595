//! Helpers of the `kneerig compare` tests: short study runs on the
//! simulated rig (the built-in full-knee config with a chosen noise seed),
//! the binary's JSON, table lookups, and the external tools' policy
//! (missing under `CI=true` fails, else skips with a reason).
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Run the binary; panics with its stderr unless it succeeds.
pub fn kneerig(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_kneerig")).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "kneerig {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The built-in study config with noise seed `seed`, written to `dir`.
pub fn study_config(dir: &Path, seed: u64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/study/full-knee.toml")).unwrap();
    assert!(text.contains("seed = 1\n"));
    let p = dir.join(format!("study-seed-{seed}.toml"));
    std::fs::write(&p, text.replace("seed = 1\n", &format!("seed = {seed}\n"))).unwrap();
    p
}

/// A short DKB (2 cycles at 0.1 Hz, 0–80°) on the simulated full knee:
/// its recording.
pub fn sim_dkb(dir: &Path, seed: u64, patella: &str) -> PathBuf {
    let cfg = study_config(dir, seed);
    let data = dir.join(format!("dkb-{seed}-{patella}"));
    let out = kneerig(&[
        "sim",
        "dkb",
        "--patella",
        patella,
        "--cycles",
        "2",
        "--frequency-hz",
        "0.1",
        "--json",
        "--config",
        cfg.to_str().unwrap(),
        "--data-dir",
        data.to_str().unwrap(),
    ]);
    let v: Value = serde_json::from_str(&out).unwrap();
    PathBuf::from(v["runs"][0]["recording"].as_str().unwrap())
}

/// Short isolated loading (2 cycles at 0.5 Hz) at 15 and 30°: the
/// recordings.
pub fn sim_isolated(dir: &Path, seed: u64) -> Vec<PathBuf> {
    let cfg = study_config(dir, seed);
    let data = dir.join(format!("iso-{seed}"));
    let out = kneerig(&[
        "sim",
        "isolated",
        "--flexions",
        "15,30",
        "--cycles",
        "2",
        "--frequency-hz",
        "0.5",
        "--json",
        "--config",
        cfg.to_str().unwrap(),
        "--data-dir",
        data.to_str().unwrap(),
    ]);
    let v: Value = serde_json::from_str(&out).unwrap();
    v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| PathBuf::from(r["recording"].as_str().unwrap()))
        .collect()
}

/// `kneerig compare --json`.
pub fn compare(experiment: &[String], model: &[String], out: &Path) -> Value {
    let mut args = vec!["compare".to_string(), "--json".into(), "--out".into()];
    args.push(out.display().to_string());
    args.push("--experiment".into());
    args.extend(experiment.iter().cloned());
    args.push("--model".into());
    args.extend(model.iter().cloned());
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    serde_json::from_str(&kneerig(&a)).unwrap()
}

/// Paths as arguments.
pub fn args(p: &[PathBuf]) -> Vec<String> {
    p.iter().map(|p| p.display().to_string()).collect()
}

/// Table `id` of a compare report.
pub fn table<'a>(report: &'a Value, id: &str) -> &'a Value {
    report["tables"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["id"] == id)
        .unwrap_or_else(|| panic!("no {id}"))
}

/// Column `name` of `table`.
pub fn col(table: &Value, name: &str) -> usize {
    table["columns"]
        .as_array()
        .unwrap()
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// The metric columns.
pub const METRICS: [&str; 4] = ["RMSE", "nRMSE (%)", "ME", "STD"];

/// Whether an external tool may be missing here: under `CI=true` it must
/// be there (panics); otherwise the test prints why it skips.
pub fn tool_missing(what: &str, how: &str) -> bool {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{what} is missing and CI=true: {how}");
    }
    eprintln!("SKIPPED: {what} is missing ({how})");
    true
}

/// `kneerig export FILE --tidy OUT`.
pub fn export_tidy(rec: &Path, out: &Path) {
    kneerig(&["export", rec.to_str().unwrap(), "--tidy", out.to_str().unwrap()]);
}

//! Lockstep runs are deterministic: the same config and seed record the same
//! messages on every channel (topic, timestamps, sequence, payload: the
//! same bytes, batches included), in either message encoding.

mod common;

use common::*;
use std::path::Path;

fn short_config(dir: &Path, encoding: &str) -> std::path::PathBuf {
    let profile = dir.join("short.toml");
    std::fs::write(
        &profile,
        "name = \"short-dkb\"\n[vivo]\nmotion = { kind = \"cosine\", min_deg = 0.0, max_deg = 80.0 }\n\
         frequency_hz = 0.2\ncycles = 1\nsteps_per_cycle = 100\nstart_delay_s = 2.0\n\
         [quad]\nkind = \"constant\"\nforce_n = 300.0\n",
    )
    .unwrap();
    let base = std::fs::read_to_string(root().join("configs/sim-dkb.toml")).unwrap();
    let tuning = root().join("configs/tuning/sim-30.toml");
    let text = base
        .replace("profiles/dkb-500.toml", profile.to_str().unwrap())
        .replace("tuning/sim-30.toml", tuning.to_str().unwrap())
        .replace("[recording]\n", &format!("[recording]\nencoding = \"{encoding}\"\n"));
    assert!(text.contains("encoding = "), "sim-dkb.toml has a [recording] table");
    let cfg = dir.join(format!("short-dkb-{encoding}.toml"));
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// The messages of a run as written, and its samples (batches expanded).
fn record(cfg: &Path, dir: &Path, seed: &str) -> (Vec<Msg>, Vec<(String, u64, serde_json::Value)>) {
    let s = run_lockstep(cfg, dir, &["--seed", seed]);
    let bytes = read_file(Path::new(s["recording"].as_str().unwrap()));
    let samples = kneerig::recording::decode::json_messages(&bytes, |_| true).unwrap();
    (messages(&bytes, |_| true), samples)
}

#[test]
fn same_seed_same_messages_other_seed_other_noise_protobuf() {
    same_seed_same_messages_other_seed_other_noise("protobuf");
}

#[test]
fn same_seed_same_messages_other_seed_other_noise_json() {
    same_seed_same_messages_other_seed_other_noise("json");
}

/// Three runs in `encoding`: two on seed 7, equal message for message,
/// and one on seed 8, whose load samples differ.
fn same_seed_same_messages_other_seed_other_noise(encoding: &str) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), encoding);
    let (a, sa) = record(&cfg, &dir.path().join("a"), "7");
    let want = if encoding == "json" { "json" } else { "protobuf" };
    assert!(
        a.iter().any(|m| m.topic == "/control" && m.encoding == want),
        "/control is not recorded as {want}"
    );
    let (b, sb) = record(&cfg, &dir.path().join("b"), "7");
    assert!(sa.len() > 30_000, "{} samples", sa.len());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x, y, "runs diverge at {} t={}", x.topic, x.log_time);
    }
    assert_eq!(sa, sb);
    let (_, sc) = record(&cfg, &dir.path().join("c"), "8");
    assert_eq!(sa.len(), sc.len());
    let differ = sa
        .iter()
        .zip(&sc)
        .filter(|(x, y)| x.0 == "/quad/load" && x.2 != y.2)
        .count();
    assert!(differ > 1000, "another seed changed only {differ} load samples");
}

//! A real one-node Slurm cluster (`deploy/slurm/ci-cluster.sh`): a small
//! sweep (8 trials, DKB to 120°) submitted as a 4-task job array with its
//! dependent merge (`deploy/slurm/submit.sh … --wait`), whose merged
//! results must be byte-identical to the same sweep run unsharded here;
//! also resume and a refused foreign folder. Needs Debian's slurmctld,
//! slurmd and munge as root: fails when `CI=true` and they are missing or
//! do not start, skips with a printed reason otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;

const PROBLEM: &str = r#"
name = "slurm-ci"
trials = 8
seed = 7
[protocol]
max_flexion_deg = 120
cycles = 1
frequency_hz = 0.05
[outputs]
angles_deg = [15, 60, 120]
[[parameters]]
key = "tuberosity_ap_mm"
distribution = "normal"
sd = 2.5
[[parameters]]
key = "patellar_tendon_mm"
distribution = "normal"
sd = 5.0
[[parameters]]
key = "q_angle_deg"
distribution = "normal"
sd = 2.5
"#;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn kneerig() -> &'static str {
    env!("CARGO_BIN_EXE_kneerig")
}

fn unavailable(msg: &str) {
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{msg}: CI needs a Slurm cluster (.ci/run installs slurmctld, slurmd, munge)"
    );
    eprintln!("skipped: {msg}");
}

/// Stops the cluster's daemons (by the PIDs the script saved) however the
/// test ends.
struct Cluster {
    state: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("deploy/slurm/ci-cluster.sh"))
            .arg("stop")
            .arg(&self.state)
            .status();
    }
}

fn results(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_slurm_array_sweep_merges_to_the_unsharded_result() {
    let is_root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.starts_with(b"0"));
    let have = |t: &str| {
        Command::new("sh")
            .args(["-c", &format!("command -v {t}")])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !is_root
        || !["munged", "slurmctld", "slurmd", "sbatch", "sinfo"]
            .iter()
            .all(|t| have(t))
    {
        return unavailable("Slurm (slurmctld, slurmd, munge) is not installed, or not root");
    }
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::write(d.join("problem.toml"), PROBLEM).unwrap();

    // The same sweep on this machine, unsharded.
    let local = d.join("local");
    let out = Command::new(kneerig())
        .args(["sweep", "--problem"])
        .arg(d.join("problem.toml"))
        .arg("--out")
        .arg(&local)
        .args(["--jobs", "2", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((r["trials"].as_u64(), r["ran"].as_u64()), (Some(8), Some(8)), "{r}");
    // Run again: everything is kept, nothing runs.
    let again = Command::new(kneerig())
        .args(["sweep", "--problem"])
        .arg(d.join("problem.toml"))
        .arg("--out")
        .arg(&local)
        .arg("--json")
        .output()
        .unwrap();
    let r2: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!((r2["kept"].as_u64(), r2["ran"].as_u64()), (Some(8), Some(0)), "{r2}");

    // The cluster.
    let state = d.join("slurm");
    let start = Command::new(root().join("deploy/slurm/ci-cluster.sh"))
        .arg("start")
        .arg(&state)
        .output()
        .unwrap();
    let _cluster = Cluster { state: state.clone() };
    if !start.status.success() {
        return unavailable(&format!(
            "the one-node cluster did not start: {}",
            String::from_utf8_lossy(&start.stderr)
        ));
    }
    let conf = state.join("slurm.conf");
    let slurm = d.join("slurm-sweep");
    let sub = Command::new(root().join("deploy/slurm/submit.sh"))
        .arg(d.join("problem.toml"))
        .arg(&slurm)
        .args(["4", "--wait"])
        .env("SLURM_CONF", &conf)
        .env("KNEERIG", kneerig())
        .output()
        .unwrap();
    let logs: String = std::fs::read_dir(&slurm)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".out"))
                .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        sub.status.success(),
        "submit: {}\n{}\njob logs:\n{logs}",
        String::from_utf8_lossy(&sub.stdout),
        String::from_utf8_lossy(&sub.stderr)
    );
    for k in 1..=4 {
        assert!(
            slurm.join(format!("shard-{k}-of-4/sweep.json")).exists(),
            "shard {k}\n{logs}"
        );
    }
    let merged = results(&slurm.join("merged/results"));
    let here = results(&local.join("results"));
    assert_eq!(
        merged.iter().map(|f| &f.0).collect::<Vec<_>>(),
        here.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, a), (_, b)) in merged.iter().zip(&here) {
        assert!(a == b, "{name} differs between the Slurm merge and the unsharded sweep");
    }

    // A shard of another problem is refused by merge.
    let other = d.join("other");
    std::fs::write(d.join("other.toml"), PROBLEM.replace("seed = 7", "seed = 8")).unwrap();
    let st = Command::new(kneerig())
        .args(["sweep", "--problem"])
        .arg(d.join("other.toml"))
        .arg("--out")
        .arg(&other)
        .args(["--shard", "1/4", "--dry-run"])
        .status()
        .unwrap();
    assert!(st.success());
    let m = Command::new(kneerig())
        .args(["sweep", "merge"])
        .arg(slurm.join("shard-1-of-4"))
        .arg(&other)
        .arg("--out")
        .arg(d.join("bad-merge"))
        .output()
        .unwrap();
    assert!(!m.status.success());
    assert!(String::from_utf8_lossy(&m.stderr).contains("not shards of one sweep"));
}

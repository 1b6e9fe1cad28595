//! `kneerig sweep --design`: a matrix written by SALib's `salib sample
//! latin` becomes the sweep's design exactly (same rows, same values to the
//! bit). Needs SALib (`pip install SALib`): fails when `CI=true` and it is
//! missing, skips with a printed reason otherwise.

use std::path::Path;
use std::process::Command;

fn kneerig() -> &'static str {
    env!("CARGO_BIN_EXE_kneerig")
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn parse(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            l.split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .map(|s| s.parse().unwrap())
                .collect()
        })
        .collect()
}

const PROBLEM: &str = r#"
name = "salib"
trials = 10
seed = 1
[outputs]
angles_deg = [60]
[[parameters]]
key = "tuberosity_ap_mm"
distribution = "normal"
sd = 2.5
[[parameters]]
key = "patellar_tendon_mm"
distribution = "normal"
sd = 5.0
"#;

#[test]
fn a_salib_latin_design_is_reproduced_exactly() {
    if !have("salib") {
        let msg = "salib (pip install SALib) is not installed";
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{msg}: CI needs it (.ci/run installs it)"
        );
        eprintln!("skipped: {msg}");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::write(
        d.join("params.txt"),
        "tuberosity_ap_mm,0,2.5,NA,norm\npatellar_tendon_mm,60,5,NA,norm\n",
    )
    .unwrap();
    let st = Command::new("salib")
        .args([
            "sample",
            "latin",
            "-p",
            "params.txt",
            "-o",
            "design.txt",
            "-n",
            "37",
            "--seed",
            "5",
        ])
        .current_dir(d)
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::write(d.join("problem.toml"), PROBLEM).unwrap();
    let out = Command::new(kneerig())
        .args([
            "sweep",
            "--problem",
            "problem.toml",
            "--out",
            "sweep",
            "--design",
            "design.txt",
            "--dry-run",
            "--json",
        ])
        .current_dir(d)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let salib = parse(&std::fs::read_to_string(d.join("design.txt")).unwrap());
    let ours = parse(&std::fs::read_to_string(Path::new(d).join("sweep/design.csv")).unwrap());
    assert_eq!(salib.len(), 37);
    assert_eq!(ours, salib);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["trials"], 37);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("sweep/sweep.json")).unwrap()).unwrap();
    assert!(m["design_source"].as_str().unwrap().ends_with("design.txt"));
    // a wrong column count is refused, naming the line
    std::fs::write(d.join("bad.txt"), "1 2 3\n").unwrap();
    let out = Command::new(kneerig())
        .args([
            "sweep",
            "--problem",
            "problem.toml",
            "--out",
            "bad",
            "--design",
            "bad.txt",
            "--dry-run",
        ])
        .current_dir(d)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 1: 3 columns"));
}

//! `kneerig compare` on short study runs of the simulated rig: a recording
//! against itself gives zeros everywhere; against its tidy export with one
//! channel offset by c, ME = c, STD = 0, RMSE = |c| there and zeros
//! elsewhere; the tables agree with an independent numpy computation from
//! the exported CSV; missing pieces are errors naming the file.

#[path = "compare_common/mod.rs"]
mod compare_common;

use compare_common::*;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Every metric cell of every table row.
fn metric_cells(report: &Value) -> Vec<(String, String, &'static str, f64)> {
    let mut out = Vec::new();
    for t in report["tables"].as_array().unwrap() {
        for r in t["rows"].as_array().unwrap() {
            for m in METRICS {
                let k = col(t, m);
                out.push((
                    t["id"].as_str().unwrap().to_string(),
                    format!("{} {}", r[0].as_str().unwrap(), r[1].as_str().unwrap()),
                    m,
                    num(&r[k]),
                ));
            }
        }
    }
    out
}

#[test]
fn a_recording_compared_with_itself_gives_zeros_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let dkb = sim_dkb(dir.path(), 1, "neutral");
    let iso = sim_isolated(dir.path(), 1);
    let mut inputs = vec![dkb];
    inputs.extend(iso);
    let r = compare(&args(&inputs), &args(&inputs), &dir.path().join("out"));
    for id in ["table1", "table2", "table3", "table4"] {
        assert!(!table(&r, id)["rows"].as_array().unwrap().is_empty(), "{id} is empty");
    }
    let cells = metric_cells(&r);
    assert!(cells.len() > 100, "{} cells", cells.len());
    for (t, row, m, v) in cells {
        assert_eq!(v, 0.0, "{t} {row} {m}");
    }
    // The outputs exist: four tables in three forms, figures with their
    // data, the report.
    let out = dir.path().join("out");
    for f in [
        "table1.md",
        "table4.csv",
        "tables.json",
        "report.html",
        "fig2-tf-kinematics.svg",
        "fig1-pf-force-isolated.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // Self-contained: the figures inline, nothing fetched.
    assert_eq!(html.matches("<svg").count(), 6, "six figures inline");
    assert!(!html.contains("src=") && !html.contains("href=") && !html.contains("<script"));
    assert!(
        html.contains(r["experiment"][0]["run_id"].as_str().unwrap()),
        "provenance in the report"
    );
}

/// `csv` with `c` added to every value of `channel`.
fn offset_csv(csv: &Path, channel: &str, c: f64, out: &Path) {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut o = String::new();
    let mut hit = 0;
    for line in text.lines() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() == 7 && f[5] == channel {
            let v: f64 = f[6].parse().unwrap();
            o.push_str(&format!("{},{}\n", f[..6].join(","), v + c));
            hit += 1;
        } else {
            o.push_str(line);
            o.push('\n');
        }
    }
    assert!(hit > 100, "{hit} rows of {channel}");
    std::fs::write(out, o).unwrap();
}

#[test]
fn one_channel_offset_by_c_gives_me_c_std_0_rmse_abs_c_there_and_zeros_elsewhere() {
    let dir = tempfile::tempdir().unwrap();
    let dkb = sim_dkb(dir.path(), 1, "neutral");
    let csv = dir.path().join("dkb.csv");
    export_tidy(&dkb, &csv);
    let c = -0.37;
    let shifted = dir.path().join("shifted.csv");
    offset_csv(&csv, "tf_ap_mm", c, &shifted);
    // The recording as the experiment, the shifted export as the model.
    let r = compare(&args(&[dkb]), &args(&[shifted]), &dir.path().join("out"));
    let mut seen = 0;
    for (t, row, m, v) in metric_cells(&r) {
        if t == "table2" && row == "neutral T-F A-P" {
            seen += 1;
            match m {
                "ME" => assert!((v - c).abs() < 1e-9, "ME {v}"),
                "STD" => assert!(v.abs() < 1e-9, "STD {v}"),
                "RMSE" => assert!((v - c.abs()).abs() < 1e-9, "RMSE {v}"),
                _ => assert!(v > 0.0, "nRMSE {v}"),
            }
        } else {
            assert_eq!(v, 0.0, "{t} {row} {m}");
        }
    }
    assert_eq!(seen, 4);
}

#[test]
fn the_tables_agree_with_numpy_from_the_exported_csv() {
    let ok = Command::new("python3")
        .args(["-c", "import numpy"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok && tool_missing("python3 with numpy", "python3 -m pip install numpy") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (e, m) = (dir.path().join("e"), dir.path().join("m"));
    std::fs::create_dir_all(&e).unwrap();
    std::fs::create_dir_all(&m).unwrap();
    let mut exp = vec![sim_dkb(&e, 1, "neutral")];
    exp.extend(sim_isolated(&e, 1));
    let mut model = vec![sim_dkb(&m, 2, "neutral")];
    model.extend(sim_isolated(&m, 2));
    let out = dir.path().join("out");
    compare(&args(&exp), &args(&model), &out);
    let mut csvs = Vec::new();
    for (side, recs) in [("e", &exp), ("m", &model)] {
        for (k, r) in recs.iter().enumerate() {
            let p = dir.path().join(format!("{side}{k}.csv"));
            export_tidy(r, &p);
            csvs.push((side, p));
        }
    }
    let mut cmd = Command::new("python3");
    cmd.arg(root().join("tests/compare_numpy.py"))
        .arg(out.join("tables.json"));
    for (side, p) in &csvs {
        cmd.arg(format!("{side}={}", p.display()));
    }
    let o = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    eprintln!("{stdout}");
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("cells agree"), "{stdout}");
}

#[test]
fn errors_name_the_file_and_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let dkb = sim_dkb(dir.path(), 1, "alta");
    let run = |e: &str, m: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_kneerig"))
            .args(["compare", "--out"])
            .arg(dir.path().join("out"))
            .args(["--experiment", e, "--model", m])
            .output()
            .unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let rec = dkb.display().to_string();
    // A condition only one side has.
    let e = run(&rec, &format!("baja={rec}"));
    assert!(
        e.contains("dkb alta") && e.contains(&rec) && e.contains("dkb baja"),
        "{e}"
    );
    // A channel missing from a CSV.
    let csv = dir.path().join("x.csv");
    std::fs::write(&csv, "condition,protocol,cycle,time_s,flexion_deg,channel,value\nalta,dkb,0,0.1,1.0,quad_force_n,500\nalta,dkb,0,0.1,1.0,pf_force_ml_n,1\n").unwrap();
    let e = run(&rec, csv.to_str().unwrap());
    assert!(e.contains("x.csv") && e.contains("pf_force_ap_n"), "{e}");
    // An unknown channel, with its line.
    std::fs::write(
        &csv,
        "condition,protocol,cycle,time_s,flexion_deg,channel,value\nalta,dkb,0,0.1,1.0,knee_n,5\n",
    )
    .unwrap();
    let e = run(&rec, csv.to_str().unwrap());
    assert!(e.contains("x.csv, line 2") && e.contains("knee_n"), "{e}");
    // No overlap in flexion.
    let mut text = String::from("condition,protocol,cycle,time_s,flexion_deg,channel,value\n");
    for name in [
        "quad_force_n",
        "pf_force_ml_n",
        "pf_force_ap_n",
        "pf_force_si_n",
        "tf_flexion_deg",
        "tf_varus_deg",
        "tf_internal_deg",
        "tf_ml_mm",
        "tf_ap_mm",
        "tf_si_mm",
        "pf_flexion_deg",
        "pf_varus_deg",
        "pf_internal_deg",
        "pf_ml_mm",
        "pf_ap_mm",
        "pf_si_mm",
        "lowest_medial_ml_mm",
        "lowest_medial_ap_mm",
        "lowest_medial_si_mm",
        "lowest_lateral_ml_mm",
        "lowest_lateral_ap_mm",
        "lowest_lateral_si_mm",
    ] {
        text.push_str(&format!("alta,dkb,0,0.1,200.0,{name},1\n"));
    }
    std::fs::write(&csv, text).unwrap();
    let e = run(&rec, csv.to_str().unwrap());
    assert!(e.contains("no overlap in flexion") && e.contains("x.csv"), "{e}");
}

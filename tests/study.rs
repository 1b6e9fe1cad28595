//! The study commands (`kneerig sim isolated|dkb`): their library entry
//! points on shortened protocols (one flexion, one fast cycle; a shallow
//! fast DKB) and the binary with `--json`. They check the output's shape,
//! the sign conventions (the femur's force on the patella in the patella's
//! frame: anterior positive; friction makes the S-I component more superior
//! while flexing than while extending) and physically sane values, not the
//! published numbers. The full knee is slow in the dev profile: rig time is
//! kept to a few seconds per test.

mod common;

use kneerig::study::dkb::{Direction, DkbOptions, run_dkb};
use kneerig::study::execute::RunContext;
use kneerig::study::isolated::{IsolatedOptions, run_isolated};
use kneerig::study::{Patella, StudyRig};
use serde_json::Value;

/// The built-in config (which ends with its `[sim.full_knee]` table) on
/// its calibrated geometry. (These tests ran on a coarser one, 1.5 mm
/// edges and a 1 mm field, while the knee was slow in the dev profile; the
/// dev profile now builds it optimised, and with the calibrated set of
/// issue 21's fifth pass the coarse facets snap the patella's seat at the
/// start of isolated loading at 15°: an 84 kN/s step of the strap force,
/// a `quad_rate` fault at 0.25 s.)
fn config_text() -> String {
    let text = kneerig::study::setup::BUILTIN_TEXT;
    assert!(
        text.trim_end().ends_with("[sim.full_knee]"),
        "the built-in config changed its last table"
    );
    format!("{}\n", text.trim_end())
}

fn rig(dir: &std::path::Path) -> StudyRig {
    let p = dir.join("study.toml");
    std::fs::write(&p, config_text()).unwrap();
    StudyRig::load(&p).unwrap()
}

fn ctx(dir: &std::path::Path) -> RunContext {
    RunContext {
        data_dir: Some(dir.to_path_buf()),
        ..RunContext::default()
    }
}

fn force_keys(v: &Value) {
    for k in ["ml", "ap", "si", "resultant"] {
        assert!(v[k].is_f64(), "pf_force_n.{k} missing in {v}");
    }
}

#[test]
fn isolated_loading_at_one_flexion_gives_an_anterior_pf_force_below_the_quadriceps_load() {
    // 15°: the knee model's start-up under a low quadriceps force is
    // robust there (at 30–60° it can jump and trip the supervisor's rate
    // limit; see the report of issue 3).
    let dir = tempfile::tempdir().unwrap();
    let opts = IsolatedOptions {
        flexions_deg: vec![15.0],
        patella: Patella::Neutral,
        cycles: 1,
        frequency_hz: 0.5,
    };
    let r = run_isolated(&rig(dir.path()), &opts, &ctx(dir.path())).unwrap();
    assert!(r.all_completed(), "{:?}", r.runs);
    assert_eq!(r.results.len(), 1);
    let e = &r.results[0];
    assert_eq!((e.flexion_deg, e.cycles), (15.0, 1));
    assert!((e.measured_flexion_deg - 15.0).abs() < 0.5, "{e:?}");
    // The peak is the profile's 1000 N, tracked by the loop.
    assert!((e.quad_force_n - 1000.0).abs() < 20.0, "{e:?}");
    assert!(e.quad_rmse_n < 10.0, "{e:?}");
    // The femur pushes the patella anteriorly, with a fraction of the
    // quadriceps load near extension; the other components are small.
    let f = e.pf_force_n;
    assert!(f.ap > 50.0 && f.ap < 0.5 * e.quad_force_n, "{f:?}");
    assert!(f.ml.abs() < 0.3 * f.ap && f.si.abs() < 0.5 * f.ap, "{f:?}");
    assert!((f.resultant - (f.ml * f.ml + f.ap * f.ap + f.si * f.si).sqrt()).abs() < 1e-9);
    // The tendon carries about the quadriceps load; the T-F joint the
    // compression plus the extensor mechanism's pull.
    assert!(
        e.patellar_tendon_n > 0.5 * e.quad_force_n && e.patellar_tendon_n < 1.5 * e.quad_force_n,
        "{e:?}"
    );
    assert!(e.tf_compression_n > 200.0 && e.tf_compression_n < 3000.0, "{e:?}");
    assert!(e.wrap_force_n >= 0.0);
    let rec = e.recording.as_ref().unwrap();
    assert!(rec.exists() && rec.starts_with(dir.path()), "{rec:?}");
    assert!(r.table_csv.as_ref().unwrap().exists());

    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["protocol"], "isolated");
    assert_eq!(v["patella"], "neutral");
    force_keys(&v["results"][0]["pf_force_n"]);
    assert!(v["results"][0]["flexion_deg"].is_f64());
    assert!(v["runs"][0]["quad_rmse_n"].is_f64());
    assert!(v["runs"][0]["recording"].is_string());
}

#[test]
fn a_short_dkb_bins_every_degree_in_both_directions_with_sane_signs() {
    let dir = tempfile::tempdir().unwrap();
    let opts = DkbOptions {
        patella: Patella::Neutral,
        max_flexion_deg: 40.0,
        cycles: 1,
        frequency_hz: 0.2,
    };
    let r = run_dkb(&rig(dir.path()), &opts, &ctx(dir.path())).unwrap();
    assert!(r.all_completed(), "{:?}", r.runs);
    let at = |d: Direction, f: f64| {
        r.samples
            .iter()
            .find(|s| s.phase == d && s.flexion_deg == f)
            .unwrap_or_else(|| panic!("no {d:?} sample at {f}°"))
    };
    for d in [Direction::Flexing, Direction::Extending] {
        for f in 0..=40 {
            let s = at(d, f as f64);
            assert!((s.quad_force_n - 500.0).abs() < 15.0, "{s:?}");
            // The tracker's T-F flexion is the VIVO's, within the binning.
            assert!((s.tf_kinematics.flexion_deg - f as f64).abs() < 1.5, "{s:?}");
            assert!(s.tf_compression_n > 150.0 && s.patellar_tendon_n > 0.0, "{s:?}");
        }
        // The P-F force grows with flexion and points anteriorly; the
        // patella flexes with the knee, less than it (from its pose at 0°:
        // the fixture's zero is where the strap hinges hang it, −23° with
        // the calibrated set, docs/knee-model.md §4 "Fifth pass").
        let (z, a, b) = (at(d, 0.0), at(d, 20.0), at(d, 40.0));
        assert!(
            a.pf_force_n.ap > 20.0 && b.pf_force_n.ap > a.pf_force_n.ap,
            "{a:?} {b:?}"
        );
        let gain = b.pf_kinematics.flexion_deg - z.pf_kinematics.flexion_deg;
        assert!(gain > 0.0 && gain < 40.0, "{z:?} {b:?}");
    }
    // Friction on the patella opposes its sliding: superior while the knee
    // flexes (the patella slides distally), less so while it extends.
    let (fl, ex) = (at(Direction::Flexing, 30.0), at(Direction::Extending, 30.0));
    assert!(fl.pf_force_n.si > ex.pf_force_n.si, "{fl:?} {ex:?}");

    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["protocol"], "dkb");
    let s = &v["samples"][0];
    assert_eq!(s["phase"], "flexing");
    force_keys(&s["pf_force_n"]);
    for k in [
        "flexion_deg",
        "quad_force_n",
        "tf_compression_n",
        "patellar_tendon_n",
        "wrap_force_n",
    ] {
        assert!(s[k].is_f64(), "{k} missing in {s}");
    }
    for kin in ["tf_kinematics", "pf_kinematics"] {
        for k in ["flexion_deg", "varus_deg", "internal_deg", "ml_mm", "ap_mm", "si_mm"] {
            assert!(s[kin][k].is_f64(), "{kin}.{k} missing in {s}");
        }
    }
    assert!(
        v["samples"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["phase"] == "extending")
    );
    assert!(v["runs"][0]["recording"].is_string() && v["runs"][0]["quad_rmse_n"].is_f64());
    for k in ["medial_mm", "lateral_mm"] {
        assert_eq!(s["lowest_points"][k].as_array().map(Vec::len), Some(3), "{k} in {s}");
    }
    assert!(s["lowest_points"]["axial_rotation_deg"].is_f64(), "{s}");
    // The tracker's lowest points follow the implant's J-curves: the
    // asymmetric condyles turn the line joining them with flexion (the
    // medial one ahead: tibia internal, negative).
    let (e, f) = (at(Direction::Flexing, 0.0), at(Direction::Flexing, 40.0));
    assert!(
        f.lowest_points.axial_rotation_deg < e.lowest_points.axial_rotation_deg - 1.5,
        "{:?} → {:?}",
        e.lowest_points,
        f.lowest_points
    );
}

#[test]
fn the_binary_prints_one_json_object() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("study.toml");
    std::fs::write(&config, config_text()).unwrap();
    let out = common::kneerig()
        .args([
            "sim",
            "dkb",
            "--patella",
            "neutral",
            "--max-flexion",
            "10",
            "--cycles",
            "1",
        ])
        .args(["--frequency-hz", "0.5", "--json", "--config"])
        .arg(&config)
        .arg("--data-dir")
        .arg(dir.path())
        .output()
        .expect("kneerig runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}\n{stderr}", out.status);
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1, "{stdout}");
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        (v["protocol"].as_str(), v["max_flexion_deg"].as_f64()),
        (Some("dkb"), Some(10.0))
    );
    let samples = v["samples"].as_array().unwrap();
    for phase in ["flexing", "extending"] {
        let n = samples.iter().filter(|s| s["phase"] == phase).count();
        assert_eq!(n, 11, "{phase}: 0–10° in 1° bins");
    }
    for s in samples {
        force_keys(&s["pf_force_n"]);
        assert!(
            s["tf_kinematics"]["ap_mm"].is_f64() && s["pf_kinematics"]["ml_mm"].is_f64(),
            "{s}"
        );
    }
    let rec = v["runs"][0]["recording"].as_str().unwrap();
    assert!(std::path::Path::new(rec).exists(), "{rec}");
    assert!(v["runs"][0]["quad_rmse_n"].as_f64().unwrap() < 10.0);
    assert!(std::path::Path::new(v["table_csv"].as_str().unwrap()).exists());
}

/// `kneerig sim dkb --seed S` on the short DKB: the samples as JSON.
fn short_dkb_samples(dir: &std::path::Path, seed: u64) -> Value {
    let config = dir.join("study.toml");
    std::fs::write(&config, config_text()).unwrap();
    let out = common::kneerig()
        .args(["sim", "dkb", "--patella", "neutral", "--max-flexion", "10"])
        .args(["--cycles", "1", "--frequency-hz", "0.5", "--json", "--seed"])
        .arg(seed.to_string())
        .arg("--config")
        .arg(&config)
        .arg("--data-dir")
        .arg(dir)
        .output()
        .expect("kneerig runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    v["samples"].clone()
}

#[test]
fn the_seed_from_the_command_line_reaches_the_rig() {
    let dir = tempfile::tempdir().unwrap();
    let a = short_dkb_samples(dir.path(), 11);
    let b = short_dkb_samples(dir.path(), 11);
    let c = short_dkb_samples(dir.path(), 12);
    assert_eq!(a, b, "the same seed, the same samples");
    assert_ne!(a, c, "another seed, other sensor noise");
}

#[test]
fn isolated_flexions_run_at_once_give_the_results_and_recordings_of_one_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let opts = IsolatedOptions {
        // (20° trips the supervisor's rate limit at this fast cycle)
        flexions_deg: vec![15.0, 25.0],
        patella: Patella::Neutral,
        cycles: 1,
        frequency_hz: 0.5,
    };
    let rig = rig(dir.path());
    let run = |jobs: usize| {
        let sub = dir.path().join(format!("jobs-{jobs}"));
        let ctx = RunContext {
            jobs: Some(jobs),
            ..ctx(&sub)
        };
        run_isolated(&rig, &opts, &ctx).unwrap()
    };
    let (one, two) = (run(1), run(2));
    assert!(
        one.all_completed() && two.all_completed(),
        "{:?} {:?}",
        one.runs,
        two.runs
    );
    assert_eq!(one.results.len(), 2);
    // Everything but where the files are and how long the loops took.
    let comparable = |r: &kneerig::study::isolated::IsolatedReport| {
        let mut v = serde_json::to_value(r).unwrap();
        for e in v["results"].as_array_mut().unwrap() {
            e["recording"] = Value::Null;
        }
        for e in v["runs"].as_array_mut().unwrap() {
            for k in ["recording", "wall_time_s", "realtime_factor"] {
                e[k] = Value::Null;
            }
        }
        v["table_csv"] = Value::Null;
        v
    };
    assert_eq!(comparable(&one), comparable(&two));
    for (a, b) in one.runs.iter().zip(&two.runs) {
        let read = |p: &Option<std::path::PathBuf>| common::messages(&common::read_file(p.as_ref().unwrap()), |_| true);
        let (ma, mb) = (read(&a.recording), read(&b.recording));
        assert!(ma.len() > 1000, "{} messages", ma.len());
        assert!(ma == mb, "{}: the recordings differ", a.profile);
    }
}

//! The protobuf encoding carries what the JSON encoding does: the same
//! lockstep run recorded both ways, checked field by field by the reference
//! python reader (`tests/recording_protobuf.py`: `mcap` and
//! `mcap-protobuf-support`), and read back by kneerig's own readers
//! (`inspect`, `export --csv`) to the same tables (numbers equal at float
//! precision: `/control`'s and `/sim/truth`'s doubles are floats in
//! protobuf), `/tf`'s stamp as `{sec, nsec}` in both.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A short DKB (one 5 s cycle, as tests/determinism.rs runs it) with `encoding`, on the full knee's sim
/// config.
fn config(dir: &Path, encoding: &str) -> PathBuf {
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
    let cfg = dir.join(format!("short-{encoding}.toml"));
    std::fs::write(&cfg, text).unwrap();
    cfg
}

fn record(dir: &Path, encoding: &str) -> PathBuf {
    let s = run_lockstep(&config(dir, encoding), &dir.join(encoding), &["--seed", "3"]);
    PathBuf::from(s["recording"].as_str().unwrap())
}

/// Equal JSON values, numbers equal at float precision: the fields the
/// protobuf encoding records as `float` where the JSON writes the double.
fn same_at_f32(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(p), V::Number(q)) => match (p.as_f64(), q.as_f64()) {
            (Some(p), Some(q)) => p == q || p as f32 == q as f32,
            _ => p == q,
        },
        (V::Array(p), V::Array(q)) => p.len() == q.len() && p.iter().zip(q).all(|(x, y)| same_at_f32(x, y)),
        (V::Object(p), V::Object(q)) => {
            p.len() == q.len() && p.iter().all(|(k, x)| q.get(k).is_some_and(|y| same_at_f32(x, y)))
        }
        _ => a == b,
    }
}

fn python_has_readers() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf"])
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn protobuf_and_json_recordings_agree_field_by_field() {
    let dir = tempfile::tempdir().unwrap();
    let pb = record(dir.path(), "protobuf");
    let js = record(dir.path(), "json");
    let (a, b) = (read_file(&pb), read_file(&js));
    assert!(a.len() < b.len(), "protobuf {} bytes, JSON {} bytes", a.len(), b.len());

    // kneerig's own readers see the same messages in both.
    let x = kneerig::recording::decode::json_messages(&a, |_| true).unwrap();
    let y = kneerig::recording::decode::json_messages(&b, |_| true).unwrap();
    assert_eq!(x.len(), y.len());
    for (p, j) in x.iter().zip(&y) {
        assert_eq!((&p.0, p.1), (&j.0, j.1));
        assert!(same_at_f32(&p.2, &j.2), "{} at {} ns: {} != {}", p.0, p.1, p.2, j.2);
    }
    // The study's series, read from the protobuf wire by field number and
    // from the JSON through serde, agree (at float precision).
    let (sa, sb) = (
        kneerig::study::series::read_series(&pb).unwrap(),
        kneerig::study::series::read_series(&js).unwrap(),
    );
    assert_eq!(sa.len(), sb.len());
    assert!(sa.len() > 500, "{} samples", sa.len());
    let f32s = |s: &kneerig::study::series::Sample| {
        let mut v = vec![
            s.setpoint_n,
            s.quad_n,
            s.flexion_deg,
            s.patellar_tendon_n,
            s.wrap_force_n,
        ];
        v.extend(s.pf_n);
        v.extend(s.tf_kin);
        v.extend(s.pf_kin);
        v.extend(s.lowest_mm.concat());
        v.push(s.tf_compression_n);
        v.into_iter().map(|x| x as f32).collect::<Vec<_>>()
    };
    for (a, b) in sa.iter().zip(&sb) {
        assert_eq!(
            (a.t_us, a.running, a.phase.is_some()),
            (b.t_us, b.running, b.phase.is_some())
        );
        // (serde_json's default float parsing may land one ulp off the
        // double the JSON wrote; the wire path reads the double's bits.)
        let dphase = a.phase.unwrap_or(0.0) - b.phase.unwrap_or(0.0);
        assert!(
            dphase.abs() < 1e-12,
            "phase at {} µs: {:?} != {:?}",
            a.t_us,
            a.phase,
            b.phase
        );
        let (x, y) = (f32s(a), f32s(b));
        assert!(
            x.iter().zip(&y).all(|(p, q)| p == q || p.is_nan() && q.is_nan()),
            "series at {} µs: {x:?} != {y:?}",
            a.t_us
        );
    }
    assert!(sa.iter().any(|s| s.running && s.phase.is_some() && s.pf_n[1] != 0.0));

    let export = |file: &Path, out: &Path| {
        let o = kneerig()
            .arg("export")
            .arg(file)
            .arg("--csv")
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (ea, eb) = (dir.path().join("csv-pb"), dir.path().join("csv-json"));
    export(&pb, &ea);
    export(&js, &eb);
    for t in [
        "control",
        "quad_load",
        "sim_truth",
        "vivo_state",
        "kinematics_lowest_points",
        "events",
        "tf",
    ] {
        let f = format!("{t}.csv");
        let (a, b) = (
            std::fs::read_to_string(ea.join(&f)).unwrap(),
            std::fs::read_to_string(eb.join(&f)).unwrap(),
        );
        assert_eq!(a.lines().count(), b.lines().count(), "{f}");
        for (k, (la, lb)) in a.lines().zip(b.lines()).enumerate() {
            let (ca, cb): (Vec<_>, Vec<_>) = (la.split(',').collect(), lb.split(',').collect());
            assert_eq!(ca.len(), cb.len(), "{f} line {k}");
            for (u, v) in ca.iter().zip(&cb) {
                let same =
                    u == v || matches!((u.parse::<f64>(), v.parse::<f64>()), (Ok(p), Ok(q)) if p as f32 == q as f32);
                assert!(same, "{f} line {k}: {la} != {lb}");
            }
        }
    }

    // The reference python reader, field by field.
    if !python_has_readers() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI: python3 with mcap and mcap-protobuf-support is required (.ci/run installs them)"
        );
        eprintln!("skipped the python check: python3 -m pip install mcap mcap-protobuf-support");
        return;
    }
    let out = Command::new("python3")
        .arg(root().join("tests/recording_protobuf.py"))
        .arg(&pb)
        .arg(&js)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    eprintln!("{text}");
}

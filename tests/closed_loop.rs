//! Closed-loop runs of the study's profiles on the simulated rig, through
//! the real binary on the lockstep clock; tracking is judged from the
//! recording, not from the summary.

mod common;

use common::*;

#[test]
fn deep_knee_bend_tracks_500n_within_5n() {
    let dir = tempfile::tempdir().unwrap();
    let summary = run_lockstep(&root().join("configs/sim-dkb.toml"), dir.path(), &[]);
    assert_eq!(summary["state"], "done");
    let path = std::path::PathBuf::from(summary["recording"].as_str().unwrap());
    let bytes = read_file(&path);

    let (rmse, max, n, lo, hi) = tracking(&bytes);
    assert!(rmse <= 5.0, "DKB tracking RMSE {rmse:.3} N > 5 N");
    assert_eq!((lo, hi), (500.0, 500.0), "the DKB setpoint is a constant 500 N");
    // Five cycles of 66.7 s at 1 kHz were phase-locked.
    assert!(n >= 333_000, "only {n} running ticks");
    assert_eq!(summary["tracking_samples"].as_u64().unwrap() as usize, n);
    // The recording holds the forces at float precision (6e-5 N at 1000 N),
    // the summary is computed in double.
    assert!((summary["quad_rmse_n"].as_f64().unwrap() - rmse).abs() < 1e-4);
    assert!((summary["quad_max_abs_error_n"].as_f64().unwrap() - max).abs() < 1e-4);

    // The VIVO ran its five cycles through 80°, and the knee moved under it.
    let steps = json_of(&bytes, "/vivo/step");
    assert_eq!(steps.len(), 5 * 1000 + 1);
    assert_eq!(steps.last().unwrap()["cycle"], 5);
    let flex: Vec<f64> = json_of(&bytes, "/vivo/state")
        .iter()
        .map(|s| s["kinematics"]["flexion_deg"].as_f64().unwrap())
        .collect();
    let fmax = flex.iter().cloned().fold(f64::MIN, f64::max);
    assert!((79.0..81.0).contains(&fmax), "peak flexion {fmax}");
    // The actuator had to pay out strap as the knee flexed.
    let pos: Vec<f64> = json_of(&bytes, "/drive/feedback")
        .iter()
        .map(|d| d["position_mm"].as_f64().unwrap())
        .collect();
    let travel = pos.iter().cloned().fold(f64::MIN, f64::max) - pos.iter().cloned().fold(f64::MAX, f64::min);
    assert!(travel > 20.0, "carriage travel only {travel} mm");
    assert_eq!(summary["vivo_missing_steps"], 0);
    assert_eq!(summary["recording_dropped"], 0);
}

#[test]
fn isolated_loading_at_60_tracks_the_cosine_within_10n() {
    let dir = tempfile::tempdir().unwrap();
    let summary = run_lockstep(&root().join("configs/sim-isolated-60.toml"), dir.path(), &[]);
    assert_eq!(summary["state"], "done");
    let bytes = read_file(std::path::Path::new(summary["recording"].as_str().unwrap()));
    let (rmse, _max, n, lo, hi) = tracking(&bytes);
    assert!(rmse <= 10.0, "isolated-60 RMSE {rmse:.3} N > 10 N");
    assert!(lo < 101.0 && hi > 999.0, "setpoint spanned only {lo}..{hi} N");
    assert!(n >= 60_000);
    // Flexion held at 60°.
    for s in json_of(&bytes, "/vivo/state").iter().skip(300) {
        let f = s["kinematics"]["flexion_deg"].as_f64().unwrap();
        assert!((f - 60.0).abs() < 0.5, "flexion {f}");
    }
}

#[test]
fn every_channel_is_recorded_with_a_schema_and_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let summary = run_lockstep(&root().join("configs/sim-isolated-30.toml"), dir.path(), &[]);
    let bytes = read_file(std::path::Path::new(summary["recording"].as_str().unwrap()));
    let s = mcap::Summary::read(&bytes).unwrap().expect("summary section");
    let topics: Vec<_> = s.channels.values().map(|c| c.topic.clone()).collect();
    for t in [
        "/quad/load",
        "/pf/load",
        "/vivo/step",
        "/vivo/state",
        "/tracker/femur",
        "/tracker/tibia",
        "/tracker/patella",
        "/drive/feedback",
        "/control",
        "/events",
        "/sim/truth",
        "/tf",
        "/log",
        "/kinematics/tibiofemoral",
        "/kinematics/patellofemoral",
        "/kinematics/lowest_points",
        "/loop/timing",
    ] {
        assert!(topics.iter().any(|x| x == t), "{t} missing from {topics:?}");
    }
    for c in s.channels.values() {
        let schema = c.schema.as_ref().expect("every channel has a schema");
        // High-rate channels in protobuf (the default encoding), the rest
        // JSON with JSON Schemas.
        if c.message_encoding == "protobuf" {
            assert_eq!(schema.encoding, "protobuf", "{}", c.topic);
        } else {
            assert_eq!(schema.encoding, "jsonschema", "{}", c.topic);
            let v: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert!(v["properties"].is_object(), "{}", c.topic);
        }
    }
    for t in ["/control", "/quad/load", "/tracker/femur", "/tf", "/sim/truth"] {
        let c = s.channels.values().find(|c| c.topic == t).unwrap();
        assert_eq!(c.message_encoding, "protobuf", "{t}");
    }
    // (The high-rate channels' messages are batches of samples: counted
    // in samples, batches expanded.)
    let samples = kneerig::recording::decode::json_messages(&bytes, |_| true).unwrap();
    assert_eq!(samples.len() as u64, summary["recording_messages"].as_u64().unwrap());
    assert!(s.stats.unwrap().message_count <= samples.len() as u64);
    // What the loop produced is what the file holds: one control record
    // per tick, one load sample per 1 kHz DAQ sample, every VIVO step.
    let ticks = summary["ticks"].as_u64().unwrap();
    assert_eq!(json_of(&bytes, "/control").len() as u64, ticks);
    let quad = json_of(&bytes, "/quad/load").len() as u64;
    assert!(quad.abs_diff(ticks) <= 1, "{quad} quad samples in {ticks} ticks");
    assert_eq!(
        messages(&bytes, |t| t == "/vivo/step").len() as u64,
        summary["vivo_steps"].as_u64().unwrap()
    );
    assert_eq!(summary["recording_dropped"], 0);
    // Derived channels: Foxglove transforms in metres, joint kinematics.
    let tf = json_of(&bytes, "/tf");
    assert!(tf.iter().any(|m| m["child_frame_id"] == "patella"));
    assert!(
        tf.iter().all(|m| m["translation"]["x"].as_f64().unwrap().abs() < 1.0),
        "translations in metres"
    );
    let kin = json_of(&bytes, "/kinematics/tibiofemoral");
    let flex = kin.last().unwrap()["coords"]["flexion_deg"].as_f64().unwrap();
    assert!((flex - 30.0).abs() < 1.0, "T-F flexion from the tracker {flex}");
    assert!(!json_of(&bytes, "/kinematics/lowest_points").is_empty());
    assert!(json_of(&bytes, "/log").iter().any(|l| l["level"].is_number()));
    // The run's metadata and config travel with it.
    assert_eq!(s.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &s.metadata_indexes[0]).unwrap();
    for k in [
        "run_id",
        "git_revision",
        "software",
        "pid",
        "seed",
        "config_path",
        "profile",
    ] {
        assert!(meta.metadata.contains_key(k), "metadata lacks {k}");
    }
    let names: Vec<_> = s.attachment_indexes.iter().map(|a| a.name.clone()).collect();
    assert!(names.contains(&"config.toml".to_string()) && names.contains(&"profile.toml".to_string()));
}

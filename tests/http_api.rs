//! The real daemon on the paced clock, driven through its real HTTP API:
//! status answers while the loop runs, the setpoint endpoint accepts,
//! refuses and validates as documented, and SIGTERM stops cleanly with the
//! actuator disabled and the recording finished.

mod common;

use common::daemon::Daemon;
use common::*;
use serde_json::{Value, json};
use std::time::Duration;

#[test]
fn manual_mode_status_and_setpoint() {
    let d = Daemon::start("configs/sim-manual.toml");
    assert_eq!(d.status()["state"], "manual", "the first status already knows the mode");
    let s = d.wait_for("the loop to tick", 30, |s| s["loop"]["ticks"].as_u64().unwrap() > 0);
    for (path, want) in [
        ("/state", "manual"),
        ("/backend", "sim"),
        ("/mode", "manual"),
        ("/clock", "paced"),
    ] {
        assert_eq!(s.pointer(path).and_then(Value::as_str), Some(want), "{path} in {s}");
    }
    for path in [
        "/quad/setpoint_n",
        "/quad/measured_n",
        "/vivo/flexion_deg",
        "/loop/period_us",
        "/loop/overruns",
        "/loop/latency_us/p99_us",
    ] {
        assert!(s.pointer(path).is_some_and(Value::is_number), "{path} missing in {s}");
    }
    assert!(
        s.pointer("/recording/path")
            .and_then(Value::as_str)
            .is_some_and(|p| p.ends_with(".mcap"))
    );
    assert!(
        s.pointer("/vivo")
            .is_some_and(|v| v.get("cycle").is_some() && v.get("step").is_some())
    );
    assert!(s.pointer("/loop/realtime/mlockall").is_some(), "{s}");

    // Status answers while the loop runs: rig time advances between calls.
    let t0 = s["rig_time_s"].as_f64().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert!(d.status()["rig_time_s"].as_f64().unwrap() > t0 + 0.1);

    // The knee is held at 30° by the simulated VIVO.
    d.wait_for("flexion 30°", 30, |s| {
        (s["vivo"]["flexion_deg"].as_f64().unwrap() - 30.0).abs() < 0.5
    });

    let (code, body) = d.put_setpoint(r#"{"quad_force_n": 200}"#);
    assert_eq!((code, &body["accepted"]), (200, &json!(true)), "{body}");
    d.wait_for("200 N", 30, |s| {
        (s["quad"]["measured_n"].as_f64().unwrap() - 200.0).abs() < 5.0
    });

    // Out of range: 422 naming the limit.
    let (code, body) = d.put_setpoint(r#"{"quad_force_n": 5000}"#);
    assert_eq!(code, 422, "{body}");
    assert_eq!(body["limit"], "limits.quad_max_n");
    assert_eq!(body["field"], "quad_force_n");
    let (code, body) = d.put_setpoint(r#"{"quad_force_n": -3}"#);
    assert_eq!((code, body["limit"].as_str()), (422, Some("limits.quad_min_n")));
    // Malformed or mistyped bodies: 400 naming the field.
    for bad in ["{", r#"{"quad_force_n": "lots"}"#, r#"{"force": 3}"#, ""] {
        let (code, body) = d.put_setpoint(bad);
        assert_eq!(code, 400, "{bad}: {body}");
        assert!(body["error"].as_str().unwrap().contains("quad_force_n"), "{body}");
    }
    // The rejected values never reached the loop.
    assert!((d.status()["quad"]["manual_target_n"].as_f64().unwrap() - 200.0).abs() < 1e-9);

    let data = d.data.clone();
    let (status, log, _dir) = d.terminate();
    assert!(status.success(), "exit {status}; log:\n{}", log.join("\n"));
    // The recording is finished and says the run was stopped with the
    // actuator disabled before the loop ended.
    let file = std::fs::read_dir(&data).unwrap().next().unwrap().unwrap().path();
    let bytes = read_file(&file);
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "recording not finalised"
    );
    let events = json_of(&bytes, "/events");
    let kinds: Vec<&str> = events.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    let stop = kinds
        .iter()
        .position(|k| *k == "stop_requested")
        .expect("stop recorded");
    assert_eq!(kinds.last(), Some(&"loop_stopped"));
    assert!(kinds[stop..].contains(&"state_changed"));
    let last_drive = json_of(&bytes, "/drive/feedback").pop().unwrap();
    assert_eq!(
        last_drive["statusword"].as_u64().unwrap() & 0x4,
        0,
        "drive still enabled at the end"
    );
    let ctl = json_of(&bytes, "/control");
    let last_ctl = ctl.last().unwrap();
    assert_eq!(last_ctl["enabled"], false);
    assert_eq!(last_ctl["state"], "stopped");
    // SIGTERM unloaded the force under control before disabling: from
    // 200 N down (never up) at no more than `control.ramp_n_per_s` (250 N/s,
    // 0.25 N per 1 ms tick) to `control.unload_to_n` (20 N), the measured
    // force following it down.
    let from = ctl.iter().position(|c| c["state"] == "stopping").expect("stopping");
    let off = ctl.iter().rposition(|c| c["enabled"] == true).unwrap();
    assert!(off > from + 100, "disabled {} ticks after the stop", off - from);
    let sp = |c: &Value| c["setpoint_n"].as_f64().unwrap();
    assert!(sp(&ctl[from]) > 190.0, "{}", ctl[from]);
    for w in ctl[from..=off].windows(2) {
        assert!(
            sp(&w[1]) <= sp(&w[0]) + 1e-9 && sp(&w[0]) - sp(&w[1]) <= 0.25 + 1e-6,
            "{} → {}",
            w[0],
            w[1]
        );
    }
    assert!(sp(&ctl[off]) <= 20.5, "setpoint at the disable: {}", ctl[off]);
    let measured = ctl[off]["measured_n"].as_f64().unwrap();
    assert!(measured < 60.0, "measured {measured} N at the disable");
}

#[test]
fn a_second_signal_disables_at_once_during_the_unload() {
    let d = Daemon::start("configs/sim-manual.toml");
    let (code, body) = d.put_setpoint(r#"{"quad_force_n": 800}"#);
    assert_eq!(code, 200, "{body}");
    d.wait_for("800 N", 60, |s| {
        (s["quad"]["measured_n"].as_f64().unwrap() - 800.0).abs() < 10.0
    });
    let data = d.data.clone();
    // SIGINT, then SIGTERM 0.3 s later: the unload from 800 N at 250 N/s
    // takes 3.1 s, so the second signal lands in it.
    let (status, log, _dir) = d.signal_and_wait(&["-INT", "-TERM"], Duration::from_millis(300));
    assert!(status.success(), "exit {status}; log:\n{}", log.join("\n"));
    assert!(log.iter().any(|l| l.contains("second signal")), "{}", log.join("\n"));
    let file = std::fs::read_dir(&data).unwrap().next().unwrap().unwrap().path();
    let bytes = read_file(&file);
    let stops: Vec<f64> = json_of(&bytes, "/events")
        .iter()
        .filter(|e| e["kind"] == "stop_requested")
        .map(|e| e["value"].as_f64().unwrap())
        .collect();
    assert_eq!(stops, [1.0, 2.0], "the first and the second signal");
    let ctl = json_of(&bytes, "/control");
    let off = ctl.iter().rposition(|c| c["enabled"] == true).unwrap();
    assert_eq!(ctl[off]["state"], "stopping");
    let sp = ctl[off]["setpoint_n"].as_f64().unwrap();
    assert!(sp > 300.0, "disabled at once, still loaded: setpoint {sp} N");
    assert_eq!(ctl.last().unwrap()["state"], "stopped");
}

#[test]
fn profile_mode_refuses_manual_setpoints() {
    let d = Daemon::start("configs/sim-dkb.toml");
    let (code, body) = d.put_setpoint(r#"{"quad_force_n": 200}"#);
    assert_eq!(code, 409, "{body}");
    assert!(body["error"].as_str().unwrap().contains("profile"));
    // Still validated first: a bad value is a 422 even in profile mode.
    assert_eq!(d.put_setpoint(r#"{"quad_force_n": 1e9}"#).0, 422);
    let s = d.wait_for("the VIVO's first step", 30, |s| s["state"] == "running");
    assert_eq!(s["mode"], "profile");
    assert!(s["vivo"]["cycle"].is_number());
    let (status, _, _) = d.terminate();
    assert!(status.success());
}

#[test]
fn config_errors_name_the_file_key_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[control.pid]\nkp = -1.0\n").unwrap();
    let out = kneerig().arg("run").arg("--config").arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("control.pid.kp") && err.contains("-1"),
        "{err}"
    );
}

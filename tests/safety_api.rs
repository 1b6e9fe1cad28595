//! The supervisor through the real daemon's API (paced clock, simulated
//! rig): a drive fault injected through the API latches; `POST /api/v1/faults/reset`
//! needs the token, is refused while the cause persists and accepted once
//! it has cleared; nothing restarts by itself; faults injected through the
//! API are detected too; the recordings hold it all.

mod common;

use common::daemon::Daemon;
use common::*;

const TOKEN: &str = "s3cret-token";

fn config(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("configs/sim-manual.toml"))
        .unwrap()
        .replace(
            "profile = \"profiles/",
            &format!("profile = \"{}/configs/profiles/", root().display()),
        );
    let text = text
        .replace("[http]\n", &format!("[http]\ntoken = \"{TOKEN}\"\n"))
        .replace(
            "tuning = \"tuning/",
            &format!("tuning = \"{}/configs/tuning/", root().display()),
        );
    let p = dir.join("faulty.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn fault_reset_is_guarded_refused_while_the_cause_persists_and_nothing_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start_path(&config(dir.path()));
    d.wait_for("the run", 60, |s| s["loop"]["ticks"].as_u64().unwrap_or(0) > 200);
    // A tare under load would hide the load: refused while the drive is on.
    let (code, body) = d.request("POST", "/quad/tare", None, Some(TOKEN));
    assert_eq!(code, 409, "{body}");
    assert!(body["error"].as_str().unwrap().contains("drive is enabled"), "{body}");
    let (code, body) = d.request(
        "POST",
        "/faults/inject",
        Some(r#"{"kind": "drive_fault", "duration_s": 5.0}"#),
        Some(TOKEN),
    );
    assert_eq!(code, 200, "{body}");
    let t_fault = body["injected"]["at_s"].as_f64().unwrap();
    let s = d.wait_for("the drive fault", 60, |s| s["supervisor"]["state"] == "faulted");
    assert_eq!(s["supervisor"]["cause"], "drive_fault", "{s}");
    assert_eq!(s["supervisor"]["reaction"], "disable");
    assert_eq!(s["state"], "faulted");
    assert_eq!(s["quad"]["enabled"], false);
    let first_recording = s["recording"]["path"].as_str().unwrap().to_string();

    // Guarded like every state-changing route.
    assert_eq!(d.request("POST", "/faults/reset", None, None).0, 401);
    assert_eq!(d.request("POST", "/quad/tare", None, None).0, 401);
    // With the drive off a tare is taken (and recorded).
    let (code, body) = d.request("POST", "/quad/tare", None, Some(TOKEN));
    assert_eq!((code, &body["tare"]), (200, &serde_json::json!(true)), "{body}");
    // Refused while the drive still reports its fault (for 5 s of rig time).
    let before = d.status()["rig_time_s"].as_f64().unwrap();
    let (code, body) = d.request("POST", "/faults/reset", None, Some(TOKEN));
    let after = d.status()["rig_time_s"].as_f64().unwrap();
    if after < t_fault + 4.9 {
        assert_eq!(code, 409, "{body}");
        assert_eq!(body["cause"], "drive_fault", "{body}");
        assert!(body["error"].as_str().unwrap().contains("persists"));
    } else {
        panic!("the daemon was too slow to test the refusal (rig time {before}..{after} s)");
    }
    // No new run while it is latched.
    assert_eq!(
        d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), Some(TOKEN))
            .0,
        409
    );

    // Once the fault has cleared the reset is accepted; the faulted run
    // ends and nothing restarts by itself.
    let s = d.wait_for("the fault to clear", 60, |s| {
        s["rig_time_s"].as_f64().unwrap() > t_fault + 5.1 && s["supervisor"]["active"] == serde_json::json!([])
    });
    assert_eq!(s["supervisor"]["state"], "faulted", "still latched: {s}");
    let (code, body) = d.request("POST", "/faults/reset", None, Some(TOKEN));
    assert_eq!((code, &body["reset"]), (200, &serde_json::json!(true)), "{body}");
    let s = d.wait_for("the run to end", 60, |s| s["daemon"]["active_run"] == false);
    assert_eq!(s["supervisor"]["state"], "idle", "{s}");
    assert_eq!(s["supervisor"]["fault_latched"], false);

    // A new run, and a fault injected through the API (sim mode).
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), Some(TOKEN));
    assert_eq!(code, 201, "{body}");
    d.wait_for("the second run", 60, |s| {
        s["state"] == "manual" && s["loop"]["ticks"].as_u64().unwrap() > 700
    });
    assert_eq!(
        d.request("POST", "/faults/inject", Some(r#"{"kind": "tracker_occlusion"}"#), None)
            .0,
        401
    );
    let (code, body) = d.request("POST", "/faults/inject", Some(r#"{"kind": "nope"}"#), Some(TOKEN));
    assert_eq!(code, 422, "{body}");
    assert!(body["available"].as_array().unwrap().iter().any(|k| k == "link_loss"));
    let (code, body) = d.request(
        "POST",
        "/faults/inject",
        Some(r#"{"kind": "tracker_occlusion"}"#),
        Some(TOKEN),
    );
    assert_eq!(code, 200, "{body}");
    let s = d.wait_for("the occlusion fault", 60, |s| s["supervisor"]["state"] == "faulted");
    assert_eq!(s["supervisor"]["cause"], "tracker_occlusion", "{s}");
    let second_recording = s["recording"]["path"].as_str().unwrap().to_string();
    let (status, _log, _dir) = d.terminate();
    assert!(status.success() || status.code() == Some(3), "{status}");

    // The first run's recording: the fault, the refused reset, the reset.
    let bytes = read_file(first_recording.as_ref());
    let sup = json_of(&bytes, "/supervisor");
    let causes: Vec<&str> = sup.iter().map(|r| r["cause"].as_str().unwrap()).collect();
    assert!(causes.contains(&"drive_fault"), "{causes:?}");
    assert!(causes.contains(&"quad_tare"), "{causes:?}");
    let refused = causes.iter().position(|c| *c == "reset_refused");
    let reset = causes.iter().position(|c| *c == "reset").expect("reset recorded");
    if let Some(r) = refused {
        assert!(r < reset);
    }
    assert!(mcap::Summary::read(&bytes).unwrap().is_some(), "finalised");
    // The second: the injection and the ramp-down to the hold.
    let bytes = read_file(second_recording.as_ref());
    let ev = json_of(&bytes, "/events");
    assert!(ev.iter().any(|e| e["kind"] == "fault_injected"), "injection recorded");
    let sup = json_of(&bytes, "/supervisor");
    assert!(
        sup.iter()
            .any(|r| r["cause"] == "tracker_occlusion" && r["to"] == "holding"),
        "{sup:?}"
    );
    assert!(sup.iter().any(|r| r["cause"] == "hold_complete"), "{sup:?}");
}

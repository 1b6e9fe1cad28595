//! Run control through the real API: runs started, stopped and listed with
//! their files, the e-stop latching and resetting, the config, metrics and
//! live stream endpoints, and the OpenAPI document checked against the
//! running server.

mod common;

use common::daemon::Daemon;
use common::*;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::time::Duration;

fn manual_config(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("configs/sim-manual.toml")).unwrap();
    let profiles = root().join("configs/profiles");
    let text = text
        .replace(
            "profile = \"profiles/hold-30.toml\"",
            &format!(
                "profile = \"{}/hold-30.toml\"\nprofiles = [\"{}/isolated-45.toml\"]",
                profiles.display(),
                profiles.display()
            ),
        )
        .replace("[http]\n", &format!("[http]\n{extra}"))
        .replace(
            "tuning = \"tuning/",
            &format!("tuning = \"{}/configs/tuning/", root().display()),
        );
    let p = dir.join("api.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn wait_idle(d: &Daemon) -> Value {
    for _ in 0..600 {
        let (_, runs) = d.request("GET", "/runs", None, None);
        if runs["current"].is_null() && !runs["runs"].as_array().unwrap().is_empty() {
            return runs;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("run did not end");
}

#[test]
fn runs_estop_config_metrics_stream() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start_path(&manual_config(dir.path(), ""));
    d.wait_for("the first run", 30, |s| s["loop"]["ticks"].as_u64().unwrap() > 0);

    // One run at a time.
    let (_, runs) = d.request("GET", "/runs", None, None);
    let first = runs["current"]["id"].as_str().unwrap().to_string();
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), None);
    assert_eq!(code, 409, "{body}");
    // Stop it: it lands in the history with its recording.
    assert_eq!(d.request("POST", "/runs/current/stop", None, None).0, 200);
    let runs = wait_idle(&d);
    assert_eq!(runs["runs"][0]["id"], first.as_str());
    assert_eq!(runs["runs"][0]["state"], "stopped");
    let file = runs["runs"][0]["recording"].as_str().unwrap().to_string();
    assert!(
        mcap::Summary::read(&read_file(std::path::Path::new(&file)))
            .unwrap()
            .is_some()
    );
    assert_eq!(d.request("POST", "/runs/current/stop", None, None).0, 409);

    // Unknown profiles are named with what is on offer; malformed bodies 400.
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "nope"}"#), None);
    assert_eq!(code, 404);
    assert!(
        body["available"].as_array().unwrap().iter().any(|p| p == "isolated-45"),
        "{body}"
    );
    assert_eq!(d.request("POST", "/runs", Some(r#"{"prof": 1}"#), None).0, 400);

    // Tuning needs the rig to itself: refused during a run (below), run
    // here while idle, with the tuning file written under the data folder.
    let (code, body) = d.request(
        "POST",
        "/tune",
        Some(r#"{"flexion_deg": 30.0, "out": "api-30.toml"}"#),
        None,
    );
    assert_eq!(code, 200, "{body}");
    assert!(body["result"]["ku"].as_f64().unwrap() > 0.0 && body["result"]["kp"].as_f64().unwrap() > 0.0);
    assert!(std::path::Path::new(body["written"].as_str().unwrap()).exists());
    assert_eq!(
        d.request("POST", "/tune", Some(r#"{"out": "../escape.toml"}"#), None).0,
        422
    );

    // A second run from the configured set.
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), None);
    assert_eq!(code, 201, "{body}");
    d.wait_for("second run", 30, |s| {
        s["state"] == "manual" && s["loop"]["ticks"].as_u64().unwrap() > 100
    });
    assert_eq!(d.put_setpoint(r#"{"quad_force_n": 100}"#).0, 200);
    assert_eq!(
        d.request("POST", "/tune", Some("{}"), None).0,
        409,
        "tuning during a run"
    );

    // E-stop: actuator off at once, latched; new runs refused until reset.
    let (code, body) = d.request("POST", "/estop", None, None);
    assert_eq!((code, body["estop"].as_bool()), (200, Some(true)));
    let s = d.status();
    assert_eq!(s["state"], "estopped");
    assert_eq!(s["supervisor"]["estop_latched"], true);
    let runs = wait_idle(&d);
    assert_eq!(runs["runs"][0]["state"], "estopped");
    assert_eq!(
        d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), None).0,
        409
    );
    assert_eq!(d.request("POST", "/estop/reset", None, None).0, 200);
    assert_eq!(
        d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), None).0,
        201
    );
    d.wait_for("third run", 30, |s| s["state"] == "manual");

    // Config, with where it came from.
    let (code, cfg) = d.request("GET", "/config", None, None);
    assert_eq!(code, 200);
    assert_eq!(cfg["config"]["loop"]["period_us"], 1000);
    assert!(cfg["path"].as_str().unwrap().ends_with("api.toml"));

    // Prometheus metrics.
    let (code, text) = d.request("GET", "/metrics", None, None);
    assert_eq!(code, 200);
    let text = text.as_str().unwrap().to_string();
    for m in [
        "kneerig_loop_overruns_total",
        "kneerig_loop_latency_seconds_bucket{le=\"+Inf\"}",
        "kneerig_quad_error_newtons",
        "kneerig_link_errors_total",
        "kneerig_recorder_queue_depth",
        "kneerig_recorder_dropped_total",
    ] {
        assert!(text.contains(m), "{m} missing from metrics:\n{text}");
    }

    // Live stream: server-sent events at the chosen decimation.
    let resp = ureq::get(&format!("{}/stream?decimation=5", d.base)).call().unwrap();
    assert_eq!(resp.header("content-type"), Some("text/event-stream"));
    let mut events = Vec::new();
    for line in BufReader::new(resp.into_reader()).lines() {
        let line = line.unwrap();
        if let Some(data) = line.strip_prefix("data: ") {
            events.push(serde_json::from_str::<Value>(data).unwrap());
            if events.len() == 5 {
                break;
            }
        }
    }
    let t: Vec<f64> = events.iter().map(|e| e["rig_time_s"].as_f64().unwrap()).collect();
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "{t:?}");
    assert!(events[0]["measured_n"].is_number() && events[0]["state"].is_string());
    let (code, body) = d.request("GET", "/stream?decimation=0", None, None);
    assert_eq!((code, body["field"].as_str()), (422, Some("decimation")));
    assert_eq!(d.request("GET", "/stream?rate=3", None, None).0, 400);

    let (status, log, _dir) = d.terminate();
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}

#[test]
fn openapi_matches_the_server_and_the_token_guards_state_changes() {
    let dir = tempfile::tempdir().unwrap();
    let d = Daemon::start_path(&manual_config(dir.path(), "token = \"s3cret\"\n"));
    d.wait_for("the first run", 30, |s| s["loop"]["ticks"].as_u64().unwrap() > 0);
    let (code, doc) = d.request("GET", "/openapi.json", None, None);
    assert_eq!(code, 200);
    assert_eq!(doc["openapi"], "3.1.0");
    let mut guarded = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        let sub = path.strip_prefix("/api/v1").unwrap();
        for (method, op) in item.as_object().unwrap() {
            if sub == "/stream" || sub == "/estop" {
                continue; // streaming; and pressing the e-stop here would end the test's run
            }
            let body = op.get("requestBody").map(|_| {
                if sub == "/setpoint" {
                    r#"{"quad_force_n": 10}"#
                } else if sub == "/runs" {
                    // A profile on offer: the body passes, the busy rig is 409.
                    r#"{"profile": "hold-30"}"#
                } else {
                    r#"{"profile": "nope"}"#
                }
            });
            let needs_token = op.get("security").is_some();
            let (code, resp) = d.request(&method.to_uppercase(), sub, body, None);
            if needs_token {
                guarded += 1;
                assert_eq!(code, 401, "{method} {path} without the token: {resp}");
                let (code, _) = d.request(&method.to_uppercase(), sub, body, Some("wrong"));
                assert_eq!(code, 401, "{method} {path} with a wrong token");
            }
            let (code, resp) = d.request(&method.to_uppercase(), sub, body, Some("s3cret"));
            assert!(
                code != 404 && code != 405 && code != 401,
                "{method} {path}: {code} {resp}"
            );
            // Documented responses only.
            assert!(
                op["responses"].get(code.to_string()).is_some(),
                "{method} {path} answered undocumented {code}"
            );
        }
    }
    assert_eq!(
        guarded, 8,
        "setpoint, runs, stop, e-stop reset, tune, fault reset, quadriceps tare and fault injection need the token"
    );
    // Reads stay open; undocumented paths do not exist.
    assert_eq!(d.request("GET", "/status", None, None).0, 200);
    assert_eq!(d.request("GET", "/nothing", None, None).0, 404);
    // The e-stop never needs a token.
    assert_eq!(d.request("POST", "/estop", None, None).0, 200);
    let (status, log, _dir) = d.terminate();
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}

#[test]
fn beyond_loopback_needs_a_token() {
    let out = kneerig()
        .args(["run", "--config"])
        .arg(root().join("configs/sim-manual.toml"))
        .args(["--http", "0.0.0.0:0"])
        .env_remove("KNEERIG_API_TOKEN")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("http.token") && err.contains("0.0.0.0"), "{err}");
}

#[test]
fn a_run_killed_with_sigkill_is_recovered_to_its_last_chunk() {
    let d = Daemon::start("configs/sim-dkb.toml");
    d.wait_for("3 s of rig time", 60, |s| s["rig_time_s"].as_f64().unwrap() > 3.5);
    let file = d.status()["recording"]["path"].as_str().unwrap().to_string();
    let mut child = d.child;
    child.kill().unwrap(); // SIGKILL: nothing is finalised
    child.wait().unwrap();
    let bytes = read_file(std::path::Path::new(&file));
    assert!(
        mcap::Summary::read(&bytes).map(|s| s.is_none()).unwrap_or(true),
        "a killed run cannot have a summary"
    );
    let out = std::path::PathBuf::from(format!("{file}.recovered.mcap"));
    let r = kneerig()
        .arg("recover")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rec = read_file(&out);
    let s = mcap::Summary::read(&rec)
        .unwrap()
        .expect("the recovered file is finalised");
    // More than a thousand samples come back (a batch message of a 1 kHz
    // channel holds up to a second's samples, so count samples, not
    // messages).
    let samples = kneerig::recording::decode::json_messages(&rec, |_| true).unwrap().len();
    assert!(samples > 1000, "{samples} samples recovered");
    let ctl = messages(&rec, |t| t == "/control");
    let last = ctl.last().unwrap().log_time as f64 * 1e-9;
    // Chunks are flushed every second: at most about a second is lost.
    assert!(last > 1.5, "recovered only up to {last} s");
    assert_eq!(s.metadata_indexes.len(), 1, "the run's metadata survives");
    // Every message recovered is intact (protobuf, decoded with the
    // schema the recovered file carries).
    let intact = kneerig::recording::decode::json_messages(&rec, |t| t == "/control").unwrap();
    // (A protobuf message of /control is a batch of several samples:
    // every sample the recovered batches hold is read back.)
    let in_batches: u64 = ctl
        .iter()
        .map(|m| kneerig::recording::batch::times(&m.data).expect("a /control batch").0)
        .sum();
    assert_eq!(
        intact.len() as u64,
        in_batches,
        "{} samples read from {} batches",
        intact.len(),
        ctl.len()
    );
    assert!(
        intact.len() > ctl.len(),
        "{} samples in {} batches",
        intact.len(),
        ctl.len()
    );
    assert!(intact.iter().take(500).all(|(_, _, v)| v["setpoint_n"].is_number()));
}

//! The wedged states and the hostile bodies of issue 14: an out-of-range
//! injection is refused with 422 naming the range (and nothing wedges); a
//! run whose fault persists ends on a stop and the operator gets back to a
//! new run through the API; `POST /tune` refuses a bad file name before the
//! experiment; bodies that are not objects of the documented shape, not
//! JSON, too large or of another media type get their 4xx in the error
//! shape; the bearer scheme is case-insensitive.

mod hardening_common;

use hardening_common::{Spawned, TOKEN, config_copy};
use std::time::Duration;

/// A raw request: method, path, content type, body, token header value.
fn raw(
    d: &Spawned,
    method: &str,
    path: &str,
    ctype: Option<&str>,
    body: &str,
    auth: Option<&str>,
) -> (u16, serde_json::Value, String) {
    let mut req = ureq::request(method, &format!("{}{path}", d.base)).timeout(Duration::from_secs(30));
    if let Some(a) = auth {
        req = req.set("authorization", a);
    }
    if let Some(c) = ctype {
        req = req.set("content-type", c);
    }
    let resp = match req.send_string(body) {
        Ok(r) => r,
        Err(ureq::Error::Status(_, r)) => r,
        Err(e) => panic!("{method} {path}: {e}"),
    };
    let code = resp.status();
    let ct = resp.content_type().to_string();
    let text = resp.into_string().unwrap_or_default();
    (
        code,
        serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text)),
        ct,
    )
}

#[test]
fn no_request_wedges_the_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy("sim-manual.toml", "max_body_bytes = 1024", dir.path());
    let data = dir.path().join("data");
    let d = Spawned::start(&cfg, &data, None);
    d.wait_for("the manual run, supervised", 30, |s| {
        s["state"] == "manual" && s["supervisor"]["state"] == "running"
    });
    let bearer = format!("Bearer {TOKEN}");

    // The wedging injection: refused, naming the field and its range.
    let (code, body) = d.request(
        "POST",
        "/faults/inject",
        Some(r#"{"kind":"strap_slack","magnitude":-1e300}"#),
        true,
    );
    assert_eq!(code, 422, "{body}");
    assert_eq!(body["field"], "magnitude");
    assert!(body["min"].is_number() && body["max"].is_number(), "{body}");
    for bad in [
        r#"{"kind":"drive_fault","at_s":1e6}"#,
        r#"{"kind":"quad_drift","magnitude":1e9}"#,
        r#"{"kind":"quad_spike","duration_s":-1}"#,
    ] {
        let (code, body) = d.request("POST", "/faults/inject", Some(bad), true);
        assert_eq!(code, 422, "{bad}: {body}");
        assert!(body["error"].as_str().unwrap().contains("outside"), "{body}");
    }
    for bad in [
        r#"{"kind":"strap_slack","magnitude":null}"#,
        "[300]",
        r#"{"kind":"drive_fault","magnitude":3}"#,
    ] {
        let (code, body) = d.request("POST", "/faults/inject", Some(bad), true);
        assert_eq!(code, 400, "{bad}: {body}");
    }
    // Nothing latched, the run goes on and takes a setpoint.
    let s = d.status();
    assert_eq!(s["supervisor"]["state"], "running", "{s}");
    assert_eq!(
        d.request("PUT", "/setpoint", Some(r#"{"quad_force_n": 100}"#), true).0,
        200
    );

    // A cause that persists: reset refused, a stop ends the run, and then
    // the fault resets and a new run starts.
    let (code, body) = d.request("POST", "/faults/inject", Some(r#"{"kind": "quad_dropout"}"#), true);
    assert_eq!(code, 200, "{body}");
    d.wait_for("the fault", 30, |s| s["supervisor"]["state"] == "faulted");
    let (code, body) = d.request("POST", "/faults/reset", None, true);
    assert_eq!(code, 409, "{body}");
    let (code, body) = d.request("POST", "/runs/current/stop", None, true);
    assert_eq!(code, 200, "{body}");
    d.wait_no_run();
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), true);
    assert_eq!(code, 409, "the fault is still latched: {body}");
    let (code, body) = d.request("POST", "/faults/reset", None, true);
    assert_eq!((code, body["reset"].as_bool()), (200, Some(true)), "{body}");
    let (code, body) = d.request("POST", "/runs", Some(r#"{"profile": "hold-30"}"#), true);
    assert_eq!(code, 201, "{body}");
    d.wait_for("the new run", 30, |s| s["state"] == "manual");

    // Tuning: a bad file name is refused before any experiment (a run is
    // active, so an experiment would have been 409).
    for out in ["a\u{0}b", &"x".repeat(300), "../up", ""] {
        let body = serde_json::json!({ "out": out }).to_string();
        let (code, resp) = d.request("POST", "/tune", Some(&body), true);
        assert_eq!((code, resp["field"].as_str()), (422, Some("out")), "{out:?}: {resp}");
    }
    let (code, resp) = d.request("POST", "/tune", Some(r#"{"rule": "magic"}"#), true);
    assert_eq!((code, resp["field"].as_str()), (422, Some("rule")), "{resp}");
    assert!(!data.join("tuning").exists());

    // Shapes, media types, sizes: the error shape every time.
    for path in ["/setpoint", "/runs", "/faults/inject"] {
        let method = if path == "/setpoint" { "PUT" } else { "POST" };
        let (code, body, ct) = raw(&d, method, path, Some("application/json"), "[300]", Some(&bearer));
        assert_eq!(code, 400, "{path}: {body}");
        assert!(
            ct.starts_with("application/json") && body["error"].is_string(),
            "{path}: {ct} {body}"
        );
        let (code, body, _) = raw(&d, method, path, Some("application/json"), "", Some(&bearer));
        assert_eq!(code, 400, "{path} empty: {body}");
        let (code, body, _) = raw(
            &d,
            method,
            path,
            Some("text/plain"),
            r#"{"quad_force_n": 1}"#,
            Some(&bearer),
        );
        assert_eq!(code, 415, "{path}: {body}");
        assert!(body["error"].is_string(), "{body}");
    }
    let big = format!(r#"{{"quad_force_n": 1{}}}"#, " ".repeat(4096));
    let (code, body, ct) = raw(&d, "PUT", "/setpoint", Some("application/json"), &big, Some(&bearer));
    assert_eq!(code, 413, "{body}");
    assert!(ct.starts_with("application/json") && body["error"].as_str().unwrap().contains("max_body_bytes"));
    // The e-stop takes anything: no token, any media type, any size.
    let (code, _, _) = raw(
        &d,
        "POST",
        "/estop/reset",
        Some("application/json"),
        "",
        Some("bearer nope"),
    );
    assert_eq!(code, 401);
    for auth in [format!("bearer {TOKEN}"), format!("BEARER {TOKEN}")] {
        let (code, body, _) = raw(
            &d,
            "PUT",
            "/setpoint",
            Some("application/json"),
            r#"{"quad_force_n": 50}"#,
            Some(&auth),
        );
        assert_eq!(code, 200, "{auth}: {body}");
    }
    let (code, _, _) = raw(&d, "POST", "/estop", Some("text/plain"), &big, None);
    assert_eq!(code, 200);
    assert_eq!(d.status()["supervisor"]["estop_latched"], true);
    let (status, log) = d.signal_and_wait("INT");
    assert!(
        status.success() || status.code() == Some(3),
        "{status}\n{}",
        log.join("\n")
    );
}

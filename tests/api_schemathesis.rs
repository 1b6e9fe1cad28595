//! schemathesis against the served OpenAPI document (issue 14): the real
//! daemon in manual and in profile mode, with the token, every check, at
//! least 100 examples per operation, zero failures; and a pass without the
//! token over every state-changing operation, in which every answer is 401
//! and nothing changes.
//!
//! `GET /api/v1/stream` is left out of the schemathesis passes: it is an
//! endless server-sent event stream, which a schemathesis request would
//! wait on until its timeout (`tests/http_api.rs` covers it). The CLI comes
//! from PyPI (`.ci/run` installs it); without it the tests fail when
//! `CI=true` and are skipped, saying why, otherwise.

mod hardening_common;

use hardening_common::{Spawned, TOKEN, config_copy};
use serde_json::Value;
use std::process::Command;

/// Examples per operation and phase.
const EXAMPLES: &str = "100";

/// Whether the schemathesis CLI is here; panics when it is not and CI is.
fn have_schemathesis() -> bool {
    let ok = Command::new("schemathesis")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "schemathesis is not installed (pip install schemathesis; .ci/run does it)"
        );
        eprintln!("SKIPPED: schemathesis is not installed (pip install schemathesis)");
    }
    ok
}

/// Run `schemathesis run` against `d`'s document with `args`, in `dir`
/// (where it keeps its cache); its exit status and output.
fn schemathesis(d: &Spawned, dir: &std::path::Path, args: &[&str]) -> (bool, String) {
    let out = Command::new("schemathesis")
        .current_dir(dir)
        .arg("run")
        .arg(format!("{}/openapi.json", d.base))
        .args([
            "--seed",
            "14",
            "--workers",
            "1",
            "--request-timeout",
            "120",
            "--no-color",
        ])
        .args(["--exclude-path", "/api/v1/stream"])
        .args(args)
        .env("SCHEMATHESIS_HOOKS", "")
        .output()
        .expect("schemathesis runs");
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn full_pass(config: &str) {
    if !have_schemathesis() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy(config, "", dir.path());
    let mut d = Spawned::start(&cfg, &dir.path().join("data"), None);
    d.wait_for("the first run", 30, |s| s["daemon"]["active_run"] == true);
    let auth = format!("Authorization: Bearer {TOKEN}");
    let (ok, out) = schemathesis(
        &d,
        dir.path(),
        &["--checks", "all", "--max-examples", EXAMPLES, "-H", &auth],
    );
    assert!(ok, "schemathesis found failures against {config}:\n{out}");
    assert!(d.alive(), "the daemon ended during the pass");
    let (status, log) = d.signal_and_wait("INT");
    assert!(
        status.success() || status.code() == Some(3),
        "{status}\n{}",
        log.join("\n")
    );
    assert!(!log.iter().any(|l| l.contains("panicked")), "{}", log.join("\n"));
}

#[test]
fn schemathesis_finds_nothing_in_manual_mode() {
    full_pass("sim-manual.toml");
}

#[test]
fn schemathesis_finds_nothing_in_profile_mode() {
    full_pass("sim-dkb.toml");
}

/// What a state-changing request would change.
fn fingerprint(d: &Spawned) -> Value {
    let s = d.status();
    let (_, runs) = d.request("GET", "/runs", None, false);
    serde_json::json!({
        "run": runs["current"]["id"],
        "history": runs["runs"].as_array().map(|r| r.len()),
        "estop": s["supervisor"]["estop_latched"],
        "fault": s["supervisor"]["fault_latched"],
        "supervisor": s["supervisor"]["state"],
        "target": s["quad"]["manual_target_n"],
    })
}

#[test]
fn without_the_token_every_state_change_is_401_and_nothing_changes() {
    if !have_schemathesis() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy("sim-manual.toml", "", dir.path());
    let data = dir.path().join("data");
    let mut d = Spawned::start(&cfg, &data, None);
    d.wait_for("the manual run, supervised", 30, |s| {
        s["state"] == "manual" && s["supervisor"]["state"] == "running"
    });
    let before = fingerprint(&d);
    let har = dir.path().join("no-token.har");
    let (_, out) = schemathesis(
        &d,
        dir.path(),
        &[
            "--checks",
            "not_a_server_error",
            "--max-examples",
            EXAMPLES,
            "--include-method",
            "POST",
            "--include-method",
            "PUT",
            "--exclude-path",
            "/api/v1/estop",
            "--report",
            "har",
            "--report-har-path",
            har.to_str().unwrap(),
        ],
    );
    let har: Value = serde_json::from_slice(&std::fs::read(&har).unwrap_or_else(|e| panic!("{e}\n{out}"))).unwrap();
    let entries = har["log"]["entries"].as_array().unwrap();
    let mut per_op = std::collections::BTreeMap::<String, usize>::new();
    for e in entries {
        let method = e["request"]["method"].as_str().unwrap();
        let url = e["request"]["url"].as_str().unwrap();
        let path = url.split("/api/v1").nth(1).unwrap_or(url).split('?').next().unwrap();
        let code = e["response"]["status"].as_u64().unwrap();
        assert_eq!(code, 401, "{method} {url} without the token answered {code}\n{out}");
        *per_op.entry(format!("{method} {path}")).or_default() += 1;
    }
    // Every state-changing operation was tried.
    for op in [
        "PUT /setpoint",
        "POST /runs",
        "POST /runs/current/stop",
        "POST /estop/reset",
        "POST /tune",
        "POST /faults/reset",
        "POST /faults/inject",
        "POST /quad/tare",
    ] {
        assert!(
            per_op.get(op).is_some_and(|&n| n > 0),
            "{op} not tried: {per_op:?}\n{out}"
        );
    }
    assert!(d.alive());
    assert_eq!(
        fingerprint(&d),
        before,
        "a request without the token changed the daemon's state"
    );
    assert!(!data.join("tuning").exists(), "a tuning file was written");
    let (status, log) = d.signal_and_wait("INT");
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}

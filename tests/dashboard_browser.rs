//! The operator's page in a real browser: the daemon on the simulated rig
//! (paced, loopback, free port), Debian's chromium driven by selenium
//! through the system chromedriver (`tests/dashboard_browser.py` holds the
//! checks). One test runs both scenarios in turn, so that only one browser
//! and one daemon share the machine at a time:
//!
//! - a profile-mode daemon: values change, a profile run is started from
//!   the page and runs, a recording downloads, the screenshot of the
//!   running page goes to `target/dashboard/running.png`, the e-stop
//!   disables the actuator and latches;
//! - a manual-mode daemon with a token: controls disabled until the token
//!   is entered, 422/409 shown, a manual setpoint reached, the e-stop
//!   working with the stream closed.
//!
//! Both check that every request the page made went to the daemon. Without
//! chromium, chromedriver or selenium the test fails when `CI=true` and
//! otherwise skips, saying why.

mod common;

use common::daemon::Daemon;
use common::*;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// What is missing to run the browser, if anything.
fn missing_tools() -> Vec<String> {
    let mut missing = Vec::new();
    let on_path = |name: &str| {
        std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
    };
    if !on_path("chromium") && !on_path("chromium-browser") {
        missing.push("chromium (apt-get install chromium)".to_string());
    }
    if !Path::new(CHROMEDRIVER).is_file() {
        missing.push(format!("{CHROMEDRIVER} (apt-get install chromium-driver)"));
    }
    let selenium = Command::new("python3")
        .args(["-c", "import selenium"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !selenium {
        missing.push("python3 with selenium (python3 -m pip install selenium)".to_string());
    }
    missing
}

/// A config under `dir`: `base` (a config of `configs/`) with every
/// relative path made absolute, `extra_control` lines added to `[control]`
/// and `http` lines to `[http]`, and the loop at SCHED_FIFO priority 50 (as
/// in the lab; granted to root, and the loop runs on without it): the
/// browser and the other builds of a shared machine must not starve the
/// simulated rig's loop into a fault in the middle of the checks.
fn config(dir: &Path, base: &str, extra_control: &str, http: &str) -> PathBuf {
    let configs = root().join("configs");
    let text = std::fs::read_to_string(configs.join(base))
        .unwrap()
        .replace(
            "profile = \"profiles/",
            &format!("profile = \"{}/profiles/", configs.display()),
        )
        .replace(
            "tuning = \"tuning/",
            &format!("tuning = \"{}/tuning/", configs.display()),
        )
        .replace("[control]\n", &format!("[control]\n{extra_control}"))
        .replace("[http]\n", &format!("[http]\n{http}"))
        .replace("priority = 0", "priority = 50");
    let p = dir.join(base);
    std::fs::write(&p, text).unwrap();
    p
}

/// Run one scenario of the script: the browser starts first, then the
/// daemon on `config`, whose address the script reads once it is `READY`.
/// Panics with the script's output if a check failed; returns the daemon.
fn scenario(config: &Path, args: &[&str]) -> Daemon {
    let mut py = Command::new("python3")
        .arg(root().join("tests/dashboard_browser.py"))
        .args(["--base", "-"])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut stdout = BufReader::new(py.stdout.take().unwrap());
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    if first.trim() != "READY" {
        let _ = py.kill();
        let mut err = String::new();
        let _ = py.stderr.take().unwrap().read_to_string(&mut err);
        panic!("the browser did not start: {first}{err}");
    }
    let d = Daemon::start_path(config);
    let base = d.base.strip_suffix("/api/v1").unwrap();
    writeln!(py.stdin.take().unwrap(), "{base}").unwrap();
    let mut rest = String::new();
    stdout.read_to_string(&mut rest).unwrap();
    let out = py.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{rest}");
    assert!(
        out.status.success(),
        "dashboard_browser.py {args:?} failed ({}):\n{rest}\n{stderr}",
        out.status
    );
    d
}

#[test]
fn dashboard_in_chromium() {
    let missing = missing_tools();
    if !missing.is_empty() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true and the browser test cannot run; missing: {missing:?} (.ci/run installs them)"
        );
        println!("SKIPPED dashboard_in_chromium: missing {missing:?} (CI unset)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let profiles = root().join("configs/profiles");

    // Profile mode: the DKB, and a short DKB to start from the page.
    let cfg = config(
        dir.path(),
        "sim-dkb.toml",
        &format!("profiles = [\"{}/dkb-500-short.toml\"]\n", profiles.display()),
        "",
    );
    let shot = root().join("target/dashboard/running.png");
    let _ = std::fs::remove_file(&shot);
    let d = scenario(&cfg, &["--scenario", "profile", "--screenshot", shot.to_str().unwrap()]);
    let s = d.status();
    assert_eq!(s["supervisor"]["estop_latched"], true, "{s}");
    assert_eq!(s["quad"]["enabled"], false, "{s}");
    let png = read_file(&shot);
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "screenshot {}",
        shot.display()
    );
    let (status, log, _) = d.terminate();
    assert!(status.success(), "exit {status}; log:\n{}", log.join("\n"));

    // Manual mode with a token.
    let cfg = config(dir.path(), "sim-manual.toml", "", "token = \"page-s3cret\"\n");
    let d = scenario(&cfg, &["--scenario", "manual", "--token", "page-s3cret"]);
    let s = d.status();
    assert_eq!(s["supervisor"]["estop_latched"], true, "{s}");
    assert_eq!(s["quad"]["enabled"], false, "{s}");
    let (status, log, _) = d.terminate();
    assert!(status.success(), "exit {status}; log:\n{}", log.join("\n"));
}

//! Helpers of the hardware tests: an emulated-rig config in a temporary
//! folder (free ports, ptys there), the emulator and the daemon as real
//! child processes, status polling, SIGTERM.
#![allow(dead_code)]

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A free loopback TCP port (bound and released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// An emulated-rig config in `dir`: configs/emulated-rig.toml with free
/// ports, ptys in `dir`, the short DKB profile, and `backend`.
pub struct Setup {
    /// The config file.
    pub config: PathBuf,
    /// HTTP port of the daemon.
    pub http: u16,
    /// The config text, with `@GATEWAY@` where the gateway address goes.
    pub template: String,
}

/// Write the config.
pub fn setup(dir: &Path, backend: &str) -> Setup {
    setup_with(dir, backend, |t| t)
}

/// Write the config, its text edited by `edit` first.
pub fn setup_with(dir: &Path, backend: &str, edit: impl FnOnce(String) -> String) -> Setup {
    let text = std::fs::read_to_string(root().join("configs/emulated-rig.toml")).unwrap();
    let http = free_port();
    let profile = root().join("configs/profiles/dkb-500-short.toml");
    let text = text
        .replace("backend = \"hardware\"", &format!("backend = \"{backend}\""))
        .replace("profiles/dkb-500-short.toml", &profile.display().to_string())
        .replace("127.0.0.1:8080", &format!("127.0.0.1:{http}"))
        .replace("127.0.0.1:20000", "@GATEWAY@")
        .replace("/tmp/kneerig-daq", &dir.join("daq").display().to_string())
        .replace("/tmp/kneerig-tracker", &dir.join("tracker").display().to_string());
    let text = edit(text);
    let config = dir.join("rig.toml");
    // The emulator binds port 0; start_emulator writes the port it got.
    std::fs::write(&config, text.replace("@GATEWAY@", "127.0.0.1:0")).unwrap();
    Setup {
        config,
        http,
        template: text,
    }
}

/// A child process that is killed if the test panics.
pub struct Proc(pub Option<Child>);

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Start `kneerig emulate --config … --once` plus `extra`, wait for its
/// ready line.
pub fn start_emulator(s: &Setup, extra: &[&str]) -> Proc {
    start_emulator_reporting(s, extra).0
}

/// [`start_emulator`], and the thread that gives the rest of its stdout
/// (the session reports, one JSON line) once it exits.
pub fn start_emulator_reporting(s: &Setup, extra: &[&str]) -> (Proc, std::thread::JoinHandle<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kneerig"))
        .args(["emulate", "--once", "--config"])
        .arg(&s.config)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("emulator starts");
    let mut line = String::new();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    out.read_line(&mut line).unwrap();
    // Keep reading, so that the emulator's last report has somewhere to go.
    let rest = drain(out);
    let v: Value = serde_json::from_str(line.trim()).unwrap_or_else(|e| panic!("ready line {line:?}: {e}"));
    assert_eq!(v["ready"], true, "{line}");
    let gateway = v["gateway"].as_str().unwrap();
    std::fs::write(&s.config, s.template.replace("@GATEWAY@", gateway)).unwrap();
    (Proc(Some(child)), rest)
}

/// Start the daemon (`kneerig run --json`, paced) on `s`; its stdout and
/// stderr drained on threads.
pub fn spawn_daemon(
    s: &Setup,
    data_dir: &Path,
) -> (Proc, std::thread::JoinHandle<String>, std::thread::JoinHandle<String>) {
    spawn_daemon_with(s, data_dir, &[])
}

/// [`spawn_daemon`] with extra `kneerig run` arguments.
fn spawn_daemon_with(
    s: &Setup,
    data_dir: &Path,
    extra: &[&str],
) -> (Proc, std::thread::JoinHandle<String>, std::thread::JoinHandle<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kneerig"))
        .args(["run", "--json"])
        .args(extra)
        .arg("--config")
        .arg(&s.config)
        .arg("--data-dir")
        .arg(data_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("daemon starts");
    let out_t = drain(child.stdout.take().unwrap());
    let err_t = drain(child.stderr.take().unwrap());
    (Proc(Some(child)), out_t, err_t)
}

/// `GET /api/v1/status` of the daemon on `s`, if it answers.
pub fn status(s: &Setup) -> Option<Value> {
    let url = format!("http://127.0.0.1:{}/api/v1/status", s.http);
    ureq::get(&url)
        .timeout(Duration::from_secs(5))
        .call()
        .ok()?
        .into_json::<Value>()
        .ok()
}

/// Read a child's pipe on a thread (a full pipe would block the child's
/// logging, and with it the child).
fn drain(mut r: impl std::io::Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut b = Vec::new();
        let _ = r.read_to_end(&mut b);
        String::from_utf8_lossy(&b).to_string()
    })
}

/// The outcome of a daemon run.
pub struct Run {
    /// The summary JSON.
    pub summary: Value,
    /// Every status seen over HTTP (polled every 20 ms), in order.
    pub statuses: Vec<Value>,
    /// `GET /api/v1/metrics` once a second of the run, in order.
    pub metrics: Vec<String>,
    /// The daemon's log.
    pub log: String,
}

/// Run the daemon on `s` until its run is over (done, error or stopped),
/// then SIGTERM it (a run ended by an error exits by itself) and collect the
/// summary.
pub fn run_daemon(s: &Setup, data_dir: &Path) -> Run {
    let (mut p, out_t, err_t) = spawn_daemon(s, data_dir);
    let url = format!("http://127.0.0.1:{}/api/v1/status", s.http);
    let deadline = Instant::now() + Duration::from_secs(240);
    let mut statuses: Vec<Value> = Vec::new();
    let mut metrics: Vec<String> = Vec::new();
    let mut next_metrics = Instant::now();
    let mut exited = false;
    loop {
        if Instant::now() > deadline {
            let mut c = p.0.take().unwrap();
            let _ = c.kill();
            let _ = c.wait();
            let log = err_t.join().unwrap();
            let tail: Vec<&str> = log.lines().rev().take(80).collect();
            panic!(
                "the run did not end in time; last status {:?}\n--- daemon log (tail) ---\n{}",
                statuses.last(),
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
        if let Some(c) = p.0.as_mut()
            && let Ok(Some(_)) = c.try_wait()
        {
            exited = true;
            break;
        }
        if let Ok(r) = ureq::get(&url).timeout(Duration::from_secs(5)).call()
            && let Ok(v) = r.into_json::<Value>()
        {
            let st = v["state"].as_str().unwrap_or("").to_string();
            let off = v["quad"]["enabled"] == false;
            statuses.push(v);
            if Instant::now() >= next_metrics
                && let Ok(r) = ureq::get(&url.replace("/status", "/metrics"))
                    .timeout(Duration::from_secs(5))
                    .call()
                && let Ok(text) = r.into_string()
            {
                metrics.push(text);
                next_metrics = Instant::now() + Duration::from_secs(1);
            }
            // A run ended by a fault stays latched (state faulted/error) with
            // the drive off until reset or SIGTERM.
            if matches!(st.as_str(), "done" | "stopped" | "error" | "faulted") && off {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let child = p.0.take().unwrap();
    if !exited {
        let pid = child.id().to_string();
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    }
    let mut child = child;
    let _ = child.wait();
    let log = err_t.join().unwrap();
    let stdout = out_t.join().unwrap();
    let summary: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("summary is not JSON ({e}): {stdout}\n--- daemon log ---\n{log}"));
    Run {
        summary,
        statuses,
        metrics,
        log,
    }
}

/// Run the daemon on the lockstep clock (`hardware.lockstep`): it runs the
/// profile to its end as fast as the emulator answers and exits.
pub fn run_daemon_lockstep(s: &Setup, data_dir: &Path) -> Run {
    run_daemon_lockstep_with(s, data_dir, &[])
}

/// [`run_daemon_lockstep`] with extra `kneerig run` arguments.
pub fn run_daemon_lockstep_with(s: &Setup, data_dir: &Path, extra: &[&str]) -> Run {
    let mut args = vec!["--clock", "lockstep"];
    args.extend_from_slice(extra);
    let (mut p, out_t, err_t) = spawn_daemon_with(s, data_dir, &args);
    let deadline = Instant::now() + Duration::from_secs(400);
    while p.0.as_mut().unwrap().try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the lockstep run did not end in time");
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = p.0.take().unwrap().wait();
    let log = err_t.join().unwrap();
    let stdout = out_t.join().unwrap();
    let summary: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("summary is not JSON ({e}): {stdout}\n--- daemon log ---\n{log}"));
    Run {
        summary,
        statuses: Vec::new(),
        metrics: Vec::new(),
        log,
    }
}

/// Every message of a recording on `topic`, as JSON.
pub fn json_of(bytes: &[u8], topic: &str) -> Vec<Value> {
    kneerig::recording::decode::json_messages(bytes, |t| t == topic)
        .expect("valid MCAP")
        .into_iter()
        .map(|(_, _, v)| v)
        .collect()
}

/// Tracking RMSE over the `running` ticks of a recording, and their count.
pub fn tracking(bytes: &[u8]) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0usize);
    for c in json_of(bytes, "/control") {
        if c["state"] != "running" {
            continue;
        }
        let e = c["setpoint_n"].as_f64().unwrap() - c["measured_n"].as_f64().unwrap();
        sum += e * e;
        n += 1;
    }
    assert!(n > 0, "no running ticks");
    ((sum / n as f64).sqrt(), n)
}

/// The recording of a summary.
pub fn recording(summary: &Value) -> Vec<u8> {
    std::fs::read(summary["recording"].as_str().expect("recording path")).unwrap()
}

/// Events of a recording: (kind, value).
pub fn events(bytes: &[u8]) -> Vec<(String, f64)> {
    json_of(bytes, "/events")
        .iter()
        .map(|e| (e["kind"].as_str().unwrap().to_string(), e["value"].as_f64().unwrap()))
        .collect()
}

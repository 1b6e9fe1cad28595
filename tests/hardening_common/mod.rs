//! Helpers of the API hardening tests: a config copied from `configs/` with
//! its relative paths made absolute and extra `[http]` keys, and a daemon
//! started from it with a token and, optionally, a low open-file limit.
#![allow(dead_code)]

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The token every hardening daemon runs with.
pub const TOKEN: &str = "hardening-token";

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `configs/NAME` written to `dir` with its profile and tuning paths made
/// absolute and `http_extra` (TOML lines) added to its `[http]` table.
pub fn config_copy(name: &str, http_extra: &str, dir: &Path) -> PathBuf {
    let configs = root().join("configs");
    let text = std::fs::read_to_string(configs.join(name)).unwrap();
    assert!(text.contains("[http]\n"), "{name} has an [http] table");
    let abs = |s: &str, key: &str, sub: &str| {
        s.replace(
            &format!("{key} = \"{sub}/"),
            &format!("{key} = \"{}/{sub}/", configs.display()),
        )
    };
    let text = abs(&abs(&text, "profile", "profiles"), "tuning", "tuning");
    let text = text.replace("[http]\n", &format!("[http]\n{http_extra}\n"));
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A daemon on the paced clock, its API on an ephemeral loopback port.
pub struct Spawned {
    /// The process.
    pub child: Child,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// `http://ADDR/api/v1`.
    pub base: String,
    /// Every stderr line so far.
    pub log: Arc<Mutex<Vec<String>>>,
}

impl Spawned {
    /// Start `kneerig run --config CONFIG` with the token in the
    /// environment; with `nofile`, under `ulimit -n NOFILE` (soft and hard).
    pub fn start(config: &Path, data: &Path, nofile: Option<u32>) -> Spawned {
        let bin = env!("CARGO_BIN_EXE_kneerig");
        let mut cmd = match nofile {
            Some(n) => {
                let mut c = Command::new("sh");
                c.arg("-c").arg(format!("ulimit -n {n} && exec \"$0\" \"$@\"")).arg(bin);
                c
            }
            None => Command::new(bin),
        };
        cmd.arg("run")
            .arg("--config")
            .arg(config)
            .args(["--http", "127.0.0.1:0", "--data-dir"])
            .arg(data)
            .env("KNEERIG_API_TOKEN", TOKEN)
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().unwrap();
        let log: Arc<Mutex<Vec<String>>> = Arc::default();
        let (tx, rx) = std::sync::mpsc::channel();
        let stderr = child.stderr.take().unwrap();
        let l = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("http api listening addr=").nth(1) {
                    let _ = tx.send(rest.split_whitespace().next().unwrap_or("").to_string());
                }
                l.lock().unwrap().push(line);
            }
        });
        let addr = rx
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| panic!("daemon did not listen; log:\n{}", log.lock().unwrap().join("\n")));
        Spawned {
            child,
            base: format!("http://{addr}/api/v1"),
            addr,
            log,
        }
    }

    /// Whether the process still runs.
    pub fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// A request: method, path under `/api/v1`, JSON body, with or without
    /// the token; the status (0 for a transport error) and the body.
    pub fn request(&self, method: &str, path: &str, body: Option<&str>, token: bool) -> (u16, Value) {
        let mut req = ureq::request(method, &format!("{}{path}", self.base)).timeout(Duration::from_secs(30));
        if token {
            req = req.set("authorization", &format!("Bearer {TOKEN}"));
        }
        let resp = match body {
            Some(b) => req.set("content-type", "application/json").send_string(b),
            None => req.call(),
        };
        let resp = match resp {
            Ok(r) => r,
            Err(ureq::Error::Status(_, r)) => r,
            Err(_) => return (0, Value::Null),
        };
        let code = resp.status();
        let text = resp.into_string().unwrap_or_default();
        (code, serde_json::from_str(&text).unwrap_or(Value::String(text)))
    }

    /// `GET /status`.
    pub fn status(&self) -> Value {
        let (code, v) = self.request("GET", "/status", None, false);
        assert_eq!(code, 200, "{v}");
        v
    }

    /// Poll status until `pred` holds (within `timeout_s`).
    pub fn wait_for(&self, what: &str, timeout_s: u64, pred: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(timeout_s);
        loop {
            let s = self.status();
            if pred(&s) {
                return s;
            }
            assert!(Instant::now() < deadline, "timed out waiting for {what}; status {s}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait until no run is active (the last one reaped).
    pub fn wait_no_run(&self) {
        self.wait_for("no active run", 60, |s| s["daemon"]["active_run"] == false);
    }

    /// Send `sig` (`INT`, `TERM`) and wait for the exit; the status and log.
    pub fn signal_and_wait(mut self, sig: &str) -> (std::process::ExitStatus, Vec<String>) {
        let kill = Command::new("kill")
            .args([&format!("-{sig}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "daemon did not stop on SIG{sig}");
            std::thread::sleep(Duration::from_millis(20));
        };
        std::thread::sleep(Duration::from_millis(100));
        let log = self.log.lock().unwrap().clone();
        (status, log)
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        if self.alive() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

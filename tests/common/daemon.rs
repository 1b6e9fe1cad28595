//! A real daemon process on the paced clock, driven over its HTTP API.

use super::*;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A running daemon.
pub struct Daemon {
    /// The process.
    pub child: Child,
    /// `http://ADDR/api/v1`.
    pub base: String,
    log: mpsc::Receiver<String>,
    _dir: tempfile::TempDir,
    /// The recording folder.
    pub data: std::path::PathBuf,
}

impl Daemon {
    /// Start with a config under the workspace root.
    pub fn start(config: &str) -> Daemon {
        Self::start_path(&root().join(config))
    }

    /// Start with a config at a path.
    pub fn start_path(config: &std::path::Path) -> Daemon {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let mut child = kneerig()
            .arg("run")
            .arg("--config")
            .arg(config)
            .args(["--http", "127.0.0.1:0", "--data-dir"])
            .arg(&data)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = mpsc::channel();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let addr = loop {
            let line = rx
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                .expect("daemon logs");
            if let Some(rest) = line.split("http api listening addr=").nth(1) {
                break rest.split_whitespace().next().unwrap().to_string();
            }
        };
        Daemon {
            child,
            base: format!("http://{addr}/api/v1"),
            log: rx,
            _dir: dir,
            data,
        }
    }

    /// `GET /status`.
    pub fn status(&self) -> Value {
        ureq::get(&format!("{}/status", self.base))
            .call()
            .unwrap()
            .into_json()
            .unwrap()
    }

    /// `PUT /setpoint`.
    pub fn put_setpoint(&self, body: &str) -> (u16, Value) {
        let r = ureq::put(&format!("{}/setpoint", self.base))
            .set("content-type", "application/json")
            .send_string(body);
        match r {
            Ok(resp) => (resp.status(), resp.into_json().unwrap()),
            Err(ureq::Error::Status(code, resp)) => (code, resp.into_json().unwrap()),
            Err(e) => panic!("{e}"),
        }
    }

    /// Any request: method, path under `/api/v1`, optional JSON body,
    /// optional bearer token; the status code and the body (JSON when it
    /// parses, else a string).
    pub fn request(&self, method: &str, path: &str, body: Option<&str>, token: Option<&str>) -> (u16, Value) {
        let mut req = ureq::request(method, &format!("{}{}", self.base, path)).timeout(Duration::from_secs(30));
        if let Some(t) = token {
            req = req.set("authorization", &format!("Bearer {t}"));
        }
        let resp = match body {
            Some(b) => req.set("content-type", "application/json").send_string(b),
            None => req.call(),
        };
        let resp = match resp {
            Ok(r) => r,
            Err(ureq::Error::Status(_, r)) => r,
            Err(e) => panic!("{method} {path}: {e}"),
        };
        let code = resp.status();
        let text = resp.into_string().unwrap_or_default();
        (code, serde_json::from_str(&text).unwrap_or(Value::String(text)))
    }

    /// Poll status until `pred` holds.
    pub fn wait_for(&self, what: &str, timeout_s: u64, pred: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + Duration::from_secs(timeout_s);
        loop {
            let s = self.status();
            if pred(&s) {
                return s;
            }
            assert!(Instant::now() < deadline, "timed out waiting for {what}; status {s}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// SIGTERM, then the exit status and the log.
    pub fn terminate(self) -> (std::process::ExitStatus, Vec<String>, tempfile::TempDir) {
        self.signal_and_wait(&["-TERM"], Duration::ZERO)
    }

    /// Send `signals` (`kill` options, e.g. `-INT`), `gap` apart, and wait
    /// for the process to exit.
    pub fn signal_and_wait(
        mut self,
        signals: &[&str],
        gap: Duration,
    ) -> (std::process::ExitStatus, Vec<String>, tempfile::TempDir) {
        for (i, sig) in signals.iter().enumerate() {
            if i > 0 {
                std::thread::sleep(gap);
            }
            let kill = std::process::Command::new("kill")
                .args([*sig, &self.child.id().to_string()])
                .status();
            assert!(kill.unwrap().success());
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "daemon did not stop on SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        };
        let log: Vec<String> = self.log.try_iter().collect();
        (status, log, self._dir)
    }
}

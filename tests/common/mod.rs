//! Helpers shared by the end-to-end tests: run the real `kneerig` binary,
//! read back the real MCAP recordings.
#![allow(dead_code)]

pub mod daemon;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The binary under test.
pub fn kneerig() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kneerig"))
}

/// Run `kneerig run --config CONFIG --clock lockstep --json --data-dir DIR`
/// (plus `extra`) and return the parsed summary.
pub fn run_lockstep(config: &Path, data_dir: &Path, extra: &[&str]) -> Value {
    let out = kneerig()
        .arg("run")
        .arg("--config")
        .arg(config)
        .args(["--clock", "lockstep", "--json", "--data-dir"])
        .arg(data_dir)
        .args(extra)
        .output()
        .expect("kneerig runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "kneerig failed: {}\n{stderr}", out.status);
    let stdout = String::from_utf8(out.stdout).expect("utf-8 stdout");
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("summary is not JSON ({e}): {stdout}"))
}

/// One message of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Msg {
    /// Topic.
    pub topic: String,
    /// Log time (ns).
    pub log_time: u64,
    /// Publish time (ns).
    pub publish_time: u64,
    /// Sequence number.
    pub sequence: u32,
    /// Payload.
    pub data: Vec<u8>,
    /// The channel's message encoding (`protobuf`, `json`).
    pub encoding: String,
}

/// Read the whole file.
pub fn read_file(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every message of `bytes` whose topic passes `keep`, in file order.
pub fn messages(bytes: &[u8], keep: impl Fn(&str) -> bool) -> Vec<Msg> {
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(bytes).expect("valid MCAP") {
        let m = m.expect("readable message");
        if keep(&m.channel.topic) {
            out.push(Msg {
                topic: m.channel.topic.clone(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                sequence: m.sequence,
                data: m.data.into_owned(),
                encoding: m.channel.message_encoding.clone(),
            });
        }
    }
    out
}

/// Messages of one topic as JSON.
pub fn json_of(bytes: &[u8], topic: &str) -> Vec<Value> {
    kneerig::recording::decode::json_messages(bytes, |t| t == topic)
        .expect("readable messages")
        .into_iter()
        .map(|(_, _, v)| v)
        .collect()
}

/// The fields of a `/control` message the tests judge.
#[derive(Debug, serde::Deserialize)]
pub struct Control {
    /// Run state.
    pub state: String,
    /// Setpoint (N).
    pub setpoint_n: f64,
    /// Measured (N).
    pub measured_n: f64,
}

/// Force tracking over the phase-locked part of a run, from `/control`:
/// (RMSE, max |error|, samples, min setpoint, max setpoint).
pub fn tracking(bytes: &[u8]) -> (f64, f64, usize, f64, f64) {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    let mut n = 0;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in json_of(bytes, "/control") {
        let c: Control = serde_json::from_value(v).expect("control record");
        if c.state != "running" {
            continue;
        }
        let sp = c.setpoint_n;
        let e = sp - c.measured_n;
        sum += e * e;
        max = max.max(e.abs());
        n += 1;
        lo = lo.min(sp);
        hi = hi.max(sp);
    }
    assert!(n > 0, "no running control ticks in the recording");
    ((sum / n as f64).sqrt(), max, n, lo, hi)
}

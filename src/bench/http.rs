//! `kneerig bench http`: a bounded load test of the API on loopback. It
//! starts the daemon (this binary) on a paced simulated run, hammers GET
//! /status from several clients and holds several GET /stream clients open
//! for a fixed time and request budget, then reads the loop's overruns and
//! the recorder's drops from the daemon and stops it. The same run is first
//! watched unloaded for as long, so the overruns the machine makes by itself
//! (VM stalls, SMIs) are told apart from any the load adds.

use serde::Serialize;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What the load test measured.
#[derive(Debug, Clone, Serialize)]
pub struct HttpBench {
    /// Status requests answered.
    pub status_requests: u64,
    /// Status requests that failed.
    pub status_errors: u64,
    /// Status requests per second held.
    pub status_rate_per_s: f64,
    /// Median status latency (ms).
    pub status_p50_ms: f64,
    /// 99th percentile (ms).
    pub status_p99_ms: f64,
    /// Maximum (ms).
    pub status_max_ms: f64,
    /// Stream events received in all.
    pub stream_events: u64,
    /// Loop overruns during the test.
    pub loop_overruns: u64,
    /// Loop overruns in the unloaded window before it (the machine's own).
    pub loop_overruns_unloaded: u64,
    /// Seconds of that unloaded window.
    pub unloaded_seconds: f64,
    /// The loop's worst tick body during the test (µs).
    pub loop_max_busy_us: f64,
    /// Records the recorder dropped during the test.
    pub recorder_dropped: u64,
    /// Seconds loaded.
    pub seconds: f64,
}

/// Why the load test could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The daemon could not be started or did not come up.
    #[error("daemon: {0}")]
    Daemon(String),
}

fn get_json(url: &str) -> Option<serde_json::Value> {
    ureq::get(url)
        .timeout(Duration::from_secs(10))
        .call()
        .ok()?
        .into_json()
        .ok()
}

/// Run the load test.
pub fn bench_http(args: &crate::cli::BenchHttpArgs) -> Result<HttpBench, BenchError> {
    let exe = std::env::current_exe().map_err(|e| BenchError::Daemon(e.to_string()))?;
    let data = std::env::temp_dir().join(format!("kneerig-bench-http-{}", std::process::id()));
    if let Some(cpu) = args.cpu {
        // The load clients keep off the loop's CPU, like the daemon's own
        // threads do.
        if let crate::rt::RtOutcome::Refused(why) = crate::rt::confine_others(cpu) {
            tracing::warn!(cpu, why, "load clients could not keep off the loop's CPU");
        }
    }
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg("--config")
        .arg(&args.config)
        .args(["--http", "127.0.0.1:0", "--data-dir"])
        .arg(&data);
    if let Some(p) = args.priority {
        cmd.args(["--priority", &p.to_string()]);
    }
    if let Some(c) = args.cpu {
        cmd.args(["--cpu", &c.to_string()]);
    }
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| BenchError::Daemon(e.to_string()))?;
    let stderr = child
        .stderr
        .take()
        .ok_or_else(|| BenchError::Daemon("no stderr".into()))?;
    let mut lines = BufReader::new(stderr).lines();
    let addr = loop {
        match lines.next() {
            Some(Ok(l)) => {
                if let Some(rest) = l.split("http api listening addr=").nth(1) {
                    break rest.split_whitespace().next().unwrap_or_default().to_string();
                }
            }
            _ => {
                let _ = child.kill();
                return Err(BenchError::Daemon("exited before listening".into()));
            }
        }
    };
    // Keep draining the daemon's log so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines.map_while(Result::ok) {});
    let base = format!("http://{addr}/api/v1");
    // Let the run start before measuring.
    let deadline = Instant::now() + Duration::from_secs(30);
    let n = |v: &serde_json::Value, p: &str| v.pointer(p).and_then(|x| x.as_u64()).unwrap_or(0);
    let first = loop {
        if let Some(s) = get_json(&format!("{base}/status"))
            && s["loop"]["ticks"].as_u64().unwrap_or(0) > 500
        {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            return Err(BenchError::Daemon("no status within 30 s".into()));
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // The same run, unloaded, for as long: the machine's own overruns.
    let t_base = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(args.baseline_seconds.max(0.0)));
    let unloaded_seconds = t_base.elapsed().as_secs_f64();
    let before = get_json(&format!("{base}/status")).unwrap_or(first.clone());
    let unloaded = n(&before, "/loop/overruns").saturating_sub(n(&first, "/loop/overruns"));

    let stop = Arc::new(AtomicBool::new(false));
    let budget = Arc::new(AtomicU64::new(args.max_requests));
    let errors = Arc::new(AtomicU64::new(0));
    let events = Arc::new(AtomicU64::new(0));
    let t0 = Instant::now();
    let status_threads: Vec<_> = (0..args.clients)
        .map(|_| {
            let (stop, budget, errors, url) = (stop.clone(), budget.clone(), errors.clone(), format!("{base}/status"));
            std::thread::spawn(move || {
                let agent = ureq::AgentBuilder::new().timeout(Duration::from_secs(10)).build();
                let mut lat = Vec::new();
                while !stop.load(Ordering::Relaxed)
                    && budget
                        .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |b| b.checked_sub(1))
                        .is_ok()
                {
                    let t = Instant::now();
                    match agent.get(&url).call().map(|r| r.into_string()) {
                        Ok(Ok(_)) => lat.push(t.elapsed().as_secs_f64() * 1e3),
                        _ => {
                            errors.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                lat
            })
        })
        .collect();
    let stream_threads: Vec<_> = (0..args.streams)
        .map(|_| {
            let (stop, events, url) = (stop.clone(), events.clone(), format!("{base}/stream?decimation=1"));
            std::thread::spawn(move || {
                let agent = ureq::AgentBuilder::new().timeout_read(Duration::from_secs(5)).build();
                let Ok(resp) = agent.get(&url).call() else { return };
                for line in BufReader::new(resp.into_reader()).lines().map_while(Result::ok) {
                    if line.starts_with("data: ") {
                        events.fetch_add(1, Ordering::Relaxed);
                    }
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                }
            })
        })
        .collect();
    std::thread::sleep(Duration::from_secs_f64(args.seconds));
    stop.store(true, Ordering::Relaxed);
    let mut lat: Vec<f64> = status_threads
        .into_iter()
        .flat_map(|h| h.join().unwrap_or_default())
        .collect();
    let elapsed = t0.elapsed().as_secs_f64();
    for h in stream_threads {
        let _ = h.join();
    }
    let after = get_json(&format!("{base}/status")).unwrap_or_default();
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&data);
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if lat.is_empty() {
            0.0
        } else {
            lat[((p * lat.len() as f64).ceil() as usize).clamp(1, lat.len()) - 1]
        }
    };
    Ok(HttpBench {
        status_requests: lat.len() as u64,
        status_errors: errors.load(Ordering::Relaxed),
        status_rate_per_s: lat.len() as f64 / elapsed,
        status_p50_ms: q(0.5),
        status_p99_ms: q(0.99),
        status_max_ms: lat.last().copied().unwrap_or(0.0),
        stream_events: events.load(Ordering::Relaxed),
        loop_overruns: n(&after, "/loop/overruns").saturating_sub(n(&before, "/loop/overruns")),
        loop_overruns_unloaded: unloaded,
        unloaded_seconds,
        loop_max_busy_us: after
            .pointer("/loop/max_busy_us")
            .and_then(|x| x.as_f64())
            .unwrap_or(f64::NAN),
        recorder_dropped: n(&after, "/recording/dropped").saturating_sub(n(&before, "/recording/dropped")),
        seconds: elapsed,
    })
}

//! `kneerig bench pages`: does the operator's page disturb the loop? It
//! starts the daemon (this binary) on a paced simulated run and alternates
//! windows with no page open and with N pages open, each page emulated by
//! exactly the requests the page makes (its files once, the session, one
//! `/api/v1/stream` at the page's decimation, `/api/v1/status` every
//! second, `/api/v1/runs` every five). Each window's overrun rate and p99
//! wake-up latency come from the difference of two `/api/v1/metrics`
//! scrapes (ticks, overruns, latency histogram), so every window is
//! measured on its own. The machine stalls by itself, so the verdict is a
//! comparison: the page windows must fall within the range of the windows
//! without.

pub use crate::cli::BenchPagesArgs;
use serde::Serialize;
use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The decimation of the page's stream (one event per 5 status snapshots
/// of 10 ms: 20 events/s); `assets/app.js` opens exactly this.
pub const PAGE_STREAM_DECIMATION: u32 = 5;

/// The loop's figures over one window.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Window {
    /// Pages open during the window.
    pub pages: usize,
    /// Loop ticks in the window.
    pub ticks: u64,
    /// Overruns in the window.
    pub overruns: u64,
    /// Overruns per 1000 ticks.
    pub overrun_per_mille: f64,
    /// 99th percentile of the wake-up latency in the window (µs; the upper
    /// edge of its histogram bucket).
    pub p99_us: f64,
    /// Stream events the pages received in the window.
    pub stream_events: u64,
    /// Page requests that failed in the window.
    pub request_errors: u64,
}

/// What the comparison measured.
#[derive(Debug, Clone, Serialize)]
pub struct PagesBench {
    /// Every window, in order.
    pub windows: Vec<Window>,
    /// Range of the overrun rate without pages (per mille).
    pub overrun_per_mille_without: [f64; 2],
    /// Range with pages.
    pub overrun_per_mille_with: [f64; 2],
    /// Range of p99 without pages (µs).
    pub p99_us_without: [f64; 2],
    /// Range with pages.
    pub p99_us_with: [f64; 2],
    /// Every page window's overrun rate and p99 lie within (at most) the
    /// largest of the windows without pages.
    pub within_range: bool,
}

/// Why the comparison could not run.
#[derive(Debug, thiserror::Error)]
pub enum PagesBenchError {
    /// The daemon could not be started, did not come up, or stopped
    /// answering.
    #[error("daemon: {0}")]
    Daemon(String),
    /// `/api/v1/metrics` lacked a figure.
    #[error("metrics: {0} missing in /api/v1/metrics")]
    Metric(&'static str),
}

/// A scrape of the loop's counters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scrape {
    /// `kneerig_loop_ticks_total`.
    pub ticks: u64,
    /// `kneerig_loop_overruns_total`.
    pub overruns: u64,
    /// The cumulative latency histogram: (upper edge in s, count).
    pub buckets: Vec<(f64, u64)>,
}

/// Parse the figures a window needs from Prometheus text.
pub fn parse_metrics(text: &str) -> Result<Scrape, PagesBenchError> {
    let value = |name: &'static str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse::<f64>().ok())
            .ok_or(PagesBenchError::Metric(name))
    };
    let mut buckets = Vec::new();
    for l in text.lines() {
        let Some(rest) = l.strip_prefix("kneerig_loop_latency_seconds_bucket{le=\"") else {
            continue;
        };
        let Some((edge, count)) = rest.split_once("\"} ") else {
            continue;
        };
        let edge = if edge == "+Inf" {
            f64::INFINITY
        } else {
            edge.parse()
                .map_err(|_| PagesBenchError::Metric("a latency bucket's edge"))?
        };
        let count = count
            .trim()
            .parse()
            .map_err(|_| PagesBenchError::Metric("a latency bucket's count"))?;
        buckets.push((edge, count));
    }
    if buckets.is_empty() {
        return Err(PagesBenchError::Metric("kneerig_loop_latency_seconds_bucket"));
    }
    Ok(Scrape {
        ticks: value("kneerig_loop_ticks_total")? as u64,
        overruns: value("kneerig_loop_overruns_total")? as u64,
        buckets,
    })
}

/// The 99th percentile (µs) of the samples between two scrapes: the upper
/// edge of the first bucket whose count since `a` reaches 99 % of those
/// samples. The exported buckets are a subset of the loop's, the same
/// subset in both scrapes only where a bucket had samples in both, so the
/// count at an edge missing from `a` is taken from `a`'s next lower edge.
pub fn window_p99_us(a: &Scrape, b: &Scrape) -> f64 {
    let at = |s: &Scrape, edge: f64| {
        s.buckets
            .iter()
            .take_while(|(e, _)| *e <= edge)
            .last()
            .map_or(0, |(_, c)| *c)
    };
    let total = at(b, f64::INFINITY).saturating_sub(at(a, f64::INFINITY));
    if total == 0 {
        return f64::NAN;
    }
    let need = (total as f64 * 0.99).ceil() as u64;
    for &(edge, count) in &b.buckets {
        if count.saturating_sub(at(a, edge)) >= need {
            return edge * 1e6;
        }
    }
    f64::INFINITY
}

fn range(v: impl Iterator<Item = f64>) -> [f64; 2] {
    v.fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], x| [lo.min(x), hi.max(x)])
}

/// Whether every window with pages lies within the range of those without:
/// overrun rate and p99 no higher than the highest without pages.
pub fn compare(windows: Vec<Window>) -> PagesBench {
    let without = || windows.iter().filter(|w| w.pages == 0);
    let with = || windows.iter().filter(|w| w.pages > 0);
    let o0 = range(without().map(|w| w.overrun_per_mille));
    let o1 = range(with().map(|w| w.overrun_per_mille));
    let p0 = range(without().map(|w| w.p99_us));
    let p1 = range(with().map(|w| w.p99_us));
    let within_range = with().count() > 0 && o1[1] <= o0[1] && p1[1] <= p0[1];
    PagesBench {
        windows,
        overrun_per_mille_without: o0,
        overrun_per_mille_with: o1,
        p99_us_without: p0,
        p99_us_with: p1,
        within_range,
    }
}

struct Daemon {
    child: Child,
    base: String,
    data: std::path::PathBuf,
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.data);
    }
}

fn start_daemon(args: &BenchPagesArgs) -> Result<Daemon, PagesBenchError> {
    let err = |e: std::io::Error| PagesBenchError::Daemon(e.to_string());
    let exe = std::env::current_exe().map_err(err)?;
    let data = std::env::temp_dir().join(format!("kneerig-bench-pages-{}", std::process::id()));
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
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().map_err(err)?;
    let stderr = child
        .stderr
        .take()
        .ok_or_else(|| PagesBenchError::Daemon("no stderr".into()))?;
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
                let _ = child.wait();
                return Err(PagesBenchError::Daemon("exited before listening".into()));
            }
        }
    };
    // Keep draining the daemon's log so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines.map_while(Result::ok) {});
    Ok(Daemon {
        child,
        base: format!("http://{addr}"),
        data,
    })
}

fn scrape(base: &str) -> Result<Scrape, PagesBenchError> {
    let text = ureq::get(&format!("{base}/api/v1/metrics"))
        .timeout(Duration::from_secs(10))
        .call()
        .map_err(|e| PagesBenchError::Daemon(format!("GET /api/v1/metrics: {e}")))?
        .into_string()
        .map_err(|e| PagesBenchError::Daemon(format!("GET /api/v1/metrics: {e}")))?;
    parse_metrics(&text)
}

/// One emulated page until `stop`: the requests `assets/app.js` makes.
fn page(base: String, stop: Arc<AtomicBool>, events: Arc<AtomicU64>, errors: Arc<AtomicU64>) {
    let agent = ureq::AgentBuilder::new()
        .timeout_connect(Duration::from_secs(5))
        .timeout_read(Duration::from_secs(5))
        .build();
    let get = |path: &str| match agent.get(&format!("{base}{path}")).call() {
        Ok(r) => {
            let mut sink = Vec::new();
            if r.into_reader().read_to_end(&mut sink).is_err() {
                errors.fetch_add(1, Ordering::Relaxed);
            }
        }
        Err(_) => {
            errors.fetch_add(1, Ordering::Relaxed);
        }
    };
    for path in [
        "/",
        "/app.css",
        "/vendor/uPlot.min.css",
        "/vendor/uPlot.iife.min.js",
        "/app.js",
        "/favicon.svg",
        "/api/v1/session",
        "/api/v1/config",
        "/api/v1/runs",
    ] {
        get(path);
    }
    let stream = {
        let (agent, base, stop, events, errors) = (
            agent.clone(),
            base.clone(),
            stop.clone(),
            events.clone(),
            errors.clone(),
        );
        std::thread::spawn(move || {
            let url = format!("{base}/api/v1/stream?decimation={PAGE_STREAM_DECIMATION}");
            let Ok(resp) = agent.get(&url).call() else {
                errors.fetch_add(1, Ordering::Relaxed);
                return;
            };
            for line in BufReader::new(resp.into_reader()).lines().map_while(Result::ok) {
                if line.starts_with("data: ") {
                    events.fetch_add(1, Ordering::Relaxed);
                }
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
        })
    };
    let mut n = 0u64;
    while !stop.load(Ordering::Relaxed) {
        get("/api/v1/status");
        if n.is_multiple_of(5) {
            get("/api/v1/runs");
        }
        n += 1;
        // One second, in short sleeps so the window ends on time.
        for _ in 0..20 {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    let _ = stream.join();
}

/// Run the comparison.
pub fn bench_pages(args: &BenchPagesArgs) -> Result<PagesBench, PagesBenchError> {
    if let Some(cpu) = args.cpu
        && let crate::rt::RtOutcome::Refused(why) = crate::rt::confine_others(cpu)
    {
        tracing::warn!(cpu, why, "page clients could not keep off the loop's CPU");
    }
    let d = start_daemon(args)?;
    // Let the run start before measuring.
    let deadline = Instant::now() + Duration::from_secs(30);
    while scrape(&d.base).map_or(0, |s| s.ticks) < 500 {
        if Instant::now() > deadline {
            return Err(PagesBenchError::Daemon("no loop ticks within 30 s".into()));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let window = Duration::from_secs_f64(args.seconds.max(0.5));
    let mut windows = Vec::with_capacity(2 * args.windows);
    for k in 0..2 * args.windows {
        let pages = if k % 2 == 0 { 0 } else { args.pages };
        let stop = Arc::new(AtomicBool::new(false));
        let events = Arc::new(AtomicU64::new(0));
        let errors = Arc::new(AtomicU64::new(0));
        let clients: Vec<_> = (0..pages)
            .map(|_| {
                let (base, stop, events, errors) = (d.base.clone(), stop.clone(), events.clone(), errors.clone());
                std::thread::spawn(move || page(base, stop, events, errors))
            })
            .collect();
        // Measured once the pages are open (their files and first requests
        // are part of the window's load: the scrape comes right after).
        let a = scrape(&d.base)?;
        std::thread::sleep(window);
        let b = scrape(&d.base)?;
        stop.store(true, Ordering::Relaxed);
        for c in clients {
            let _ = c.join();
        }
        let ticks = b.ticks.saturating_sub(a.ticks);
        let overruns = b.overruns.saturating_sub(a.overruns);
        windows.push(Window {
            pages,
            ticks,
            overruns,
            overrun_per_mille: if ticks == 0 {
                f64::NAN
            } else {
                overruns as f64 * 1000.0 / ticks as f64
            },
            p99_us: window_p99_us(&a, &b),
            stream_events: events.load(Ordering::Relaxed),
            request_errors: errors.load(Ordering::Relaxed),
        });
    }
    drop(d);
    Ok(compare(windows))
}

#[cfg(test)]
mod tests {
    use super::*;

    const METRICS: &str = "\
# HELP kneerig_loop_ticks_total Control loop ticks.
# TYPE kneerig_loop_ticks_total counter
kneerig_loop_ticks_total 1000
kneerig_loop_overruns_total 3
kneerig_loop_latency_seconds_bucket{le=\"0.00001\"} 900
kneerig_loop_latency_seconds_bucket{le=\"0.0001\"} 995
kneerig_loop_latency_seconds_bucket{le=\"0.002\"} 1000
kneerig_loop_latency_seconds_bucket{le=\"+Inf\"} 1000
";

    #[test]
    fn metrics_parse_and_window_p99_is_of_the_window_only() {
        let a = parse_metrics(METRICS).unwrap();
        assert_eq!((a.ticks, a.overruns, a.buckets.len()), (1000, 3, 4));
        // 1000 more samples, all slow (1–2 ms): the window's p99 is 2 ms,
        // though over the whole run it would be 0.1 ms.
        let mut b = a.clone();
        b.ticks = 2000;
        for (edge, c) in &mut b.buckets {
            if *edge >= 0.002 {
                *c += 1000;
            }
        }
        assert!((window_p99_us(&a, &b) - 2000.0).abs() < 1e-6);
        assert!((window_p99_us(&Scrape::default(), &a) - 100.0).abs() < 1e-6);
        assert!(window_p99_us(&a, &a).is_nan());
        assert!(matches!(
            parse_metrics("kneerig_loop_ticks_total 3\n"),
            Err(PagesBenchError::Metric(_))
        ));
    }

    #[test]
    fn verdict_compares_with_the_range_without_pages() {
        let w = |pages, overrun_per_mille, p99_us| Window {
            pages,
            ticks: 1000,
            overruns: 0,
            overrun_per_mille,
            p99_us,
            stream_events: 0,
            request_errors: 0,
        };
        let ok = compare(vec![w(0, 0.0, 60.0), w(3, 1.0, 70.0), w(0, 2.0, 90.0), w(3, 0.0, 80.0)]);
        assert!(ok.within_range);
        assert_eq!(ok.overrun_per_mille_without, [0.0, 2.0]);
        assert_eq!(ok.p99_us_with, [70.0, 80.0]);
        let bad = compare(vec![w(0, 0.0, 60.0), w(3, 0.0, 120.0)]);
        assert!(!bad.within_range);
    }

    #[test]
    fn the_page_opens_the_stream_at_the_benched_decimation() {
        let js = include_str!("../server/web/assets/app.js");
        assert!(js.contains(&format!("/api/v1/stream?decimation={PAGE_STREAM_DECIMATION}")));
    }
}

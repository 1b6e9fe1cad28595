//! The paced daemon: the run manager, the first run started at once, the
//! HTTP API until SIGINT/SIGTERM, and a reaper that finishes each run's
//! recording when its loop ends. On a signal every loop stops (actuator
//! disabled first), the server shuts down gracefully, and the last run's
//! recording is finished before the process exits.

pub mod api_bodies;
pub mod bearer;
pub mod fdlimit;
pub mod http;
pub mod listen;
pub mod openapi;
pub mod runs;
pub mod validate;
pub mod web;

use crate::config::LoadedConfig;
use crate::run::{DaemonError, RunOverrides, RunSummary, signal_flag};
use crate::server::runs::RunManager;
use http::ApiState;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Environment variable holding the API's bearer token.
pub const TOKEN_ENV: &str = "KNEERIG_API_TOKEN";

/// The bearer token: the environment variable, else `http.token`.
pub fn api_token(cfg: &LoadedConfig) -> Option<String> {
    std::env::var(TOKEN_ENV)
        .ok()
        .filter(|t| !t.is_empty())
        .or_else(|| cfg.config.http.token.clone())
}

/// Serve until a signal; returns the last run's summary.
pub fn serve_daemon(cfg: LoadedConfig, overrides: RunOverrides) -> Result<RunSummary, DaemonError> {
    let addr = overrides.http.unwrap_or(cfg.config.http.addr);
    if let Some(cpu) = cfg.config.loop_.cpu {
        // Before any other thread starts: the async runtime, the recorders
        // and the I/O threads inherit this, so the loop has its CPU alone.
        match crate::rt::confine_others(cpu) {
            crate::rt::RtOutcome::Granted => {
                tracing::info!(loop_cpu = cpu, others = ?crate::rt::current_cpus(), "the daemon's other threads keep off the loop's CPU")
            }
            other => {
                tracing::warn!(loop_cpu = cpu, outcome = ?other, "could not keep the daemon's other threads off the loop's CPU")
            }
        }
    }
    let token = api_token(&cfg);
    if !addr.ip().is_loopback() && token.is_none() {
        return Err(DaemonError::Unsupported(format!(
            "{}: the API would listen on {addr}, beyond loopback, without a token: set http.token or {TOKEN_ENV}",
            cfg.path.display()
        )));
    }
    // Before any connection is accepted: as many descriptors as the hard
    // limit allows (the connection bound is clamped to what is left).
    match crate::server::fdlimit::raise_nofile() {
        Ok(r) if r.soft != r.soft_before => {
            tracing::info!(
                from = r.soft_before,
                to = r.soft,
                hard = r.hard,
                "open-file soft limit raised"
            )
        }
        Ok(r) => tracing::info!(soft = r.soft, hard = r.hard, "open-file limit"),
        Err(e) => tracing::warn!(error = %e, "could not raise the open-file limit"),
    }
    let stop = signal_flag()?;
    let mgr = Arc::new(RunManager::new(cfg, overrides, stop.clone())?);
    mgr.start(None).map_err(|e| match e {
        crate::server::runs::RunError::Daemon(d) => d,
        other => DaemonError::Unsupported(other.to_string()),
    })?;
    let io = |what: &str| {
        let what = what.to_string();
        move |source| DaemonError::Io { what, source }
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(io("starting the async runtime"))?;
    let last: Arc<Mutex<Option<Result<RunSummary, DaemonError>>>> = Arc::default();
    let result = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(io(&format!("binding the HTTP API to {addr}")))?;
        let local = listener.local_addr().map_err(io("reading the listener address"))?;
        tracing::info!(addr = %local, "http api listening");
        let reaper = {
            let (mgr, last) = (mgr.clone(), last.clone());
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    // The summary is stored by the blocking task itself, so
                    // aborting this task at shutdown cannot lose a run that
                    // was just reaped.
                    let (m, l) = (mgr.clone(), last.clone());
                    let _ = tokio::task::spawn_blocking(move || {
                        if let Some(r) = m.reap() {
                            *l.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                        }
                    })
                    .await;
                }
            })
        };
        let state = ApiState::new(mgr.clone(), token);
        let stop_s = stop.clone();
        let served = http::serve(listener, state, async move {
            while !stop_s.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
        .await;
        reaper.abort();
        served.map_err(io("serving the HTTP API"))
    });
    // Dropping the runtime waits for its blocking tasks, so a reap in
    // flight has stored its summary before `last` is read.
    drop(rt);
    // The signal stopped every loop; wait for the last one and finish it.
    while mgr.active() {
        if let Some(r) = mgr.reap() {
            *last.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
        } else {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    result?;
    let last = last.lock().unwrap_or_else(|e| e.into_inner()).take();
    last.unwrap_or_else(|| Err(DaemonError::Unsupported("no run ended".into())))
}

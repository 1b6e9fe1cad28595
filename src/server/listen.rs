//! The HTTP API's accept loop: what a connection may cost the daemon.
//!
//! - Every connection gets a header-read timeout that also bounds the
//!   idle time between keep-alive requests (hyper starts it whenever it
//!   waits for a request head), so idle, trickling and half-sent-header
//!   connections are closed after `http.header_timeout_ms`.
//! - At most `max_connections` are served at once. A newcomer beyond that
//!   closes the longest-idle connection (no request in flight) to take
//!   its place; when every connection is busy, it goes to the reserved
//!   share of `reserved_connections`, served by a router that answers only
//!   the e-stop and the status (one request per connection, keep-alive
//!   off), so both stay reachable while the bound is hit. Beyond both, the
//!   newcomer is closed at once (its file descriptor back at once).
//! - The bound is clamped to what the open-file limit allows
//!   ([`crate::server::fdlimit`]), and accept errors (`EMFILE`) never end the loop.
//!
//! Request bodies (size, time, media type) are [`crate::server::validate`]'s job.

use axum::Router;
use axum::body::Body;
use axum::extract::Request;
use axum::response::Response;
use futures_util::StreamExt;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tokio::sync::{Notify, watch};
use tower::ServiceExt;

/// File descriptors kept back from the connection bound for everything else
/// the daemon opens (recordings, the loop's links, the runtime, logs).
pub const FD_MARGIN: u64 = 64;

/// Longest a graceful shutdown waits for connections to finish (a
/// telemetry stream never does by itself) before dropping them.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);

/// What the accept loop allows, from `[http]`, already clamped to the
/// open-file limit by [`ConnLimits::clamped`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnLimits {
    /// Header-read and keep-alive idle timeout of every connection.
    pub header_timeout: Duration,
    /// Connections served at once by the full router.
    pub max_connections: usize,
    /// Further connections for the e-stop and the status only, once all of
    /// `max_connections` are busy.
    pub reserved: usize,
}

impl ConnLimits {
    /// The limits of `[http]`.
    pub fn from_config(http: &crate::config::HttpSection) -> Self {
        ConnLimits {
            header_timeout: Duration::from_millis(http.header_timeout_ms),
            max_connections: http.max_connections,
            reserved: http.reserved_connections,
        }
    }

    /// These limits with both shares shrunk (the reserved one last, never
    /// below 1) so that they fit in `nofile` descriptors less
    /// [`FD_MARGIN`]; returns whether anything was cut.
    pub fn clamped(self, nofile: u64) -> (Self, bool) {
        let room = nofile.saturating_sub(FD_MARGIN).max(2) as usize;
        if self.max_connections + self.reserved <= room {
            return (self, false);
        }
        let reserved = self.reserved.min(room / 2).max(1);
        let max_connections = self.max_connections.min(room - reserved).max(1);
        (
            ConnLimits {
                max_connections,
                reserved,
                ..self
            },
            true,
        )
    }
}

/// One live connection, as the accept loop sees it.
struct Slot {
    /// Requests in flight (a telemetry stream counts until it ends).
    busy: AtomicUsize,
    /// When it last finished a request or was accepted (ms since the
    /// loop started): the longest idle one is evicted first.
    last_active_ms: AtomicU64,
    /// Chosen for eviction (never chosen twice).
    evicting: AtomicBool,
    /// Wakes the connection's task to drop the connection.
    close: Notify,
}

/// One share of connections (the full one or the reserved one).
struct Pool {
    max: usize,
    slots: HashMap<u64, Arc<Slot>>,
}

impl Pool {
    fn new(max: usize) -> Self {
        Pool {
            max,
            slots: HashMap::new(),
        }
    }

    /// Room for one more: at once, or by evicting the longest-idle
    /// connection; `None` when every one is busy.
    fn admit(&mut self, id: u64, now_ms: u64) -> Option<Arc<Slot>> {
        let live = self
            .slots
            .values()
            .filter(|s| !s.evicting.load(Ordering::Relaxed))
            .count();
        if live >= self.max {
            let victim = self
                .slots
                .values()
                .filter(|s| !s.evicting.load(Ordering::Relaxed) && s.busy.load(Ordering::Relaxed) == 0)
                .min_by_key(|s| s.last_active_ms.load(Ordering::Relaxed))?;
            victim.evicting.store(true, Ordering::Relaxed);
            victim.close.notify_one();
        }
        let slot = Arc::new(Slot {
            busy: AtomicUsize::new(0),
            last_active_ms: AtomicU64::new(now_ms),
            evicting: AtomicBool::new(false),
            close: Notify::new(),
        });
        self.slots.insert(id, slot.clone());
        Some(slot)
    }
}

/// Counts of what the accept loop did, for tests and the log.
#[derive(Debug, Default)]
pub struct ConnCounters {
    /// Connections accepted into the full share.
    pub accepted: AtomicU64,
    /// Connections that went to the reserved share.
    pub reserved: AtomicU64,
    /// Idle connections closed to make room.
    pub evicted: AtomicU64,
    /// Connections closed at once because both shares were busy.
    pub refused: AtomicU64,
    /// Accept errors (e.g. `EMFILE`).
    pub accept_errors: AtomicU64,
    /// Connections open now.
    pub open: AtomicUsize,
}

/// Decrements a slot's in-flight count when dropped (response sent,
/// stream ended, or the request's future cancelled).
struct Busy(Arc<Slot>, Instant);

impl Drop for Busy {
    fn drop(&mut self) {
        self.0
            .last_active_ms
            .store(self.1.elapsed().as_millis() as u64, Ordering::Relaxed);
        self.0.busy.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Serve `full` on `listener` within `limits` until `shutdown` completes,
/// with `reserved` (the e-stop and status routes) for the reserved share;
/// `counters` says what happened.
pub async fn serve(
    listener: TcpListener,
    full: Router,
    reserved: Router,
    limits: ConnLimits,
    counters: Arc<ConnCounters>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let t0 = Instant::now();
    let pools = Arc::new(Mutex::new((
        Pool::new(limits.max_connections),
        Pool::new(limits.reserved),
    )));
    let (stop_tx, stop_rx) = watch::channel(false);
    let all_closed = Arc::new(Notify::new());
    let mut next_id = 0u64;
    let mut last_error_log: Option<Instant> = None;
    tokio::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            _ = &mut shutdown => break,
            a = listener.accept() => a,
        };
        let stream = match accepted {
            Ok((stream, _peer)) => stream,
            Err(e) => {
                counters.accept_errors.fetch_add(1, Ordering::Relaxed);
                if last_error_log.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
                    tracing::warn!(error = %e, open = counters.open.load(Ordering::Relaxed), "accept error; retrying");
                    last_error_log = Some(Instant::now());
                }
                // EMFILE and friends: give closing connections a moment.
                tokio::time::sleep(Duration::from_millis(20)).await;
                continue;
            }
        };
        next_id += 1;
        let id = next_id;
        let now_ms = t0.elapsed().as_millis() as u64;
        let admitted = {
            let mut p = pools.lock().unwrap_or_else(|e| e.into_inner());
            match p.0.admit(id, now_ms) {
                Some(slot) => Some((slot, false)),
                None => p.1.admit(id, now_ms).map(|s| (s, true)),
            }
        };
        let Some((slot, is_reserved)) = admitted else {
            counters.refused.fetch_add(1, Ordering::Relaxed);
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        if is_reserved {
            counters.reserved.fetch_add(1, Ordering::Relaxed);
        } else {
            counters.accepted.fetch_add(1, Ordering::Relaxed);
        }
        counters.open.fetch_add(1, Ordering::Relaxed);
        let app = if is_reserved { reserved.clone() } else { full.clone() };
        let (pools, counters, all_closed, mut stop_rx) =
            (pools.clone(), counters.clone(), all_closed.clone(), stop_rx.clone());
        tokio::spawn(async move {
            let s = slot.clone();
            let svc = hyper::service::service_fn(move |req: Request<Incoming>| {
                let (app, slot) = (app.clone(), s.clone());
                async move {
                    slot.busy.fetch_add(1, Ordering::Relaxed);
                    let busy = Busy(slot, t0);
                    let resp = app.oneshot(req.map(Body::new)).await?;
                    Ok::<_, std::convert::Infallible>(hold_while_streaming(resp, busy))
                }
            });
            let mut builder = http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout)
                .keep_alive(!is_reserved);
            let conn = builder.serve_connection(TokioIo::new(stream), svc);
            tokio::pin!(conn);
            let mut draining = false;
            loop {
                tokio::select! {
                    r = conn.as_mut() => {
                        if let Err(e) = r {
                            tracing::debug!(error = %e, "connection ended with an error");
                        }
                        break;
                    }
                    _ = slot.close.notified() => {
                        counters.evicted.fetch_add(1, Ordering::Relaxed);
                        break;
                    }
                    _ = stop_rx.changed(), if !draining => {
                        conn.as_mut().graceful_shutdown();
                        draining = true;
                    }
                }
            }
            {
                let mut p = pools.lock().unwrap_or_else(|e| e.into_inner());
                p.0.slots.remove(&id);
                p.1.slots.remove(&id);
            }
            if counters.open.fetch_sub(1, Ordering::Relaxed) == 1 {
                all_closed.notify_waiters();
            }
        });
    }
    drop(listener);
    let _ = stop_tx.send(true);
    let deadline = tokio::time::Instant::now() + SHUTDOWN_GRACE;
    while counters.open.load(Ordering::Relaxed) > 0 {
        let wait = all_closed.notified();
        if counters.open.load(Ordering::Relaxed) == 0 {
            break;
        }
        if tokio::time::timeout_at(deadline, wait).await.is_err() {
            tracing::info!(
                open = counters.open.load(Ordering::Relaxed),
                "connections still open at shutdown are dropped"
            );
            break;
        }
    }
    Ok(())
}

/// A telemetry stream keeps its connection busy (not evictable) until the
/// stream ends; every other response is done once it is handed over.
fn hold_while_streaming(resp: Response, busy: Busy) -> Response {
    let streaming = resp
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"text/event-stream"));
    if !streaming {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let body = Body::from_stream(body.into_data_stream().map(move |chunk| {
        let _held = &busy;
        chunk
    }));
    Response::from_parts(parts, body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_fit_the_open_file_limit() {
        let l = ConnLimits {
            header_timeout: Duration::from_secs(1),
            max_connections: 256,
            reserved: 16,
        };
        assert_eq!(l.clamped(20_000), (l, false));
        let (c, cut) = l.clamped(128);
        assert!(cut);
        assert_eq!(c.max_connections + c.reserved, 64);
        assert_eq!(c.reserved, 16);
        let (c, _) = l.clamped(10);
        assert!(c.max_connections >= 1 && c.reserved >= 1);
    }

    #[test]
    fn a_full_pool_evicts_its_longest_idle_connection_and_never_a_busy_one() {
        let mut p = Pool::new(2);
        let a = p.admit(1, 10).unwrap();
        let b = p.admit(2, 5).unwrap();
        b.busy.store(1, Ordering::Relaxed);
        // b is older but busy: a goes.
        let _c = p.admit(3, 20).unwrap();
        assert!(a.evicting.load(Ordering::Relaxed));
        assert!(!b.evicting.load(Ordering::Relaxed));
        // Now b (busy) and c (idle) are live; c goes next, then none.
        assert!(p.admit(4, 30).is_some());
        let mut q = Pool::new(1);
        let only = q.admit(1, 0).unwrap();
        only.busy.store(1, Ordering::Relaxed);
        assert!(q.admit(2, 1).is_none());
    }
}

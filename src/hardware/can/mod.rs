//! CAN transports behind one trait, and the I/O threads that put a
//! transport behind wait-free queues so that the control loop never waits
//! on the bus.
//!
//! A [`CanTransport`] splits into a [`CanReader`] (its own thread, blocking
//! reads with a short timeout) and a [`CanWriter`] (its own thread, fed by a
//! bounded queue). [`CanBus`] owns both threads; the loop only ever calls
//! `try_send` and `try_recv` on bounded `crossbeam-channel` queues (no
//! allocation, no lock on the fast path). The writer thread also produces
//! the daemon's own heartbeat ([`MasterHeartbeat`]).

pub mod bitrate;
pub mod cannelloni;
pub mod socketcan;

use crate::rt::clock::monotonic_ns;
use crossbeam_channel::{Receiver, Sender, bounded};
use firmware_protocol::can::CanFrame;
use std::io;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// The receiving half of a transport.
pub trait CanReader: Send {
    /// Wait a short while (≤ ~50 ms) for frames and hand each to `out`;
    /// returns how many. A timeout is `Ok(0)`; a closed link is an error.
    fn read(&mut self, out: &mut dyn FnMut(CanFrame)) -> io::Result<usize>;
}

/// The sending half of a transport.
pub trait CanWriter: Send {
    /// Send `frames`, in order.
    fn write(&mut self, frames: &[CanFrame]) -> io::Result<()>;
}

/// A CAN transport (SocketCAN, cannelloni, …).
pub trait CanTransport: Send {
    /// What it is connected to, for logs and status.
    fn describe(&self) -> String;
    /// Split into halves for the reader and writer threads.
    fn split(self: Box<Self>) -> io::Result<(Box<dyn CanReader>, Box<dyn CanWriter>)>;
}

/// A received frame with its reception time (CLOCK_MONOTONIC, ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RxFrame {
    /// The frame.
    pub frame: CanFrame,
    /// When the reader thread got it (ns).
    pub at_ns: u64,
}

/// Counters the I/O threads keep.
#[derive(Debug, Default)]
pub struct CanCounters {
    /// Frames received.
    pub rx: AtomicU64,
    /// Frames sent.
    pub tx: AtomicU64,
    /// Frames dropped on a full queue.
    pub dropped: AtomicU64,
    /// Master heartbeats sent.
    pub heartbeats_tx: AtomicU64,
    /// Master heartbeats withheld because the loop sent no SYNC for longer
    /// than [`MasterHeartbeat::loop_hold`].
    pub heartbeats_withheld: AtomicU64,
    /// Monotonic time the last SYNC was written (ns).
    pub last_sync_ns: AtomicU64,
    /// Set when the link failed.
    pub down: AtomicBool,
}

/// A transport running on its I/O threads.
pub struct CanBus {
    tx: Sender<CanFrame>,
    rx: Receiver<RxFrame>,
    /// Counters.
    pub counters: Arc<CanCounters>,
    error: Arc<Mutex<Option<String>>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    describe: String,
}

impl std::fmt::Debug for CanBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CanBus")
            .field("link", &self.describe)
            .finish_non_exhaustive()
    }
}

/// The heartbeat the writer thread produces on behalf of the daemon (the
/// NMT master), so that a drive consuming it stops when the daemon dies or
/// hangs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MasterHeartbeat {
    /// The master's node id (COB-ID 0x700 + node).
    pub node: u8,
    /// Period.
    pub period: Duration,
    /// Once the loop has sent its first SYNC, the heartbeat is produced only
    /// while the last SYNC is younger than this: a loop that hangs (the
    /// process alive, this thread running) falls silent too.
    pub loop_hold: Duration,
}

impl CanBus {
    /// Start the reader and writer threads of `transport`.
    pub fn start(transport: Box<dyn CanTransport>, queue_capacity: usize) -> io::Result<CanBus> {
        Self::start_with_heartbeat(transport, queue_capacity, None)
    }

    /// Start the threads; the writer also sends the master's heartbeat
    /// (state operational) every `heartbeat.period`, from its own clock, so
    /// that it stops only when the process (or this thread) does.
    pub fn start_with_heartbeat(
        transport: Box<dyn CanTransport>,
        queue_capacity: usize,
        heartbeat: Option<MasterHeartbeat>,
    ) -> io::Result<CanBus> {
        let hb_frame = match heartbeat {
            Some(h) => Some((
                firmware_protocol::can::heartbeat(h.node, firmware_protocol::can::NmtState::Operational)
                    .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?,
                h.period.max(Duration::from_millis(1)),
                h.loop_hold.as_nanos() as u64,
            )),
            None => None,
        };
        let describe = transport.describe();
        let (mut reader, mut writer) = transport.split()?;
        let (tx, tx_rx) = bounded::<CanFrame>(queue_capacity);
        let (rx_tx, rx) = bounded::<RxFrame>(queue_capacity);
        let counters = Arc::new(CanCounters::default());
        let error = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        {
            let (counters, error, stop) = (counters.clone(), error.clone(), stop.clone());
            threads.push(std::thread::Builder::new().name("can-rx".into()).spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let r = reader.read(&mut |frame| {
                        counters.rx.fetch_add(1, Ordering::Relaxed);
                        let item = RxFrame {
                            frame,
                            at_ns: monotonic_ns(),
                        };
                        if rx_tx.try_send(item).is_err() {
                            counters.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    });
                    if let Err(e) = r {
                        if !stop.load(Ordering::Relaxed) {
                            *error.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("receive: {e}"));
                            counters.down.store(true, Ordering::Relaxed);
                        }
                        break;
                    }
                }
            })?);
        }
        {
            let (counters, error, stop) = (counters.clone(), error.clone(), stop.clone());
            threads.push(std::thread::Builder::new().name("can-tx".into()).spawn(move || {
                let mut batch: Vec<CanFrame> = Vec::with_capacity(64);
                let mut next_hb = std::time::Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    let mut wait = Duration::from_millis(50);
                    if let Some((f, period, hold_ns)) = hb_frame {
                        let now = std::time::Instant::now();
                        if now >= next_hb {
                            let last_sync = counters.last_sync_ns.load(Ordering::Relaxed);
                            let loop_alive = last_sync == 0 || monotonic_ns().saturating_sub(last_sync) <= hold_ns;
                            if loop_alive {
                                batch.push(f);
                                counters.heartbeats_tx.fetch_add(1, Ordering::Relaxed);
                            } else {
                                counters.heartbeats_withheld.fetch_add(1, Ordering::Relaxed);
                            }
                            next_hb += period;
                            if next_hb < now {
                                next_hb = now + period;
                            }
                        }
                        wait = wait.min(next_hb.saturating_duration_since(now));
                    }
                    if batch.is_empty() {
                        match tx_rx.recv_timeout(wait) {
                            Ok(f) => batch.push(f),
                            Err(crossbeam_channel::RecvTimeoutError::Timeout) => continue,
                            Err(_) => break,
                        }
                    }
                    while batch.len() < 64 {
                        match tx_rx.try_recv() {
                            Ok(f) => batch.push(f),
                            Err(_) => break,
                        }
                    }
                    let has_sync = batch.iter().any(|f| f.id == firmware_protocol::can::cob::SYNC);
                    let r = writer.write(&batch);
                    if has_sync {
                        counters.last_sync_ns.store(monotonic_ns(), Ordering::Relaxed);
                    }
                    counters.tx.fetch_add(batch.len() as u64, Ordering::Relaxed);
                    batch.clear();
                    if let Err(e) = r {
                        *error.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("send: {e}"));
                        counters.down.store(true, Ordering::Relaxed);
                        break;
                    }
                }
            })?);
        }
        Ok(CanBus {
            tx,
            rx,
            counters,
            error,
            stop,
            threads,
            describe,
        })
    }

    /// What the bus is connected to.
    pub fn describe(&self) -> &str {
        &self.describe
    }

    /// Queue a frame without waiting; `false` (and counted) when the queue
    /// is full.
    pub fn send(&self, f: CanFrame) -> bool {
        if self.tx.try_send(f).is_ok() {
            true
        } else {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            false
        }
    }

    /// The next received frame, if one is waiting.
    pub fn try_recv(&self) -> Option<RxFrame> {
        self.rx.try_recv().ok()
    }

    /// The next received frame, waiting up to `timeout` (bring-up only).
    pub fn recv_timeout(&self, timeout: Duration) -> Option<RxFrame> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Whether the link failed, and why.
    pub fn failure(&self) -> Option<String> {
        if self.counters.down.load(Ordering::Relaxed) {
            Some(
                self.error
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone()
                    .unwrap_or_else(|| "link down".into()),
            )
        } else {
            None
        }
    }

    /// Stop the threads (after the send queue drained, up to 500 ms).
    pub fn close(&mut self) {
        let t0 = std::time::Instant::now();
        while !self.tx.is_empty() && t0.elapsed() < Duration::from_millis(500) {
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(5));
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for CanBus {
    fn drop(&mut self) {
        if !self.threads.is_empty() {
            self.close();
        }
    }
}

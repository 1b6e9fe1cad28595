//! The DAQ board's and the tracker bridge's serial links (SPEC.md §2–3):
//! `serialport` (no libudev), COBS + CRC-32C frames, the version handshake
//! and start-up commands on the calling thread, then a reader thread that
//! decodes, counts (CRC errors, malformed frames, sequence gaps), applies
//! the calibration and queues the messages for the loop.

use super::HardwareError;
use super::config::{CalibrationSection, SerialSection};
use super::link_fault;
use crate::backend::RigEvent;
use crate::backend::link::SerialLinkStats;
use crate::rt::clock::monotonic_ns;
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use firmware_protocol::serial::{
    CommandStatus, DecodeOutcome, DeviceKind, FirmwareVersion, FrameDecoder, HandshakeStatus, Hello, MAX_WIRE_FRAME,
    Message, PROTOCOL_MAJOR, PROTOCOL_MINOR, ProtocolVersion, SeqTracker, SetSampleRate, Tare, encode_frame,
    tare_channels,
};
use firmware_protocol::{DeviceFault, FaultSource};
use serialport::TTYPort;
use std::io::{Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Which device a link talks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// The DAQ board.
    Daq,
    /// The tracker bridge.
    Tracker,
}

impl LinkKind {
    /// Name in logs and errors.
    pub fn name(self) -> &'static str {
        match self {
            LinkKind::Daq => "DAQ board",
            LinkKind::Tracker => "tracker bridge",
        }
    }
    fn fault_base(self) -> u16 {
        match self {
            LinkKind::Daq => link_fault::DAQ,
            LinkKind::Tracker => link_fault::TRACKER,
        }
    }
}

/// Counters of one link, kept by its reader thread.
#[derive(Debug, Default)]
pub struct SerialCounters {
    frames: AtomicU64,
    bytes: AtomicU64,
    crc_errors: AtomicU64,
    malformed: AtomicU64,
    unknown: AtomicU64,
    too_long: AtomicU64,
    version_mismatch: AtomicU64,
    seq_gaps: AtomicU64,
    lost_frames: AtomicU64,
    stale: AtomicU64,
    sample_gaps: AtomicU64,
    queue_dropped: AtomicU64,
    down: AtomicBool,
}

impl SerialCounters {
    /// A snapshot (latency fields left to the caller).
    pub fn snapshot(&self) -> SerialLinkStats {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        SerialLinkStats {
            open: !self.down.load(Ordering::Relaxed),
            frames: g(&self.frames),
            bytes: g(&self.bytes),
            crc_errors: g(&self.crc_errors),
            malformed: g(&self.malformed),
            unknown: g(&self.unknown),
            too_long: g(&self.too_long),
            version_mismatch: g(&self.version_mismatch),
            seq_gaps: g(&self.seq_gaps),
            lost_frames: g(&self.lost_frames),
            stale: g(&self.stale),
            sample_gaps: g(&self.sample_gaps),
            queue_dropped: g(&self.queue_dropped),
            latency_max_us: 0,
            latency_mean_us: 0,
        }
    }
}

/// A message from a serial link with its reception time (ns, monotonic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SerialItem {
    /// The message.
    pub event: RigEvent,
    /// When the reader thread decoded it.
    pub at_ns: u64,
}

/// The receiving state of a link: decoder, sequence trackers, counters.
struct Rx {
    kind: LinkKind,
    decoder: FrameDecoder,
    frames: SeqTracker,
    samples: SeqTracker,
    counters: Arc<SerialCounters>,
    cal: CalibrationSection,
    buf: [u8; 4096],
    last_fault_ns: u64,
}

impl Rx {
    /// A fresh receiver for `kind`, counting into `counters`.
    fn new(kind: LinkKind, counters: Arc<SerialCounters>, cal: CalibrationSection) -> Self {
        Rx {
            kind,
            decoder: FrameDecoder::new(),
            frames: SeqTracker::frames(),
            samples: SeqTracker::samples(),
            counters,
            cal,
            buf: [0; 4096],
            last_fault_ns: 0,
        }
    }

    /// One read of the port; every outcome goes to `on`.
    fn pump(&mut self, port: &mut dyn Read, on: &mut dyn FnMut(&mut Rx, u16, Message)) -> std::io::Result<usize> {
        let n = match port.read(&mut self.buf) {
            Ok(0) => return Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "port closed")),
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                ) =>
            {
                return Ok(0);
            }
            Err(e) => return Err(e),
        };
        self.counters.bytes.fetch_add(n as u64, Ordering::Relaxed);
        let input = self.buf;
        let mut rest = &input[..n];
        while !rest.is_empty() {
            let fed = self.decoder.feed(rest);
            rest = &rest[fed.consumed..];
            let c = &self.counters;
            match fed.outcome {
                DecodeOutcome::Incomplete => {}
                DecodeOutcome::Frame(f) => {
                    c.frames.fetch_add(1, Ordering::Relaxed);
                    if let firmware_protocol::serial::SeqEvent::Gap { lost } = self.frames.observe(f.seq as u32) {
                        c.seq_gaps.fetch_add(1, Ordering::Relaxed);
                        c.lost_frames.fetch_add(lost as u64, Ordering::Relaxed);
                    }
                    c.stale.store(self.frames.stale, Ordering::Relaxed);
                    on(self, f.seq, f.msg);
                }
                DecodeOutcome::BadCrc { .. } => {
                    c.crc_errors.fetch_add(1, Ordering::Relaxed);
                    self.fault(link_fault::BAD_CRC, on);
                }
                DecodeOutcome::Malformed(_) => {
                    c.malformed.fetch_add(1, Ordering::Relaxed);
                    self.fault(link_fault::MALFORMED, on);
                }
                DecodeOutcome::UnknownMessage { seq, .. } => {
                    c.unknown.fetch_add(1, Ordering::Relaxed);
                    self.frames.observe(seq as u32);
                }
                DecodeOutcome::VersionMismatch { .. } => {
                    c.version_mismatch.fetch_add(1, Ordering::Relaxed);
                    self.fault(link_fault::VERSION, on);
                }
                DecodeOutcome::TooLong => {
                    c.too_long.fetch_add(1, Ordering::Relaxed);
                    self.fault(link_fault::MALFORMED, on);
                }
            }
        }
        Ok(n)
    }

    /// Report a link fault to the loop, at most one per 10 ms (all counted).
    fn fault(&mut self, kind: u16, on: &mut dyn FnMut(&mut Rx, u16, Message)) {
        let now = monotonic_ns();
        if now.saturating_sub(self.last_fault_ns) < 10_000_000 {
            return;
        }
        self.last_fault_ns = now;
        let f = DeviceFault {
            t_us: 0,
            source: FaultSource::Link,
            code: self.kind.fault_base() | kind,
            register: firmware_protocol::can::error_register::COMMUNICATION,
        };
        on(self, 0, Message::Fault(f));
    }

    /// Turn a device message into a loop event (calibrated), if it is one.
    fn event(&mut self, msg: Message) -> Option<RigEvent> {
        let cal = &self.cal;
        Some(match msg {
            Message::QuadLoad(mut s) => {
                if let firmware_protocol::serial::SeqEvent::Gap { .. } = self.samples.observe(s.seq) {
                    self.counters.sample_gaps.fetch_add(1, Ordering::Relaxed);
                }
                s.force_n = (cal.quad_gain * s.force_n as f64 + cal.quad_offset_n) as f32;
                RigEvent::Quad(s)
            }
            Message::PfLoad(mut s) => {
                let g = cal.pf_gain;
                let o = cal.pf_offset_n;
                s.ml_n = (g[0] * s.ml_n as f64 + o[0]) as f32;
                s.ap_n = (g[1] * s.ap_n as f64 + o[1]) as f32;
                s.si_n = (g[2] * s.si_n as f64 + o[2]) as f32;
                RigEvent::Pf(s)
            }
            Message::VivoStep(s) => RigEvent::Step(s),
            Message::VivoState(s) => RigEvent::Vivo(s),
            Message::Tracker(f) => RigEvent::Tracker(f),
            Message::Fault(f) => RigEvent::Fault(f),
            _ => return None,
        })
    }
}

/// An open serial link with its reader thread.
pub struct SerialLink {
    kind: LinkKind,
    /// Commands for the writer thread (which owns the port's write side
    /// and the frame counter): the loop queues, never writes.
    cmd_tx: Option<Sender<Message>>,
    writer: Option<JoinHandle<()>>,
    udp: Option<std::net::SocketAddr>,
    /// Messages for the loop.
    pub rx: Receiver<SerialItem>,
    /// Counters.
    pub counters: Arc<SerialCounters>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for SerialLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialLink")
            .field("kind", &self.kind)
            .finish_non_exhaustive()
    }
}

fn send(port: &mut TTYPort, seq: &mut u16, msg: &Message) -> std::io::Result<u16> {
    let mut buf = [0u8; MAX_WIRE_FRAME];
    let n = encode_frame(*seq, msg, &mut buf).map_err(|e| std::io::Error::other(e.to_string()))?;
    port.write_all(&buf[..n])?;
    let s = *seq;
    *seq = seq.wrapping_add(1);
    Ok(s)
}

impl SerialLink {
    /// Open the port, do the handshake and start-up commands (SPEC.md
    /// §2.4), then start the reader thread.
    pub fn open(kind: LinkKind, cfg: &SerialSection, cal: CalibrationSection) -> Result<SerialLink, HardwareError> {
        let io = |what: &str| {
            let what = format!("{} at {}: {what}", kind.name(), cfg.port.display());
            move |e: std::io::Error| HardwareError::Serial(format!("{what}: {e}"))
        };
        let mut port = serialport::new(cfg.port.to_string_lossy(), cfg.baud)
            .timeout(Duration::from_millis(50))
            .open_native()
            .map_err(|e| {
                HardwareError::Serial(format!("{} at {}: cannot open: {e}", kind.name(), cfg.port.display()))
            })?;
        let counters = Arc::new(SerialCounters::default());
        let mut rx = Rx::new(kind, counters.clone(), cal);
        let mut tx_seq = 0u16;
        let timeout = Duration::from_millis(cfg.timeout_ms);
        port.write_all(&[0]).map_err(io("write"))?;
        let hello = Message::Hello(Hello {
            protocol: ProtocolVersion {
                major: PROTOCOL_MAJOR,
                minor: PROTOCOL_MINOR,
            },
            kind: DeviceKind::Host,
            firmware: software_version(),
        });
        send(&mut port, &mut tx_seq, &hello).map_err(io("send Hello"))?;
        let mut ack = None;
        wait(&mut rx, &mut port, timeout, &mut |m| {
            if let Message::HelloAck(a) = m {
                ack = Some(*a);
            }
            ack.is_some()
        })
        .map_err(|e| HardwareError::Serial(format!("{} at {}: handshake: {e}", kind.name(), cfg.port.display())))?;
        let ack = ack.unwrap_or_default();
        if ack.status != HandshakeStatus::Accepted || ack.protocol.major != PROTOCOL_MAJOR {
            return Err(HardwareError::Serial(format!(
                "{} at {}: incompatible protocol: device speaks {}.{} (status {:?}), the daemon {}.{}",
                kind.name(),
                cfg.port.display(),
                ack.protocol.major,
                ack.protocol.minor,
                ack.status,
                PROTOCOL_MAJOR,
                PROTOCOL_MINOR
            )));
        }
        tracing::info!(link = kind.name(), port = %cfg.port.display(), device_kind = ?ack.kind, firmware = ?ack.firmware, "serial handshake done");
        let mut commands = Vec::new();
        if cfg.sample_rate_hz > 0 {
            commands.push(Message::SetSampleRate(SetSampleRate {
                rate_hz: cfg.sample_rate_hz,
            }));
        }
        if cfg.tare_on_start && kind == LinkKind::Daq {
            commands.push(Message::Tare(Tare {
                channels: tare_channels::ALL,
            }));
        }
        commands.push(Message::StartStreaming);
        for cmd in commands {
            let seq = send(&mut port, &mut tx_seq, &cmd).map_err(io("send command"))?;
            let mut status = None;
            wait(&mut rx, &mut port, timeout, &mut |m| {
                if let Message::CommandAck(a) = m
                    && a.command_seq == seq
                {
                    status = Some(a.status);
                }
                status.is_some()
            })
            .map_err(|e| HardwareError::Serial(format!("{} at {}: {cmd:?}: {e}", kind.name(), cfg.port.display())))?;
            if status != Some(CommandStatus::Ok) {
                return Err(HardwareError::Serial(format!(
                    "{} at {}: {cmd:?} refused: {status:?}",
                    kind.name(),
                    cfg.port.display()
                )));
            }
        }
        let rport = port
            .try_clone_native()
            .map_err(|e| HardwareError::Serial(format!("{}: {e}", kind.name())))?;
        let (q_rx, stop, thread) = spawn_reader(rx, Box::new(rport), cfg.queue_capacity)?;
        let (cmd_tx, writer) = spawn_writer(kind, port, tx_seq)?;
        Ok(SerialLink {
            kind,
            cmd_tx: Some(cmd_tx),
            writer: Some(writer),
            udp: None,
            rx: q_rx,
            counters,
            stop,
            thread: Some(thread),
        })
    }

    /// A receive-only link on UDP: the device sends one frame per datagram
    /// (delimiter optional) to `bind`; no handshake (SPEC.md §2).
    pub fn open_udp(
        kind: LinkKind,
        bind: std::net::SocketAddr,
        cfg: &SerialSection,
        cal: CalibrationSection,
    ) -> Result<SerialLink, HardwareError> {
        let sock = std::net::UdpSocket::bind(bind)
            .map_err(|e| HardwareError::Serial(format!("{} on UDP {bind}: {e}", kind.name())))?;
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(|e| HardwareError::Serial(format!("{} on UDP {bind}: {e}", kind.name())))?;
        let counters = Arc::new(SerialCounters::default());
        let rx = Rx::new(kind, counters.clone(), cal);
        let local = sock.local_addr().ok();
        tracing::info!(link = kind.name(), udp = ?local, "UDP link open");
        let (q_rx, stop, thread) = spawn_reader(rx, Box::new(UdpRead(sock)), cfg.queue_capacity)?;
        Ok(SerialLink {
            kind,
            cmd_tx: None,
            writer: None,
            udp: local,
            rx: q_rx,
            counters,
            stop,
            thread: Some(thread),
        })
    }
}

/// A UDP socket read as a stream of frames: each datagram is one frame, a
/// delimiter is added when the sender left it out.
struct UdpRead(std::net::UdpSocket);

impl Read for UdpRead {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let room = buf.len().saturating_sub(1);
        let n = self.0.recv(&mut buf[..room])?;
        if n == 0 {
            return Err(std::io::ErrorKind::WouldBlock.into());
        }
        if buf[n - 1] != 0 {
            buf[n] = 0;
            return Ok(n + 1);
        }
        Ok(n)
    }
}

type Reader = (Receiver<SerialItem>, Arc<AtomicBool>, JoinHandle<()>);

/// Commands queued to a link's writer (a tare, the stop at the end): a few
/// at most are ever in flight.
const COMMAND_QUEUE: usize = 8;

/// The writer thread of a serial link: it owns the port's write side and
/// the frame counter, and writes each queued command as it comes (a
/// blocked or slow port stalls this thread, never the loop). It ends when
/// the sender is dropped.
fn spawn_writer(
    kind: LinkKind,
    mut port: TTYPort,
    mut seq: u16,
) -> Result<(Sender<Message>, JoinHandle<()>), HardwareError> {
    let (tx, rx) = bounded::<Message>(COMMAND_QUEUE);
    let t = std::thread::Builder::new()
        .name(match kind {
            LinkKind::Daq => "daq-tx".into(),
            LinkKind::Tracker => "tracker-tx".into(),
        })
        .spawn(move || {
            for msg in rx {
                if let Err(e) = send(&mut port, &mut seq, &msg) {
                    tracing::error!(link = kind.name(), error = %e, command = ?msg, "serial command not written");
                }
            }
        })
        .map_err(|e| HardwareError::Serial(format!("{}: writer thread: {e}", kind.name())))?;
    Ok((tx, t))
}

fn spawn_reader(mut rx: Rx, mut rport: Box<dyn Read + Send>, capacity: usize) -> Result<Reader, HardwareError> {
    let kind = rx.kind;
    let counters = rx.counters.clone();
    let (q_tx, q_rx) = bounded::<SerialItem>(capacity);
    let stop = Arc::new(AtomicBool::new(false));
    let stop_out = stop.clone();
    std::thread::Builder::new()
        .name(match kind {
            LinkKind::Daq => "daq-rx".into(),
            LinkKind::Tracker => "tracker-rx".into(),
        })
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let r = rx.pump(&mut *rport, &mut |rx, _seq, msg| {
                    if let Some(event) = rx.event(msg) {
                        let item = SerialItem {
                            event,
                            at_ns: monotonic_ns(),
                        };
                        if q_tx.try_send(item).is_err() {
                            counters.queue_dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                });
                if r.is_err() {
                    if !stop.load(Ordering::Relaxed) {
                        counters.down.store(true, Ordering::Relaxed);
                    }
                    break;
                }
            }
        })
        .map_err(|e| HardwareError::Serial(format!("{}: thread: {e}", kind.name())))
        .map(|t| (q_rx, stop_out, t))
}

impl SerialLink {
    /// The local UDP address of a UDP link.
    pub fn udp_addr(&self) -> Option<std::net::SocketAddr> {
        self.udp
    }

    /// Whether the link went down.
    pub fn is_down(&self) -> bool {
        self.counters.down.load(Ordering::Relaxed)
    }

    /// Which device.
    pub fn kind(&self) -> LinkKind {
        self.kind
    }

    /// Queue one command during the run for the link's writer thread (the
    /// caller, the loop, never writes to the port); its acknowledgement
    /// arrives with the stream (and is not waited for). A UDP link carries
    /// no commands.
    pub fn send_command(&mut self, msg: &Message) -> Result<(), HardwareError> {
        let tx = self.cmd_tx.as_ref().ok_or_else(|| {
            HardwareError::Serial(format!(
                "{}: a UDP link carries no commands ({msg:?})",
                self.kind.name()
            ))
        })?;
        tx.try_send(*msg).map_err(|e| {
            let why = match e {
                TrySendError::Full(_) => format!("{COMMAND_QUEUE} commands already queued"),
                TrySendError::Disconnected(_) => "the writer thread ended".to_string(),
            };
            HardwareError::Serial(format!("{}: {msg:?} not queued: {why}", self.kind.name()))
        })
    }

    /// Stop streaming, then the writer and reader threads.
    pub fn close(&mut self) {
        if let Some(tx) = self.cmd_tx.take() {
            let _ = tx.send(Message::StopStreaming);
        }
        if let Some(t) = self.writer.take() {
            let _ = t.join();
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for SerialLink {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.close();
        }
    }
}

/// The daemon's software version, for the handshake.
pub fn software_version() -> FirmwareVersion {
    let v = |s: &str| s.parse::<u8>().unwrap_or(0);
    FirmwareVersion {
        major: v(env!("CARGO_PKG_VERSION_MAJOR")),
        minor: v(env!("CARGO_PKG_VERSION_MINOR")),
        patch: v(env!("CARGO_PKG_VERSION_PATCH")),
    }
}

fn wait(
    rx: &mut Rx,
    port: &mut TTYPort,
    timeout: Duration,
    done: &mut dyn FnMut(&Message) -> bool,
) -> Result<(), String> {
    let deadline = Instant::now() + timeout;
    let mut finished = false;
    while !finished {
        if Instant::now() > deadline {
            return Err(format!("no answer within {} ms", timeout.as_millis()));
        }
        rx.pump(port, &mut |_, _, m| {
            if !finished && done(&m) {
                finished = true;
            }
        })
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

//! The rig emulator: `sim-backend`'s [`SimRig`] behind the real wire
//! protocols, so that the hardware backend runs against it exactly as
//! against the rig.
//!
//! - **Drive**: a cannelloni TCP server (the address of `hardware.can.gateway`)
//!   answering as the CiA 402 node `hardware.drive.node`: NMT (boot-up on
//!   connect and on reset), heartbeats at the producer time written to
//!   0x1017, expedited SDO on a small object dictionary (PDO configuration,
//!   mode, controlword, statusword; aborts for unknown or read-only
//!   objects), RPDO1 → actuator command in the mode of operation written
//!   to 0x6060 (a velocity for the drive's velocity loop, or a torque
//!   straight to the motor), TPDO1/TPDO2 at each SYNC, EMCY on a fault,
//!   and a heartbeat consumer of the master (0x1016:01): no master
//!   heartbeat within its time → EMCY 0x8130 and fault, also after the
//!   daemon's link closed (to the drive, a silent bus).
//! - **DAQ board and tracker bridge**: pty pairs whose slaves are linked at
//!   `hardware.daq.port` and `hardware.tracker.port`; the serial handshake
//!   and commands, then the samples as COBS + CRC-32C frames.
//!
//! **Time.** The emulator's rig time advances only with the daemon's SYNCs:
//! SYNC number *n* runs the simulated rig to *n* × `loop.period_us` before
//! the TPDOs answer it. The daemon sends SYNC *k + 1* at the end of its tick
//! *k*, so the rig is exactly as far as the loop's rig time, the samples of
//! a tick are those the simulated backend would give (if they arrive within
//! the period), and the two clocks cannot drift; a slow host only makes
//! samples late, never shifts the physics (`hardware.drive.sync_catch_up`
//! sends missed SYNCs after an overrun).
//!
//! **Cycle objects and stop reactions.** Like a strict drive, it accepts
//! 0x1006 and 0x60C2 (index −3, whole milliseconds only) and refuses to
//! enable a cyclic synchronous mode unless both were written and match the
//! SYNC period (EMCY 0x6320, parameter error, and fault). The option codes
//! 0x605A/B/C/E take effect: a slow-down (0x6084) or quick stop (0x6085)
//! ramp of the carriage velocity before the state changes, or the power
//! stage off at once (code 0); its defaults before they are written are
//! 0x605A 2, 0x605B 0, 0x605C 1, 0x605E 0.
//!
//! **Device clocks** (`[hardware.emulator]`): the DAQ board's and tracker
//! bridge's stamps may carry an epoch, an offset and a drift against the
//! rig time, and their frames a seeded transmission jitter (held back to
//! the SYNC nearest the drawn send time, in order). In paced mode the
//! device time still counts SYNCs (it is the simulated rig's time, which
//! advances one period per SYNC): a loop that skips ticks leaves it behind,
//! which to the daemon is a device clock that stepped back. That is kept
//! on purpose: stamping from the emulator's wall clock instead would date
//! samples of the rig time *n* × period at some other time (the physics
//! did not run during the skipped ticks), and a real device clock can step
//! too (a reset, a resync), which the daemon's clock fit must survive
//! (`rt::clocksync`).
//!
//! **Fault injection** (for tests): a drive fault at a rig time (EMCY 0x2310
//! and the statusword's fault bit), heartbeat loss from a rig time,
//! CRC-corrupted DAQ frames from a rig time, and a drive that starts in
//! fault.

mod guard;

use super::can::CanReader;
use super::can::cannelloni::{CannelloniTcp, TcpWriter};
use super::config::{DeviceClockSection, HardwareSection};
use crate::hardware::can::CanWriter;
use firmware_protocol::can::{self, CanFrame, CobKind, Emcy, NmtCommand, NmtState, classify};
use firmware_protocol::cia402::{self, State};
use firmware_protocol::pdo::{DriveRpdo1, DriveRpdo1Torque, DriveScaling, DriveTpdo1, DriveTpdo2};
use firmware_protocol::sdo::{AbortCode, SdoData, SdoRequest, SdoResponse};
use firmware_protocol::serial::{
    CommandAck, CommandStatus, DeviceKind, FirmwareVersion, FrameDecoder, HandshakeStatus, HelloAck, MAX_RAW_FRAME,
    Message, PROTOCOL_MAJOR, PROTOCOL_MINOR, ProtocolVersion, encode_raw,
};
use firmware_protocol::setup::{INTERPOLATION_PERIOD_INDEX, INTERPOLATION_PERIOD_VALUE};
use firmware_protocol::{ActuatorCommand, od, statusword};
pub use guard::GuardTrip;
use serde::Serialize;
use serialport::TTYPort;
use sim_backend::rig::SimMessage;
use sim_backend::{RigParams, SimRig, VivoProgram};
use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Faults to inject, at rig times of the emulator.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultPlan {
    /// Drive fault (EMCY 0x2310 over-current + statusword fault) at this rig time (s).
    pub drive_fault_at_s: Option<f64>,
    /// Stop sending heartbeats from this rig time (s).
    pub heartbeat_loss_at_s: Option<f64>,
    /// Corrupt DAQ frames (one payload bit each, CRC left) from this rig time (s).
    pub corrupt_daq_at_s: Option<f64>,
    /// How many DAQ frames to corrupt, one in every ten.
    pub corrupt_daq_frames: u32,
    /// The drive powers up in fault (needs a fault reset).
    pub start_in_fault: bool,
}

/// What the emulator needs.
#[derive(Debug, Clone)]
pub struct EmulatorSetup {
    /// `[hardware]` of the config (addresses, node, scaling, ports).
    pub hardware: HardwareSection,
    /// The simulated rig.
    pub sim: RigParams,
    /// The VIVO program.
    pub program: VivoProgram,
    /// Noise seed.
    pub seed: u64,
    /// Rig time per SYNC (µs): the config's loop period.
    pub period_us: u32,
    /// Faults.
    pub faults: FaultPlan,
    /// Serve one daemon session, then return.
    pub once: bool,
}

/// What a session saw.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SessionReport {
    /// SYNCs received.
    pub syncs: u64,
    /// Rig time reached (s).
    pub rig_time_s: f64,
    /// CiA 402 states the drive went through, in order.
    pub cia402_states: Vec<String>,
    /// Controlwords received that changed the state, in order.
    pub controlwords: Vec<u16>,
    /// NMT commands received.
    pub nmt: Vec<String>,
    /// SDO requests answered, and how many were aborted.
    pub sdo: (u64, u64),
    /// DAQ frames sent, and how many were corrupted.
    pub daq_frames: (u64, u64),
    /// Tracker frames sent.
    pub tracker_frames: u64,
    /// Faults injected.
    pub injected: Vec<String>,
    /// The mode of operation written to 0x6060 (0 = none).
    pub mode: i8,
    /// RPDO1, TPDO1 and TPDO2 mapping entries (0x1600, 0x1A00, 0x1A01
    /// sub 1..), as written.
    pub pdo_maps: [Vec<u32>; 3],
    /// The drive's heartbeat consumer (0x1016:01): master node and ms.
    pub consumer: Option<(u8, u16)>,
    /// Master heartbeats received.
    pub master_heartbeats: u64,
    /// The heartbeat consumer tripped: no master heartbeat for longer than
    /// its time; the drive raised EMCY 0x8130 and went to fault.
    pub guard_trip: Option<GuardTrip>,
    /// What the drive refused, readable (e.g. a cyclic mode without 0x60C2).
    pub refusals: Vec<String>,
    /// Stop ramps the drive ran: (from state, to state, rig time at start
    /// and end in s, carriage velocity at the start in mm/s).
    pub ramps: Vec<(String, String, f64, f64, f64)>,
}

enum Ev {
    Can(CanFrame),
    CanClosed(String),
    Serial(usize, u16, Message),
}

struct Pty {
    master: TTYPort,
    _slave: TTYPort,
    link: PathBuf,
}

/// A bound emulator, ready to serve.
pub struct Emulator {
    setup: EmulatorSetup,
    listener: TcpListener,
    ptys: [Option<Pty>; 2],
    events: crossbeam_channel::Receiver<Ev>,
    events_tx: crossbeam_channel::Sender<Ev>,
    tracker_udp: Option<(std::net::UdpSocket, SocketAddr)>,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("gateway", &self.listener.local_addr().ok())
            .finish_non_exhaustive()
    }
}

fn link_pty(slave: &TTYPort, link: &Path) -> io::Result<()> {
    let target = serialport::SerialPort::name(slave).ok_or_else(|| io::Error::other("pty slave has no name"))?;
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(link)?,
        Ok(_) => {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a symlink; not replacing it", link.display()),
            ));
        }
        Err(_) => {}
    }
    std::os::unix::fs::symlink(&target, link)
}

impl Emulator {
    /// Bind the gateway address and create the ptys (linked at the
    /// configured paths). Port 0 in the gateway address picks a free port.
    pub fn bind(setup: EmulatorSetup) -> io::Result<Emulator> {
        let listener = TcpListener::bind(setup.hardware.can.gateway)?;
        listener.set_nonblocking(true)?;
        let (events_tx, events) = crossbeam_channel::unbounded();
        let mut ptys: [Option<Pty>; 2] = [None, None];
        for (i, l) in [&setup.hardware.daq, &setup.hardware.tracker].into_iter().enumerate() {
            if !l.enabled || l.udp.is_some() {
                continue;
            }
            let (mut master, slave) = TTYPort::pair().map_err(io::Error::other)?;
            serialport::SerialPort::set_timeout(&mut master, Duration::from_secs(2)).map_err(io::Error::other)?;
            link_pty(&slave, &l.port)?;
            let mut reader = master.try_clone_native().map_err(io::Error::other)?;
            serialport::SerialPort::set_timeout(&mut reader, Duration::from_millis(100)).map_err(io::Error::other)?;
            let tx = events_tx.clone();
            std::thread::Builder::new().name(format!("emu-pty{i}")).spawn(move || {
                let mut dec = FrameDecoder::new();
                let mut buf = [0u8; 1024];
                loop {
                    match reader.read(&mut buf) {
                        Ok(0) => std::thread::sleep(Duration::from_millis(10)),
                        Ok(n) => {
                            for o in dec.decode_all(&buf[..n]) {
                                if let firmware_protocol::serial::DecodeOutcome::Frame(f) = o
                                    && tx.send(Ev::Serial(i, f.seq, f.msg)).is_err()
                                {
                                    return;
                                }
                            }
                        }
                        Err(e)
                            if matches!(
                                e.kind(),
                                io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
                            ) => {}
                        Err(_) => std::thread::sleep(Duration::from_millis(10)),
                    }
                }
            })?;
            ptys[i] = Some(Pty {
                master,
                _slave: slave,
                link: l.port.clone(),
            });
        }
        let tracker_udp = match (setup.hardware.tracker.enabled, setup.hardware.tracker.udp) {
            (true, Some(to)) => Some((std::net::UdpSocket::bind("127.0.0.1:0")?, to)),
            _ => None,
        };
        Ok(Emulator {
            setup,
            listener,
            ptys,
            events,
            events_tx,
            tracker_udp,
        })
    }

    /// The address the drive's gateway listens on.
    pub fn gateway(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// The pty links (DAQ, tracker).
    pub fn links(&self) -> [Option<PathBuf>; 2] {
        [0, 1].map(|i| self.ptys[i].as_ref().map(|p| p.link.clone()))
    }

    /// Serve sessions until `stop` is set (or after one, with `once`).
    pub fn serve(&mut self, stop: &AtomicBool) -> io::Result<Vec<SessionReport>> {
        let mut reports = Vec::new();
        while !stop.load(Ordering::Relaxed) {
            let stream = match self.listener.accept() {
                Ok((s, _)) => s,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
                Err(e) => return Err(e),
            };
            stream.set_nonblocking(false)?;
            let conn = match CannelloniTcp::handshake(stream, Duration::from_secs(5)) {
                Ok(c) => c,
                Err(e) => {
                    tracing::warn!(error = %e, "emulator: cannelloni handshake failed");
                    continue;
                }
            };
            tracing::info!(peer = %conn.peer(), "emulator: daemon connected");
            let (mut reader, writer) = conn.into_halves()?;
            let tx = self.events_tx.clone();
            let done = Arc::new(AtomicBool::new(false));
            let done2 = done.clone();
            let rx_thread = std::thread::Builder::new().name("emu-can-rx".into()).spawn(move || {
                while !done2.load(Ordering::Relaxed) {
                    let mut frames = Vec::new();
                    match reader.read(&mut |f| frames.push(f)) {
                        Ok(_) => {
                            for f in frames {
                                if tx.send(Ev::Can(f)).is_err() {
                                    return;
                                }
                            }
                        }
                        Err(e) => {
                            let _ = tx.send(Ev::CanClosed(e.to_string()));
                            return;
                        }
                    }
                }
            })?;
            // Drop what the previous session left.
            while self.events.try_recv().is_ok() {}
            let report = Session::new(self, writer)?.run(stop);
            done.store(true, Ordering::Relaxed);
            let _ = rx_thread.join();
            tracing::info!(
                syncs = report.syncs,
                rig_time_s = report.rig_time_s,
                "emulator: session ended"
            );
            reports.push(report);
            if self.setup.once {
                break;
            }
        }
        Ok(reports)
    }
}

/// What the heartbeat thread needs to know.
#[derive(Debug, Default)]
struct Heartbeat {
    ms: std::sync::atomic::AtomicU64,
    nmt: std::sync::atomic::AtomicU8,
    stopped: AtomicBool,
    done: AtomicBool,
}

/// The last RPDO1, as its mapping (0x1600) laid it out.
#[derive(Debug, Clone, Copy)]
enum Rpdo {
    Velocity(DriveRpdo1),
    Torque(DriveRpdo1Torque),
}

impl Rpdo {
    fn controlword(&self) -> u16 {
        match self {
            Rpdo::Velocity(r) => r.controlword,
            Rpdo::Torque(r) => r.controlword,
        }
    }
}

struct Session<'a> {
    emu: &'a mut Emulator,
    can: Arc<std::sync::Mutex<TcpWriter>>,
    hb: Arc<Heartbeat>,
    node: u8,
    scaling: DriveScaling,
    period_us: u64,
    rig: SimRig,
    nmt: NmtState,
    od: BTreeMap<(u16, u8), SdoData>,
    cia: State,
    prev_cw: u16,
    enabled: bool,
    latched_fault: bool,
    heartbeat_ms: u16,
    next_hb: Instant,
    hb_stopped: bool,
    rpdo: Option<Rpdo>,
    syncs: u64,
    streaming: [bool; 2],
    tx_seq: [u16; 2],
    corrupt_left: u32,
    corrupt_phase: u32,
    fault_done: bool,
    msgs: Vec<SimMessage>,
    report: SessionReport,
    /// Last master heartbeat (wall clock), once the consumer is set.
    last_master_hb: Option<Instant>,
    /// A stop ramp in progress (the option codes' slow-down or quick stop).
    ramp: Option<Ramp>,
    /// Frames held back by the transmission jitter: (release rig time,
    /// message, corrupt), per link, in order.
    held: [std::collections::VecDeque<(u64, Message, bool)>; 2],
    /// The jitter's generator state.
    jitter_rng: u64,
}

/// A stop ramp: the carriage velocity brought to 0 at `decel_mm_s2`, then
/// the drive goes to `then` (power stage on only when that is *quick stop
/// active* holding).
#[derive(Debug, Clone, Copy)]
struct Ramp {
    then: State,
    decel_mm_s2: f64,
    v_mm_s: f64,
    started_us: u64,
    v0_mm_s: f64,
    from: State,
}

/// The next number of a seeded splitmix64 sequence.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn emu_version() -> FirmwareVersion {
    FirmwareVersion {
        major: 0,
        minor: 1,
        patch: 0,
    }
}

impl<'a> Session<'a> {
    fn new(emu: &'a mut Emulator, can: TcpWriter) -> io::Result<Self> {
        let s = &emu.setup;
        let rig = SimRig::new(s.sim.clone(), s.program, s.seed).map_err(|e| io::Error::other(e.to_string()))?;
        let mut session = Session {
            node: s.hardware.drive.node,
            scaling: s.hardware.drive.scaling.into(),
            period_us: s.period_us as u64,
            corrupt_left: s.faults.corrupt_daq_frames,
            latched_fault: s.faults.start_in_fault,
            rig,
            can: Arc::new(std::sync::Mutex::new(can)),
            hb: Arc::new(Heartbeat::default()),
            nmt: NmtState::BootUp,
            od: BTreeMap::new(),
            cia: State::SwitchOnDisabled,
            prev_cw: 0,
            enabled: false,
            heartbeat_ms: 0,
            next_hb: Instant::now(),
            hb_stopped: false,
            rpdo: None,
            syncs: 0,
            streaming: [false; 2],
            tx_seq: [0; 2],
            corrupt_phase: 0,
            fault_done: false,
            msgs: Vec::with_capacity(64),
            report: SessionReport::default(),
            last_master_hb: None,
            ramp: None,
            held: Default::default(),
            jitter_rng: s.seed ^ 0x6A09_E667_F3BC_C909,
            emu,
        };
        session.boot();
        Ok(session)
    }

    fn note_state(&mut self) {
        self.report.cia402_states.push(self.cia.name().to_string());
    }

    /// Power-on or NMT reset: object dictionary defaults, boot-up message,
    /// pre-operational.
    fn boot(&mut self) {
        self.od.clear();
        self.report.consumer = None;
        self.last_master_hb = None;
        self.heartbeat_ms = 0;
        self.cia = if self.latched_fault {
            State::Fault
        } else {
            State::SwitchOnDisabled
        };
        self.note_state();
        self.set_enabled(false);
        self.prev_cw = 0;
        self.od.insert((od::MODES_OF_OPERATION, 0), SdoData::i8(0));
        self.ramp = None;
        // The drive's own defaults of its stop reactions.
        for (idx, v) in [
            (od::QUICK_STOP_OPTION_CODE, 2),
            (od::SHUTDOWN_OPTION_CODE, 0),
            (od::DISABLE_OPERATION_OPTION_CODE, 1),
            (od::FAULT_REACTION_OPTION_CODE, 0),
        ] {
            self.od.insert((idx, 0), SdoData::i16(v));
        }
        self.od
            .insert((od::PROFILE_DECELERATION, 0), SdoData::u32(1_000_000_000));
        self.od
            .insert((od::QUICK_STOP_DECELERATION, 0), SdoData::u32(2_000_000_000));
        self.od.insert(
            (od::ERROR_REGISTER, 0),
            SdoData::u8(if self.latched_fault { 1 } else { 0 }),
        );
        self.od.insert(
            (od::ERROR_CODE, 0),
            SdoData::u16(if self.latched_fault { 0x5000 } else { 0 }),
        );
        if let Ok(f) = can::heartbeat(self.node, NmtState::BootUp) {
            self.send(&[f]);
        }
        self.nmt = NmtState::PreOperational;
    }

    fn send(&mut self, frames: &[CanFrame]) {
        let r = self.can.lock().unwrap_or_else(|p| p.into_inner()).write(frames);
        if let Err(e) = r {
            tracing::debug!(error = %e, "emulator: CAN write failed");
        }
    }

    fn set_enabled(&mut self, on: bool) {
        if on != self.enabled {
            self.enabled = on;
            self.rig.set_enabled(on);
        }
    }

    /// An INTEGER16 option code from the object dictionary.
    fn option(&self, index: u16) -> i16 {
        self.od.get(&(index, 0)).map_or(0, |d| d.to_i32() as i16)
    }

    /// A deceleration object (velocity units/s) in mm/s².
    fn decel_mm_s2(&self, index: u16) -> f64 {
        let units = self.od.get(&(index, 0)).map_or(1, |d| d.to_u32()).max(1);
        (self.scaling.velocity_mm_s(units.min(i32::MAX as u32) as i32) as f64).abs()
    }

    /// Whether the cycle objects were written and match the SYNC period.
    fn cycle_objects_match(&self) -> bool {
        let get = |i, s| self.od.get(&(i, s)).map(|d| d.to_i32() as i64);
        get(od::COMMUNICATION_CYCLE_PERIOD, 0) == Some(self.period_us as i64)
            && get(od::INTERPOLATION_TIME_PERIOD, 2) == Some(-3)
            && get(od::INTERPOLATION_TIME_PERIOD, 1).map(|ms| ms * 1000) == Some(self.period_us as i64)
    }

    fn go_to(&mut self, next: State, cw: u16) {
        tracing::info!(from = %self.cia, to = %next, controlword = format!("0x{cw:04X}"), "emulator: cia402");
        self.cia = next;
        self.report.controlwords.push(cw);
        self.note_state();
    }

    fn start_ramp(&mut self, then: State, decel_index: u16) {
        let v = self.rig.latest().drive.velocity_mm_s as f64;
        self.ramp = Some(Ramp {
            then,
            decel_mm_s2: self.decel_mm_s2(decel_index),
            v_mm_s: v,
            started_us: self.syncs * self.period_us,
            v0_mm_s: v,
            from: self.cia,
        });
    }

    fn apply_cw(&mut self, cw: u16) {
        if self.ramp.is_some() {
            // Stopping: only disable voltage (9, 12) cuts the ramp short;
            // a fault reaction is not interrupted.
            if cw & 0x82 == 0 && self.cia != State::FaultReactionActive {
                self.ramp = None;
                self.go_to(State::SwitchOnDisabled, cw);
            }
            self.prev_cw = cw;
            self.set_enabled(self.ramp.is_some() || self.cia == State::OperationEnabled);
            return;
        }
        let qs = self.option(od::QUICK_STOP_OPTION_CODE);
        if let Some(next) = cia402::transition_with(self.cia, self.prev_cw, cw, qs) {
            if next == State::OperationEnabled && self.mode().is_cyclic() && !self.cycle_objects_match() {
                self.refuse_cyclic();
                self.prev_cw = cw;
                return;
            }
            if self.cia == State::Fault {
                self.latched_fault = false;
                self.od.insert((od::ERROR_REGISTER, 0), SdoData::u8(0));
                self.od.insert((od::ERROR_CODE, 0), SdoData::u16(0));
                if let Ok(f) = (Emcy {
                    node: self.node,
                    ..Default::default()
                })
                .encode()
                {
                    self.send(&[f]);
                }
            }
            let was_enabled = self.cia == State::OperationEnabled;
            match (was_enabled, next) {
                (true, State::SwitchedOn) if self.option(od::DISABLE_OPERATION_OPTION_CODE) == 1 => {
                    self.start_ramp(next, od::PROFILE_DECELERATION);
                    self.report.controlwords.push(cw);
                }
                (true, State::ReadyToSwitchOn) if self.option(od::SHUTDOWN_OPTION_CODE) == 1 => {
                    self.start_ramp(next, od::PROFILE_DECELERATION);
                    self.report.controlwords.push(cw);
                }
                (true, State::QuickStopActive) => {
                    self.go_to(next, cw);
                    let then = if cia402::quick_stop_holds(qs) {
                        State::QuickStopActive
                    } else {
                        State::SwitchOnDisabled
                    };
                    match qs {
                        0 => self.go_to(State::SwitchOnDisabled, cw),
                        1 | 5 => self.start_ramp(then, od::PROFILE_DECELERATION),
                        _ => self.start_ramp(then, od::QUICK_STOP_DECELERATION),
                    }
                }
                _ => self.go_to(next, cw),
            }
        }
        self.prev_cw = cw;
        self.set_enabled(self.ramp.is_some() || self.cia == State::OperationEnabled);
    }

    /// A cyclic synchronous mode without matching cycle objects: refuse to
    /// enable, as a strict drive does (EMCY 0x6320 parameter error, fault).
    fn refuse_cyclic(&mut self) {
        let why = format!(
            "enable operation in {:?} refused: 0x1006 / 0x60C2 not written for the {} µs SYNC period \
             (0x1006 = {:?}, 0x60C2:01 = {:?}, 0x60C2:02 = {:?})",
            self.mode(),
            self.period_us,
            self.od.get(&(od::COMMUNICATION_CYCLE_PERIOD, 0)).map(|d| d.to_i32()),
            self.od.get(&(od::INTERPOLATION_TIME_PERIOD, 1)).map(|d| d.to_i32()),
            self.od.get(&(od::INTERPOLATION_TIME_PERIOD, 2)).map(|d| d.to_i32()),
        );
        tracing::warn!("emulator: {why}");
        self.report.refusals.push(why);
        self.cia = State::Fault;
        self.note_state();
        self.latched_fault = true;
        self.od.insert((od::ERROR_REGISTER, 0), SdoData::u8(0x01));
        self.od.insert((od::ERROR_CODE, 0), SdoData::u16(0x6320));
        let e = Emcy {
            node: self.node,
            error_code: 0x6320,
            error_register: 0x01,
            manufacturer: [0; 5],
        };
        if let Ok(f) = e.encode() {
            self.send(&[f]);
        }
        self.set_enabled(false);
    }

    /// One SYNC period of a stop ramp: the velocity command brought toward
    /// 0; once there, the state the ramp leads to. Whether a ramp ran.
    fn step_ramp(&mut self, t0: u64) -> bool {
        let Some(mut r) = self.ramp else { return false };
        let dv = r.decel_mm_s2 * self.period_us as f64 * 1e-6;
        r.v_mm_s = if r.v_mm_s > 0.0 {
            (r.v_mm_s - dv).max(0.0)
        } else {
            (r.v_mm_s + dv).min(0.0)
        };
        self.rig.set_torque_mode(false);
        self.rig.command(&ActuatorCommand {
            seq: self.syncs as u32,
            t_us: t0,
            velocity_mm_s: r.v_mm_s as f32,
            torque_nm: 0.0,
        });
        if r.v_mm_s == 0.0 {
            self.ramp = None;
            self.report.ramps.push((
                r.from.name().to_string(),
                r.then.name().to_string(),
                r.started_us as f64 * 1e-6,
                t0 as f64 * 1e-6,
                r.v0_mm_s,
            ));
            let cw = self.prev_cw;
            self.go_to(r.then, cw);
            let hold = r.then == State::QuickStopActive;
            self.set_enabled(hold);
        } else {
            self.ramp = Some(r);
        }
        true
    }

    /// The mode of operation written to 0x6060 (cyclic synchronous
    /// velocity until one is).
    fn mode(&self) -> firmware_protocol::DriveMode {
        self.od
            .get(&(od::MODES_OF_OPERATION, 0))
            .and_then(|d| firmware_protocol::DriveMode::from_code(d.to_i32() as i8))
            .unwrap_or_default()
    }

    fn statusword(&self) -> u16 {
        let limit = self.rig.latest().drive.statusword & statusword::INTERNAL_LIMIT;
        self.cia.statusword() | statusword::REMOTE | limit
    }

    fn sdo(&mut self, req: SdoRequest) -> SdoResponse {
        let addr = req.addr();
        let key = (addr.index, addr.sub);
        let abort = |code| SdoResponse::Abort { addr, code };
        let is_pdo = matches!(addr.index, 0x1400..=0x1403 | 0x1600..=0x1603 | 0x1800..=0x1803 | 0x1A00..=0x1A03);
        match req {
            SdoRequest::Upload { .. } => {
                let data = match addr.index {
                    od::STATUSWORD => Some(SdoData::u16(self.statusword())),
                    od::CONTROLWORD => Some(SdoData::u16(self.prev_cw)),
                    od::MODES_OF_OPERATION_DISPLAY => self.od.get(&(od::MODES_OF_OPERATION, 0)).copied(),
                    od::PRODUCER_HEARTBEAT_TIME => Some(SdoData::u16(self.heartbeat_ms)),
                    od::CONSUMER_HEARTBEAT_TIME if addr.sub == 0 => Some(SdoData::u8(1)),
                    od::INTERPOLATION_TIME_PERIOD if addr.sub == 0 => Some(SdoData::u8(2)),
                    _ => self.od.get(&key).copied(),
                };
                match data {
                    Some(data) => SdoResponse::Upload { addr, data },
                    None => abort(AbortCode::NO_OBJECT),
                }
            }
            SdoRequest::Download { data, .. } => match addr.index {
                od::STATUSWORD | od::MODES_OF_OPERATION_DISPLAY | od::ERROR_REGISTER | od::ERROR_CODE => {
                    abort(AbortCode::READ_ONLY)
                }
                od::CONTROLWORD => {
                    self.apply_cw(data.to_u32() as u16);
                    SdoResponse::DownloadAck { addr }
                }
                od::MODES_OF_OPERATION => {
                    if [3, 4, 9, 10].contains(&data.to_i32()) {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    } else {
                        abort(AbortCode(0x0609_0030))
                    }
                }
                od::CONSUMER_HEARTBEAT_TIME if addr.sub == 1 => {
                    let v = data.to_u32();
                    let (node, ms) = ((v >> 16) as u8, v as u16);
                    self.od.insert(key, data);
                    // CiA 301: monitoring starts with the first heartbeat
                    // received after the entry is set; 0 ms disables it.
                    self.report.consumer = (ms != 0).then_some((node, ms));
                    self.last_master_hb = None;
                    SdoResponse::DownloadAck { addr }
                }
                od::CONSUMER_HEARTBEAT_TIME => abort(AbortCode::READ_ONLY),
                od::COMMUNICATION_CYCLE_PERIOD | od::PROFILE_DECELERATION | od::QUICK_STOP_DECELERATION
                    if addr.sub == 0 =>
                {
                    if data.to_u32() == 0 {
                        abort(AbortCode::VALUE_RANGE)
                    } else {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    }
                }
                od::INTERPOLATION_TIME_PERIOD => match addr.sub {
                    INTERPOLATION_PERIOD_VALUE if data.to_u32() > 0 => {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    }
                    // Whole milliseconds only, as the AKD.
                    INTERPOLATION_PERIOD_INDEX if data.to_i32() == -3 => {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    }
                    INTERPOLATION_PERIOD_VALUE | INTERPOLATION_PERIOD_INDEX => abort(AbortCode::VALUE_RANGE),
                    _ => abort(AbortCode::NO_SUB_INDEX),
                },
                od::QUICK_STOP_OPTION_CODE
                | od::SHUTDOWN_OPTION_CODE
                | od::DISABLE_OPERATION_OPTION_CODE
                | od::FAULT_REACTION_OPTION_CODE
                    if addr.sub == 0 =>
                {
                    let v = data.to_i32();
                    let ok = match addr.index {
                        od::QUICK_STOP_OPTION_CODE => matches!(v, 0..=3 | 5..=7),
                        od::FAULT_REACTION_OPTION_CODE => matches!(v, 0..=2),
                        _ => matches!(v, 0 | 1),
                    };
                    if ok {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    } else {
                        abort(AbortCode::VALUE_RANGE)
                    }
                }
                od::PRODUCER_HEARTBEAT_TIME => {
                    self.heartbeat_ms = data.to_u32() as u16;
                    self.next_hb = Instant::now();
                    SdoResponse::DownloadAck { addr }
                }
                _ if is_pdo => {
                    if self.nmt == NmtState::Operational {
                        abort(AbortCode(0x0800_0022))
                    } else {
                        self.od.insert(key, data);
                        SdoResponse::DownloadAck { addr }
                    }
                }
                _ => abort(AbortCode::NO_OBJECT),
            },
            SdoRequest::Abort { .. } => SdoResponse::DownloadAck { addr },
        }
    }

    fn on_can(&mut self, f: CanFrame) {
        match classify(f.id) {
            CobKind::Nmt => {
                let Ok((cmd, node)) = can::decode_nmt(&f) else { return };
                if node != 0 && node != self.node {
                    return;
                }
                self.report.nmt.push(format!("{cmd:?}"));
                match cmd {
                    NmtCommand::Start => {
                        self.nmt = NmtState::Operational;
                        self.note_config();
                    }
                    NmtCommand::Stop => self.nmt = NmtState::Stopped,
                    NmtCommand::PreOperational => self.nmt = NmtState::PreOperational,
                    NmtCommand::ResetNode | NmtCommand::ResetCommunication => self.boot(),
                }
                if cmd != NmtCommand::Start && self.cia == State::OperationEnabled {
                    // Leaving operational stops the PDOs: the drive disables.
                    self.cia = State::SwitchOnDisabled;
                    self.note_state();
                    self.set_enabled(false);
                }
            }
            CobKind::Sync if self.nmt == NmtState::Operational => self.on_sync(),
            CobKind::Heartbeat(n) if self.report.consumer.is_some_and(|(m, _)| m == n) => {
                self.report.master_heartbeats += 1;
                self.last_master_hb = Some(Instant::now());
            }
            CobKind::Rpdo(1, n) if n == self.node => {
                if self.nmt != NmtState::Operational {
                    return;
                }
                let torque_mapped = self.od.get(&(od::RPDO_MAP, 2)).map(|d| d.to_u32())
                    == Some(firmware_protocol::pdo::rpdo1_target(
                        firmware_protocol::DriveMode::CyclicSyncTorque,
                    ));
                let r = if torque_mapped {
                    DriveRpdo1Torque::decode(&f).ok().map(|(_, r)| Rpdo::Torque(r))
                } else {
                    DriveRpdo1::decode(&f).ok().map(|(_, r)| Rpdo::Velocity(r))
                };
                if r.is_some() {
                    self.rpdo = r;
                }
            }
            CobKind::SdoRx(n) if n == self.node => {
                if self.nmt == NmtState::Stopped {
                    return;
                }
                let resp = match SdoRequest::decode(&f) {
                    Ok((_, req)) => self.sdo(req),
                    Err(_) => SdoResponse::Abort {
                        addr: firmware_protocol::sdo::ObjectAddr::new(
                            u16::from_le_bytes([f.data[1], f.data[2]]),
                            f.data[3],
                        ),
                        code: AbortCode::BAD_COMMAND,
                    },
                };
                self.report.sdo.0 += 1;
                if matches!(resp, SdoResponse::Abort { .. }) {
                    self.report.sdo.1 += 1;
                }
                if let Ok(out) = resp.encode(self.node) {
                    self.send(&[out]);
                }
            }
            _ => {}
        }
    }

    /// What the daemon configured, as of NMT start.
    fn note_config(&mut self) {
        self.report.mode = self.mode().code();
        for (k, idx) in [od::RPDO_MAP, od::TPDO_MAP, od::TPDO_MAP + 1].into_iter().enumerate() {
            let n = self.od.get(&(idx, 0)).map_or(0, |d| d.to_u32() as u8);
            self.report.pdo_maps[k] = (1..=n)
                .map(|sub| self.od.get(&(idx, sub)).map_or(0, |d| d.to_u32()))
                .collect();
        }
    }

    fn inject(&mut self, t_us: u64) {
        let at = |s: Option<f64>| s.map(|s| (s * 1e6) as u64).is_some_and(|a| t_us >= a);
        let plan = self.emu.setup.faults;
        if !self.fault_done && at(plan.drive_fault_at_s) {
            self.fault_done = true;
            // 0x605E: power off at once (0), or a ramp in fault reaction
            // active first (1 slow-down, 2 quick stop); then fault.
            let reaction = self.option(od::FAULT_REACTION_OPTION_CODE);
            self.ramp = None;
            if self.cia == State::OperationEnabled && reaction != 0 {
                self.cia = State::FaultReactionActive;
                self.note_state();
                let decel = if reaction == 1 {
                    od::PROFILE_DECELERATION
                } else {
                    od::QUICK_STOP_DECELERATION
                };
                self.start_ramp(State::Fault, decel);
            } else {
                self.cia = State::Fault;
                self.note_state();
                self.set_enabled(false);
            }
            self.latched_fault = true;
            self.od.insert((od::ERROR_REGISTER, 0), SdoData::u8(0x03));
            self.od.insert((od::ERROR_CODE, 0), SdoData::u16(0x2310));
            let e = Emcy {
                node: self.node,
                error_code: 0x2310,
                error_register: 0x03,
                manufacturer: [0; 5],
            };
            if let Ok(f) = e.encode() {
                self.send(&[f]);
            }
            self.report
                .injected
                .push(format!("drive fault (EMCY 0x2310) at {:.3} s", t_us as f64 * 1e-6));
            tracing::warn!(t_s = t_us as f64 * 1e-6, "emulator: injected drive fault");
        }
        if !self.hb_stopped && at(plan.heartbeat_loss_at_s) {
            self.hb_stopped = true;
            self.report
                .injected
                .push(format!("heartbeat loss at {:.3} s", t_us as f64 * 1e-6));
            tracing::warn!(t_s = t_us as f64 * 1e-6, "emulator: heartbeats stopped");
        }
    }

    fn write_serial(&mut self, i: usize, msg: &Message, corrupt: bool) {
        if i == 1
            && let Some((sock, to)) = &self.emu.tracker_udp
        {
            let mut buf = [0u8; firmware_protocol::serial::MAX_WIRE_FRAME];
            if let Ok(n) = firmware_protocol::serial::encode_frame(self.tx_seq[i], msg, &mut buf) {
                self.tx_seq[i] = self.tx_seq[i].wrapping_add(1);
                let _ = sock.send_to(&buf[..n], to);
            }
            return;
        }
        let Some(pty) = self.emu.ptys[i].as_mut() else { return };
        let mut raw = [0u8; MAX_RAW_FRAME];
        let Ok(n) = encode_raw(self.tx_seq[i], msg, &mut raw) else {
            return;
        };
        self.tx_seq[i] = self.tx_seq[i].wrapping_add(1);
        if corrupt && n > 8 {
            raw[5] ^= 0x10; // one payload bit; the CRC no longer matches
        }
        let mut out = [0u8; MAX_RAW_FRAME + 8];
        let Ok(k) = cobs::try_encode(&raw[..n], &mut out[..MAX_RAW_FRAME + 7]) else {
            return;
        };
        out[k] = 0;
        if let Err(e) = pty.master.write_all(&out[..=k]) {
            // The host stopped reading (or went away): stop this stream
            // rather than stall the rig on a full pty.
            tracing::warn!(error = %e, link = i, "emulator: pty write failed; streaming stopped");
            self.streaming[i] = false;
        }
    }

    fn on_sync(&mut self) {
        let t0 = self.syncs * self.period_us;
        let rpdo = self.rpdo.take();
        if let Some(r) = rpdo {
            self.apply_cw(r.controlword());
        }
        if self.step_ramp(t0) {
            // The ramp commands the carriage.
        } else if let Some(r) = rpdo {
            // The mode of operation decides what the drive acts on: a
            // velocity target into its velocity loop, or a torque target
            // straight to the motor; a target the mode does not use is 0.
            let torque_mode = !self.mode().is_velocity();
            self.rig.set_torque_mode(torque_mode);
            let on = self.cia == State::OperationEnabled;
            let (v, t) = match r {
                Rpdo::Velocity(r) if on && !torque_mode => (self.scaling.velocity_mm_s(r.target_velocity), 0.0),
                Rpdo::Torque(r) if on && torque_mode => (0.0, self.scaling.torque_nm(r.target_torque)),
                _ => (0.0, 0.0),
            };
            self.rig.command(&ActuatorCommand {
                seq: self.syncs as u32,
                t_us: t0,
                velocity_mm_s: v,
                torque_nm: t,
            });
        }
        self.syncs += 1;
        let t = self.syncs * self.period_us;
        self.inject(t);
        let mut msgs = std::mem::take(&mut self.msgs);
        msgs.clear();
        self.rig.advance_to(t, &mut |m| msgs.push(m));
        let corrupt_from = self.emu.setup.faults.corrupt_daq_at_s.map(|s| (s * 1e6) as u64);
        let mut fb = None;
        for m in &msgs {
            let clocks = self.emu.setup.hardware.emulator;
            let (dc, tc) = (clocks.daq_clock, clocks.tracker_clock);
            // Each device stamps with its own clock: the stamp replaces the
            // rig time, which is kept for the jitter's send time.
            let restamp = |t_us: &mut u64, clock: &DeviceClockSection| {
                let t = *t_us;
                *t_us = clock.stamp(t);
                t
            };
            let (i, t_true, msg) = match *m {
                SimMessage::Quad(mut s) => (0, restamp(&mut s.t_us, &dc), Message::QuadLoad(s)),
                SimMessage::Pf(mut s) => (0, restamp(&mut s.t_us, &dc), Message::PfLoad(s)),
                SimMessage::Step(mut s) => (0, restamp(&mut s.t_us, &dc), Message::VivoStep(s)),
                SimMessage::Vivo(mut s) => (0, restamp(&mut s.t_us, &dc), Message::VivoState(s)),
                SimMessage::Tracker(mut f) => (1, restamp(&mut f.t_us, &tc), Message::Tracker(f)),
                SimMessage::Drive(d) => {
                    fb = Some(d);
                    continue;
                }
            };
            // A UDP tracker streams without a handshake.
            let udp_tracker = i == 1 && self.emu.tracker_udp.is_some();
            if !(self.streaming[i] || udp_tracker) {
                continue;
            }
            let mut corrupt = false;
            if i == 0 && self.corrupt_left > 0 && corrupt_from.is_some_and(|a| t >= a) {
                self.corrupt_phase += 1;
                if self.corrupt_phase % 10 == 1 {
                    corrupt = true;
                    self.corrupt_left -= 1;
                    self.report.daq_frames.1 += 1;
                }
            }
            let jitter = [dc.jitter_us, tc.jitter_us][i];
            if jitter == 0 && self.held[i].is_empty() {
                self.write_serial(i, &msg, corrupt);
            } else {
                // Sent `0..jitter` µs after it was taken, never before the
                // frame ahead of it (a serial link keeps the order).
                let delay = (splitmix(&mut self.jitter_rng) % (jitter + 1)).min(jitter);
                let after = self.held[i].back().map_or(0, |h| h.0);
                self.held[i].push_back(((t_true + delay).max(after), msg, corrupt));
            }
            if i == 0 {
                self.report.daq_frames.0 += 1;
            } else {
                self.report.tracker_frames += 1;
            }
        }
        self.msgs = msgs;
        // A held frame goes out at the SYNC nearest its send time: the
        // daemon sees frames once per tick, and rounding up instead would
        // cost every delayed frame a whole tick (then a bucket's least
        // delay is a tick unless a draw is exactly 0: the tracker's offset
        // came out a tick low, the DAQ's bucket minima jumped between 0 and
        // a tick and its drift 70 ppm off).
        let release_before = t + self.period_us / 2;
        for i in 0..2 {
            while self.held[i].front().is_some_and(|h| h.0 < release_before.max(t + 1)) {
                if let Some((_, msg, corrupt)) = self.held[i].pop_front() {
                    self.write_serial(i, &msg, corrupt);
                }
            }
        }
        let fb = fb.unwrap_or(self.rig.latest().drive);
        let t1 = DriveTpdo1 {
            statusword: self.statusword(),
            position_actual: self.scaling.position_units(fb.position_mm),
        };
        let t2 = DriveTpdo2 {
            velocity_actual: self.scaling.velocity_units(fb.velocity_mm_s),
            torque_actual: self.scaling.torque_permille(fb.torque_nm),
        };
        if let (Ok(a), Ok(b)) = (t1.encode(self.node), t2.encode(self.node)) {
            self.send(&[a, b]);
        }
        self.report.syncs = self.syncs;
        self.report.rig_time_s = t as f64 * 1e-6;
    }

    fn on_hello(&mut self, i: usize, msg: Message) {
        let kind = if i == 0 {
            DeviceKind::DaqBoard
        } else {
            DeviceKind::TrackerBridge
        };
        let reply = match msg {
            Message::Hello(h) => Message::HelloAck(HelloAck {
                protocol: ProtocolVersion {
                    major: PROTOCOL_MAJOR,
                    minor: PROTOCOL_MINOR,
                },
                kind,
                firmware: emu_version(),
                status: if h.protocol.major == PROTOCOL_MAJOR {
                    HandshakeStatus::Accepted
                } else {
                    HandshakeStatus::IncompatibleVersion
                },
            }),
            _ => return,
        };
        self.write_serial(i, &reply, false);
    }

    fn on_command(&mut self, i: usize, seq: u16, msg: Message) {
        let status = match msg {
            Message::StartStreaming => {
                self.streaming[i] = true;
                CommandStatus::Ok
            }
            Message::StopStreaming => {
                self.streaming[i] = false;
                CommandStatus::Ok
            }
            Message::SetSampleRate(r) => {
                let rate = if i == 0 {
                    self.rig.params().daq_rate_hz
                } else {
                    self.rig.params().tracker.rate_hz
                };
                if (r.rate_hz as f64 - rate).abs() < 1e-9 {
                    CommandStatus::Ok
                } else {
                    CommandStatus::BadArgument
                }
            }
            Message::Tare(t) => {
                if i == 0 && t.channels & firmware_protocol::serial::tare_channels::QUAD != 0 {
                    self.rig.tare_quad();
                }
                CommandStatus::Ok
            }
            _ => return,
        };
        let ack = Message::CommandAck(CommandAck {
            command_seq: seq,
            command_type: msg.type_id(),
            status,
        });
        self.write_serial(i, &ack, false);
    }

    /// The heartbeat producer: its own thread, on the wall clock, so that a
    /// busy rig does not delay it.
    fn spawn_heartbeat(&self) -> io::Result<std::thread::JoinHandle<()>> {
        let (hb, can, node) = (self.hb.clone(), self.can.clone(), self.node);
        std::thread::Builder::new().name("emu-heartbeat".into()).spawn(move || {
            let mut next = Instant::now();
            while !hb.done.load(Ordering::Relaxed) {
                let ms = hb.ms.load(Ordering::Relaxed);
                if ms == 0 {
                    std::thread::sleep(Duration::from_millis(5));
                    next = Instant::now();
                    continue;
                }
                let now = Instant::now();
                if now < next {
                    std::thread::sleep((next - now).min(Duration::from_millis(5)));
                    continue;
                }
                next += Duration::from_millis(ms);
                if next < now {
                    next = now + Duration::from_millis(ms);
                }
                if hb.stopped.load(Ordering::Relaxed) {
                    continue;
                }
                let state = NmtState::from_code(hb.nmt.load(Ordering::Relaxed)).unwrap_or(NmtState::PreOperational);
                if let Ok(f) = can::heartbeat(node, state) {
                    let _ = can.lock().unwrap_or_else(|p| p.into_inner()).write(&[f]);
                }
            }
        })
    }

    fn publish_heartbeat(&self) {
        self.hb.ms.store(self.heartbeat_ms as u64, Ordering::Relaxed);
        self.hb.nmt.store(self.nmt as u8, Ordering::Relaxed);
        self.hb.stopped.store(self.hb_stopped, Ordering::Relaxed);
    }

    fn run(mut self, stop: &AtomicBool) -> SessionReport {
        self.publish_heartbeat();
        let hb_thread = self.spawn_heartbeat().ok();
        while !stop.load(Ordering::Relaxed) {
            self.publish_heartbeat();
            // Only with every queued frame taken: after a stall of this
            // thread the heartbeats that did arrive are in the queue.
            if self.emu.events.is_empty() {
                self.check_guard(true);
            }
            match self.emu.events.recv_timeout(Duration::from_millis(20)) {
                Ok(Ev::Can(f)) => self.on_can(f),
                Ok(Ev::CanClosed(why)) => {
                    tracing::info!(reason = %why, "emulator: daemon disconnected");
                    self.bus_silent(stop);
                    break;
                }
                Ok(Ev::Serial(i, seq, msg)) => match msg {
                    Message::Hello(_) => self.on_hello(i, msg),
                    _ => self.on_command(i, seq, msg),
                },
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
                Err(_) => break,
            }
        }
        self.streaming = [false; 2];
        self.hb.done.store(true, Ordering::Relaxed);
        if let Some(t) = hb_thread {
            let _ = t.join();
        }
        self.can.lock().unwrap_or_else(|p| p.into_inner()).shutdown();
        self.report
    }
}

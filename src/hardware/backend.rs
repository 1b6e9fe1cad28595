//! The hardware backend: the rig's devices behind the `RigBackend` trait.
//!
//! [`HardwareBackend::connect`] does the whole bring-up before the loop
//! starts (CAN transport and its bit rate, the master's heartbeat and the
//! drive's consumer of it, NMT, mode and PDO mapping by SDO, CiA 402 to
//! *switched on*, serial handshakes). During the run every link has its
//! own I/O threads; [`RigBackend::sync`] only drains bounded queues, and
//! [`RigBackend::command`] only queues RPDO1 (the velocity or the torque
//! target of the configured mode) and the SYNC. Reactions (see
//! `docs/hardware.md`): a drive EMCY or a fault in the statusword, a lost
//! heartbeat, the drive leaving NMT operational, or a link going down each
//! surface as a `RigEvent::Fault` and end the run with one backend error
//! (the loop then disables the actuator); CRC and framing errors on the
//! serial links are counted, reported as link faults, and the run goes on.

use super::HardwareError;
use super::can::cannelloni::CannelloniTcp;
use super::can::socketcan::SocketCan;
use super::can::{CanBus, CanTransport, MasterHeartbeat};
use super::canopen::{BringUpStep, BusState, DriveSetup, Master, MasterTimeouts, Seen, run_controlword};
use super::config::{CanTransportKind, HardwareSection};
use super::serial::{LinkKind, SerialItem, SerialLink};
use super::{HEARTBEAT_LOST_CODE, STATUSWORD_FAULT_CODE, link_fault};
use crate::backend::link::{CanLinkStats, ClockStats, LinkClock, LinkStats, SerialLinkStats};
use crate::backend::{BackendError, BackendInfo, RigBackend, RigEvent};
use crate::rt::clock::monotonic_ns;
use crate::rt::clocksync::{ClockEstimator, ClockMaps};
use firmware_protocol::can::{self, NmtCommand, NmtState, error_register};
use firmware_protocol::cia402::{Command, State};
use firmware_protocol::pdo::{DriveScaling, DriveTpdo1};
use firmware_protocol::sdo::SdoData;
use firmware_protocol::{ActuatorCommand, DeviceFault, DriveMode, FaultSource, od};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, Default)]
struct Lat {
    max_ns: u64,
    sum_ns: u64,
    n: u64,
}

impl Lat {
    fn add(&mut self, ns: u64) {
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += ns;
        self.n += 1;
    }
    fn max_us(&self) -> u64 {
        self.max_ns / 1000
    }
    fn mean_us(&self) -> u64 {
        self.sum_ns.checked_div(self.n).unwrap_or(0) / 1000
    }
}

/// The physical rig (or the rig emulator) behind the backend trait.
pub struct HardwareBackend {
    bus: CanBus,
    bus_state: BusState,
    scaling: DriveScaling,
    mode: DriveMode,
    daq: Option<SerialLink>,
    tracker: Option<SerialLink>,
    period_us: u64,
    heartbeat_timeout_ns: u64,
    sync_catch_up: bool,
    syncs_sent: u64,
    want_enabled: bool,
    last_cw: u16,
    quick_stop: bool,
    /// The drive's heartbeat consumer of the master was set at bring-up
    /// (`hardware.guard`): a clean shutdown switches it off again.
    guarded: bool,
    /// SDO response timeout (`hardware.drive.sdo_timeout_ms`).
    sdo_timeout: Duration,
    pending_error: Option<BackendError>,
    failed: bool,
    fault_reported: bool,
    heartbeat_lost: bool,
    last_emcy_code: u16,
    pending_tpdo1: Option<DriveTpdo1>,
    daq_lat: Lat,
    tracker_lat: Lat,
    rtt: Lat,
    bringup: Vec<BringUpStep>,
    lockstep: Option<Lockstep>,
    last_quad_us: Option<u64>,
    last_tracker_us: Option<u64>,
    /// Device clock against loop clock, DAQ board and tracker bridge.
    clock_est: [ClockEstimator; 2],
    clock_bounds: super::config::ClockSection,
    clock_warned: [bool; 2],
    /// Clock steps already logged, per link.
    clock_steps_logged: [u64; 2],
    /// The clocks as of the last `sync` (link_stats takes `&self`).
    clocks_snapshot: ClockStats,
}

/// What a lockstep tick waits for (rig emulator only).
#[derive(Debug, Clone, Copy)]
struct Lockstep {
    timeout_ns: u64,
    /// DAQ sample period (µs), if the DAQ link is used.
    daq_period_us: Option<u64>,
    /// Tracker frame period (µs), if the tracker link is used.
    tracker_period_us: Option<u64>,
    /// How far the newest sample may lag and still be fresh (µs).
    slack_us: u64,
}

impl std::fmt::Debug for HardwareBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HardwareBackend")
            .field("bus", &self.bus)
            .finish_non_exhaustive()
    }
}

/// Open the configured CAN transport; for SocketCAN, first check (and where
/// allowed set) the interface's bit rate, noted as the first bring-up step.
pub fn open_transport(cfg: &HardwareSection) -> Result<(Box<dyn CanTransport>, Option<BringUpStep>), HardwareError> {
    let c = &cfg.can;
    match c.transport {
        CanTransportKind::Cannelloni => {
            let t = CannelloniTcp::connect(c.gateway, Duration::from_millis(c.connect_timeout_ms))
                .map_err(|e| HardwareError::Can(format!("cannelloni gateway {}: {e}", c.gateway)))?;
            Ok((Box::new(t), None))
        }
        CanTransportKind::Socketcan => {
            let step = super::can::bitrate::ensure(&c.interface, c.bitrate, c.set_bitrate)?;
            let t = SocketCan::open(&c.interface).map_err(|e| {
                if super::can::socketcan::is_unavailable(&e) {
                    HardwareError::Can(format!(
                        "SocketCAN interface {}: {e} (no AF_CAN in this kernel, or no such interface)",
                        c.interface
                    ))
                } else {
                    HardwareError::Can(format!("SocketCAN interface {}: {e}", c.interface))
                }
            })?;
            Ok((Box::new(t), Some(step)))
        }
    }
}

impl HardwareBackend {
    /// Bring the rig up: CAN, drive (to *switched on*), serial links.
    pub fn connect(cfg: &HardwareSection, period_us: u32) -> Result<Self, HardwareError> {
        let (transport, bitrate_step) = open_transport(cfg)?;
        tracing::info!(link = %transport.describe(), bitrate = cfg.can.bitrate, "CAN transport open");
        let g = &cfg.guard;
        let heartbeat = g.enabled.then(|| MasterHeartbeat {
            node: g.master_node,
            period: Duration::from_millis(g.heartbeat_ms as u64),
            loop_hold: Duration::from_millis(g.drive_timeout_ms as u64),
        });
        let bus = CanBus::start_with_heartbeat(transport, cfg.can.queue_capacity, heartbeat)
            .map_err(|e| HardwareError::Can(e.to_string()))?;
        let d = &cfg.drive;
        let mut master = Master::new(
            &bus,
            d.node,
            MasterTimeouts {
                sdo: Duration::from_millis(d.sdo_timeout_ms),
                step: Duration::from_millis(d.step_timeout_ms),
            },
        );
        master.bring_up(&DriveSetup {
            mode: d.mode,
            heartbeat_ms: d.heartbeat_ms,
            reset: d.reset_on_start,
            guard: g.enabled.then_some((g.master_node, g.drive_timeout_ms)),
            period_us,
            stop: Some(d.stop.codes(&d.scaling)),
        })?;
        let bus_state = master.state;
        let mut bringup: Vec<BringUpStep> = bitrate_step.into_iter().collect();
        bringup.append(&mut master.log);
        let daq = if cfg.daq.enabled {
            Some(SerialLink::open(LinkKind::Daq, &cfg.daq, cfg.calibration)?)
        } else {
            None
        };
        let tracker = if cfg.tracker.enabled {
            Some(match cfg.tracker.udp {
                Some(bind) => SerialLink::open_udp(LinkKind::Tracker, bind, &cfg.tracker, cfg.calibration)?,
                None => SerialLink::open(LinkKind::Tracker, &cfg.tracker, cfg.calibration)?,
            })
        } else {
            None
        };
        Ok(HardwareBackend {
            bus,
            bus_state,
            scaling: d.scaling.into(),
            mode: d.mode,
            daq,
            tracker,
            period_us: period_us.max(1) as u64,
            // On the lockstep clock (emulator) host load, not the drive, sets
            // the pace: the heartbeat timeout is at least the lockstep bound.
            heartbeat_timeout_ns: if cfg.lockstep {
                d.heartbeat_timeout_ms.max(cfg.lockstep_timeout_ms) * 1_000_000
            } else {
                d.heartbeat_timeout_ms * 1_000_000
            },
            sync_catch_up: d.sync_catch_up,
            syncs_sent: 0,
            want_enabled: false,
            last_cw: Command::SwitchOn.controlword(),
            quick_stop: false,
            guarded: g.enabled,
            sdo_timeout: Duration::from_millis(d.sdo_timeout_ms),
            pending_error: None,
            failed: false,
            fault_reported: false,
            heartbeat_lost: false,
            last_emcy_code: 0,
            pending_tpdo1: None,
            daq_lat: Lat::default(),
            tracker_lat: Lat::default(),
            rtt: Lat::default(),
            bringup,
            lockstep: cfg.lockstep.then(|| {
                let period = |l: &super::config::SerialSection| {
                    (l.enabled && l.sample_rate_hz > 0).then(|| (1_000_000 / l.sample_rate_hz as u64).max(1))
                };
                Lockstep {
                    timeout_ns: cfg.lockstep_timeout_ms * 1_000_000,
                    slack_us: cfg.lockstep_slack_us,
                    daq_period_us: period(&cfg.daq),
                    tracker_period_us: period(&cfg.tracker),
                }
            }),
            last_quad_us: None,
            last_tracker_us: None,
            clock_est: [0, 1].map(|_| ClockEstimator::new(cfg.clocks.sync_config())),
            clock_bounds: cfg.clocks,
            clock_warned: [false; 2],
            clock_steps_logged: [0; 2],
            clocks_snapshot: ClockStats::default(),
        })
    }

    /// What the bring-up did, in order.
    pub fn bringup_log(&self) -> &[BringUpStep] {
        &self.bringup
    }

    fn fail(&mut self, e: BackendError) {
        if !self.failed {
            self.failed = true;
            self.pending_error = Some(e);
        }
    }

    /// Take what a serial link queued: each stamped sample feeds the
    /// link's clock estimator (arrival in loop time: the tick's own time on
    /// the lockstep clock, else the tick's time less how long ago the I/O
    /// thread received it), and `last` becomes the newest aligned time.
    #[allow(clippy::too_many_arguments)]
    fn drain_serial(
        link: &Option<SerialLink>,
        lat: &mut Lat,
        last: &mut Option<u64>,
        est: &mut ClockEstimator,
        lockstep: bool,
        t_us: u64,
        now: u64,
        sink: &mut dyn FnMut(RigEvent),
    ) {
        let Some(l) = link else { return };
        while let Ok(SerialItem { mut event, at_ns }) = l.rx.try_recv() {
            let age_ns = now.saturating_sub(at_ns);
            lat.add(age_ns);
            // The newest rig time the link has reached (any sample: one
            // lost frame must not stall a lockstep tick).
            let t = match &event {
                RigEvent::Quad(q) => Some(q.t_us),
                RigEvent::Pf(p) => Some(p.t_us),
                RigEvent::Step(s) => Some(s.t_us),
                RigEvent::Vivo(v) => Some(v.t_us),
                RigEvent::Tracker(f) => Some(f.t_us),
                _ => None,
            };
            if let Some(t) = t {
                let arrival = if lockstep {
                    t_us as i64
                } else {
                    t_us as i64 - (age_ns / 1000) as i64
                };
                est.observe(t, arrival);
                let aligned = est.map().to_loop_us(t);
                *last = Some(last.map_or(aligned, |l| l.max(aligned)));
            }
            if let RigEvent::Fault(f) = &mut event
                && f.t_us == 0
            {
                f.t_us = t_us;
            }
            sink(event);
        }
    }

    /// The clocks' estimates, each flagged when beyond its bounds (logged
    /// once per link).
    fn clock_stats(&mut self) -> ClockStats {
        let b = self.clock_bounds;
        let mut out = [LinkClock::default(); 2];
        for (i, o) in out.iter_mut().enumerate() {
            let e = self.clock_est[i].estimate();
            // Drift needs a window to mean anything: half the configured one.
            let half = (b.buckets as u64 / 2).max(2) * b.bucket_ms * 1000;
            let spans = e.samples > 0 && self.clock_est[i].window_us() >= half;
            let out_of_bounds = spans && (e.drift_ppm.abs() > b.max_drift_ppm || e.jitter_us > b.max_jitter_us);
            if out_of_bounds && !self.clock_warned[i] {
                self.clock_warned[i] = true;
                tracing::warn!(
                    link = ["daq", "tracker"][i],
                    offset_us = e.offset_us,
                    drift_ppm = e.drift_ppm,
                    jitter_us = e.jitter_us,
                    max_drift_ppm = b.max_drift_ppm,
                    max_jitter_us = b.max_jitter_us,
                    "device clock beyond hardware.clocks bounds"
                );
            }
            if e.steps > self.clock_steps_logged[i] {
                self.clock_steps_logged[i] = e.steps;
                tracing::warn!(
                    link = ["daq", "tracker"][i],
                    steps = e.steps,
                    offset_us = e.offset_us,
                    "device clock stepped against the loop's; its fit restarted"
                );
            }
            *o = LinkClock {
                estimate: e,
                out_of_bounds,
            };
        }
        ClockStats {
            daq: out[0],
            tracker: out[1],
        }
    }
}

impl RigBackend for HardwareBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            name: "hardware",
            lockstep: self.lockstep.is_some(),
        }
    }

    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        let Some(ls) = self.lockstep else {
            return self.sync_once(t_us, sink);
        };
        // Lockstep (emulator only): wait for the answer to the last SYNC,
        // also after a failure (shorter), so that the recording shows the
        // drive's answer to it.
        let start = monotonic_ns();
        let mut result = Ok(());
        loop {
            if let Err(e) = self.sync_once(t_us, sink) {
                result = Err(e);
            }
            if self.syncs_sent == 0 {
                return result;
            }
            let fresh = |last: Option<u64>, period: Option<u64>| match period {
                None => true,
                Some(p) => last.is_some_and(|l| l + p + ls.slack_us > t_us),
            };
            let b = &self.bus_state;
            if b.tpdo1_count.min(b.tpdo2_count) >= self.syncs_sent
                && self.pending_tpdo1.is_none()
                && fresh(self.last_quad_us, ls.daq_period_us)
                && fresh(self.last_tracker_us, ls.tracker_period_us)
            {
                return result;
            }
            let waited = monotonic_ns().saturating_sub(start);
            if self.failed && waited > 200_000_000 {
                return result;
            }
            if waited > ls.timeout_ns {
                self.failed = true;
                return Err(BackendError::Link {
                    device: "emulator",
                    reason: format!(
                        "lockstep: no answer to SYNC {} within {} ms",
                        self.syncs_sent,
                        ls.timeout_ns / 1_000_000
                    ),
                });
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }

    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        self.command_inner(cmd)
    }

    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        if enabled {
            self.quick_stop = false;
        }
        self.want_enabled = enabled;
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), BackendError> {
        self.want_enabled = false;
        self.quick_stop = true;
        Ok(())
    }

    fn tare_quad(&mut self) -> Result<(), BackendError> {
        let daq = self.daq.as_mut().ok_or(BackendError::Unsupported {
            backend: "hardware",
            what: "taring the quadriceps cell without a DAQ link",
        })?;
        daq.send_command(&firmware_protocol::serial::Message::Tare(
            firmware_protocol::serial::Tare {
                channels: firmware_protocol::serial::tare_channels::QUAD,
            },
        ))
        .map_err(|e| BackendError::Link {
            device: "daq",
            reason: e.to_string(),
        })
    }

    fn startup_log(&self) -> Option<String> {
        let mut s = String::new();
        for step in &self.bringup {
            s.push_str(&step.what);
            s.push('\n');
        }
        Some(s)
    }

    fn bringup(&self) -> &[BringUpStep] {
        &self.bringup
    }

    fn link_stats(&self) -> Option<LinkStats> {
        self.link_stats_inner()
    }

    fn clock_maps(&self) -> ClockMaps {
        ClockMaps {
            daq: self.clock_est[0].map(),
            tracker: self.clock_est[1].map(),
        }
    }

    fn shutdown(&mut self) -> Result<(), BackendError> {
        self.shutdown_inner()
    }
}

impl HardwareBackend {
    fn sync_once(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        let now = monotonic_ns();
        let lockstep = self.lockstep.is_some();
        let [daq_est, tracker_est] = &mut self.clock_est;
        Self::drain_serial(
            &self.daq,
            &mut self.daq_lat,
            &mut self.last_quad_us,
            daq_est,
            lockstep,
            t_us,
            now,
            sink,
        );
        Self::drain_serial(
            &self.tracker,
            &mut self.tracker_lat,
            &mut self.last_tracker_us,
            tracker_est,
            lockstep,
            t_us,
            now,
            sink,
        );
        let last_sync_ns = self.bus.counters.last_sync_ns.load(Ordering::Relaxed);
        while let Some(rx) = self.bus.try_recv() {
            match self.bus_state.observe(&rx) {
                Seen::Tpdo1(p) => {
                    if last_sync_ns != 0 {
                        self.rtt.add(rx.at_ns.saturating_sub(last_sync_ns));
                    }
                    self.pending_tpdo1 = Some(p);
                }
                Seen::Tpdo2(p2) => {
                    if let Some(p1) = self.pending_tpdo1.take() {
                        sink(RigEvent::Drive(self.scaling.feedback(t_us, &p1, &p2)));
                        if State::from_statusword(p1.statusword).is_some_and(|s| s.is_fault()) && !self.fault_reported {
                            self.fault_reported = true;
                            if self.last_emcy_code == 0 {
                                sink(RigEvent::Fault(DeviceFault {
                                    t_us,
                                    source: FaultSource::Drive,
                                    code: STATUSWORD_FAULT_CODE,
                                    register: error_register::GENERIC,
                                }));
                            }
                            self.fail(BackendError::Link {
                                device: "drive",
                                reason: format!("drive in fault (statusword 0x{:04X})", p1.statusword),
                            });
                        }
                    }
                }
                Seen::Emcy(e) => {
                    sink(RigEvent::Fault(e.to_fault(FaultSource::Drive, t_us)));
                    if !e.is_reset() {
                        self.last_emcy_code = e.error_code;
                        self.fault_reported = true;
                        self.fail(BackendError::Link {
                            device: "drive",
                            reason: format!("EMCY 0x{:04X} ({})", e.error_code, e.class()),
                        });
                    }
                }
                Seen::Heartbeat(s) => {
                    if s != NmtState::Operational {
                        self.fail(BackendError::Link {
                            device: "drive",
                            reason: format!("drive left NMT operational (heartbeat: {})", s.name()),
                        });
                    }
                }
                Seen::Sdo(_) | Seen::Other => {}
            }
        }
        let hb_age = now.saturating_sub(self.bus_state.last_heartbeat_ns);
        if !self.heartbeat_lost && hb_age > self.heartbeat_timeout_ns {
            self.heartbeat_lost = true;
            self.quick_stop = true;
            sink(RigEvent::Fault(DeviceFault {
                t_us,
                source: FaultSource::Drive,
                code: HEARTBEAT_LOST_CODE,
                register: error_register::COMMUNICATION,
            }));
            self.fail(BackendError::Link {
                device: "drive",
                reason: format!(
                    "heartbeat lost: none for {} ms (timeout {} ms)",
                    hb_age / 1_000_000,
                    self.heartbeat_timeout_ns / 1_000_000
                ),
            });
        }
        if !self.failed {
            if let Some(reason) = self.bus.failure() {
                sink(RigEvent::Fault(DeviceFault {
                    t_us,
                    source: FaultSource::Link,
                    code: link_fault::CAN | link_fault::DOWN,
                    register: error_register::COMMUNICATION,
                }));
                self.fail(BackendError::Link { device: "CAN", reason });
            }
            for l in [&self.daq, &self.tracker].into_iter().flatten() {
                if l.is_down() && !self.failed {
                    let base = match l.kind() {
                        LinkKind::Daq => link_fault::DAQ,
                        LinkKind::Tracker => link_fault::TRACKER,
                    };
                    sink(RigEvent::Fault(DeviceFault {
                        t_us,
                        source: FaultSource::Link,
                        code: base | link_fault::DOWN,
                        register: error_register::COMMUNICATION,
                    }));
                    self.failed = true;
                    self.pending_error = Some(BackendError::Link {
                        device: l.kind().name(),
                        reason: "serial link closed".into(),
                    });
                }
            }
        }
        self.clocks_snapshot = self.clock_stats();
        match self.pending_error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn command_inner(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        let state = self.bus_state.cia402();
        let cw = self.next_controlword(state);
        self.last_cw = cw;
        let moving = self.want_enabled && state == Some(State::OperationEnabled);
        let mut c = *cmd;
        if !moving {
            c.velocity_mm_s = 0.0;
            c.torque_nm = 0.0;
        }
        let node = self.bus_state.node;
        if let Ok(f) = self.scaling.rpdo1_frame(self.mode, node, &c, cw) {
            self.bus.send(f);
        }
        let tick = cmd.t_us / self.period_us;
        let due = tick + 1;
        let n = if self.sync_catch_up {
            due.saturating_sub(self.syncs_sent).clamp(1, 10)
        } else {
            1
        };
        for _ in 0..n {
            self.bus.send(can::sync(None));
        }
        self.syncs_sent += n;
        Ok(())
    }

    fn link_stats_inner(&self) -> Option<LinkStats> {
        let c = &self.bus.counters;
        let serial = |l: &Option<SerialLink>, lat: &Lat| match l {
            Some(l) => SerialLinkStats {
                latency_max_us: lat.max_us(),
                latency_mean_us: lat.mean_us(),
                ..l.counters.snapshot()
            },
            None => SerialLinkStats::default(),
        };
        let b = &self.bus_state;
        Some(LinkStats {
            can: CanLinkStats {
                frames_rx: c.rx.load(Ordering::Relaxed),
                frames_tx: c.tx.load(Ordering::Relaxed),
                queue_dropped: c.dropped.load(Ordering::Relaxed),
                rx_errors: b.rx_errors,
                syncs: self.syncs_sent,
                tpdo1: b.tpdo1_count,
                tpdo2: b.tpdo2_count,
                heartbeats: b.heartbeats,
                master_heartbeats: c.heartbeats_tx.load(Ordering::Relaxed),
                master_heartbeats_withheld: c.heartbeats_withheld.load(Ordering::Relaxed),
                heartbeat_age_ms: monotonic_ns().saturating_sub(b.last_heartbeat_ns) / 1_000_000,
                heartbeat_lost: self.heartbeat_lost,
                emcy: b.emcy_count,
                last_emcy_code: self.last_emcy_code,
                statusword: b.tpdo1.map_or(0, |p| p.statusword),
                sync_rtt_max_us: self.rtt.max_us(),
                sync_rtt_mean_us: self.rtt.mean_us(),
            },
            daq: serial(&self.daq, &self.daq_lat),
            tracker: serial(&self.tracker, &self.tracker_lat),
            clocks: self.clocks_snapshot,
        })
    }

    /// The controlword for the drive in `state`: the run's (enable or
    /// shut down), or, after a quick stop, quick stop (0x0002) until the
    /// drive has finished its quick-stop ramp and left *quick stop active*
    /// by itself (0x605A), then disable voltage (0x0000), so that the ramp
    /// is never cut short and the drive stays in *switch on disabled*.
    fn next_controlword(&self, state: Option<State>) -> u16 {
        if self.quick_stop {
            match state {
                Some(State::OperationEnabled | State::QuickStopActive) => Command::QuickStop.controlword(),
                _ => Command::DisableVoltage.controlword(),
            }
        } else {
            run_controlword(state, self.want_enabled, self.last_cw)
        }
    }

    fn shutdown_inner(&mut self) -> Result<(), BackendError> {
        // Disable the drive and wait (bounded) for the statusword to say so.
        self.want_enabled = false;
        let node = self.bus_state.node;
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(500) {
            let cw = self.next_controlword(self.bus_state.cia402());
            self.last_cw = cw;
            let cmd = ActuatorCommand::default();
            if let Ok(f) = self.scaling.rpdo1_frame(self.mode, node, &cmd, cw) {
                self.bus.send(f);
            }
            self.bus.send(can::sync(None));
            self.syncs_sent += 1;
            std::thread::sleep(Duration::from_millis(self.period_us.div_ceil(1000).max(1)));
            while let Some(rx) = self.bus.try_recv() {
                self.bus_state.observe(&rx);
            }
            let enabled = self
                .bus_state
                .cia402()
                .is_some_and(|s| matches!(s, State::OperationEnabled | State::QuickStopActive));
            if !enabled || self.bus.failure().is_some() {
                break;
            }
        }
        // Account for every SYNC: wait (bounded) for the last TPDOs.
        let t1 = Instant::now();
        while self.bus_state.tpdo1_count.min(self.bus_state.tpdo2_count) < self.syncs_sent
            && self.bus.failure().is_none()
            && t1.elapsed() < Duration::from_millis(500)
        {
            if let Some(rx) = self.bus.recv_timeout(Duration::from_millis(5)) {
                self.bus_state.observe(&rx);
            }
        }
        tracing::info!(
            statusword = format!("0x{:04X}", self.bus_state.tpdo1.map_or(0, |p| p.statusword)),
            "drive disabled; NMT pre-operational"
        );
        // A clean end: the drive is disabled and the master's heartbeat is
        // about to stop, which the drive's consumer would take for a dead
        // daemon (EMCY 0x8130, fault, a fault reset at the next bring-up).
        // Switch the consumer off first (0x1016:01 = 0); a drive that does
        // not answer keeps guarding, which is the safe side.
        if self.guarded && self.bus.failure().is_none() {
            let mut m = Master::new(
                &self.bus,
                node,
                MasterTimeouts {
                    sdo: self.sdo_timeout,
                    step: self.sdo_timeout,
                },
            );
            match m.sdo_write(od::CONSUMER_HEARTBEAT_TIME, 1, SdoData::u32(0)) {
                Ok(()) => tracing::info!("drive heartbeat consumer switched off (0x1016:01 = 0)"),
                Err(e) => tracing::warn!(error = %e, "could not switch off the drive's heartbeat consumer"),
            }
        }
        if let Ok(f) = can::nmt(NmtCommand::PreOperational, node) {
            self.bus.send(f);
        }
        if let Some(l) = self.daq.as_mut() {
            l.close();
        }
        if let Some(l) = self.tracker.as_mut() {
            l.close();
        }
        self.bus.close();
        Ok(())
    }
}

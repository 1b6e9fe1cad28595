//! The CANopen master for the quadriceps drive: NMT, SDO expedited
//! read/write (aborts as readable errors), the drive's heartbeat consumer
//! of the master (0x1016), the mode of operation and its PDO mapping by SDO
//! with the mode read back, the CiA 402 bring-up driven from the statusword
//! (blocking, before the loop starts; every step a [`BringUpStep`]),
//! and [`BusState`], the per-frame bookkeeping (heartbeat consumer, EMCY,
//! TPDOs) the loop runs without blocking.

use super::HardwareError;
use super::can::{CanBus, RxFrame};
pub use crate::backend::bringup::{BringUpAction, BringUpStep};
use firmware_protocol::can::{self, CanFrame, CobKind, Emcy, NmtCommand, NmtState, classify};
use firmware_protocol::cia402::{self, BringUp, State};
use firmware_protocol::pdo::{DriveTpdo1, DriveTpdo2, drive_pdo_config};
use firmware_protocol::sdo::{ObjectAddr, SdoData, SdoRequest, SdoResponse};
use firmware_protocol::{DriveMode, od, setup};
use std::time::{Duration, Instant};

/// What the master knows of the drive from the frames it received.
#[derive(Debug, Clone, Copy, Default)]
pub struct BusState {
    /// Drive node id.
    pub node: u8,
    /// Last heartbeat reception (ns, monotonic); 0 = none yet.
    pub last_heartbeat_ns: u64,
    /// NMT state from the last heartbeat.
    pub nmt: Option<NmtState>,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// Last TPDO1.
    pub tpdo1: Option<DriveTpdo1>,
    /// Last TPDO2.
    pub tpdo2: Option<DriveTpdo2>,
    /// TPDO1 received.
    pub tpdo1_count: u64,
    /// TPDO2 received.
    pub tpdo2_count: u64,
    /// EMCYs received.
    pub emcy_count: u64,
    /// Frames that were not expected or did not decode.
    pub rx_errors: u64,
}

/// What one received frame was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seen {
    /// Drive TPDO1 (statusword, position).
    Tpdo1(DriveTpdo1),
    /// Drive TPDO2 (velocity, torque).
    Tpdo2(DriveTpdo2),
    /// Drive EMCY.
    Emcy(Emcy),
    /// Drive heartbeat.
    Heartbeat(NmtState),
    /// An SDO response from the drive.
    Sdo(SdoResponse),
    /// Anything else.
    Other,
}

impl BusState {
    /// Bookkeeping for a drive at `node`.
    pub fn new(node: u8) -> Self {
        BusState {
            node,
            ..Default::default()
        }
    }

    /// Take one received frame.
    pub fn observe(&mut self, rx: &RxFrame) -> Seen {
        let f = &rx.frame;
        let seen = match classify(f.id) {
            CobKind::Tpdo(1, n) if n == self.node => DriveTpdo1::decode(f).ok().map(|(_, p)| {
                self.tpdo1 = Some(p);
                self.tpdo1_count += 1;
                Seen::Tpdo1(p)
            }),
            CobKind::Tpdo(2, n) if n == self.node => DriveTpdo2::decode(f).ok().map(|(_, p)| {
                self.tpdo2 = Some(p);
                self.tpdo2_count += 1;
                Seen::Tpdo2(p)
            }),
            CobKind::Emcy(n) if n == self.node => Emcy::decode(f).ok().map(|e| {
                self.emcy_count += 1;
                Seen::Emcy(e)
            }),
            CobKind::Heartbeat(n) if n == self.node => can::decode_heartbeat(f).ok().map(|(_, s)| {
                self.last_heartbeat_ns = rx.at_ns;
                self.nmt = Some(s);
                self.heartbeats += 1;
                Seen::Heartbeat(s)
            }),
            CobKind::SdoTx(n) if n == self.node => SdoResponse::decode(f).ok().map(|(_, r)| Seen::Sdo(r)),
            _ => Some(Seen::Other),
        };
        match seen {
            Some(s) => s,
            None => {
                self.rx_errors += 1;
                Seen::Other
            }
        }
    }

    /// The drive's CiA 402 state from the last TPDO1.
    pub fn cia402(&self) -> Option<State> {
        self.tpdo1.and_then(|p| State::from_statusword(p.statusword))
    }
}

/// Timeouts of the master.
#[derive(Debug, Clone, Copy)]
pub struct MasterTimeouts {
    /// SDO response.
    pub sdo: Duration,
    /// NMT confirmations and each CiA 402 step.
    pub step: Duration,
}

/// The blocking master used before the loop starts.
pub struct Master<'a> {
    bus: &'a CanBus,
    /// Bookkeeping, carried over into the run.
    pub state: BusState,
    t: MasterTimeouts,
    /// What the bring-up did, in order.
    pub log: Vec<BringUpStep>,
    /// EMCYs seen during bring-up.
    pub emcys: Vec<Emcy>,
}

impl<'a> Master<'a> {
    /// A master for the drive at `node` on `bus`.
    pub fn new(bus: &'a CanBus, node: u8, t: MasterTimeouts) -> Self {
        Master {
            bus,
            state: BusState::new(node),
            t,
            log: Vec::new(),
            emcys: Vec::new(),
        }
    }

    fn node(&self) -> u8 {
        self.state.node
    }

    fn note(&mut self, action: BringUpAction, index: u16, sub: u8, value: i64, what: String) {
        tracing::info!(node = self.node(), "canopen: {what}");
        self.log.push(BringUpStep {
            action,
            index,
            sub,
            value,
            what,
        });
    }

    fn send(&self, f: CanFrame) -> Result<(), HardwareError> {
        if let Some(e) = self.bus.failure() {
            return Err(HardwareError::Can(e));
        }
        if self.bus.send(f) {
            Ok(())
        } else {
            Err(HardwareError::Can("send queue full".into()))
        }
    }

    /// Wait until `pred` accepts a received frame, or time out.
    fn wait_for<T>(
        &mut self,
        timeout: Duration,
        what: &str,
        mut pred: impl FnMut(&Seen) -> Option<T>,
    ) -> Result<T, HardwareError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(HardwareError::Timeout {
                    node: self.node(),
                    what: what.to_string(),
                    ms: timeout.as_millis() as u64,
                });
            }
            if let Some(e) = self.bus.failure() {
                return Err(HardwareError::Can(e));
            }
            let Some(rx) = self.bus.recv_timeout(left.min(Duration::from_millis(50))) else {
                continue;
            };
            let seen = self.state.observe(&rx);
            if let Seen::Emcy(e) = seen {
                tracing::warn!(
                    node = e.node,
                    code = format!("0x{:04X}", e.error_code),
                    class = e.class(),
                    "EMCY during bring-up"
                );
                self.emcys.push(e);
            }
            if let Some(v) = pred(&seen) {
                return Ok(v);
            }
        }
    }

    /// NMT command to the drive.
    pub fn nmt(&mut self, cmd: NmtCommand) -> Result<(), HardwareError> {
        let f = can::nmt(cmd, self.node()).map_err(|e| HardwareError::Can(e.to_string()))?;
        self.note(BringUpAction::Nmt, 0, 0, cmd as u8 as i64, format!("NMT {cmd:?}"));
        self.send(f)
    }

    /// Wait for a heartbeat in one of `states`.
    pub fn wait_nmt(&mut self, states: &[NmtState]) -> Result<NmtState, HardwareError> {
        let what = format!("a heartbeat in {states:?}");
        let s = self.wait_for(self.t.step, &what, |s| match s {
            Seen::Heartbeat(st) if states.contains(st) => Some(*st),
            _ => None,
        })?;
        self.note(
            BringUpAction::Heartbeat,
            0,
            0,
            s as u8 as i64,
            format!("heartbeat: {}", s.name()),
        );
        Ok(s)
    }

    fn sdo(&mut self, req: SdoRequest) -> Result<SdoData, HardwareError> {
        let f = req.encode(self.node()).map_err(|e| HardwareError::Can(e.to_string()))?;
        let addr = req.addr();
        self.send(f)?;
        let what = format!("SDO response for {addr}");
        let node = self.node();
        let resp = self.wait_for(self.t.sdo, &what, |s| match s {
            Seen::Sdo(r) if r.addr() == addr => Some(*r),
            _ => None,
        })?;
        match resp {
            SdoResponse::Abort { code, .. } => Err(HardwareError::SdoAbort { node, addr, code }),
            SdoResponse::Upload { data, .. } => Ok(data),
            SdoResponse::DownloadAck { .. } => Ok(SdoData::u8(0)),
        }
    }

    /// SDO expedited write.
    pub fn sdo_write(&mut self, index: u16, sub: u8, data: SdoData) -> Result<(), HardwareError> {
        self.sdo(SdoRequest::write(index, sub, data)).map(|_| ())
    }

    /// SDO expedited read.
    pub fn sdo_read(&mut self, index: u16, sub: u8) -> Result<SdoData, HardwareError> {
        self.sdo(SdoRequest::read(index, sub))
    }

    /// The drive's statusword and state by SDO.
    pub fn read_state(&mut self) -> Result<(u16, Option<State>), HardwareError> {
        let sw = self.sdo_read(od::STATUSWORD, 0)?.to_u32() as u16;
        Ok((sw, State::from_statusword(sw)))
    }

    /// The whole start-up: (reset and boot-up,) pre-operational, heartbeat
    /// producer time, the drive's heartbeat consumer of the master (0x1016,
    /// when `s.guard` is set), PDO mapping and mode, mode read back, NMT
    /// start, then CiA 402 fault reset → shutdown → switch on by SDO. Enable
    /// operation is left to the loop (RPDO1, when it enables the actuator).
    pub fn bring_up(&mut self, s: &DriveSetup) -> Result<(), HardwareError> {
        let mode = s.mode;
        if s.reset {
            self.nmt(NmtCommand::ResetNode)?;
            self.wait_nmt(&[NmtState::BootUp])?;
        } else {
            self.nmt(NmtCommand::PreOperational)?;
        }
        self.write_step(
            BringUpAction::SdoWrite,
            SdoRequest::write(od::PRODUCER_HEARTBEAT_TIME, 0, SdoData::u16(s.heartbeat_ms)),
            format!("producer heartbeat = {} ms", s.heartbeat_ms),
        )?;
        self.wait_nmt(&[NmtState::PreOperational])?;
        if let Some((master, ms)) = s.guard {
            let v = (master as u32) << 16 | ms as u32;
            self.write_step(
                BringUpAction::SdoWrite,
                SdoRequest::write(od::CONSUMER_HEARTBEAT_TIME, 1, SdoData::u32(v)),
                format!("heartbeat consumer of master node {master}, {ms} ms"),
            )?;
        }
        self.write_cycle_and_stop(s)?;
        let cfg = drive_pdo_config(self.node(), mode).map_err(|e| HardwareError::Can(e.to_string()))?;
        for req in cfg {
            let (action, what) = if req.addr().index == od::MODES_OF_OPERATION {
                (
                    BringUpAction::SdoWrite,
                    format!("mode of operation {mode:?} ({})", mode.code()),
                )
            } else {
                (BringUpAction::PdoMapping, "PDO mapping".to_string())
            };
            self.write_step(action, req, what)?;
        }
        self.note(
            BringUpAction::PdoMapping,
            0,
            0,
            cfg.len() as i64,
            format!("PDO mapping and mode {mode:?} written ({} SDO writes)", cfg.len()),
        );
        let shown = self.sdo_read(od::MODES_OF_OPERATION_DISPLAY, 0)?.to_i32();
        self.note(
            BringUpAction::ModeReadback,
            od::MODES_OF_OPERATION_DISPLAY,
            0,
            shown as i64,
            format!("SDO 0x6061:00 mode of operation display = {shown}"),
        );
        if shown != mode.code() as i32 {
            return Err(HardwareError::Drive(format!(
                "drive shows mode of operation {shown} after {} ({mode:?}) was written",
                mode.code()
            )));
        }
        self.nmt(NmtCommand::Start)?;
        self.wait_nmt(&[NmtState::Operational])?;
        // CiA 402 by SDO, driven from the statusword.
        let mut last_cw = 0u16;
        let deadline_per_step = self.t.step;
        let mut step_started = Instant::now();
        let mut last_state = None;
        loop {
            let (sw, state) = self.read_state()?;
            let Some(state) = state else {
                return Err(HardwareError::Drive(format!(
                    "statusword 0x{sw:04X} is no CiA 402 state"
                )));
            };
            if last_state != Some(state) {
                self.note(
                    BringUpAction::Cia402State,
                    od::STATUSWORD,
                    0,
                    sw as i64,
                    format!("cia402: {state} (statusword 0x{sw:04X})"),
                );
                last_state = Some(state);
                step_started = Instant::now();
            } else if step_started.elapsed() > deadline_per_step {
                return Err(HardwareError::Timeout {
                    node: self.node(),
                    what: format!("the drive to leave {state}"),
                    ms: deadline_per_step.as_millis() as u64,
                });
            }
            if state == State::SwitchedOn {
                return Ok(());
            }
            let cw = match state {
                State::OperationEnabled => cia402::Command::DisableOperation.controlword(),
                s => match cia402::next_controlword(s, last_cw) {
                    BringUp::Send(cw) => cw,
                    BringUp::Wait => {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    BringUp::Done => return Ok(()),
                },
            };
            self.sdo_write(od::CONTROLWORD, 0, SdoData::u16(cw))?;
            self.note(
                BringUpAction::Controlword,
                od::CONTROLWORD,
                0,
                cw as i64,
                format!("cia402: controlword 0x{cw:04X}"),
            );
            last_cw = cw;
        }
    }

    /// The cycle objects (0x1006, and 0x60C2 in the cyclic modes) from the
    /// loop period, then the stop option codes and ramps; each written,
    /// then read back and compared (a drive that keeps another value, or
    /// refuses the object, stops the bring-up naming object and value).
    fn write_cycle_and_stop(&mut self, s: &DriveSetup) -> Result<(), HardwareError> {
        let cycle = setup::cycle_config(s.period_us, s.mode)
            .map_err(|e| HardwareError::Drive(format!("loop period {} µs: {e}", s.period_us)))?;
        let mut writes: Vec<(SdoRequest, String)> = cycle
            .as_slice()
            .iter()
            .map(|r| {
                let what = match r.addr().index {
                    od::COMMUNICATION_CYCLE_PERIOD => format!("communication cycle period = {} µs", s.period_us),
                    _ => "interpolation time period (ms, index −3)".to_string(),
                };
                (*r, what)
            })
            .collect();
        if let Some(codes) = s.stop {
            let names = [
                "quick stop option code",
                "shutdown option code",
                "disable operation option code",
                "fault reaction option code",
                "profile deceleration (slow-down ramp)",
                "quick stop deceleration",
            ];
            writes.extend(codes.writes().into_iter().zip(names).map(|(r, n)| (r, n.to_string())));
        }
        for (req, what) in writes {
            let SdoRequest::Download { addr, data } = req else {
                continue;
            };
            self.sdo(req).map_err(|e| match e {
                HardwareError::SdoAbort { node, addr, code } => HardwareError::Drive(format!(
                    "drive node {node} refused {what}: SDO {addr} = {} aborted: {code}",
                    data.to_i32()
                )),
                e => e,
            })?;
            let back = self.sdo_read(addr.index, addr.sub)?;
            let (want, got) = (data.to_i32(), back.to_i32());
            self.note(
                BringUpAction::Readback,
                addr.index,
                addr.sub,
                got as i64,
                format!("SDO {addr} = {want} written, read back {got}: {what}"),
            );
            if want != got {
                return Err(HardwareError::Drive(format!(
                    "drive node {} keeps SDO {addr} ({what}) at {got} after {want} was written",
                    self.node()
                )));
            }
        }
        Ok(())
    }

    /// One SDO write of the bring-up, noted once acknowledged.
    fn write_step(&mut self, action: BringUpAction, req: SdoRequest, what: String) -> Result<(), HardwareError> {
        let SdoRequest::Download { addr, data } = req else {
            return self.sdo(req).map(|_| ());
        };
        self.sdo(req)?;
        let v = data.to_u32();
        self.note(
            action,
            addr.index,
            addr.sub,
            v as i64,
            format!("SDO {addr} = 0x{v:X}: {what}"),
        );
        Ok(())
    }
}

/// What the bring-up puts the drive in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveSetup {
    /// Mode of operation (and the PDO mapping that goes with it).
    pub mode: DriveMode,
    /// The drive's producer heartbeat time (ms).
    pub heartbeat_ms: u16,
    /// Reset the node first.
    pub reset: bool,
    /// The drive's heartbeat consumer: the master's node id and the
    /// consumer time (ms); `None` leaves 0x1016 alone.
    pub guard: Option<(u8, u16)>,
    /// The loop period (µs), also the SYNC period: 0x1006 and 0x60C2.
    pub period_us: u32,
    /// The stop option codes and ramps; `None` leaves them at the drive's
    /// defaults.
    pub stop: Option<setup::StopCodes>,
}

/// The controlword that moves the drive towards `enabled` from `state`
/// (during the run, sent in RPDO1 at each SYNC).
pub fn run_controlword(state: Option<State>, enabled: bool, last_cw: u16) -> u16 {
    use cia402::Command as C;
    match (enabled, state) {
        (true, Some(State::Fault | State::FaultReactionActive)) => C::DisableVoltage.controlword(),
        (true, Some(s)) => match cia402::next_controlword(s, last_cw) {
            BringUp::Send(cw) => cw,
            BringUp::Wait => last_cw,
            BringUp::Done => C::EnableOperation.controlword(),
        },
        (true, None) => last_cw,
        (false, Some(State::QuickStopActive)) => C::DisableVoltage.controlword(),
        (false, Some(State::Fault | State::FaultReactionActive)) => C::DisableVoltage.controlword(),
        (false, _) => C::Shutdown.controlword(),
    }
}

/// An `ObjectAddr` for logs.
pub fn addr(index: u16, sub: u8) -> ObjectAddr {
    ObjectAddr::new(index, sub)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_controlword_follows_the_statusword() {
        use State::*;
        assert_eq!(run_controlword(Some(SwitchOnDisabled), true, 0), 0x0006);
        assert_eq!(run_controlword(Some(ReadyToSwitchOn), true, 0x0006), 0x0007);
        assert_eq!(run_controlword(Some(SwitchedOn), true, 0x0007), 0x000F);
        assert_eq!(run_controlword(Some(OperationEnabled), true, 0x000F), 0x000F);
        // No automatic fault reset during a run.
        assert_eq!(run_controlword(Some(Fault), true, 0x000F), 0x0000);
        assert_eq!(run_controlword(Some(OperationEnabled), false, 0x000F), 0x0006);
        assert_eq!(run_controlword(Some(QuickStopActive), false, 0x0002), 0x0000);
        assert_eq!(run_controlword(None, true, 0x0007), 0x0007);
    }

    #[test]
    fn bus_state_tracks_the_drive() {
        let mut b = BusState::new(1);
        let rx = |frame| RxFrame { frame, at_ns: 42 };
        let hb = can::heartbeat(1, NmtState::Operational).unwrap();
        assert_eq!(b.observe(&rx(hb)), Seen::Heartbeat(NmtState::Operational));
        assert_eq!((b.last_heartbeat_ns, b.heartbeats), (42, 1));
        let t1 = DriveTpdo1 {
            statusword: 0x0237,
            position_actual: 5,
        };
        b.observe(&rx(t1.encode(1).unwrap()));
        assert_eq!(b.cia402(), Some(State::OperationEnabled));
        let e = Emcy {
            node: 1,
            error_code: 0x2310,
            error_register: 3,
            manufacturer: [0; 5],
        };
        assert!(matches!(b.observe(&rx(e.encode().unwrap())), Seen::Emcy(x) if x.error_code == 0x2310));
        // Another node's frames are not the drive's.
        let other = can::heartbeat(2, NmtState::Stopped).unwrap();
        assert_eq!(b.observe(&rx(other)), Seen::Other);
        assert_eq!(b.heartbeats, 1);
    }
}

//! The emulated drive's heartbeat consumer (CiA 301, object 0x1016): it
//! watches the master's heartbeat and, when none comes within the consumer
//! time, raises EMCY 0x8130 and goes to fault, also after the daemon's
//! link closed (to the drive, a silent bus).

use super::Session;
use firmware_protocol::can::Emcy;
use firmware_protocol::cia402::State;
use firmware_protocol::od;
use firmware_protocol::sdo::SdoData;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// When and how the drive's heartbeat consumer tripped.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct GuardTrip {
    /// Wall time since the last master heartbeat when it tripped (ms).
    pub silent_ms: f64,
    /// The consumer time (ms).
    pub timeout_ms: u16,
    /// CiA 402 state before the trip.
    pub from_state: &'static str,
    /// Whether the daemon's link was still connected.
    pub connected: bool,
    /// Rig time of the trip (s).
    pub rig_time_s: f64,
}

impl Session<'_> {
    /// The heartbeat consumer (CiA 301): no master heartbeat within the
    /// consumer time → EMCY 0x8130 (life guard / heartbeat error) and, as
    /// the drive's reaction to a communication error, fault: power stage
    /// off, the carriage held by the brake.
    pub(super) fn check_guard(&mut self, connected: bool) {
        let (Some((_, ms)), Some(last)) = (self.report.consumer, self.last_master_hb) else {
            return;
        };
        let silent = last.elapsed();
        if silent <= Duration::from_millis(ms as u64) {
            return;
        }
        self.last_master_hb = None; // re-armed by the next heartbeat
        let from = self.cia.name();
        if !self.cia.is_fault() {
            self.cia = State::Fault;
            self.note_state();
            self.set_enabled(false);
            self.latched_fault = true;
        }
        self.od.insert((od::ERROR_REGISTER, 0), SdoData::u8(0x11));
        self.od.insert((od::ERROR_CODE, 0), SdoData::u16(0x8130));
        let e = Emcy {
            node: self.node,
            error_code: 0x8130,
            error_register: 0x11,
            manufacturer: [0; 5],
        };
        if let Ok(f) = e.encode() {
            self.send(&[f]);
        }
        let trip = GuardTrip {
            silent_ms: silent.as_secs_f64() * 1e3,
            timeout_ms: ms,
            from_state: from,
            connected,
            rig_time_s: self.syncs as f64 * self.period_us as f64 * 1e-6,
        };
        tracing::warn!(
            silent_ms = trip.silent_ms,
            timeout_ms = ms,
            from = from,
            "emulator: no master heartbeat: drive heartbeat consumer tripped (EMCY 0x8130, fault)"
        );
        self.report.guard_trip.get_or_insert(trip);
    }

    /// The daemon's link closed (it died, or the gateway lost it): to the
    /// drive the bus has gone silent. Its heartbeat consumer, if armed, then
    /// trips after the consumer time, as on a real bus; wait for that.
    pub(super) fn bus_silent(&mut self, stop: &AtomicBool) {
        let Some((_, ms)) = self.report.consumer else { return };
        if self.last_master_hb.is_none() || self.cia.is_fault() {
            return;
        }
        let until = Instant::now() + Duration::from_millis(ms as u64 + 50);
        while self.report.guard_trip.is_none() && Instant::now() < until && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(2));
            self.check_guard(false);
        }
    }
}

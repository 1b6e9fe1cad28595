//! `[hardware]`: how the daemon reaches the physical rig (or the rig
//! emulator): the CAN transport, the drive's node id, mode, scaling and
//! timeouts, the DAQ board's and tracker bridge's serial ports, and the
//! load cells' calibration. Every key has a default; unknown keys are
//! errors.

use firmware_protocol::DriveMode;
use firmware_protocol::pdo::DriveScaling;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::PathBuf;

/// Which CAN transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CanTransportKind {
    /// Linux SocketCAN (`interface`), for a CAN adapter on the lab PC.
    Socketcan,
    /// cannelloni over TCP: a client to `gateway` (an Ethernet-CAN gateway
    /// or the rig emulator).
    #[default]
    Cannelloni,
}

/// `[hardware.can]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CanSection {
    /// Transport.
    pub transport: CanTransportKind,
    /// SocketCAN interface name.
    pub interface: String,
    /// cannelloni gateway address (TCP).
    pub gateway: SocketAddr,
    /// Bus bit rate (bit/s). SocketCAN: checked by netlink at start-up and
    /// set when `set_bitrate` allows (and the daemon has CAP_NET_ADMIN);
    /// gateways: configured on the gateway.
    pub bitrate: u32,
    /// SocketCAN: set the interface to `bitrate` when it is at another rate
    /// or down (else such an interface is an error naming both rates).
    pub set_bitrate: bool,
    /// Connect / handshake timeout (ms).
    pub connect_timeout_ms: u64,
    /// Capacity of the receive and send queues (frames).
    pub queue_capacity: usize,
}

impl Default for CanSection {
    fn default() -> Self {
        CanSection {
            transport: CanTransportKind::Cannelloni,
            interface: "can0".into(),
            gateway: SocketAddr::from(([127, 0, 0, 1], 20000)),
            bitrate: 1_000_000,
            set_bitrate: true,
            connect_timeout_ms: 3000,
            queue_capacity: 4096,
        }
    }
}

/// `[hardware.drive.scaling]`: the drive's units (see `SPEC.md` §4.7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalingSection {
    /// Position units per mm of carriage travel.
    pub position_units_per_mm: f64,
    /// Velocity units per mm/s.
    pub velocity_units_per_mm_s: f64,
    /// Motor rated torque (N·m), 0x6076.
    pub rated_torque_nm: f64,
    /// The drive's positive direction is the carriage's negative.
    pub invert: bool,
}

impl Default for ScalingSection {
    fn default() -> Self {
        let d = DriveScaling::default();
        ScalingSection {
            position_units_per_mm: d.position_units_per_mm,
            velocity_units_per_mm_s: d.velocity_units_per_mm_s,
            rated_torque_nm: d.rated_torque_nm,
            invert: d.invert,
        }
    }
}

impl From<ScalingSection> for DriveScaling {
    fn from(s: ScalingSection) -> Self {
        DriveScaling {
            position_units_per_mm: s.position_units_per_mm,
            velocity_units_per_mm_s: s.velocity_units_per_mm_s,
            rated_torque_nm: s.rated_torque_nm,
            invert: s.invert,
        }
    }
}

/// `[hardware.drive.torque]`: the torque modes' force loop and the drive
/// train's statics (see `control::torque`). Used only when `mode` is
/// `profile_torque` / `cyclic_sync_torque`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TorqueSection {
    /// Ball screw lead (mm per screw turn).
    pub screw_lead_mm: f64,
    /// Belt reduction (motor turns per screw turn).
    pub belt_ratio: f64,
    /// Mechanical efficiency of belt and screw (0–1].
    pub efficiency: f64,
    /// Largest pulling motor torque commanded (N·m).
    pub max_nm: f64,
    /// Largest pushing motor torque commanded (N·m, ≤ 0).
    pub min_nm: f64,
    /// The train's Coulomb friction referred to the motor (N·m),
    /// compensated in the direction of the carriage's motion.
    pub coulomb_friction_nm: f64,
    /// Carriage speed over which that compensation changes sign (mm/s).
    pub friction_smoothing_mm_s: f64,
    /// Viscous friction referred to the motor (N·m per rad/s); with the
    /// inertia, for the supervisor's tension estimate (`safety.drift_*`).
    pub viscous_friction_nm_s: f64,
    /// Inertia of motor, pulleys, screw and carriage referred to the motor (kg·m²).
    pub reflected_inertia_kgm2: f64,
    /// Proportional gain (N of force command per N of error).
    pub kp: f64,
    /// Integral gain (N per N·s).
    pub ki: f64,
    /// Derivative gain (N per N/s = s): damps the carriage against the strap.
    pub kd: f64,
    /// Corner of the derivative's low-pass filter (Hz).
    pub d_filter_hz: f64,
    /// Feed-forward of the setpoint's rate (N per N/s = s).
    pub ff1_s: f64,
    /// Limit of the force command (N).
    pub force_max_n: f64,
    /// Rate limit of the force command (N/s).
    pub force_rate_max_n_s: f64,
}

impl Default for TorqueSection {
    /// The simulated rig's drive train (5 mm lead, 2:1 belt, 90 %) and gains
    /// for its 250 N/mm strap against ~540 kg of reflected inertia.
    fn default() -> Self {
        TorqueSection {
            screw_lead_mm: 5.0,
            belt_ratio: 2.0,
            efficiency: 0.9,
            max_nm: 2.0,
            min_nm: -1.0,
            coulomb_friction_nm: 0.02,
            friction_smoothing_mm_s: 0.2,
            viscous_friction_nm_s: 2e-4,
            reflected_inertia_kgm2: 0.9524e-4,
            kp: 1.0,
            ki: 12.0,
            kd: 0.08,
            d_filter_hz: 50.0,
            ff1_s: 0.0,
            force_max_n: 2000.0,
            force_rate_max_n_s: 200_000.0,
        }
    }
}

/// `[hardware.drive]`: the quadriceps servo drive (CiA 402 node).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveSection {
    /// CANopen node id (1–127).
    pub node: u8,
    /// Mode of operation.
    pub mode: DriveMode,
    /// Producer heartbeat time written to the drive (0x1017, ms).
    pub heartbeat_ms: u16,
    /// Heartbeat consumer timeout (ms): no heartbeat for longer stops the run.
    pub heartbeat_timeout_ms: u64,
    /// SDO response timeout (ms).
    pub sdo_timeout_ms: u64,
    /// Timeout of each CiA 402 bring-up step and of NMT confirmations (ms).
    pub step_timeout_ms: u64,
    /// Send NMT reset node at start-up and wait for the boot-up message.
    pub reset_on_start: bool,
    /// After overruns, send the missed SYNCs so that a SYNC-driven device
    /// (the rig emulator) stays on the loop's rig time. Off for a real drive.
    pub sync_catch_up: bool,
    /// Units.
    pub scaling: ScalingSection,
    /// The torque modes' force loop and drive-train statics.
    pub torque: TorqueSection,
    /// The drive's own stop reactions, written at bring-up and read back
    /// (`[hardware.drive.stop]`; the reasoning is in `docs/hardware.md`).
    pub stop: StopSection,
}

/// `[hardware.drive.stop]`: what the drive does by itself on each way out
/// of *operation enabled* (CiA 402 option codes) and its ramps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StopSection {
    /// 0x605A quick stop option code (0–3, 5–7). Default 2: quick stop
    /// ramp, then *switch on disabled* (power off, tendon not held).
    pub quick_stop_option: i16,
    /// 0x605B shutdown option code (0, 1). Default 1: slow-down ramp, then
    /// *ready to switch on*.
    pub shutdown_option: i16,
    /// 0x605C disable operation option code (0, 1). Default 1: slow-down
    /// ramp, then *switched on*.
    pub disable_operation_option: i16,
    /// 0x605E fault reaction option code (0–2). Default 0: power stage off
    /// at once, motor free (a faulted drive's control is not trusted).
    pub fault_reaction_option: i16,
    /// 0x6084 profile deceleration, the slow-down ramp (mm/s², converted
    /// with `drive.scaling.velocity_units_per_mm_s`).
    pub slow_down_mm_s2: f64,
    /// 0x6085 quick stop deceleration (mm/s², converted likewise).
    pub quick_stop_mm_s2: f64,
}

impl Default for StopSection {
    fn default() -> Self {
        StopSection {
            quick_stop_option: 2,
            shutdown_option: 1,
            disable_operation_option: 1,
            fault_reaction_option: 0,
            slow_down_mm_s2: 500.0,
            quick_stop_mm_s2: 5000.0,
        }
    }
}

impl StopSection {
    /// The option codes and ramps in the drive's units.
    pub fn codes(&self, scaling: &ScalingSection) -> firmware_protocol::setup::StopCodes {
        let units = |mm_s2: f64| {
            (mm_s2 * scaling.velocity_units_per_mm_s)
                .round()
                .clamp(1.0, u32::MAX as f64) as u32
        };
        firmware_protocol::setup::StopCodes {
            quick_stop: self.quick_stop_option,
            shutdown: self.shutdown_option,
            disable_operation: self.disable_operation_option,
            fault_reaction: self.fault_reaction_option,
            profile_deceleration: units(self.slow_down_mm_s2),
            quick_stop_deceleration: units(self.quick_stop_mm_s2),
        }
    }
}

impl Default for DriveSection {
    fn default() -> Self {
        DriveSection {
            node: 1,
            mode: DriveMode::CyclicSyncVelocity,
            heartbeat_ms: 50,
            heartbeat_timeout_ms: 250,
            sdo_timeout_ms: 500,
            step_timeout_ms: 1000,
            reset_on_start: true,
            sync_catch_up: false,
            scaling: ScalingSection::default(),
            torque: TorqueSection::default(),
            stop: StopSection::default(),
        }
    }
}

/// `[hardware.guard]`: drive-side guarding, so that the drive stops on its
/// own when the daemon dies or hangs. The daemon's CAN I/O thread produces
/// a heartbeat (COB-ID 0x700 + `master_node`, state operational) every
/// `heartbeat_ms`; at bring-up the drive's heartbeat consumer (0x1016:01) is
/// set to `master_node` and `drive_timeout_ms`, so a drive that hears no
/// master heartbeat for that long raises EMCY 0x8130 and goes to fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuardSection {
    /// Configure the drive's consumer and produce the master heartbeat.
    pub enabled: bool,
    /// The daemon's (the NMT master's) node id, 1–127.
    pub master_node: u8,
    /// Period of the daemon's heartbeat (ms).
    pub heartbeat_ms: u16,
    /// The drive's consumer time (ms): at least twice `heartbeat_ms`.
    pub drive_timeout_ms: u16,
}

impl Default for GuardSection {
    fn default() -> Self {
        GuardSection {
            enabled: true,
            master_node: 127,
            heartbeat_ms: 20,
            drive_timeout_ms: 100,
        }
    }
}

/// `[hardware.daq]` / `[hardware.tracker]`: a serial link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialSection {
    /// Whether the link is used.
    pub enabled: bool,
    /// Device path (e.g. /dev/ttyACM0; the emulator links a pty here).
    pub port: PathBuf,
    /// Baud rate (ignored by USB-CDC and ptys).
    pub baud: u32,
    /// Handshake and command-ack timeout (ms).
    pub timeout_ms: u64,
    /// Sample rate to ask for (Hz); 0 leaves the device's rate.
    pub sample_rate_hz: u32,
    /// Tare the load cells at start-up (DAQ only).
    pub tare_on_start: bool,
    /// Capacity of the queue to the loop (messages).
    pub queue_capacity: usize,
    /// Tracker only: receive the frames as UDP datagrams on this address
    /// instead of the serial port (no handshake).
    pub udp: Option<SocketAddr>,
}

impl Default for SerialSection {
    fn default() -> Self {
        SerialSection::with_port("")
    }
}

impl SerialSection {
    fn with_port(port: &str) -> Self {
        SerialSection {
            enabled: true,
            port: PathBuf::from(port),
            baud: 921_600,
            timeout_ms: 2000,
            sample_rate_hz: 0,
            tare_on_start: false,
            queue_capacity: 16_384,
            udp: None,
        }
    }
}

/// `[hardware.calibration]`: `value = gain · raw + offset` per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationSection {
    /// Uniaxial (quadriceps) cell gain.
    pub quad_gain: f64,
    /// Uniaxial cell offset (N).
    pub quad_offset_n: f64,
    /// Triaxial P-F cell gains [ml, ap, si].
    pub pf_gain: [f64; 3],
    /// Triaxial P-F cell offsets [ml, ap, si] (N).
    pub pf_offset_n: [f64; 3],
}

impl Default for CalibrationSection {
    fn default() -> Self {
        CalibrationSection {
            quad_gain: 1.0,
            quad_offset_n: 0.0,
            pf_gain: [1.0; 3],
            pf_offset_n: [0.0; 3],
        }
    }
}

/// `[hardware]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HardwareSection {
    /// CAN transport.
    pub can: CanSection,
    /// The drive.
    pub drive: DriveSection,
    /// Drive-side guarding (the master's heartbeat and the drive's consumer).
    pub guard: GuardSection,
    /// DAQ board link.
    pub daq: SerialSection,
    /// Tracker bridge link.
    pub tracker: SerialSection,
    /// Calibration.
    pub calibration: CalibrationSection,
    /// Rig emulator only: allow the lockstep clock. Each tick's `sync` then
    /// waits (up to `lockstep_timeout_ms`) for the answer to the previous
    /// SYNC: its TPDOs and the serial samples up to the tick's rig time. Never
    /// for the real rig, whose time is the wall clock.
    pub lockstep: bool,
    /// Bound of that wait (ms).
    pub lockstep_timeout_ms: u64,
    /// Lockstep: how far (µs of aligned time) a link's newest sample may
    /// lag the tick and still count as fresh (the emulator's transmission
    /// jitter holds samples back to a later SYNC).
    pub lockstep_slack_us: u64,
    /// The device clocks' estimation and its warning bounds.
    pub clocks: ClockSection,
    /// What the rig emulator's devices do with their clocks (ignored by
    /// the daemon).
    pub emulator: EmulatorSection,
}

/// `[hardware.clocks]`: the per-link estimate of the device clock against
/// the loop's (`rt::clocksync`), and when to warn about it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClockSection {
    /// Device time per bucket of the minimum-delay fit (ms).
    pub bucket_ms: u64,
    /// Buckets in the sliding window.
    pub buckets: usize,
    /// Warn when a link's clock drifts by more than this (|ppm|).
    pub max_drift_ppm: f64,
    /// Warn when a link's residual jitter exceeds this (µs).
    pub max_jitter_us: f64,
    /// A clock step: samples more than this off the fit (µs) ...
    pub step_us: u64,
    /// ... over at least this much device time (ms; `rt::clocksync`).
    pub step_confirm_ms: u64,
}

impl Default for ClockSection {
    fn default() -> Self {
        ClockSection {
            bucket_ms: 500,
            buckets: 16,
            max_drift_ppm: 500.0,
            max_jitter_us: 5000.0,
            step_us: 5000,
            step_confirm_ms: 50,
        }
    }
}

impl ClockSection {
    /// The estimator's settings.
    pub fn sync_config(&self) -> crate::rt::clocksync::ClockSyncConfig {
        crate::rt::clocksync::ClockSyncConfig {
            bucket_us: self.bucket_ms.max(1) * 1000,
            buckets: self.buckets.max(2),
            step_us: self.step_us.max(1),
            step_confirm_us: self.step_confirm_ms * 1000,
        }
    }
}

/// One emulated device's clock: `stamp = epoch_us + t + offset_us +
/// drift_ppm·1e-6·t` (`t` the rig time), each frame sent `0..jitter_us`
/// (uniform, seeded) after its stamp, in order. The device's counter is
/// unsigned, as a board's free-running µs counter is: `epoch_us +
/// offset_us` must not be negative (checked at load), so a clock behind the
/// loop's needs an epoch (the time the board had been up at rig time 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct DeviceClockSection {
    /// The device counter at rig time 0 before the offset (µs; a board
    /// that has been up for a while).
    pub epoch_us: u64,
    /// Offset of the device clock at rig time 0 (µs), against the epoch.
    pub offset_us: i64,
    /// Rate error (ppm; positive runs fast).
    pub drift_ppm: f64,
    /// Transmission jitter (µs).
    pub jitter_us: u64,
}

impl DeviceClockSection {
    /// Whether the clock is the rig's own and nothing is delayed.
    pub fn is_ideal(&self) -> bool {
        self.epoch_us == 0 && self.offset_us == 0 && self.drift_ppm == 0.0 && self.jitter_us == 0
    }

    /// The device stamp of rig time `t_us`.
    pub fn stamp(&self, t_us: u64) -> u64 {
        if self.epoch_us == 0 && self.offset_us == 0 && self.drift_ppm == 0.0 {
            return t_us;
        }
        let d = self.epoch_us as f64 + t_us as f64 + self.offset_us as f64 + self.drift_ppm * 1e-6 * t_us as f64;
        d.round().max(0.0) as u64
    }
}

/// `[hardware.emulator]`: the emulated devices' clocks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EmulatorSection {
    /// The DAQ board's clock.
    pub daq_clock: DeviceClockSection,
    /// The tracker bridge's clock.
    pub tracker_clock: DeviceClockSection,
}

impl Default for HardwareSection {
    fn default() -> Self {
        HardwareSection {
            can: CanSection::default(),
            drive: DriveSection::default(),
            guard: GuardSection::default(),
            daq: SerialSection::with_port("/dev/ttyACM0"),
            tracker: SerialSection::with_port("/dev/ttyUSB0"),
            calibration: CalibrationSection::default(),
            lockstep: false,
            lockstep_timeout_ms: 5000,
            lockstep_slack_us: 0,
            clocks: ClockSection::default(),
            emulator: EmulatorSection::default(),
        }
    }
}

impl HardwareSection {
    /// Check that the drive can follow the loop period `period_us` in its
    /// mode (0x1006, and 0x60C2 in whole milliseconds for the cyclic
    /// modes): `Err((key, value, reason))` naming the object.
    pub fn validate_period(&self, period_us: u32) -> Result<(), (String, String, String)> {
        match firmware_protocol::setup::cycle_config(period_us, self.drive.mode) {
            Ok(_) => Ok(()),
            Err(e) => Err((
                "loop.period_us".to_string(),
                period_us.to_string(),
                format!(
                    "the drive cannot follow it with hardware.drive.mode = {:?}: {e}",
                    self.drive.mode
                ),
            )),
        }
    }

    /// Check the ranges the types do not: `Err((key, value, reason))`.
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        let bad =
            |k: &str, v: &dyn std::fmt::Display, r: &str| Err((format!("hardware.{k}"), v.to_string(), r.to_string()));
        let c = &self.can;
        if !(10_000..=1_000_000).contains(&c.bitrate) {
            return bad("can.bitrate", &c.bitrate, "must be 10000–1000000 bit/s");
        }
        if c.transport == CanTransportKind::Socketcan && c.interface.is_empty() {
            return bad("can.interface", &"\"\"", "must name a SocketCAN interface");
        }
        if c.queue_capacity < 64 {
            return bad("can.queue_capacity", &c.queue_capacity, "must be at least 64");
        }
        if c.connect_timeout_ms == 0 {
            return bad("can.connect_timeout_ms", &0, "must be positive");
        }
        let d = &self.drive;
        if !(1..=127).contains(&d.node) {
            return bad("drive.node", &d.node, "must be a CANopen node id 1–127");
        }
        let g = &self.guard;
        if g.enabled {
            if !(1..=127).contains(&g.master_node) || g.master_node == d.node {
                return bad(
                    "guard.master_node",
                    &g.master_node,
                    "must be a CANopen node id 1–127 other than hardware.drive.node",
                );
            }
            if g.heartbeat_ms == 0 {
                return bad("guard.heartbeat_ms", &0, "must be positive");
            }
            if g.drive_timeout_ms < g.heartbeat_ms.saturating_mul(2) {
                return bad(
                    "guard.drive_timeout_ms",
                    &g.drive_timeout_ms,
                    "must be at least twice hardware.guard.heartbeat_ms",
                );
            }
        }
        let t = &d.torque;
        for (k, v) in [
            ("drive.torque.screw_lead_mm", t.screw_lead_mm),
            ("drive.torque.belt_ratio", t.belt_ratio),
            ("drive.torque.efficiency", t.efficiency),
            ("drive.torque.max_nm", t.max_nm),
            ("drive.torque.d_filter_hz", t.d_filter_hz),
            ("drive.torque.friction_smoothing_mm_s", t.friction_smoothing_mm_s),
            ("drive.torque.force_max_n", t.force_max_n),
            ("drive.torque.force_rate_max_n_s", t.force_rate_max_n_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, &v, "must be positive");
            }
        }
        if t.efficiency > 1.0 {
            return bad("drive.torque.efficiency", &t.efficiency, "must be at most 1");
        }
        if !(t.min_nm.is_finite() && t.min_nm <= 0.0) {
            return bad("drive.torque.min_nm", &t.min_nm, "must be a finite number ≤ 0");
        }
        for (k, v) in [
            ("drive.torque.kp", t.kp),
            ("drive.torque.ki", t.ki),
            ("drive.torque.kd", t.kd),
            ("drive.torque.ff1_s", t.ff1_s),
            ("drive.torque.coulomb_friction_nm", t.coulomb_friction_nm),
            ("drive.torque.viscous_friction_nm_s", t.viscous_friction_nm_s),
            ("drive.torque.reflected_inertia_kgm2", t.reflected_inertia_kgm2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, &v, "must be a finite number ≥ 0");
            }
        }
        if !d.mode.is_velocity() && d.torque.max_nm > d.scaling.rated_torque_nm * 32.767 {
            return bad(
                "drive.torque.max_nm",
                &t.max_nm,
                "exceeds what target torque 0x6071 can carry (32767 ‰ of drive.scaling.rated_torque_nm)",
            );
        }
        if d.heartbeat_ms == 0 {
            return bad("drive.heartbeat_ms", &0, "must be positive");
        }
        if d.heartbeat_timeout_ms <= d.heartbeat_ms as u64 {
            return bad(
                "drive.heartbeat_timeout_ms",
                &d.heartbeat_timeout_ms,
                "must exceed drive.heartbeat_ms",
            );
        }
        if d.sdo_timeout_ms == 0 || d.step_timeout_ms == 0 {
            return bad(
                "drive.sdo_timeout_ms",
                &d.sdo_timeout_ms.min(d.step_timeout_ms),
                "timeouts must be positive",
            );
        }
        let st = &d.stop;
        for (k, v) in [
            ("drive.stop.slow_down_mm_s2", st.slow_down_mm_s2),
            ("drive.stop.quick_stop_mm_s2", st.quick_stop_mm_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, &v, "must be positive");
            }
        }
        if let Err((index, value)) = st.codes(&d.scaling).check() {
            let key = match index {
                firmware_protocol::od::QUICK_STOP_OPTION_CODE => "drive.stop.quick_stop_option",
                firmware_protocol::od::SHUTDOWN_OPTION_CODE => "drive.stop.shutdown_option",
                firmware_protocol::od::DISABLE_OPERATION_OPTION_CODE => "drive.stop.disable_operation_option",
                _ => "drive.stop.fault_reaction_option",
            };
            return bad(
                key,
                &value,
                &format!("is no option code CiA 402 defines for 0x{index:04X} (see docs/hardware.md)"),
            );
        }
        let s = &d.scaling;
        for (k, v) in [
            ("drive.scaling.position_units_per_mm", s.position_units_per_mm),
            ("drive.scaling.velocity_units_per_mm_s", s.velocity_units_per_mm_s),
            ("drive.scaling.rated_torque_nm", s.rated_torque_nm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, &v, "must be positive");
            }
        }
        for (name, c) in [
            ("daq_clock", &self.emulator.daq_clock),
            ("tracker_clock", &self.emulator.tracker_clock),
        ] {
            if (c.epoch_us as i128) + (c.offset_us as i128) < 0 {
                return bad(
                    &format!("emulator.{name}.offset_us"),
                    &c.offset_us,
                    &format!(
                        "puts the device's unsigned µs counter below 0 at rig time 0 (epoch_us {}): \
                         set epoch_us to at least {}",
                        c.epoch_us, -c.offset_us
                    ),
                );
            }
            if !c.drift_ppm.is_finite() || c.drift_ppm.abs() >= 1e5 {
                return bad(
                    &format!("emulator.{name}.drift_ppm"),
                    &c.drift_ppm,
                    "must be finite and below 100000 ppm",
                );
            }
        }
        for (name, l) in [("daq", &self.daq), ("tracker", &self.tracker)] {
            if l.enabled && l.port.as_os_str().is_empty() {
                return bad(&format!("{name}.port"), &"\"\"", "must name a serial device");
            }
            if l.timeout_ms == 0 {
                return bad(&format!("{name}.timeout_ms"), &0, "must be positive");
            }
            if l.queue_capacity < 64 {
                return bad(
                    &format!("{name}.queue_capacity"),
                    &l.queue_capacity,
                    "must be at least 64",
                );
            }
        }
        if self.daq.udp.is_some() {
            return bad(
                "daq.udp",
                &format!("{:?}", self.daq.udp),
                "only the tracker bridge can stream over UDP",
            );
        }
        let cal = &self.calibration;
        let gains = [cal.quad_gain, cal.pf_gain[0], cal.pf_gain[1], cal.pf_gain[2]];
        if gains.iter().any(|g| !(g.is_finite() && *g != 0.0)) {
            return bad(
                "calibration",
                &format!("{gains:?}"),
                "gains must be finite and non-zero",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{BackendKind, LoadedConfig};
    use std::path::Path;

    fn load_str(text: &str) -> Result<LoadedConfig, crate::config::ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("hw.toml");
        std::fs::write(&p, text).unwrap();
        LoadedConfig::load(&p)
    }

    #[test]
    fn a_period_the_cyclic_drive_cannot_follow_is_refused_naming_0x60c2() {
        let e = load_str("[rig]\nbackend = \"hardware\"\n[loop]\nperiod_us = 1500\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("loop.period_us") && e.contains("1500") && e.contains("0x60C2"),
            "{e}"
        );
        let ok = load_str(
            "[rig]\nbackend = \"hardware\"\n[loop]\nperiod_us = 1500\n[hardware.drive]\nmode = \"profile_velocity\"\n",
        );
        assert!(ok.is_ok(), "{:?}", ok.err());
    }

    #[test]
    fn an_emulated_clock_behind_the_loop_needs_an_epoch() {
        let e = load_str("[hardware.emulator.daq_clock]\noffset_us = -5000000\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hardware.emulator.daq_clock.offset_us") && e.contains("-5000000") && e.contains("epoch_us"),
            "{e}"
        );
        let c = load_str("[hardware.emulator.daq_clock]\nepoch_us = 60000000\noffset_us = -5000000\n").unwrap();
        let clock = c.config.hardware.emulator.daq_clock;
        // The counter is 55 s at rig time 0, and runs at the loop's rate.
        assert_eq!(clock.stamp(0), 55_000_000);
        assert_eq!(clock.stamp(1_000_000), 56_000_000);
    }

    #[test]
    fn shipped_hardware_configs_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        for f in ["configs/rig.toml", "configs/emulated-rig.toml"] {
            let c = LoadedConfig::load(&root.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            assert_eq!(c.config.rig.backend, BackendKind::Hardware);
            assert!(c.profile_path().exists(), "{f}");
        }
    }

    #[test]
    fn defaults_are_valid_and_documented_values() {
        let c = load_str("[rig]\nbackend = \"hardware\"\n").unwrap();
        let h = &c.config.hardware;
        assert_eq!(h.can.bitrate, 1_000_000);
        assert_eq!(h.drive.node, 1);
        assert_eq!(h.drive.mode, firmware_protocol::DriveMode::CyclicSyncVelocity);
    }

    #[test]
    fn every_mode_by_its_short_name() {
        use firmware_protocol::DriveMode::*;
        for (name, mode) in [
            ("csv", CyclicSyncVelocity),
            ("pv", ProfileVelocity),
            ("cst", CyclicSyncTorque),
            ("tq", ProfileTorque),
            ("cyclic_sync_torque", CyclicSyncTorque),
            ("profile_velocity", ProfileVelocity),
        ] {
            let c = load_str(&format!("[hardware.drive]\nmode = \"{name}\"\n")).unwrap();
            assert_eq!(c.config.hardware.drive.mode, mode, "{name}");
        }
    }

    #[test]
    fn errors_name_file_key_and_value() {
        let e = load_str("[hardware.drive]\nnod = 1\n").unwrap_err().to_string();
        assert!(
            e.contains("hw.toml") && e.contains("hardware.drive") && e.contains("nod"),
            "{e}"
        );
        let e = load_str("[hardware.drive]\nnode = 200\n").unwrap_err().to_string();
        assert!(e.contains("hardware.drive.node") && e.contains("= 200"), "{e}");
        let e = load_str("[hardware.drive]\nmode = \"sync_torque\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("hardware.drive") && e.contains("sync_torque"), "{e}");
        let e = load_str("[hardware.guard]\nheartbeat_ms = 60\ndrive_timeout_ms = 100\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hardware.guard.drive_timeout_ms") && e.contains("= 100"),
            "{e}"
        );
        let e = load_str("[hardware.guard]\nmaster_node = 1\n").unwrap_err().to_string();
        assert!(e.contains("hardware.guard.master_node"), "{e}");
        let e = load_str("[hardware.drive.torque]\nefficiency = 1.5\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hardware.drive.torque.efficiency") && e.contains("1.5"),
            "{e}"
        );
        let e = load_str("[hardware.drive.torque]\nmin_nm = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("hardware.drive.torque.min_nm"), "{e}");
        let e = load_str("[hardware.can]\ntransport = \"usb\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("hardware.can.transport") && e.contains("usb"), "{e}");
        let e = load_str("[hardware.drive]\nheartbeat_ms = 100\nheartbeat_timeout_ms = 50\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hardware.drive.heartbeat_timeout_ms") && e.contains("= 50"),
            "{e}"
        );
    }
}

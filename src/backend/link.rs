//! Link statistics of a hardware backend: frames, CRC errors, sequence
//! gaps and latency per device link, as a `Copy` snapshot the loop can put
//! into its status without allocating.

use serde::Serialize;

/// One serial link (DAQ board or tracker bridge).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct SerialLinkStats {
    /// Whether the link is configured and open.
    pub open: bool,
    /// Good frames received.
    pub frames: u64,
    /// Bytes received.
    pub bytes: u64,
    /// Frames with a CRC mismatch.
    pub crc_errors: u64,
    /// Frames with invalid stuffing, too short, or a bad payload.
    pub malformed: u64,
    /// Frames of an unknown message type (skipped).
    pub unknown: u64,
    /// Frames longer than the decoder accepts.
    pub too_long: u64,
    /// Frames of another protocol major.
    pub version_mismatch: u64,
    /// Gaps in the frame sequence numbers.
    pub seq_gaps: u64,
    /// Frames lost according to those gaps.
    pub lost_frames: u64,
    /// Duplicate or out-of-order frames.
    pub stale: u64,
    /// Gaps in the DAQ's sample counter.
    pub sample_gaps: u64,
    /// Messages dropped because the loop's queue was full.
    pub queue_dropped: u64,
    /// Largest delay from reception (I/O thread) to use (loop), µs.
    pub latency_max_us: u64,
    /// Mean of that delay, µs.
    pub latency_mean_us: u64,
}

/// The CAN link and the CANopen drive on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct CanLinkStats {
    /// Frames received.
    pub frames_rx: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// Frames dropped because a queue was full.
    pub queue_dropped: u64,
    /// Received frames that could not be decoded or were not expected.
    pub rx_errors: u64,
    /// SYNCs sent.
    pub syncs: u64,
    /// Drive TPDO1 received (one per SYNC expected).
    pub tpdo1: u64,
    /// Drive TPDO2 received (one per SYNC expected).
    pub tpdo2: u64,
    /// Drive heartbeats received.
    pub heartbeats: u64,
    /// The daemon's own heartbeats sent (drive-side guarding).
    pub master_heartbeats: u64,
    /// Of those due, the ones withheld because the loop sent no SYNC for
    /// longer than `hardware.guard.drive_timeout_ms` (a hung loop).
    pub master_heartbeats_withheld: u64,
    /// Milliseconds since the last drive heartbeat.
    pub heartbeat_age_ms: u64,
    /// Whether the heartbeat timed out.
    pub heartbeat_lost: bool,
    /// EMCY messages received.
    pub emcy: u64,
    /// Last EMCY error code (0 = none).
    pub last_emcy_code: u16,
    /// Last drive statusword.
    pub statusword: u16,
    /// Largest SYNC → TPDO1 round trip, µs.
    pub sync_rtt_max_us: u64,
    /// Mean SYNC → TPDO1 round trip, µs.
    pub sync_rtt_mean_us: u64,
}

impl SerialLinkStats {
    /// Frames that arrived damaged or were lost.
    pub fn errors(&self) -> u64 {
        self.crc_errors + self.malformed + self.too_long + self.version_mismatch + self.lost_frames + self.queue_dropped
    }
}

/// All links of a hardware backend.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LinkStats {
    /// CAN bus and drive.
    pub can: CanLinkStats,
    /// DAQ board serial link.
    pub daq: SerialLinkStats,
    /// Tracker bridge serial link.
    pub tracker: SerialLinkStats,
    /// The serial devices' clocks against the loop's (status `clocks`).
    #[serde(skip)]
    pub clocks: ClockStats,
}

/// The device clocks of the serial links against the loop clock
/// (`rt::clocksync`), for the status's `clocks` object, the metrics and
/// the recording's `/clock/sync`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ClockStats {
    /// DAQ board clock.
    pub daq: LinkClock,
    /// Tracker bridge clock.
    pub tracker: LinkClock,
}

/// One device clock's estimate, and whether it is outside the configured
/// bounds (`hardware.clocks.max_drift_ppm`, `max_jitter_us`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LinkClock {
    /// The estimate.
    #[serde(flatten)]
    pub estimate: crate::rt::clocksync::ClockEstimate,
    /// Drift or jitter beyond the configured bound.
    pub out_of_bounds: bool,
}

impl LinkStats {
    /// Every link error counted so far: damaged or lost serial frames, CAN
    /// frames that could not be decoded or were dropped.
    pub fn errors(&self) -> u64 {
        self.daq.errors() + self.tracker.errors() + self.can.rx_errors + self.can.queue_dropped
    }
}

//! The physical rig's links: CAN transports ([`can`]: SocketCAN and
//! cannelloni over TCP), the CANopen master and CiA 402 drive handling
//! ([`canopen`]), the DAQ board's and tracker bridge's serial links
//! ([`serial`]), the [`backend::HardwareBackend`] that puts them behind the
//! `RigBackend` trait, its `[hardware]` [`config`], and the rig
//! [`emulator`] that answers as all three devices. See `docs/hardware.md`.

pub mod backend;
pub mod can;
pub mod canopen;
pub mod config;
pub mod emulator;
pub mod serial;

use firmware_protocol::sdo::{AbortCode, ObjectAddr};

/// Codes of `DeviceFault { source: Link, .. }`: link in the high byte,
/// what happened in the low byte.
pub mod link_fault {
    /// The DAQ board's serial link.
    pub const DAQ: u16 = 0x0100;
    /// The tracker bridge's serial link.
    pub const TRACKER: u16 = 0x0200;
    /// The CAN link.
    pub const CAN: u16 = 0x0300;
    /// A frame failed its CRC.
    pub const BAD_CRC: u16 = 0x01;
    /// A frame was malformed (stuffing, length, payload) or too long.
    pub const MALFORMED: u16 = 0x02;
    /// A frame of another protocol major.
    pub const VERSION: u16 = 0x03;
    /// The link went down.
    pub const DOWN: u16 = 0x06;
}

/// EMCY-class code used for a lost drive heartbeat (CiA 301 0x8130, "life
/// guard or heartbeat error"), in `DeviceFault { source: Drive, .. }`.
pub const HEARTBEAT_LOST_CODE: u16 = 0x8130;

/// Code used when the statusword shows a fault without an EMCY (generic).
pub const STATUSWORD_FAULT_CODE: u16 = 0x1000;

/// Why the hardware could not be brought up.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    /// The CAN transport failed.
    #[error("CAN: {0}")]
    Can(String),
    /// A serial link failed.
    #[error("serial: {0}")]
    Serial(String),
    /// An SDO transfer was aborted.
    #[error("drive node {node}: SDO {addr}: {code}")]
    SdoAbort {
        /// CANopen node id of the drive.
        node: u8,
        /// The object dictionary entry (index, sub-index) addressed.
        addr: ObjectAddr,
        /// Abort code (its Display is the CiA 301 meaning).
        code: AbortCode,
    },
    /// No answer in time.
    #[error("drive node {node}: no {what} within {ms} ms")]
    Timeout {
        /// CANopen node id of the drive.
        node: u8,
        /// What was awaited.
        what: String,
        /// Timeout (ms).
        ms: u64,
    },
    /// The drive did something unexpected.
    #[error("drive: {0}")]
    Drive(String),
}

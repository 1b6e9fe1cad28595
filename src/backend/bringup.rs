//! The bring-up log a backend keeps before its loop starts: each step
//! (CAN bit rate, NMT, SDO writes, PDO mapping, CiA 402 state changes) as a
//! [`BringUpStep`], for the recording's `bring_up` events, the status and
//! the tests. The hardware backend's CANopen master writes them; the
//! simulated rig has none.

/// One step of the bring-up: for the log, the recording's `/events`
/// (`bring_up` events, see [`crate::recording::record::BringUpDetail`]), the status
/// and the tests.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BringUpStep {
    /// What kind of step.
    pub action: BringUpAction,
    /// Object index (SDO steps), else 0.
    pub index: u16,
    /// Object sub-index (SDO steps), else 0.
    pub sub: u8,
    /// The number the step carries: the data written or read, the NMT
    /// command or state code, the statusword or controlword, the bit rate.
    pub value: i64,
    /// What was done, readable.
    pub what: String,
}

/// Kinds of bring-up step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BringUpAction {
    /// The CAN interface's bit rate checked or set (`value` = bit/s).
    CanBitrate,
    /// An NMT command sent (`value` = command specifier).
    Nmt,
    /// A heartbeat received in the awaited state (`value` = NMT state code).
    Heartbeat,
    /// An SDO write outside the PDO mapping (`value` = data).
    SdoWrite,
    /// One SDO write of the PDO mapping (`value` = data).
    PdoMapping,
    /// The mode of operation read back from 0x6061 (`value` = mode code).
    ModeReadback,
    /// The drive's CiA 402 state from its statusword (`value` = statusword).
    Cia402State,
    /// A controlword written (`value` = controlword).
    Controlword,
    /// An object written and read back (cycle objects, stop option codes;
    /// `value` = the value read).
    Readback,
}

impl BringUpAction {
    /// The name used in events and status.
    pub fn name(self) -> &'static str {
        match self {
            BringUpAction::CanBitrate => "can_bitrate",
            BringUpAction::Nmt => "nmt",
            BringUpAction::Heartbeat => "heartbeat",
            BringUpAction::SdoWrite => "sdo_write",
            BringUpAction::PdoMapping => "pdo_mapping",
            BringUpAction::ModeReadback => "mode_readback",
            BringUpAction::Cia402State => "cia402_state",
            BringUpAction::Controlword => "controlword",
            BringUpAction::Readback => "readback",
        }
    }
}

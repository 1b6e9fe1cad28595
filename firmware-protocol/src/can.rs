//! Classic CAN frames (11-bit ids, ≤ 8 data bytes) and the CiA 301 services
//! carried on them that are not SDO or PDO: NMT, SYNC, EMCY and heartbeat,
//! plus the predefined connection set's COB-ID classification
//! (`SPEC.md` §4).

use crate::messages::{DeviceFault, FaultSource};

/// Largest 11-bit identifier.
pub const MAX_STD_ID: u16 = 0x7FF;

/// A classic CAN 2.0A frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CanFrame {
    /// 11-bit identifier (COB-ID), `0..=0x7FF`.
    pub id: u16,
    /// Remote transmission request: no data, `len` is the requested DLC.
    pub rtr: bool,
    /// Data length code, `0..=8`.
    pub len: u8,
    /// Data; bytes at and past `len` are zero.
    pub data: [u8; 8],
}

/// Why a [`CanFrame`] could not be built or a CiA 301 frame decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CanError {
    /// Identifier above 0x7FF.
    IdOutOfRange(u16),
    /// More than 8 data bytes.
    TooLong(usize),
    /// The frame's COB-ID is not the service being decoded.
    WrongId(u16),
    /// The data length is not the service's.
    WrongLength {
        /// The COB-ID.
        id: u16,
        /// The frame's length.
        len: u8,
    },
    /// A remote frame where a data frame was expected.
    Remote,
    /// A byte holds a value outside the service's set (e.g. an NMT command).
    BadValue {
        /// Byte index in the data.
        byte: u8,
        /// The value.
        value: u8,
    },
    /// Node id outside `1..=127` (or `0..=127` where 0 means all nodes).
    BadNode(u8),
}

impl core::fmt::Display for CanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CanError::IdOutOfRange(id) => write!(f, "CAN id 0x{id:x} exceeds 11 bits"),
            CanError::TooLong(n) => write!(f, "{n} data bytes exceed the 8 of classic CAN"),
            CanError::WrongId(id) => write!(f, "COB-ID 0x{id:03x} is not this service's"),
            CanError::WrongLength { id, len } => {
                write!(
                    f,
                    "frame 0x{id:03x} has {len} data bytes, the service needs another length"
                )
            }
            CanError::Remote => write!(f, "remote frame where a data frame was expected"),
            CanError::BadValue { byte, value } => {
                write!(f, "data byte {byte} holds undefined value 0x{value:02x}")
            }
            CanError::BadNode(n) => write!(f, "node id {n} is outside 1..=127"),
        }
    }
}

impl core::error::Error for CanError {}

impl CanFrame {
    /// A data frame with `data` (≤ 8 bytes).
    pub fn new(id: u16, data: &[u8]) -> Result<CanFrame, CanError> {
        if id > MAX_STD_ID {
            return Err(CanError::IdOutOfRange(id));
        }
        if data.len() > 8 {
            return Err(CanError::TooLong(data.len()));
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Ok(CanFrame {
            id,
            rtr: false,
            len: data.len() as u8,
            data: d,
        })
    }

    /// A remote frame requesting `dlc` bytes.
    pub fn remote(id: u16, dlc: u8) -> Result<CanFrame, CanError> {
        if id > MAX_STD_ID {
            return Err(CanError::IdOutOfRange(id));
        }
        if dlc > 8 {
            return Err(CanError::TooLong(dlc as usize));
        }
        Ok(CanFrame {
            id,
            rtr: true,
            len: dlc,
            data: [0; 8],
        })
    }

    /// A data frame from a full 8-byte array and a length; internal builder
    /// for ids known to be valid.
    pub(crate) const fn from_parts(id: u16, data: [u8; 8], len: u8) -> CanFrame {
        CanFrame {
            id: id & MAX_STD_ID,
            rtr: false,
            len,
            data,
        }
    }

    /// The data bytes (empty for a remote frame).
    pub fn data(&self) -> &[u8] {
        if self.rtr {
            return &[];
        }
        let n = (self.len as usize).min(8);
        &self.data[..n]
    }

    /// Whether the frame is well-formed (id ≤ 0x7FF, len ≤ 8, unused data
    /// bytes zero).
    pub fn is_valid(&self) -> bool {
        self.id <= MAX_STD_ID
            && self.len <= 8
            && (self.rtr && self.data == [0; 8] || !self.rtr && self.data[self.len as usize..].iter().all(|&b| b == 0))
    }

    /// A data frame of exactly `len` bytes with COB-ID `id`, or the matching error.
    pub(crate) fn expect(&self, id: u16, len: u8) -> Result<&[u8], CanError> {
        if self.id != id {
            return Err(CanError::WrongId(self.id));
        }
        if self.rtr {
            return Err(CanError::Remote);
        }
        if self.len != len {
            return Err(CanError::WrongLength {
                id: self.id,
                len: self.len,
            });
        }
        Ok(self.data())
    }
}

/// Checks a node id is in `1..=127`.
pub const fn check_node(node: u8) -> Result<u8, CanError> {
    if node >= 1 && node <= 127 {
        Ok(node)
    } else {
        Err(CanError::BadNode(node))
    }
}

/// Function codes of the CiA 301 predefined connection set (COB-ID bits
/// 10..7).
pub mod cob {
    /// NMT module control (master → nodes).
    pub const NMT: u16 = 0x000;
    /// SYNC.
    pub const SYNC: u16 = 0x080;
    /// EMCY base (+ node id).
    pub const EMCY: u16 = 0x080;
    /// TIME stamp.
    pub const TIME: u16 = 0x100;
    /// TPDO1..4 bases (+ node id).
    pub const TPDO: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
    /// RPDO1..4 bases (+ node id).
    pub const RPDO: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
    /// SDO server → client (response) base (+ node id).
    pub const SDO_TX: u16 = 0x580;
    /// SDO client → server (request) base (+ node id).
    pub const SDO_RX: u16 = 0x600;
    /// NMT error control (heartbeat, boot-up) base (+ node id).
    pub const HEARTBEAT: u16 = 0x700;
}

/// What a COB-ID is in the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CobKind {
    /// 0x000.
    Nmt,
    /// 0x080.
    Sync,
    /// 0x081..=0x0FF.
    Emcy(u8),
    /// 0x100.
    Time,
    /// TPDO `n` (1..=4) of a node.
    Tpdo(u8, u8),
    /// RPDO `n` (1..=4) of a node.
    Rpdo(u8, u8),
    /// SDO response from a node's server.
    SdoTx(u8),
    /// SDO request to a node's server.
    SdoRx(u8),
    /// Heartbeat / boot-up of a node.
    Heartbeat(u8),
    /// Not in the predefined set (e.g. node id 0 of a per-node service, or
    /// the reserved ranges).
    Other(u16),
}

/// Classifies a COB-ID by the predefined connection set.
pub const fn classify(id: u16) -> CobKind {
    let function = id & 0x780;
    let node = (id & 0x7F) as u8;
    if id > MAX_STD_ID {
        return CobKind::Other(id);
    }
    if id == cob::NMT {
        return CobKind::Nmt;
    }
    if id == cob::SYNC {
        return CobKind::Sync;
    }
    if id == cob::TIME {
        return CobKind::Time;
    }
    if node == 0 {
        return CobKind::Other(id);
    }
    match function {
        0x080 => CobKind::Emcy(node),
        0x180 => CobKind::Tpdo(1, node),
        0x280 => CobKind::Tpdo(2, node),
        0x380 => CobKind::Tpdo(3, node),
        0x480 => CobKind::Tpdo(4, node),
        0x200 => CobKind::Rpdo(1, node),
        0x300 => CobKind::Rpdo(2, node),
        0x400 => CobKind::Rpdo(3, node),
        0x500 => CobKind::Rpdo(4, node),
        0x580 => CobKind::SdoTx(node),
        0x600 => CobKind::SdoRx(node),
        0x700 => CobKind::Heartbeat(node),
        _ => CobKind::Other(id),
    }
}

// ---------------------------------------------------------------- NMT

/// NMT module-control command specifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(u8)]
pub enum NmtCommand {
    /// Start remote node (0x01): to operational.
    Start = 0x01,
    /// Stop remote node (0x02): to stopped.
    Stop = 0x02,
    /// Enter pre-operational (0x80).
    PreOperational = 0x80,
    /// Reset node (0x81): application and communication.
    ResetNode = 0x81,
    /// Reset communication (0x82).
    ResetCommunication = 0x82,
}

impl NmtCommand {
    /// From a command specifier.
    pub const fn from_code(cs: u8) -> Option<NmtCommand> {
        Some(match cs {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::PreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
}

/// An NMT command to `node` (0 = all nodes): id 0x000, data `[cs, node]`.
pub fn nmt(cmd: NmtCommand, node: u8) -> Result<CanFrame, CanError> {
    if node > 127 {
        return Err(CanError::BadNode(node));
    }
    Ok(CanFrame::from_parts(cob::NMT, [cmd as u8, node, 0, 0, 0, 0, 0, 0], 2))
}

/// Decodes an NMT frame into (command, node; 0 = all).
pub fn decode_nmt(f: &CanFrame) -> Result<(NmtCommand, u8), CanError> {
    let d = f.expect(cob::NMT, 2)?;
    let cmd = NmtCommand::from_code(d[0]).ok_or(CanError::BadValue { byte: 0, value: d[0] })?;
    if d[1] > 127 {
        return Err(CanError::BadNode(d[1]));
    }
    Ok((cmd, d[1]))
}

// ---------------------------------------------------------------- SYNC

/// A SYNC frame: id 0x080, no data, or one counter byte (1..=240) when the
/// producer's synchronous counter overflow value (0x1019) is set.
pub fn sync(counter: Option<u8>) -> CanFrame {
    match counter {
        None => CanFrame::from_parts(cob::SYNC, [0; 8], 0),
        Some(c) => CanFrame::from_parts(cob::SYNC, [c, 0, 0, 0, 0, 0, 0, 0], 1),
    }
}

/// Decodes a SYNC frame into its counter, if it has one.
pub fn decode_sync(f: &CanFrame) -> Result<Option<u8>, CanError> {
    if f.id != cob::SYNC {
        return Err(CanError::WrongId(f.id));
    }
    if f.rtr {
        return Err(CanError::Remote);
    }
    match f.len {
        0 => Ok(None),
        1 => Ok(Some(f.data[0])),
        len => Err(CanError::WrongLength { id: f.id, len }),
    }
}

// ---------------------------------------------------------------- heartbeat

/// NMT states as a node reports them in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(u8)]
pub enum NmtState {
    /// Boot-up (0x00): sent once after initialisation.
    BootUp = 0x00,
    /// Stopped (0x04).
    Stopped = 0x04,
    /// Operational (0x05).
    Operational = 0x05,
    /// Pre-operational (0x7F).
    PreOperational = 0x7F,
}

impl NmtState {
    /// From the heartbeat state byte.
    pub const fn from_code(b: u8) -> Option<NmtState> {
        Some(match b {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            _ => return None,
        })
    }

    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            NmtState::BootUp => "boot-up",
            NmtState::Stopped => "stopped",
            NmtState::Operational => "operational",
            NmtState::PreOperational => "pre-operational",
        }
    }
}

/// A heartbeat (or, with [`NmtState::BootUp`], the boot-up message) of
/// `node`: id 0x700 + node, data `[state]`.
pub fn heartbeat(node: u8, state: NmtState) -> Result<CanFrame, CanError> {
    let node = check_node(node)?;
    Ok(CanFrame::from_parts(
        cob::HEARTBEAT + node as u16,
        [state as u8, 0, 0, 0, 0, 0, 0, 0],
        1,
    ))
}

/// Decodes a heartbeat into (node, state). Bit 7 (the node-guarding toggle
/// bit, not used by heartbeats) is ignored.
pub fn decode_heartbeat(f: &CanFrame) -> Result<(u8, NmtState), CanError> {
    let CobKind::Heartbeat(node) = classify(f.id) else {
        return Err(CanError::WrongId(f.id));
    };
    let d = f.expect(f.id, 1)?;
    let b = d[0] & 0x7F;
    let state = NmtState::from_code(b).ok_or(CanError::BadValue { byte: 0, value: d[0] })?;
    Ok((node, state))
}

// ---------------------------------------------------------------- EMCY

/// An emergency message (id 0x080 + node): error code (u16 LE), error
/// register (object 0x1001), 5 manufacturer-specific bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Emcy {
    /// Producing node, 1..=127.
    pub node: u8,
    /// CiA 301 / CiA 402 error code; 0x0000 = error reset (no error).
    pub error_code: u16,
    /// Error register (object 0x1001), see [`error_register`].
    pub error_register: u8,
    /// Manufacturer-specific error field.
    pub manufacturer: [u8; 5],
}

/// Bits of the error register (object 0x1001).
pub mod error_register {
    /// Generic error (set whenever any error is present).
    pub const GENERIC: u8 = 1 << 0;
    /// Current.
    pub const CURRENT: u8 = 1 << 1;
    /// Voltage.
    pub const VOLTAGE: u8 = 1 << 2;
    /// Temperature.
    pub const TEMPERATURE: u8 = 1 << 3;
    /// Communication error (overrun, error state).
    pub const COMMUNICATION: u8 = 1 << 4;
    /// Device-profile specific.
    pub const PROFILE: u8 = 1 << 5;
    /// Manufacturer specific.
    pub const MANUFACTURER: u8 = 1 << 7;
}

impl Emcy {
    /// Encodes this EMCY.
    pub fn encode(&self) -> Result<CanFrame, CanError> {
        let node = check_node(self.node)?;
        let c = self.error_code.to_le_bytes();
        let m = self.manufacturer;
        Ok(CanFrame::from_parts(
            cob::EMCY + node as u16,
            [c[0], c[1], self.error_register, m[0], m[1], m[2], m[3], m[4]],
            8,
        ))
    }

    /// Decodes an EMCY frame.
    pub fn decode(f: &CanFrame) -> Result<Emcy, CanError> {
        let CobKind::Emcy(node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = f.expect(f.id, 8)?;
        let mut manufacturer = [0u8; 5];
        manufacturer.copy_from_slice(&d[3..8]);
        Ok(Emcy {
            node,
            error_code: u16::from_le_bytes([d[0], d[1]]),
            error_register: d[2],
            manufacturer,
        })
    }

    /// Whether this is an "error reset / no error" EMCY (code 0x0000).
    pub const fn is_reset(&self) -> bool {
        self.error_code == 0
    }

    /// The error code's class in the CiA 301 table (see [`emcy_class`]).
    pub const fn class(&self) -> &'static str {
        emcy_class(self.error_code)
    }

    /// This EMCY as a [`DeviceFault`] from `source` at `t_us`.
    pub const fn to_fault(&self, source: FaultSource, t_us: u64) -> DeviceFault {
        DeviceFault {
            t_us,
            source,
            code: self.error_code,
            register: self.error_register,
        }
    }
}

/// Readable class of an EMCY error code (CiA 301 Table "Emergency error
/// codes", with the communication sub-codes spelled out).
pub const fn emcy_class(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset or no error",
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8210 => "PDO not processed due to length error",
        0x8220 => "PDO length exceeded",
        0x8230 => "DAM MPDO not processed, destination object not available",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        _ => match code >> 8 {
            0x10 => "generic error",
            0x20..=0x2F => "current",
            0x30..=0x3F => "voltage",
            0x40..=0x4F => "temperature",
            0x50 => "device hardware",
            0x60..=0x6F => "device software",
            0x70 => "additional modules",
            0x80 => "monitoring",
            0x81 => "communication",
            0x82 => "protocol error",
            0x83..=0x8F => "monitoring",
            0x90 => "external error",
            0xF0 => "additional functions",
            0xFF => "device specific",
            _ => "unassigned error code",
        },
    }
}

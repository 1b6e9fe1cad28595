//! Expedited SDO (CiA 301 §7.2.4): requests (client → server, id 0x600 +
//! node) and responses (server → client, id 0x580 + node) of up to 4 data
//! bytes, and the abort codes decoded into readable errors (`SPEC.md` §4.5).
//! Segmented and block transfers are not supported (the daemon needs none).

use crate::can::{CanError, CanFrame, CobKind, check_node, classify, cob};

/// An object dictionary entry: index and sub-index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ObjectAddr {
    /// Index, e.g. 0x6041.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl ObjectAddr {
    /// `index:sub`.
    pub const fn new(index: u16, sub: u8) -> Self {
        ObjectAddr { index, sub }
    }
}

impl core::fmt::Display for ObjectAddr {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "0x{:04X}:{:02X}", self.index, self.sub)
    }
}

/// Up to 4 bytes of expedited SDO data, little-endian as in the object
/// dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SdoData {
    /// The bytes; those at and past `len` are zero.
    pub bytes: [u8; 4],
    /// Number of bytes, 1..=4.
    pub len: u8,
}

impl SdoData {
    /// From a slice of 1..=4 bytes.
    pub fn from_slice(b: &[u8]) -> Option<SdoData> {
        if b.is_empty() || b.len() > 4 {
            return None;
        }
        let mut bytes = [0u8; 4];
        bytes[..b.len()].copy_from_slice(b);
        Some(SdoData {
            bytes,
            len: b.len() as u8,
        })
    }
    /// An UNSIGNED8 / INTEGER8 value.
    pub const fn u8(v: u8) -> SdoData {
        SdoData {
            bytes: [v, 0, 0, 0],
            len: 1,
        }
    }
    /// An INTEGER8 value.
    pub const fn i8(v: i8) -> SdoData {
        SdoData::u8(v as u8)
    }
    /// An UNSIGNED16 value.
    pub const fn u16(v: u16) -> SdoData {
        let b = v.to_le_bytes();
        SdoData {
            bytes: [b[0], b[1], 0, 0],
            len: 2,
        }
    }
    /// An INTEGER16 value.
    pub const fn i16(v: i16) -> SdoData {
        SdoData::u16(v as u16)
    }
    /// An UNSIGNED32 value.
    pub const fn u32(v: u32) -> SdoData {
        SdoData {
            bytes: v.to_le_bytes(),
            len: 4,
        }
    }
    /// An INTEGER32 value.
    pub const fn i32(v: i32) -> SdoData {
        SdoData::u32(v as u32)
    }
    /// The data bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..(self.len as usize).min(4)]
    }
    /// The value zero-extended to u32 (whatever the length).
    pub const fn to_u32(&self) -> u32 {
        u32::from_le_bytes(self.bytes)
    }
    /// The value sign-extended from its length to i32.
    pub const fn to_i32(&self) -> i32 {
        let v = u32::from_le_bytes(self.bytes);
        match self.len {
            1 => v as u8 as i8 as i32,
            2 => v as u16 as i16 as i32,
            3 => ((v << 8) as i32) >> 8,
            _ => v as i32,
        }
    }
}

/// A request from the SDO client (the daemon) to a node's server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SdoRequest {
    /// Write `data` to `addr` (expedited download, ccs 1).
    Download {
        /// Object.
        addr: ObjectAddr,
        /// 1..=4 bytes.
        data: SdoData,
    },
    /// Read `addr` (upload initiate, ccs 2).
    Upload {
        /// Object.
        addr: ObjectAddr,
    },
    /// Abort a transfer (cs 0x80).
    Abort {
        /// Object.
        addr: ObjectAddr,
        /// Reason.
        code: AbortCode,
    },
}

/// A response from a node's SDO server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SdoResponse {
    /// The download to `addr` succeeded (scs 3, 0x60).
    DownloadAck {
        /// Object.
        addr: ObjectAddr,
    },
    /// The value of `addr` (expedited upload response, scs 2).
    Upload {
        /// Object.
        addr: ObjectAddr,
        /// 1..=4 bytes.
        data: SdoData,
    },
    /// The server aborted the transfer (0x80).
    Abort {
        /// Object.
        addr: ObjectAddr,
        /// Reason.
        code: AbortCode,
    },
}

/// Why an SDO frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SdoError {
    /// Not a well-formed SDO frame of the expected direction.
    Can(CanError),
    /// A command specifier this implementation does not handle: segmented
    /// or block transfers, or an undefined specifier.
    UnsupportedCommand(u8),
}

impl From<CanError> for SdoError {
    fn from(e: CanError) -> Self {
        SdoError::Can(e)
    }
}

impl core::fmt::Display for SdoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SdoError::Can(e) => write!(f, "SDO frame: {e}"),
            SdoError::UnsupportedCommand(cs) => {
                write!(f, "SDO command specifier 0x{cs:02x} is not an expedited transfer")
            }
        }
    }
}

impl core::error::Error for SdoError {}

/// Command byte of an expedited transfer with `len` (1..=4) bytes, `base`
/// being 0x20 (download request) or 0x40 (upload response): n = 4 − len in
/// bits 3..2, e = s = 1.
const fn expedited_cs(base: u8, len: u8) -> u8 {
    let n = 4u8.saturating_sub(len) & 0x3;
    base | (n << 2) | 0x03
}

/// Data of an expedited command byte `cs` (e = 1) and its 4 data bytes.
fn expedited_data(cs: u8, d: &[u8]) -> Option<SdoData> {
    if cs & 0x02 == 0 {
        return None; // segmented
    }
    // s = 0: size not indicated; take all 4 bytes.
    let len = if cs & 0x01 != 0 { 4 - ((cs >> 2) & 0x3) } else { 4 };
    SdoData::from_slice(d.get(..len as usize)?)
}

fn frame(id: u16, cs: u8, addr: ObjectAddr, payload: [u8; 4]) -> CanFrame {
    let i = addr.index.to_le_bytes();
    let mut data = [cs, i[0], i[1], addr.sub, 0, 0, 0, 0];
    data[4..].copy_from_slice(&payload);
    CanFrame::from_parts(id, data, 8)
}

fn split(f: &CanFrame) -> Result<(u8, ObjectAddr, &[u8]), SdoError> {
    let d = f.expect(f.id, 8)?;
    let addr = ObjectAddr {
        index: u16::from_le_bytes([d[1], d[2]]),
        sub: d[3],
    };
    Ok((d[0], addr, &d[4..8]))
}

impl SdoRequest {
    /// The object addressed.
    pub const fn addr(&self) -> ObjectAddr {
        match self {
            SdoRequest::Download { addr, .. } | SdoRequest::Upload { addr } | SdoRequest::Abort { addr, .. } => *addr,
        }
    }

    /// A write of `data` to `index:sub`.
    pub const fn write(index: u16, sub: u8, data: SdoData) -> SdoRequest {
        SdoRequest::Download {
            addr: ObjectAddr::new(index, sub),
            data,
        }
    }

    /// A read of `index:sub`.
    pub const fn read(index: u16, sub: u8) -> SdoRequest {
        SdoRequest::Upload {
            addr: ObjectAddr::new(index, sub),
        }
    }

    /// Encodes this request to `node` (id 0x600 + node, always 8 bytes).
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = cob::SDO_RX + check_node(node)? as u16;
        Ok(match self {
            SdoRequest::Download { addr, data } => frame(id, expedited_cs(0x20, data.len), *addr, data.bytes),
            SdoRequest::Upload { addr } => frame(id, 0x40, *addr, [0; 4]),
            SdoRequest::Abort { addr, code } => frame(id, 0x80, *addr, code.0.to_le_bytes()),
        })
    }

    /// Decodes a request frame into (node, request) — the server's side.
    pub fn decode(f: &CanFrame) -> Result<(u8, SdoRequest), SdoError> {
        let CobKind::SdoRx(node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id).into());
        };
        let (cs, addr, d) = split(f)?;
        let req = match cs >> 5 {
            1 => SdoRequest::Download {
                addr,
                data: expedited_data(cs, d).ok_or(SdoError::UnsupportedCommand(cs))?,
            },
            2 => SdoRequest::Upload { addr },
            4 => SdoRequest::Abort {
                addr,
                code: AbortCode(u32::from_le_bytes(d4(d))),
            },
            _ => return Err(SdoError::UnsupportedCommand(cs)),
        };
        Ok((node, req))
    }
}

fn d4(d: &[u8]) -> [u8; 4] {
    let mut a = [0u8; 4];
    for (o, i) in a.iter_mut().zip(d) {
        *o = *i;
    }
    a
}

impl SdoResponse {
    /// The object addressed.
    pub const fn addr(&self) -> ObjectAddr {
        match self {
            SdoResponse::DownloadAck { addr } | SdoResponse::Upload { addr, .. } | SdoResponse::Abort { addr, .. } => {
                *addr
            }
        }
    }

    /// Encodes this response from `node` (id 0x580 + node, always 8 bytes).
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = cob::SDO_TX + check_node(node)? as u16;
        Ok(match self {
            SdoResponse::DownloadAck { addr } => frame(id, 0x60, *addr, [0; 4]),
            SdoResponse::Upload { addr, data } => frame(id, expedited_cs(0x40, data.len), *addr, data.bytes),
            SdoResponse::Abort { addr, code } => frame(id, 0x80, *addr, code.0.to_le_bytes()),
        })
    }

    /// Decodes a response frame into (node, response) — the client's side.
    pub fn decode(f: &CanFrame) -> Result<(u8, SdoResponse), SdoError> {
        let CobKind::SdoTx(node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id).into());
        };
        let (cs, addr, d) = split(f)?;
        let resp = match cs >> 5 {
            3 => SdoResponse::DownloadAck { addr },
            2 => SdoResponse::Upload {
                addr,
                data: expedited_data(cs, d).ok_or(SdoError::UnsupportedCommand(cs))?,
            },
            4 => SdoResponse::Abort {
                addr,
                code: AbortCode(u32::from_le_bytes(d4(d))),
            },
            _ => return Err(SdoError::UnsupportedCommand(cs)),
        };
        Ok((node, resp))
    }

    /// Whether this response answers `req` (same object, matching kind: an
    /// abort answers anything).
    pub fn answers(&self, req: &SdoRequest) -> bool {
        self.addr() == req.addr()
            && matches!(
                (self, req),
                (SdoResponse::DownloadAck { .. }, SdoRequest::Download { .. })
                    | (SdoResponse::Upload { .. }, SdoRequest::Upload { .. })
                    | (SdoResponse::Abort { .. }, _)
            )
    }
}

/// An SDO abort code (CiA 301 Table 22). `Display` gives the standard's
/// description.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AbortCode(pub u32);

#[allow(missing_docs)]
impl AbortCode {
    pub const TOGGLE_BIT: AbortCode = AbortCode(0x0503_0000);
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    pub const BAD_COMMAND: AbortCode = AbortCode(0x0504_0001);
    pub const BAD_BLOCK_SIZE: AbortCode = AbortCode(0x0504_0002);
    pub const BAD_SEQUENCE: AbortCode = AbortCode(0x0504_0003);
    pub const CRC_ERROR: AbortCode = AbortCode(0x0504_0004);
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    pub const UNSUPPORTED_ACCESS: AbortCode = AbortCode(0x0601_0000);
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    pub const CANNOT_MAP: AbortCode = AbortCode(0x0604_0041);
    pub const PDO_LENGTH: AbortCode = AbortCode(0x0604_0042);
    pub const PARAMETER_INCOMPATIBLE: AbortCode = AbortCode(0x0604_0043);
    pub const INTERNAL_INCOMPATIBLE: AbortCode = AbortCode(0x0604_0047);
    pub const HARDWARE_ERROR: AbortCode = AbortCode(0x0606_0000);
    pub const TYPE_LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    pub const TYPE_LENGTH_TOO_HIGH: AbortCode = AbortCode(0x0607_0012);
    pub const TYPE_LENGTH_TOO_LOW: AbortCode = AbortCode(0x0607_0013);
    pub const NO_SUB_INDEX: AbortCode = AbortCode(0x0609_0011);
    pub const VALUE_RANGE: AbortCode = AbortCode(0x0609_0030);
    pub const VALUE_TOO_HIGH: AbortCode = AbortCode(0x0609_0031);
    pub const VALUE_TOO_LOW: AbortCode = AbortCode(0x0609_0032);
    pub const MAX_BELOW_MIN: AbortCode = AbortCode(0x0609_0036);
    pub const NO_RESOURCE: AbortCode = AbortCode(0x060A_0023);
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    pub const CANNOT_STORE: AbortCode = AbortCode(0x0800_0020);
    pub const LOCAL_CONTROL: AbortCode = AbortCode(0x0800_0021);
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);
    pub const NO_DICTIONARY: AbortCode = AbortCode(0x0800_0023);
    pub const NO_DATA: AbortCode = AbortCode(0x0800_0024);
}

impl AbortCode {
    /// The standard's description, `None` for a code outside CiA 301's table
    /// (manufacturer-specific codes).
    pub const fn description(self) -> Option<&'static str> {
        Some(match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write-only object",
            0x0601_0002 => "attempt to write a read-only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => "the number and length of the objects to be mapped would exceed the PDO length",
            0x0604_0043 => "general parameter incompatibility",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "value range of parameter exceeded",
            0x0609_0031 => "value of parameter written too high",
            0x0609_0032 => "value of parameter written too low",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => "data cannot be transferred or stored to the application because of local control",
            0x0800_0022 => {
                "data cannot be transferred or stored to the application because of the present device state"
            }
            0x0800_0023 => "object dictionary dynamic generation failed or no object dictionary is present",
            0x0800_0024 => "no data available",
            _ => return None,
        })
    }
}

impl core::fmt::Display for AbortCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.description() {
            Some(d) => write!(f, "SDO abort 0x{:08X}: {d}", self.0),
            None => write!(f, "SDO abort 0x{:08X}: manufacturer-specific or unknown code", self.0),
        }
    }
}

impl core::error::Error for AbortCode {}

//! Process data objects: the daemon's PDO mappings of the quadriceps drive
//! (RPDO1, TPDO1, TPDO2), the SDO writes that configure them, the scaling
//! between drive units and mm, mm/s, N·m ([`DriveScaling`]), and the DAQ
//! board's samples as CAN PDOs (`SPEC.md` §4.6–§4.8).

use crate::can::{CanError, CanFrame, CobKind, check_node, classify, cob};
use crate::messages::{ActuatorCommand, DriveFeedback, DriveMode, PfLoadSample, QuadLoadSample, VivoStep};
use crate::od;
use crate::sdo::{SdoData, SdoRequest};
use crate::wire::{Reader, round_i16, round_i32};

/// COB-ID of TPDO `n` (1..=4) of `node`.
pub fn tpdo_id(n: u8, node: u8) -> Result<u16, CanError> {
    let base = *cob::TPDO
        .get((n as usize).wrapping_sub(1))
        .ok_or(CanError::BadValue { byte: 0, value: n })?;
    Ok(base + check_node(node)? as u16)
}

/// COB-ID of RPDO `n` (1..=4) of `node`.
pub fn rpdo_id(n: u8, node: u8) -> Result<u16, CanError> {
    let base = *cob::RPDO
        .get((n as usize).wrapping_sub(1))
        .ok_or(CanError::BadValue { byte: 0, value: n })?;
    Ok(base + check_node(node)? as u16)
}

fn check_pdo(f: &CanFrame, want: CobKind, len: u8) -> Result<[u8; 8], CanError> {
    if classify(f.id) != want {
        return Err(CanError::WrongId(f.id));
    }
    f.expect(f.id, len)?;
    Ok(f.data)
}

// ---------------------------------------------------------------- drive

/// Drive RPDO1 (0x200 + node), 6 bytes: controlword (0x6040, u16) at 0,
/// target velocity (0x60FF, i32, drive velocity units) at 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveRpdo1 {
    /// Controlword.
    pub controlword: u16,
    /// Target velocity, drive units.
    pub target_velocity: i32,
}

/// Drive RPDO1 in the torque modes (0x200 + node), 4 bytes: controlword
/// (0x6040, u16) at 0, target torque (0x6071, i16, ‰ of rated torque) at 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveRpdo1Torque {
    /// Controlword.
    pub controlword: u16,
    /// Target torque, per mille of the motor's rated torque.
    pub target_torque: i16,
}

/// Drive TPDO1 (0x180 + node), 6 bytes: statusword (0x6041, u16) at 0,
/// position actual (0x6064, i32, drive position units) at 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveTpdo1 {
    /// Statusword.
    pub statusword: u16,
    /// Position actual value, drive units.
    pub position_actual: i32,
}

/// Drive TPDO2 (0x280 + node), 6 bytes: velocity actual (0x606C, i32) at 0,
/// torque actual (0x6077, i16, ‰ of rated torque) at 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveTpdo2 {
    /// Velocity actual value, drive units.
    pub velocity_actual: i32,
    /// Torque actual value, per mille of the motor's rated torque.
    pub torque_actual: i16,
}

fn six(a: [u8; 2], b: [u8; 4]) -> [u8; 8] {
    [a[0], a[1], b[0], b[1], b[2], b[3], 0, 0]
}

impl DriveRpdo1 {
    /// Encodes for `node`.
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = rpdo_id(1, node)?;
        Ok(CanFrame::from_parts(
            id,
            six(self.controlword.to_le_bytes(), self.target_velocity.to_le_bytes()),
            6,
        ))
    }
    /// Decodes (the drive's side); returns the node too.
    pub fn decode(f: &CanFrame) -> Result<(u8, DriveRpdo1), CanError> {
        let CobKind::Rpdo(1, node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = check_pdo(f, CobKind::Rpdo(1, node), 6)?;
        let mut r = Reader::new(&d);
        let v = (|| {
            Some(DriveRpdo1 {
                controlword: r.u16_le().ok()?,
                target_velocity: r.i32_le().ok()?,
            })
        })();
        v.map(|v| (node, v))
            .ok_or(CanError::WrongLength { id: f.id, len: f.len })
    }
}

impl DriveRpdo1Torque {
    /// Encodes for `node`.
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = rpdo_id(1, node)?;
        let c = self.controlword.to_le_bytes();
        let t = self.target_torque.to_le_bytes();
        Ok(CanFrame::from_parts(id, [c[0], c[1], t[0], t[1], 0, 0, 0, 0], 4))
    }
    /// Decodes (the drive's side); returns the node too.
    pub fn decode(f: &CanFrame) -> Result<(u8, DriveRpdo1Torque), CanError> {
        let CobKind::Rpdo(1, node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = check_pdo(f, CobKind::Rpdo(1, node), 4)?;
        let mut r = Reader::new(&d);
        let v = (|| {
            Some(DriveRpdo1Torque {
                controlword: r.u16_le().ok()?,
                target_torque: r.i16_le().ok()?,
            })
        })();
        v.map(|v| (node, v))
            .ok_or(CanError::WrongLength { id: f.id, len: f.len })
    }
}

impl DriveTpdo1 {
    /// Encodes for `node`.
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = tpdo_id(1, node)?;
        Ok(CanFrame::from_parts(
            id,
            six(self.statusword.to_le_bytes(), self.position_actual.to_le_bytes()),
            6,
        ))
    }
    /// Decodes; returns the node too.
    pub fn decode(f: &CanFrame) -> Result<(u8, DriveTpdo1), CanError> {
        let CobKind::Tpdo(1, node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = check_pdo(f, CobKind::Tpdo(1, node), 6)?;
        let mut r = Reader::new(&d);
        let v = (|| {
            Some(DriveTpdo1 {
                statusword: r.u16_le().ok()?,
                position_actual: r.i32_le().ok()?,
            })
        })();
        v.map(|v| (node, v))
            .ok_or(CanError::WrongLength { id: f.id, len: f.len })
    }
}

impl DriveTpdo2 {
    /// Encodes for `node`.
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let id = tpdo_id(2, node)?;
        let v = self.velocity_actual.to_le_bytes();
        let t = self.torque_actual.to_le_bytes();
        Ok(CanFrame::from_parts(id, [v[0], v[1], v[2], v[3], t[0], t[1], 0, 0], 6))
    }
    /// Decodes; returns the node too.
    pub fn decode(f: &CanFrame) -> Result<(u8, DriveTpdo2), CanError> {
        let CobKind::Tpdo(2, node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = check_pdo(f, CobKind::Tpdo(2, node), 6)?;
        let mut r = Reader::new(&d);
        let v = (|| {
            Some(DriveTpdo2 {
                velocity_actual: r.i32_le().ok()?,
                torque_actual: r.i16_le().ok()?,
            })
        })();
        v.map(|v| (node, v))
            .ok_or(CanError::WrongLength { id: f.id, len: f.len })
    }
}

/// Scaling between the drive's units and the carriage's physical units.
///
/// Position and velocity units are whatever the drive is configured for
/// (encoder counts, or the drive's own user units); the torque unit is the
/// CiA 402 one, per mille of the motor's rated torque (0x6076). The sign
/// convention is the messages' (positive pulling on the tendon); set
/// `invert` when the drive counts the other way.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveScaling {
    /// Position units (0x6064) per millimetre of carriage travel.
    pub position_units_per_mm: f64,
    /// Velocity units (0x606C, 0x60FF) per mm/s of carriage velocity.
    pub velocity_units_per_mm_s: f64,
    /// Motor rated torque (0x6076), N·m: one torque unit is a thousandth.
    pub rated_torque_nm: f64,
    /// Whether the drive's positive direction is the carriage's negative.
    pub invert: bool,
}

impl Default for DriveScaling {
    /// A ball screw of 5 mm lead with a 2:1 belt and a 2^20-count encoder,
    /// velocity in counts/s, rated torque 1 N·m (a placeholder: configure
    /// the lab's values).
    fn default() -> Self {
        let counts_per_mm = 1_048_576.0 * 2.0 / 5.0;
        DriveScaling {
            position_units_per_mm: counts_per_mm,
            velocity_units_per_mm_s: counts_per_mm,
            rated_torque_nm: 1.0,
            invert: false,
        }
    }
}

impl DriveScaling {
    fn sign(&self) -> f64 {
        if self.invert { -1.0 } else { 1.0 }
    }
    /// Drive position units → mm.
    pub fn position_mm(&self, units: i32) -> f32 {
        (self.sign() * units as f64 / self.position_units_per_mm) as f32
    }
    /// Drive velocity units → mm/s.
    pub fn velocity_mm_s(&self, units: i32) -> f32 {
        (self.sign() * units as f64 / self.velocity_units_per_mm_s) as f32
    }
    /// mm/s → drive velocity units (rounded, saturating).
    pub fn velocity_units(&self, mm_s: f32) -> i32 {
        round_i32(self.sign() * mm_s as f64 * self.velocity_units_per_mm_s)
    }
    /// mm → drive position units (rounded, saturating).
    pub fn position_units(&self, mm: f32) -> i32 {
        round_i32(self.sign() * mm as f64 * self.position_units_per_mm)
    }
    /// Torque units (‰ of rated) → N·m.
    pub fn torque_nm(&self, permille: i16) -> f32 {
        (self.sign() * permille as f64 * self.rated_torque_nm / 1000.0) as f32
    }
    /// N·m → torque units (‰ of rated; rounded, saturating).
    pub fn torque_permille(&self, nm: f32) -> i16 {
        if self.rated_torque_nm == 0.0 {
            return 0;
        }
        round_i16(self.sign() * nm as f64 * 1000.0 / self.rated_torque_nm)
    }

    /// The RPDO1 carrying `cmd` with `controlword`.
    pub fn rpdo1(&self, cmd: &ActuatorCommand, controlword: u16) -> DriveRpdo1 {
        DriveRpdo1 {
            controlword,
            target_velocity: self.velocity_units(cmd.velocity_mm_s),
        }
    }

    /// The torque-mode RPDO1 carrying `cmd`'s torque with `controlword`.
    pub fn rpdo1_torque(&self, cmd: &ActuatorCommand, controlword: u16) -> DriveRpdo1Torque {
        DriveRpdo1Torque {
            controlword,
            target_torque: self.torque_permille(cmd.torque_nm),
        }
    }

    /// The RPDO1 frame of `mode` for `node`: controlword with the target
    /// velocity (velocity modes) or the target torque (torque modes).
    pub fn rpdo1_frame(
        &self,
        mode: DriveMode,
        node: u8,
        cmd: &ActuatorCommand,
        controlword: u16,
    ) -> Result<CanFrame, CanError> {
        if mode.is_velocity() {
            self.rpdo1(cmd, controlword).encode(node)
        } else {
            self.rpdo1_torque(cmd, controlword).encode(node)
        }
    }

    /// The drive feedback of one SYNC cycle's TPDO1 and TPDO2.
    pub fn feedback(&self, t_us: u64, tpdo1: &DriveTpdo1, tpdo2: &DriveTpdo2) -> DriveFeedback {
        DriveFeedback {
            t_us,
            position_mm: self.position_mm(tpdo1.position_actual),
            velocity_mm_s: self.velocity_mm_s(tpdo2.velocity_actual),
            torque_nm: self.torque_nm(tpdo2.torque_actual),
            statusword: tpdo1.statusword,
        }
    }
}

/// The second entry of RPDO1 in `mode`: target velocity (32 bits) or
/// target torque (16 bits).
pub const fn rpdo1_target(mode: DriveMode) -> u32 {
    if mode.is_velocity() {
        od::mapping_entry(od::TARGET_VELOCITY, 0, 32)
    } else {
        od::mapping_entry(od::TARGET_TORQUE, 0, 16)
    }
}

/// Number of SDO writes [`drive_pdo_config`] returns.
pub const DRIVE_CONFIG_LEN: usize = 27;

/// The SDO writes, in order, that put `node` in `mode` and configure the
/// daemon's drive PDO mapping for it (RPDO1 = controlword + target velocity
/// 0x60FF in the velocity modes, controlword + target torque 0x6071 in the
/// torque modes; TPDO1 = statusword + position, TPDO2 = velocity + torque
/// actual in every mode, so the torque modes have the velocity feedback the
/// supervisor checks and the velocity modes the torque feedback; all
/// synchronous: acted
/// on / sent at every SYNC), as CiA 301 prescribes for changing a mapping:
/// invalidate the PDO (COB-ID bit 31), clear the mapping count (sub 0),
/// write the entries, set the count, set the transmission type, validate
/// the PDO. RPDO2..4 and TPDO3..4 are left invalid so that the drive sends
/// nothing else. Send them in pre-operational; each must be answered by a
/// download acknowledgement (an abort names the failing object).
pub fn drive_pdo_config(node: u8, mode: DriveMode) -> Result<[SdoRequest; DRIVE_CONFIG_LEN], CanError> {
    let node32 = check_node(node)? as u32;
    let mut out = [SdoRequest::read(0, 0); DRIVE_CONFIG_LEN];
    let mut i = 0;
    let mut push = |r: SdoRequest| {
        if let Some(slot) = out.get_mut(i) {
            *slot = r;
        }
        i += 1;
    };
    push(SdoRequest::write(od::MODES_OF_OPERATION, 0, SdoData::i8(mode.code())));
    // (communication index, mapping index, COB-ID, entries)
    let rpdo1 = cob::RPDO[0] as u32 + node32;
    let tpdo1 = cob::TPDO[0] as u32 + node32;
    let tpdo2 = cob::TPDO[1] as u32 + node32;
    let pdos: [(u16, u16, u32, [u32; 2]); 3] = [
        (
            od::RPDO_COMM,
            od::RPDO_MAP,
            rpdo1,
            [od::mapping_entry(od::CONTROLWORD, 0, 16), rpdo1_target(mode)],
        ),
        (
            od::TPDO_COMM,
            od::TPDO_MAP,
            tpdo1,
            [
                od::mapping_entry(od::STATUSWORD, 0, 16),
                od::mapping_entry(od::POSITION_ACTUAL, 0, 32),
            ],
        ),
        (
            od::TPDO_COMM + 1,
            od::TPDO_MAP + 1,
            tpdo2,
            [
                od::mapping_entry(od::VELOCITY_ACTUAL, 0, 32),
                od::mapping_entry(od::TORQUE_ACTUAL, 0, 16),
            ],
        ),
    ];
    for (comm, map, cob_id, entries) in pdos {
        push(SdoRequest::write(
            comm,
            od::PDO_COB_ID,
            SdoData::u32(od::PDO_INVALID | cob_id),
        ));
        push(SdoRequest::write(map, 0, SdoData::u8(0)));
        push(SdoRequest::write(map, 1, SdoData::u32(entries[0])));
        push(SdoRequest::write(map, 2, SdoData::u32(entries[1])));
        push(SdoRequest::write(map, 0, SdoData::u8(2)));
        push(SdoRequest::write(comm, od::PDO_TRANSMISSION_TYPE, SdoData::u8(1)));
        push(SdoRequest::write(comm, od::PDO_COB_ID, SdoData::u32(cob_id)));
    }
    // Unused PDOs: RPDO2..4, TPDO3..4 invalid.
    for n in 1..4u16 {
        let cob_id = cob::RPDO[n as usize] as u32 + node32;
        push(SdoRequest::write(
            od::RPDO_COMM + n,
            od::PDO_COB_ID,
            SdoData::u32(od::PDO_INVALID | cob_id),
        ));
    }
    for n in 2..4u16 {
        let cob_id = cob::TPDO[n as usize] as u32 + node32;
        push(SdoRequest::write(
            od::TPDO_COMM + n,
            od::PDO_COB_ID,
            SdoData::u32(od::PDO_INVALID | cob_id),
        ));
    }
    debug_assert_eq!(i, DRIVE_CONFIG_LEN);
    Ok(out)
}

// ---------------------------------------------------------------- DAQ

/// The DAQ board's samples when it streams as a CANopen node instead of
/// over serial (`SPEC.md` §4.8). Time stamps are not carried: the receiver
/// stamps each sample at reception (or at the SYNC it follows).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DaqPdo {
    /// TPDO1 (0x180 + node), 8 bytes: force_n f32 at 0, seq u32 at 4.
    Quad {
        /// Sample counter.
        seq: u32,
        /// Tension, N.
        force_n: f32,
    },
    /// TPDO2 (0x280 + node), 8 bytes: M-L, A-P, S-I as i16 in 0.1 N at 0, 2,
    /// 4; low 16 bits of the sample counter (u16) at 6.
    Pf {
        /// Low 16 bits of the sample counter.
        seq: u16,
        /// M-L, 0.1 N.
        ml_dn: i16,
        /// A-P, 0.1 N.
        ap_dn: i16,
        /// S-I, 0.1 N.
        si_dn: i16,
    },
    /// TPDO3 (0x380 + node), 8 bytes: cycle u16 at 0, step u16 at 2,
    /// steps_per_cycle u16 at 4, flexion command i16 in 0.01° at 6.
    Step {
        /// Profile cycle (low 16 bits).
        cycle: u16,
        /// Step within the cycle.
        step: u16,
        /// Steps per cycle.
        steps_per_cycle: u16,
        /// Flexion command, 0.01°.
        flexion_cdeg: i16,
    },
}

impl DaqPdo {
    /// From a quadriceps sample (its time stamp is not carried).
    pub fn from_quad(s: &QuadLoadSample) -> DaqPdo {
        DaqPdo::Quad {
            seq: s.seq,
            force_n: s.force_n,
        }
    }
    /// From a P-F sample: rounded to 0.1 N, saturating at ±3276.7 N.
    pub fn from_pf(s: &PfLoadSample) -> DaqPdo {
        let dn = |v: f32| round_i16(v as f64 * 10.0);
        DaqPdo::Pf {
            seq: s.seq as u16,
            ml_dn: dn(s.ml_n),
            ap_dn: dn(s.ap_n),
            si_dn: dn(s.si_n),
        }
    }
    /// From a VIVO step (counters truncated to 16 bits, flexion to 0.01°).
    pub fn from_step(s: &VivoStep) -> DaqPdo {
        DaqPdo::Step {
            cycle: s.cycle as u16,
            step: s.step as u16,
            steps_per_cycle: s.steps_per_cycle as u16,
            flexion_cdeg: round_i16(s.flexion_cmd_deg as f64 * 100.0),
        }
    }
    /// As a quadriceps sample stamped `t_us`, if this is one.
    pub fn quad(&self, t_us: u64) -> Option<QuadLoadSample> {
        match *self {
            DaqPdo::Quad { seq, force_n } => Some(QuadLoadSample { seq, t_us, force_n }),
            _ => None,
        }
    }
    /// As a P-F sample stamped `t_us` (seq is the 16-bit counter), if this is one.
    pub fn pf(&self, t_us: u64) -> Option<PfLoadSample> {
        match *self {
            DaqPdo::Pf {
                seq,
                ml_dn,
                ap_dn,
                si_dn,
            } => Some(PfLoadSample {
                seq: seq as u32,
                t_us,
                ml_n: ml_dn as f32 / 10.0,
                ap_n: ap_dn as f32 / 10.0,
                si_n: si_dn as f32 / 10.0,
            }),
            _ => None,
        }
    }
    /// As a VIVO step stamped `t_us`, if this is one.
    pub fn step(&self, t_us: u64) -> Option<VivoStep> {
        match *self {
            DaqPdo::Step {
                cycle,
                step,
                steps_per_cycle,
                flexion_cdeg,
            } => Some(VivoStep {
                t_us,
                cycle: cycle as u32,
                step: step as u32,
                steps_per_cycle: steps_per_cycle as u32,
                flexion_cmd_deg: flexion_cdeg as f32 / 100.0,
            }),
            _ => None,
        }
    }

    /// Encodes as a TPDO of DAQ node `node`.
    pub fn encode(&self, node: u8) -> Result<CanFrame, CanError> {
        let (n, data) = match *self {
            DaqPdo::Quad { seq, force_n } => {
                let f = force_n.to_le_bytes();
                let s = seq.to_le_bytes();
                (1, [f[0], f[1], f[2], f[3], s[0], s[1], s[2], s[3]])
            }
            DaqPdo::Pf {
                seq,
                ml_dn,
                ap_dn,
                si_dn,
            } => {
                let (m, a, s, q) = (
                    ml_dn.to_le_bytes(),
                    ap_dn.to_le_bytes(),
                    si_dn.to_le_bytes(),
                    seq.to_le_bytes(),
                );
                (2, [m[0], m[1], a[0], a[1], s[0], s[1], q[0], q[1]])
            }
            DaqPdo::Step {
                cycle,
                step,
                steps_per_cycle,
                flexion_cdeg,
            } => {
                let (c, s, p, x) = (
                    cycle.to_le_bytes(),
                    step.to_le_bytes(),
                    steps_per_cycle.to_le_bytes(),
                    flexion_cdeg.to_le_bytes(),
                );
                (3, [c[0], c[1], s[0], s[1], p[0], p[1], x[0], x[1]])
            }
        };
        Ok(CanFrame::from_parts(tpdo_id(n, node)?, data, 8))
    }

    /// Decodes a DAQ TPDO; returns the node too.
    pub fn decode(f: &CanFrame) -> Result<(u8, DaqPdo), CanError> {
        let CobKind::Tpdo(n, node) = classify(f.id) else {
            return Err(CanError::WrongId(f.id));
        };
        let d = check_pdo(f, CobKind::Tpdo(n, node), 8)?;
        let u16_at = |i: usize| u16::from_le_bytes([d[i], d[i + 1]]);
        let i16_at = |i: usize| i16::from_le_bytes([d[i], d[i + 1]]);
        let pdo = match n {
            1 => DaqPdo::Quad {
                force_n: f32::from_le_bytes([d[0], d[1], d[2], d[3]]),
                seq: u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
            },
            2 => DaqPdo::Pf {
                ml_dn: i16_at(0),
                ap_dn: i16_at(2),
                si_dn: i16_at(4),
                seq: u16_at(6),
            },
            3 => DaqPdo::Step {
                cycle: u16_at(0),
                step: u16_at(2),
                steps_per_cycle: u16_at(4),
                flexion_cdeg: i16_at(6),
            },
            _ => return Err(CanError::WrongId(f.id)),
        };
        Ok((node, pdo))
    }
}

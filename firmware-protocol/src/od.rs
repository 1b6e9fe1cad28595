//! Object dictionary indices the daemon reads or writes (CiA 301
//! communication area and CiA 402 drive profile), in one place so that
//! `SPEC.md` §4.7 and the code cannot drift apart.

/// Device type (UNSIGNED32, ro).
pub const DEVICE_TYPE: u16 = 0x1000;
/// Error register (UNSIGNED8, ro).
pub const ERROR_REGISTER: u16 = 0x1001;
/// COB-ID SYNC message (UNSIGNED32).
pub const COB_ID_SYNC: u16 = 0x1005;
/// Communication cycle period, µs (UNSIGNED32).
pub const COMMUNICATION_CYCLE_PERIOD: u16 = 0x1006;
/// COB-ID EMCY (UNSIGNED32).
pub const COB_ID_EMCY: u16 = 0x1014;
/// Consumer heartbeat time (ARRAY of UNSIGNED32: node << 16 | ms).
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
/// Producer heartbeat time, ms (UNSIGNED16).
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
/// Identity object (RECORD: vendor, product, revision, serial).
pub const IDENTITY: u16 = 0x1018;
/// RPDO1 communication parameter; RPDO n is `+ n − 1`.
pub const RPDO_COMM: u16 = 0x1400;
/// RPDO1 mapping parameter; RPDO n is `+ n − 1`.
pub const RPDO_MAP: u16 = 0x1600;
/// TPDO1 communication parameter; TPDO n is `+ n − 1`.
pub const TPDO_COMM: u16 = 0x1800;
/// TPDO1 mapping parameter; TPDO n is `+ n − 1`.
pub const TPDO_MAP: u16 = 0x1A00;

/// PDO communication parameter sub-index: COB-ID (bit 31 = PDO invalid).
pub const PDO_COB_ID: u8 = 1;
/// PDO communication parameter sub-index: transmission type (1 = every SYNC).
pub const PDO_TRANSMISSION_TYPE: u8 = 2;
/// COB-ID bit 31: PDO does not exist / is not valid.
pub const PDO_INVALID: u32 = 1 << 31;

/// Error code (UNSIGNED16, ro): last drive error.
pub const ERROR_CODE: u16 = 0x603F;
/// Controlword (UNSIGNED16, rw).
pub const CONTROLWORD: u16 = 0x6040;
/// Statusword (UNSIGNED16, ro).
pub const STATUSWORD: u16 = 0x6041;
/// Quick stop option code (INTEGER16).
pub const QUICK_STOP_OPTION_CODE: u16 = 0x605A;
/// Shutdown option code (INTEGER16): 0 disable drive function, 1 slow down ramp.
pub const SHUTDOWN_OPTION_CODE: u16 = 0x605B;
/// Disable operation option code (INTEGER16): 0 disable drive function, 1 slow down ramp.
pub const DISABLE_OPERATION_OPTION_CODE: u16 = 0x605C;
/// Fault reaction option code (INTEGER16): 0 disable drive function, 1 slow down ramp, 2 quick stop ramp.
pub const FAULT_REACTION_OPTION_CODE: u16 = 0x605E;
/// Modes of operation (INTEGER8, rw): see [`crate::DriveMode`].
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// Modes of operation display (INTEGER8, ro).
pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
/// Position actual value (INTEGER32, position units).
pub const POSITION_ACTUAL: u16 = 0x6064;
/// Velocity actual value (INTEGER32, velocity units).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// Target torque (INTEGER16, per mille of rated torque).
pub const TARGET_TORQUE: u16 = 0x6071;
/// Motor rated torque (UNSIGNED32, mN·m).
pub const MOTOR_RATED_TORQUE: u16 = 0x6076;
/// Torque actual value (INTEGER16, per mille of rated torque).
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// Profile acceleration (UNSIGNED32).
pub const PROFILE_ACCELERATION: u16 = 0x6083;
/// Profile deceleration (UNSIGNED32).
pub const PROFILE_DECELERATION: u16 = 0x6084;
/// Quick stop deceleration (UNSIGNED32).
pub const QUICK_STOP_DECELERATION: u16 = 0x6085;
/// Interpolation time period (RECORD): sub 1 value (UNSIGNED8), sub 2
/// index (INTEGER8): period = value × 10^index s.
pub const INTERPOLATION_TIME_PERIOD: u16 = 0x60C2;
/// Target velocity (INTEGER32, velocity units).
pub const TARGET_VELOCITY: u16 = 0x60FF;

/// A PDO mapping entry: `index << 16 | sub << 8 | bit length`.
pub const fn mapping_entry(index: u16, sub: u8, bits: u8) -> u32 {
    (index as u32) << 16 | (sub as u32) << 8 | bits as u32
}

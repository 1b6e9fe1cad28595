//! Message types: one plain `Copy` struct per thing a device says or is told.
//!
//! Units are fixed by the field names (`_n` newtons, `_nm` newton-metres,
//! `_mm` millimetres, `_deg` degrees, `_us` microseconds). Time stamps are
//! microseconds of rig time: the producing device's clock, which on the
//! simulated rig is simulation time.
//!
//! Axes of the knee frames follow the study's convention (see `SPEC.md`):
//! x medial-lateral (positive lateral), y anterior-posterior (positive
//! anterior), z superior-inferior (positive superior).

/// Serde derive, only when the `serde` feature is on.
macro_rules! message {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
        pub struct $name { $($(#[$fm])* pub $f: $t),* }
    };
}

message! {
    /// One sample of the uniaxial (tension) load cell between the actuator and
    /// the quadriceps tendon clamp: the feedback of the force loop.
    pub struct QuadLoadSample {
        /// Sample counter of the DAQ, wrapping; a gap means a lost sample.
        pub seq: u32,
        /// Sample time, rig clock.
        pub t_us: u64,
        /// Tension, positive pulling on the tendon.
        pub force_n: f32,
    }
}

message! {
    /// One sample of the triaxial piezoelectric cell under the patella button:
    /// the force the femur exerts on the patella, in the patella's frame.
    pub struct PfLoadSample {
        /// Sample counter of the DAQ, wrapping.
        pub seq: u32,
        /// Sample time, rig clock.
        pub t_us: u64,
        /// Medial-lateral component, positive lateral.
        pub ml_n: f32,
        /// Anterior-posterior component, positive anterior.
        pub ap_n: f32,
        /// Superior-inferior component, positive superior.
        pub si_n: f32,
    }
}

impl PfLoadSample {
    /// Magnitude of the P-F force.
    pub fn resultant_n(&self) -> f32 {
        let s = self.ml_n * self.ml_n + self.ap_n * self.ap_n + self.si_n * self.si_n;
        sqrt_f32(s)
    }
}

message! {
    /// A stepping command announced by the VIVO: the simulator has moved to
    /// step `step` of cycle `cycle` of its profile. The quadriceps profile is
    /// phase-locked to these.
    pub struct VivoStep {
        /// Time the step was announced, rig clock.
        pub t_us: u64,
        /// Profile cycle, counting from 0. A step with `cycle` equal to the
        /// profile's cycle count and `step == 0` marks the end of the profile.
        pub cycle: u32,
        /// Step within the cycle, `0..steps_per_cycle`.
        pub step: u32,
        /// Steps in one profile cycle (nonzero).
        pub steps_per_cycle: u32,
        /// Flexion the VIVO's profile commands at this step.
        pub flexion_cmd_deg: f32,
    }
}

impl VivoStep {
    /// Phase of this step in cycles since the start of the profile
    /// (`cycle + step / steps_per_cycle`); `None` when `steps_per_cycle` is 0.
    pub fn phase(&self) -> Option<f64> {
        if self.steps_per_cycle == 0 {
            return None;
        }
        Some(self.cycle as f64 + self.step as f64 / self.steps_per_cycle as f64)
    }
}

message! {
    /// Forces and moments, resolved at the virtual knee centre (x M-L, y A-P,
    /// z S-I).
    pub struct Wrench {
        /// Force along x (M-L).
        pub fx_n: f32,
        /// Force along y (A-P).
        pub fy_n: f32,
        /// Force along z (S-I); compression of the tibia is negative.
        pub fz_n: f32,
        /// Moment about x (flexion-extension).
        pub mx_nm: f32,
        /// Moment about y (adduction-abduction).
        pub my_nm: f32,
        /// Moment about z (internal-external).
        pub mz_nm: f32,
    }
}

message! {
    /// Joint coordinates in the Grood–Suntay three-cylinder chain.
    pub struct JointCoords {
        /// Flexion (+) / extension about the femoral M-L axis.
        pub flexion_deg: f32,
        /// Adduction (varus, +) / abduction about the floating axis.
        pub varus_deg: f32,
        /// Internal (+) / external rotation about the tibial S-I axis.
        pub internal_deg: f32,
        /// Translation along the femoral M-L axis, positive lateral.
        pub ml_mm: f32,
        /// Translation along the floating axis, positive anterior.
        pub ap_mm: f32,
        /// Translation along the tibial S-I axis, positive superior.
        pub si_mm: f32,
    }
}

impl From<[f32; 6]> for Wrench {
    /// `[fx, fy, fz, mx, my, mz]` (N, N·m).
    fn from([fx_n, fy_n, fz_n, mx_nm, my_nm, mz_nm]: [f32; 6]) -> Self {
        Wrench {
            fx_n,
            fy_n,
            fz_n,
            mx_nm,
            my_nm,
            mz_nm,
        }
    }
}

impl From<Wrench> for [f32; 6] {
    fn from(w: Wrench) -> Self {
        [w.fx_n, w.fy_n, w.fz_n, w.mx_nm, w.my_nm, w.mz_nm]
    }
}

impl From<[f32; 6]> for JointCoords {
    /// `[flexion, varus, internal, ml, ap, si]` (degrees, mm), the chain's
    /// order.
    fn from([flexion_deg, varus_deg, internal_deg, ml_mm, ap_mm, si_mm]: [f32; 6]) -> Self {
        JointCoords {
            flexion_deg,
            varus_deg,
            internal_deg,
            ml_mm,
            ap_mm,
            si_mm,
        }
    }
}

impl From<JointCoords> for [f32; 6] {
    fn from(k: JointCoords) -> Self {
        [k.flexion_deg, k.varus_deg, k.internal_deg, k.ml_mm, k.ap_mm, k.si_mm]
    }
}

message! {
    /// The VIVO's state: its tibial 6-axis load cell and its stage kinematics.
    pub struct VivoState {
        /// Sample counter, wrapping.
        pub seq: u32,
        /// Sample time, rig clock.
        pub t_us: u64,
        /// Tibial load cell, transformed to the virtual knee centre.
        pub tibial_load: Wrench,
        /// Stage kinematics (the simulator's Grood–Suntay chain).
        pub kinematics: JointCoords,
    }
}

/// The rigid bodies carrying tracker marker arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
#[repr(u8)]
pub enum RigidBody {
    /// Femoral fixture (upper stage).
    #[default]
    Femur = 0,
    /// Tibial fixture (lower stage).
    Tibia = 1,
    /// Patella fixture.
    Patella = 2,
}

impl RigidBody {
    /// All bodies, in wire order.
    pub const ALL: [RigidBody; 3] = [RigidBody::Femur, RigidBody::Tibia, RigidBody::Patella];

    /// Lower-case name, as used in topics and configs.
    pub const fn name(self) -> &'static str {
        match self {
            RigidBody::Femur => "femur",
            RigidBody::Tibia => "tibia",
            RigidBody::Patella => "patella",
        }
    }

    /// Index into arrays ordered as [`RigidBody::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The body with wire code `code`, if any.
    pub const fn from_code(code: u8) -> Option<RigidBody> {
        match code {
            0 => Some(RigidBody::Femur),
            1 => Some(RigidBody::Tibia),
            2 => Some(RigidBody::Patella),
            _ => None,
        }
    }
}

message! {
    /// A rigid-body pose in the tracker's frame.
    pub struct Pose {
        /// Unit quaternion, `[w, x, y, z]`.
        pub q_wxyz: [f32; 4],
        /// Translation, millimetres.
        pub t_mm: [f32; 3],
    }
}

message! {
    /// One rigid body of one tracker frame (100 Hz on the rig).
    pub struct TrackerFrame {
        /// Tracker frame number; all bodies of one frame share it.
        pub frame: u32,
        /// Frame time, rig clock.
        pub t_us: u64,
        /// Which marker array.
        pub body: RigidBody,
        /// Whether the tracker determined the pose; when `false` ("not
        /// visible", too few markers seen) `pose` and `rms_mm` carry no meaning.
        pub visible: bool,
        /// The body's pose.
        pub pose: Pose,
        /// RMS marker fit error of the pose.
        pub rms_mm: f32,
    }
}

/// CiA 402 modes of operation the daemon may run the drive in (values are
/// those of object 0x6060).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[repr(i8)]
pub enum DriveMode {
    /// Profile velocity (3); `"pv"` in configs.
    #[cfg_attr(feature = "serde", serde(alias = "pv"))]
    ProfileVelocity = 3,
    /// Profile torque (4); `"tq"` in configs.
    #[cfg_attr(feature = "serde", serde(alias = "tq"))]
    ProfileTorque = 4,
    /// Cyclic synchronous velocity (9), the default; `"csv"` in configs.
    #[default]
    #[cfg_attr(feature = "serde", serde(alias = "csv"))]
    CyclicSyncVelocity = 9,
    /// Cyclic synchronous torque (10); `"cst"` in configs.
    #[cfg_attr(feature = "serde", serde(alias = "cst"))]
    CyclicSyncTorque = 10,
}

message! {
    /// What the daemon tells the quadriceps actuator each loop tick.
    pub struct ActuatorCommand {
        /// Command counter, wrapping.
        pub seq: u32,
        /// Time the command was issued, rig clock.
        pub t_us: u64,
        /// Carriage velocity target along the line of action, positive
        /// pulling (increasing quadriceps tension): the command of the
        /// velocity modes.
        pub velocity_mm_s: f32,
        /// Motor torque target, positive pulling: the command of the
        /// torque modes (0 in the velocity modes).
        pub torque_nm: f32,
    }
}

message! {
    /// What the servo drive reports back each SYNC.
    pub struct DriveFeedback {
        /// Time of the feedback, rig clock.
        pub t_us: u64,
        /// Carriage position along the line of action, positive pulling.
        pub position_mm: f32,
        /// Carriage velocity, positive pulling.
        pub velocity_mm_s: f32,
        /// Motor torque.
        pub torque_nm: f32,
        /// CiA 402 statusword (object 0x6041).
        pub statusword: u16,
    }
}

/// Which device a fault came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
#[repr(u8)]
pub enum FaultSource {
    /// The quadriceps servo drive.
    #[default]
    Drive = 0,
    /// The DAQ board (load cells, VIVO sync).
    Daq = 1,
    /// The optical tracker bridge.
    Tracker = 2,
    /// The VIVO simulator.
    Vivo = 3,
    /// A communication link.
    Link = 4,
}

message! {
    /// A fault a device reports (on CAN, an EMCY).
    pub struct DeviceFault {
        /// Time of the fault, rig clock.
        pub t_us: u64,
        /// Reporting device.
        pub source: FaultSource,
        /// Device-specific error code (CiA 301 EMCY error code for drives).
        pub code: u16,
        /// CiA 301 error register (object 0x1001).
        pub register: u8,
    }
}

/// CiA 402 statusword bits (object 0x6041) used across the project.
pub mod statusword {
    /// Ready to switch on.
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    /// Switched on.
    pub const SWITCHED_ON: u16 = 1 << 1;
    /// Operation enabled.
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    /// Fault.
    pub const FAULT: u16 = 1 << 3;
    /// Voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Quick stop (active low: 0 means quick stop active).
    pub const QUICK_STOP: u16 = 1 << 5;
    /// Switch on disabled.
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    /// Warning.
    pub const WARNING: u16 = 1 << 7;
    /// Remote (controlword is obeyed).
    pub const REMOTE: u16 = 1 << 9;
    /// Internal limit active (here: a travel limit is hit).
    pub const INTERNAL_LIMIT: u16 = 1 << 11;

    /// Statusword of a drive in "operation enabled".
    pub const STATE_OPERATION_ENABLED: u16 =
        READY_TO_SWITCH_ON | SWITCHED_ON | OPERATION_ENABLED | VOLTAGE_ENABLED | QUICK_STOP;
    /// Statusword of a drive in "switch on disabled".
    pub const STATE_SWITCH_ON_DISABLED: u16 = SWITCH_ON_DISABLED | VOLTAGE_ENABLED | QUICK_STOP;
}

/// `f32::sqrt` without `std` (Newton's method from a bit-level guess; exact
/// to an ulp or two for the magnitudes of forces).
fn sqrt_f32(x: f32) -> f32 {
    if x <= 0.0 || x.is_nan() || x.is_infinite() {
        return if x == 0.0 || x.is_infinite() { x } else { f32::NAN };
    }
    let mut y = f32::from_bits((x.to_bits() >> 1) + 0x1fbd_1df5);
    for _ in 0..4 {
        y = 0.5 * (y + x / y);
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resultant_is_euclidean_norm() {
        let s = PfLoadSample {
            ml_n: 3.0,
            ap_n: 4.0,
            si_n: 12.0,
            ..Default::default()
        };
        assert!((s.resultant_n() - 13.0).abs() < 1e-4);
        let z = PfLoadSample::default();
        assert_eq!(z.resultant_n(), 0.0);
    }

    #[test]
    fn step_phase_counts_cycles() {
        let s = VivoStep {
            cycle: 2,
            step: 250,
            steps_per_cycle: 1000,
            ..Default::default()
        };
        assert_eq!(s.phase(), Some(2.25));
        let bad = VivoStep {
            steps_per_cycle: 0,
            ..Default::default()
        };
        assert_eq!(bad.phase(), None);
    }

    #[test]
    fn body_codes_round_trip() {
        for b in RigidBody::ALL {
            assert_eq!(RigidBody::from_code(b as u8), Some(b));
        }
        assert_eq!(RigidBody::from_code(3), None);
    }
}

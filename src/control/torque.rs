//! The force loop's output in the drive's torque modes (profile torque,
//! cyclic synchronous torque): a force command turned into a motor torque
//! through the drive train's statics.
//!
//! In a velocity mode the PID's output is a carriage velocity and the
//! drive's own velocity loop makes the force. In a torque mode there is no
//! velocity loop: the force PID runs in the force domain, its output a
//! carriage force command
//!
//! `F_cmd = F_sp (feed-forward, ff0 = 1) + ff1·dF_sp/dt + kp·e + ki·∫e + kd·de/dt`
//!
//! (newtons; the same [`Pid`](super::pid::Pid) with gains in N/N, N/(N·s)
//! and s), and the statics of the belt and ball screw give the motor torque
//! that pulls with that force:
//!
//! `τ = F_cmd · lead / (2π · η · belt ratio) + τ_c · tanh(v / v_s)`,
//!
//! clamped to `[min_nm, max_nm]` from `[hardware.drive.torque]`; the second
//! term compensates the train's Coulomb friction `τ_c` (referred to the
//! motor) in the direction of the carriage's measured velocity `v` (the
//! drive's velocity feedback), smoothed over `v_s`. The feed-forward carries
//! the load; the PID corrects what the statics miss (friction error,
//! efficiency, the strap-and-carriage dynamics: its derivative term damps
//! the carriage's inertia against the strap's stiffness).

use super::pid::PidParams;
use crate::hardware::config::TorqueSection;
use std::f64::consts::PI;

/// The statics of the drive train from carriage force to motor torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveTrain {
    /// Ball screw lead (mm per screw turn).
    pub screw_lead_mm: f64,
    /// Belt reduction (motor turns per screw turn).
    pub belt_ratio: f64,
    /// Mechanical efficiency of belt and screw (0–1].
    pub efficiency: f64,
    /// Largest pulling torque commanded (N·m).
    pub max_nm: f64,
    /// Largest pushing torque commanded (N·m, ≤ 0).
    pub min_nm: f64,
    /// Coulomb friction referred to the motor, compensated (N·m).
    pub coulomb_friction_nm: f64,
    /// Carriage speed over which the compensation changes sign (mm/s).
    pub friction_smoothing_mm_s: f64,
}

impl DriveTrain {
    /// Motor N·m per newton of carriage force.
    pub fn nm_per_n(&self) -> f64 {
        self.screw_lead_mm * 1e-3 / (2.0 * PI * self.efficiency * self.belt_ratio)
    }

    /// The motor torque that pulls with `force_n` while the carriage moves
    /// at `carriage_mm_s`, within the limits (`NaN` gives no torque).
    pub fn torque_nm(&self, force_n: f64, carriage_mm_s: f64) -> f64 {
        let friction = if carriage_mm_s.is_finite() {
            self.coulomb_friction_nm * (carriage_mm_s / self.friction_smoothing_mm_s).tanh()
        } else {
            0.0
        };
        let t = force_n * self.nm_per_n() + friction;
        if t.is_nan() {
            0.0
        } else {
            t.clamp(self.min_nm, self.max_nm)
        }
    }
}

/// What the loop needs to command a torque mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueOutput {
    /// The force-domain PID (output: carriage force command, N).
    pub pid: PidParams,
    /// The drive train's statics.
    pub train: DriveTrain,
}

impl TorqueOutput {
    /// From `[hardware.drive.torque]`.
    pub fn from_section(t: &TorqueSection) -> Self {
        TorqueOutput {
            pid: PidParams {
                kp: t.kp,
                ki: t.ki,
                kd: t.kd,
                d_filter_hz: t.d_filter_hz,
                ff0: 1.0,
                ff1: t.ff1_s,
                out_max_mm_s: t.force_max_n,
                rate_max_mm_s2: t.force_rate_max_n_s,
            },
            train: DriveTrain {
                screw_lead_mm: t.screw_lead_mm,
                belt_ratio: t.belt_ratio,
                efficiency: t.efficiency,
                max_nm: t.max_nm,
                min_nm: t.min_nm,
                coulomb_friction_nm: t.coulomb_friction_nm,
                friction_smoothing_mm_s: t.friction_smoothing_mm_s,
            },
        }
    }
}

/// What the loop's output is.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LoopOutput {
    /// A carriage velocity (the velocity modes and the simulated rig).
    #[default]
    Velocity,
    /// A motor torque (the drive's torque modes).
    Torque(TorqueOutput),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statics_match_the_drive_train() {
        let t = TorqueOutput::from_section(&TorqueSection::default()).train;
        // 5 mm lead, 2:1 belt, 90 %: 500 N needs 500·0.005/(2π·0.9·2) N·m.
        let want = 500.0 * 0.005 / (2.0 * PI * 0.9 * 2.0);
        assert!((t.torque_nm(500.0, 0.0) - want).abs() < 1e-12);
        assert_eq!(t.torque_nm(1e9, 0.0), t.max_nm);
        assert_eq!(t.torque_nm(-1e9, 0.0), t.min_nm);
        assert_eq!(t.torque_nm(f64::NAN, 0.0), 0.0);
        // Friction compensated in the direction of motion, not at rest.
        let fast = t.torque_nm(500.0, 100.0) - want;
        assert!((fast - t.coulomb_friction_nm).abs() < 1e-6, "{fast}");
        assert!((t.torque_nm(500.0, -100.0) - want + t.coulomb_friction_nm).abs() < 1e-6);
        assert_eq!(t.torque_nm(500.0, f64::NAN), want);
    }

    #[test]
    fn the_statics_agree_with_the_simulated_drive() {
        // The simulated drive holds a load F with F·mm_per_rad/η: the same.
        let d = sim_backend::drive::DriveParams::default();
        let t = TorqueOutput::from_section(&TorqueSection::default()).train;
        let sim = 800.0 * d.mm_per_rad() * 1e-3 / d.efficiency;
        assert!((t.torque_nm(800.0, 0.0) - sim).abs() < 1e-9);
        assert_eq!(t.coulomb_friction_nm, d.coulomb_friction_nm);
    }
}

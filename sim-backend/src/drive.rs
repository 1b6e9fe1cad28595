//! The quadriceps actuator's drive train: a servo drive with an inner
//! velocity loop of limited bandwidth and torque limit (or, in the torque
//! modes, a torque command straight to the motor, the velocity loop
//! bypassed), the motor, a belt
//! reduction, a ball screw with its lead, efficiency, inertia and friction,
//! the carriage and its travel limits, and a holding brake when disabled.
//!
//! One degree of freedom, integrated in the motor angle with semi-implicit
//! Euler; the stability bound of the explicit velocity loop is checked by
//! [`DriveParams::validate`].

use crate::error::ParamError;
use firmware_protocol::statusword;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Physical parameters of the drive train.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveParams {
    /// Rotor inertia of the servo motor (kg·m²).
    pub motor_inertia_kgm2: f64,
    /// Inertia of the motor-side pulley (kg·m²).
    pub motor_pulley_inertia_kgm2: f64,
    /// Inertia of the screw and its pulley, about the screw axis (kg·m²).
    pub screw_inertia_kgm2: f64,
    /// Mass of the carriage, load cell and clamp (kg).
    pub carriage_mass_kg: f64,
    /// Belt reduction, motor turns per screw turn.
    pub belt_ratio: f64,
    /// Ball screw lead (mm per screw turn).
    pub screw_lead_mm: f64,
    /// Mechanical efficiency of belt and screw (0–1].
    pub efficiency: f64,
    /// Coulomb friction torque, referred to the motor (N·m).
    pub coulomb_friction_nm: f64,
    /// Viscous friction, referred to the motor (N·m per rad/s).
    pub viscous_friction_nm_s: f64,
    /// Motor speed below which Coulomb friction is regularised (rad/s).
    pub friction_smoothing_rad_s: f64,
    /// Peak torque the drive delivers (N·m).
    pub torque_limit_nm: f64,
    /// Bandwidth of the drive's velocity loop (Hz).
    pub velocity_loop_hz: f64,
    /// Velocity command limit of the drive (mm/s at the carriage).
    pub max_velocity_mm_s: f64,
    /// Lower end of travel (mm, carriage position).
    pub travel_min_mm: f64,
    /// Upper end of travel (mm).
    pub travel_max_mm: f64,
    /// Stiffness of the end stops (N/mm).
    pub end_stop_stiffness_n_per_mm: f64,
    /// Whether a holding brake locks the motor while the drive is disabled.
    pub holding_brake: bool,
}

impl Default for DriveParams {
    /// An AKM2x-class servo on a 2:1 belt and a 5 mm lead ball screw.
    fn default() -> Self {
        DriveParams {
            motor_inertia_kgm2: 0.6e-4,
            motor_pulley_inertia_kgm2: 0.15e-4,
            screw_inertia_kgm2: 0.8e-4,
            carriage_mass_kg: 1.5,
            belt_ratio: 2.0,
            screw_lead_mm: 5.0,
            efficiency: 0.9,
            coulomb_friction_nm: 0.02,
            viscous_friction_nm_s: 2e-4,
            friction_smoothing_rad_s: 0.5,
            torque_limit_nm: 2.5,
            velocity_loop_hz: 80.0,
            max_velocity_mm_s: 100.0,
            travel_min_mm: -150.0,
            travel_max_mm: 150.0,
            end_stop_stiffness_n_per_mm: 1000.0,
            holding_brake: true,
        }
    }
}

impl DriveParams {
    /// Carriage millimetres per motor radian.
    pub fn mm_per_rad(&self) -> f64 {
        self.screw_lead_mm / (2.0 * PI * self.belt_ratio)
    }

    /// Inertia of the whole train referred to the motor (kg·m²).
    pub fn reflected_inertia_kgm2(&self) -> f64 {
        let r_m = self.mm_per_rad() * 1e-3;
        self.motor_inertia_kgm2
            + self.motor_pulley_inertia_kgm2
            + self.screw_inertia_kgm2 / (self.belt_ratio * self.belt_ratio)
            + self.carriage_mass_kg * r_m * r_m
    }

    /// Check ranges and the explicit integration bound for step `dt_s`.
    pub fn validate(&self, dt_s: f64) -> Result<(), ParamError> {
        let positive = [
            ("sim.drive.motor_inertia_kgm2", self.motor_inertia_kgm2),
            ("sim.drive.belt_ratio", self.belt_ratio),
            ("sim.drive.screw_lead_mm", self.screw_lead_mm),
            ("sim.drive.efficiency", self.efficiency),
            ("sim.drive.torque_limit_nm", self.torque_limit_nm),
            ("sim.drive.velocity_loop_hz", self.velocity_loop_hz),
            ("sim.drive.max_velocity_mm_s", self.max_velocity_mm_s),
            ("sim.drive.friction_smoothing_rad_s", self.friction_smoothing_rad_s),
        ];
        for (key, v) in positive {
            ParamError::require(key, v, v.is_finite() && v > 0.0, "must be a positive number")?;
        }
        ParamError::require(
            "sim.drive.efficiency",
            self.efficiency,
            self.efficiency <= 1.0,
            "must be at most 1",
        )?;
        ParamError::require(
            "sim.drive.travel_max_mm",
            self.travel_max_mm,
            self.travel_max_mm > self.travel_min_mm,
            "must exceed sim.drive.travel_min_mm",
        )?;
        // Proportional velocity gain kp = J·ω: explicit Euler needs ω·dt well
        // below 2; we demand 0.5 for accuracy.
        let w = 2.0 * PI * self.velocity_loop_hz;
        ParamError::require(
            "sim.drive.velocity_loop_hz",
            self.velocity_loop_hz,
            w * dt_s <= 0.5,
            "too high for the physics step (2π·f·dt must stay ≤ 0.5)",
        )?;
        // End stops: ω_n·dt ≤ 0.5 as well.
        let k = self.end_stop_stiffness_n_per_mm * 1e3 * (self.mm_per_rad() * 1e-3).powi(2);
        let wn = (k / self.reflected_inertia_kgm2()).sqrt();
        ParamError::require(
            "sim.drive.end_stop_stiffness_n_per_mm",
            self.end_stop_stiffness_n_per_mm,
            wn * dt_s <= 0.5,
            "too stiff for the physics step",
        )
    }
}

/// The drive train's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveState {
    /// Motor angle from the zero of the carriage (rad).
    pub angle_rad: f64,
    /// Motor speed (rad/s).
    pub speed_rad_s: f64,
    /// Velocity-loop integrator (rad).
    pub integrator: f64,
    /// Torque the drive applied in the last step (N·m).
    pub torque_nm: f64,
    /// Whether the power stage is enabled.
    pub enabled: bool,
    /// Whether the carriage is on an end stop.
    pub at_limit: bool,
}

impl DriveState {
    /// Carriage position (mm, positive pulling).
    pub fn position_mm(&self, p: &DriveParams) -> f64 {
        self.angle_rad * p.mm_per_rad()
    }

    /// Carriage velocity (mm/s).
    pub fn velocity_mm_s(&self, p: &DriveParams) -> f64 {
        self.speed_rad_s * p.mm_per_rad()
    }

    /// CiA 402 statusword for this state.
    pub fn statusword(&self) -> u16 {
        let base = if self.enabled {
            statusword::STATE_OPERATION_ENABLED
        } else {
            statusword::STATE_SWITCH_ON_DISABLED
        };
        base | statusword::REMOTE | if self.at_limit { statusword::INTERNAL_LIMIT } else { 0 }
    }
}

/// What the drive is told: a carriage velocity for its velocity loop (the
/// velocity modes) or a motor torque (the torque modes: the current loop
/// only, clamped to the torque limit, the velocity loop bypassed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveInput {
    /// Carriage velocity command (mm/s).
    Velocity(f64),
    /// Motor torque command (N·m, positive pulling).
    Torque(f64),
}

/// Advance the drive train by `dt_s` with `input` and strap tension
/// `load_n` pulling the carriage back.
pub fn step(p: &DriveParams, s: &mut DriveState, input: DriveInput, load_n: f64, dt_s: f64) {
    let r_m = p.mm_per_rad() * 1e-3; // metres of carriage per motor radian
    let j = p.reflected_inertia_kgm2();
    let x_mm = s.position_mm(p);

    // End stops act on the carriage whether or not the drive is enabled.
    let over = if x_mm > p.travel_max_mm {
        x_mm - p.travel_max_mm
    } else if x_mm < p.travel_min_mm {
        x_mm - p.travel_min_mm
    } else {
        0.0
    };
    s.at_limit = over != 0.0;
    let stop_n = -p.end_stop_stiffness_n_per_mm * over;

    if !s.enabled && p.holding_brake {
        s.speed_rad_s = 0.0;
        s.integrator = 0.0;
        s.torque_nm = 0.0;
        return;
    }

    let torque = if let (true, DriveInput::Torque(t)) = (s.enabled, input) {
        s.integrator = 0.0;
        if t.is_finite() {
            t.clamp(-p.torque_limit_nm, p.torque_limit_nm)
        } else {
            0.0
        }
    } else if let (true, DriveInput::Velocity(velocity_cmd_mm_s)) = (s.enabled, input) {
        let w_cmd = (velocity_cmd_mm_s.clamp(-p.max_velocity_mm_s, p.max_velocity_mm_s)) / p.mm_per_rad();
        let w = 2.0 * PI * p.velocity_loop_hz;
        let kp = j * w;
        let ki = kp * w / 5.0;
        let err = w_cmd - s.speed_rad_s;
        let unclamped = kp * err + ki * (s.integrator + err * dt_s);
        let t = unclamped.clamp(-p.torque_limit_nm, p.torque_limit_nm);
        // Integrator held while saturated in the direction of the error.
        if t == unclamped || (unclamped > t) != (err > 0.0) {
            s.integrator += err * dt_s;
        }
        t
    } else {
        s.integrator = 0.0;
        0.0
    };
    s.torque_nm = torque;

    // Load and end stops referred to the motor. The screw's efficiency loss
    // makes the load look heavier when driving against it.
    let load_t = -load_n * r_m / p.efficiency + stop_n * r_m;
    let friction = -(p.coulomb_friction_nm * crate::exact::tanh(s.speed_rad_s / p.friction_smoothing_rad_s)
        + p.viscous_friction_nm_s * s.speed_rad_s);
    let accel = (torque + load_t + friction) / j;
    s.speed_rad_s += accel * dt_s;
    s.angle_rad += s.speed_rad_s * dt_s;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn enabled() -> DriveState {
        DriveState {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn tracks_a_velocity_command_unloaded() {
        let p = DriveParams::default();
        let mut s = enabled();
        for _ in 0..4000 {
            step(&p, &mut s, DriveInput::Velocity(10.0), 0.0, 250e-6);
        }
        assert!((s.velocity_mm_s(&p) - 10.0).abs() < 0.05, "{}", s.velocity_mm_s(&p));
        assert!((s.position_mm(&p) - 10.0).abs() < 0.5);
    }

    #[test]
    fn velocity_loop_has_limited_bandwidth() {
        let p = DriveParams::default();
        let mut s = enabled();
        // After 1 ms an 80 Hz loop is far from the commanded speed.
        for _ in 0..4 {
            step(&p, &mut s, DriveInput::Velocity(10.0), 0.0, 250e-6);
        }
        let v = s.velocity_mm_s(&p);
        assert!(v > 1.0 && v < 8.0, "{v}");
    }

    #[test]
    fn holds_against_load_and_torque_limits() {
        let p = DriveParams::default();
        let mut s = enabled();
        for _ in 0..8000 {
            step(&p, &mut s, DriveInput::Velocity(0.0), 800.0, 250e-6);
        }
        // The integrator holds the carriage still against 800 N.
        assert!(s.velocity_mm_s(&p).abs() < 0.05);
        let needed = 800.0 * p.mm_per_rad() * 1e-3 / p.efficiency;
        assert!((s.torque_nm - needed).abs() < 0.05, "{} vs {needed}", s.torque_nm);
        // A load beyond the torque limit back-drives the screw.
        let huge = 2.0 * p.torque_limit_nm / (p.mm_per_rad() * 1e-3);
        let x0 = s.position_mm(&p);
        for _ in 0..400 {
            step(&p, &mut s, DriveInput::Velocity(0.0), huge, 250e-6);
        }
        assert!(s.position_mm(&p) < x0 - 1.0);
        assert_eq!(s.torque_nm.abs(), p.torque_limit_nm);
    }

    #[test]
    fn torque_input_bypasses_the_velocity_loop() {
        let p = DriveParams::default();
        let mut s = enabled();
        // Against a fixed load, a torque above the statics accelerates the
        // carriage; the statics hold it (no velocity loop to fight it).
        let load = 500.0;
        let statics = load * p.mm_per_rad() * 1e-3 / p.efficiency;
        for _ in 0..400 {
            step(&p, &mut s, DriveInput::Torque(statics + 0.05), load, 250e-6);
        }
        assert_eq!(s.integrator, 0.0);
        assert!((s.torque_nm - (statics + 0.05)).abs() < 1e-12);
        let v = s.velocity_mm_s(&p);
        assert!(v > 1.0, "{v} mm/s");
        // Clamped to the torque limit; a non-finite command is no torque.
        step(&p, &mut s, DriveInput::Torque(100.0), load, 250e-6);
        assert_eq!(s.torque_nm, p.torque_limit_nm);
        step(&p, &mut s, DriveInput::Torque(f64::NAN), load, 250e-6);
        assert_eq!(s.torque_nm, 0.0);
    }

    #[test]
    fn end_stop_stops_the_carriage() {
        let p = DriveParams {
            travel_max_mm: 5.0,
            ..Default::default()
        };
        let mut s = enabled();
        for _ in 0..20_000 {
            step(&p, &mut s, DriveInput::Velocity(50.0), 0.0, 250e-6);
        }
        assert!(s.at_limit);
        // The drive pushes into the stop with its full torque: the stop
        // yields by that force over its stiffness, and the carriage stands.
        let max_force_n = p.torque_limit_nm / (p.mm_per_rad() * 1e-3);
        let yield_mm = max_force_n / p.end_stop_stiffness_n_per_mm;
        let x = s.position_mm(&p);
        assert!(x > p.travel_max_mm && x < p.travel_max_mm + yield_mm + 0.5, "{x} mm");
        assert!(s.velocity_mm_s(&p).abs() < 1.0, "{}", s.velocity_mm_s(&p));
    }

    #[test]
    fn brake_holds_when_disabled() {
        let p = DriveParams::default();
        let mut s = DriveState {
            angle_rad: 3.0,
            ..Default::default()
        };
        step(&p, &mut s, DriveInput::Velocity(50.0), 500.0, 250e-6);
        assert_eq!(s.angle_rad, 3.0);
        assert_eq!(s.statusword() & statusword::OPERATION_ENABLED, 0);
    }

    #[test]
    fn rejects_unstable_bandwidth() {
        let p = DriveParams {
            velocity_loop_hz: 1000.0,
            ..Default::default()
        };
        let e = p.validate(250e-6).unwrap_err();
        assert!(e.to_string().contains("sim.drive.velocity_loop_hz"), "{e}");
    }
}

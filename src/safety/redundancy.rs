//! Analytic redundancy for the single quadriceps cell: an independent
//! estimate of the strap tension from the drive's torque feedback through
//! the drive train's statics, compared with the cell.
//!
//! The motor drives the strap through the belt and screw:
//! `τ = F · r / η + τ_c · tanh(ω / ω_s) + b · ω + J · dω/dt`
//! (`r` = lead / (2π · belt ratio) per motor radian, `η` the efficiency,
//! `τ_c` the Coulomb and `b` the viscous friction, `J` the train's inertia
//! referred to the motor, `ω` the motor speed from the drive's velocity
//! feedback), so
//!
//! `F_est = (τ − τ_c · tanh(ω / ω_s) − b · ω − J · dω/dt) · η / r`.
//!
//! Every term is a physical parameter of the drive train (`[sim.drive]`
//! on the simulated rig, `[hardware.drive.torque]` on the rig).
//!
//! The residual `F_cell − F_est` is low-pass filtered (`safety.drift_filter_hz`:
//! the carriage's inertia and the drive's velocity-loop ripple are fast,
//! a drifting zero is slow); beyond ±`safety.drift_max_n` for
//! `safety.drift_time_ms` the cell is drifting. It is evaluated only while
//! the run is loaded and the drive enabled and off its limits; the filter
//! starts from 0 N each time the check becomes applicable (one noisy first
//! sample must not count for the filter's whole time constant).

use crate::control::torque::DriveTrain;
use std::f64::consts::PI;

/// The strap tension from the drive's torque feedback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceEstimator {
    train: DriveTrain,
    /// Inertia of the train referred to the motor (kg·m²).
    inertia_kgm2: f64,
    /// Viscous friction referred to the motor (N·m per rad/s).
    viscous_nm_s: f64,
}

impl ForceEstimator {
    /// An estimator for `train` (its torque limits are not used) with the
    /// train's reflected inertia and viscous friction.
    pub fn new(train: DriveTrain, inertia_kgm2: f64, viscous_nm_s: f64) -> Self {
        ForceEstimator {
            train,
            inertia_kgm2,
            viscous_nm_s,
        }
    }

    /// Carriage mm per motor radian.
    fn mm_per_rad(&self) -> f64 {
        self.train.screw_lead_mm / (2.0 * PI * self.train.belt_ratio)
    }

    /// For the simulated rig: the drive train of its physical parameters.
    pub fn for_sim(d: &sim_backend::drive::DriveParams) -> Self {
        ForceEstimator::new(
            DriveTrain {
                screw_lead_mm: d.screw_lead_mm,
                belt_ratio: d.belt_ratio,
                efficiency: d.efficiency,
                max_nm: d.torque_limit_nm,
                min_nm: -d.torque_limit_nm,
                coulomb_friction_nm: d.coulomb_friction_nm,
                friction_smoothing_mm_s: d.friction_smoothing_rad_s * d.mm_per_rad(),
            },
            d.reflected_inertia_kgm2(),
            d.viscous_friction_nm_s,
        )
    }

    /// The tension (N) the motor's `torque_nm` pulls with at carriage
    /// velocity `velocity_mm_s` and acceleration `accel_mm_s2`.
    pub fn force_n(&self, torque_nm: f64, velocity_mm_s: f64, accel_mm_s2: f64) -> f64 {
        let t = &self.train;
        let w = velocity_mm_s / self.mm_per_rad();
        let dw = accel_mm_s2 / self.mm_per_rad();
        let friction = t.coulomb_friction_nm * sim_backend::exact::tanh(velocity_mm_s / t.friction_smoothing_mm_s)
            + self.viscous_nm_s * w;
        (torque_nm - friction - self.inertia_kgm2 * dw) / t.nm_per_n()
    }
}

/// The filtered residual between the cell and the estimate, and how long
/// it has been beyond its bound.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriftMonitor {
    residual_n: Option<f64>,
    beyond_since_us: Option<u64>,
}

impl DriftMonitor {
    /// Forget the history (the check is not applicable now).
    pub fn reset(&mut self) {
        *self = DriftMonitor::default();
    }

    /// The filtered residual (N), once there is one.
    pub fn residual_n(&self) -> Option<f64> {
        self.residual_n
    }

    /// One tick at `t_us` of length `dt_s` with the raw residual
    /// `cell − estimate`; whether it has stayed beyond ±`bound_n` for
    /// `time_us`. The filter's corner is `filter_hz`.
    pub fn update(&mut self, t_us: u64, dt_s: f64, raw_n: f64, filter_hz: f64, bound_n: f64, time_us: u64) -> bool {
        if !raw_n.is_finite() {
            return false;
        }
        let a = 1.0 - (-2.0 * PI * filter_hz * dt_s).exp();
        let r0 = self.residual_n.unwrap_or(0.0);
        let r = r0 + a * (raw_n - r0);
        self.residual_n = Some(r);
        if r.abs() > bound_n {
            let since = *self.beyond_since_us.get_or_insert(t_us);
            t_us.saturating_sub(since) >= time_us
        } else {
            self.beyond_since_us = None;
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_inverts_the_statics_of_the_simulated_drive() {
        let d = sim_backend::drive::DriveParams::default();
        let e = ForceEstimator::for_sim(&d);
        // At rest, the simulated drive holds 800 N with 800·r/η.
        let hold = 800.0 * d.mm_per_rad() * 1e-3 / d.efficiency;
        assert!((e.force_n(hold, 0.0, 0.0) - 800.0).abs() < 1e-9);
        // Moving and accelerating, friction and inertia are taken off: the
        // simulated drive's own model of them.
        let (v, a) = (50.0, 200.0);
        let w = v / d.mm_per_rad();
        let moving = hold
            + d.coulomb_friction_nm * (w / d.friction_smoothing_rad_s).tanh()
            + d.viscous_friction_nm_s * w
            + d.reflected_inertia_kgm2() * a / d.mm_per_rad();
        assert!((e.force_n(moving, v, a) - 800.0).abs() < 1e-6);
    }

    #[test]
    fn a_residual_beyond_its_bound_for_its_time_trips() {
        let mut m = DriftMonitor::default();
        // Noise within the bound never trips.
        for k in 0..5000u64 {
            let noise = if k % 2 == 0 { 60.0 } else { -60.0 };
            assert!(!m.update(k * 1000, 1e-3, noise, 2.0, 100.0, 500_000));
        }
        // A ramp of 200 N/s: beyond 100 N (plus the filter's lag), then
        // 0.5 s more.
        m.reset();
        let mut tripped = None;
        for k in 0..3000u64 {
            let raw = 200.0 * k as f64 * 1e-3;
            if m.update(k * 1000, 1e-3, raw, 2.0, 100.0, 500_000) {
                tripped = Some(k);
                break;
            }
        }
        let k = tripped.expect("tripped") as f64 * 1e-3;
        assert!((1.0..1.2).contains(&k), "tripped at {k} s");
        assert!(!m.update(0, 1e-3, f64::NAN, 2.0, 100.0, 0));
    }
}

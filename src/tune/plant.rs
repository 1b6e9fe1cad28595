//! Analytic test plants behind the [`RigBackend`] trait, so the tuning
//! experiment that runs on the rig is the one tested against known ultimate
//! gains and periods: `y = offset + K · [1/s] · Π 1/(Tᵢs + 1) · e^{−Ls} · u`,
//! the input being the actuator velocity command (zero while disabled, held
//! between commands), the output reported as the quadriceps force at every
//! sync. First-order-plus-dead-time and `K/(Ts + 1)³` are special cases.
//! Integrated with RK4 on a fine substep; the dead time is a delay line on
//! that substep. A plant can also report a device fault at a set time.

use crate::backend::{BackendError, BackendInfo, RigBackend, RigEvent};
use firmware_protocol::{ActuatorCommand, DeviceFault, FaultSource, QuadLoadSample};
use std::collections::VecDeque;
use std::f64::consts::PI;

/// Substep of the integration (µs).
const SUBSTEP_US: u64 = 100;

/// Most states (integrator and lags) a plant may have.
pub const MAX_STATES: usize = 8;

/// A linear test plant.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    /// Gain K.
    pub gain: f64,
    /// Whether the plant integrates (a 1/s factor).
    pub integrator: bool,
    /// Time constants of the first-order lags (s).
    pub lags_s: Vec<f64>,
    /// Dead time L (s).
    pub delay_s: f64,
    /// Output offset (N).
    pub offset_n: f64,
    /// Report a drive fault at this rig time (µs), once.
    pub fault_at_us: Option<u64>,
    t_us: u64,
    x: Vec<f64>,
    u: f64,
    enabled: bool,
    line: VecDeque<f64>,
    seq: u32,
}

impl LinearPlant {
    /// `K·e^{−Ls}/(Ts + 1)`.
    pub fn fopdt(k: f64, t_s: f64, l_s: f64) -> Self {
        Self::new(k, false, vec![t_s], l_s)
    }

    /// `K/(Ts + 1)³`: Ku = 8/K, ωu = √3/T.
    pub fn third_order(k: f64, t_s: f64) -> Self {
        Self::new(k, false, vec![t_s; 3], 0.0)
    }

    /// `K·e^{−Ls}/(s·Π(Tᵢs + 1))`, or without the integrator; at most
    /// [`MAX_STATES`] states in all.
    pub fn new(k: f64, integrator: bool, mut lags_s: Vec<f64>, delay_s: f64) -> Self {
        lags_s.truncate(MAX_STATES - usize::from(integrator));
        let n = lags_s.len() + usize::from(integrator);
        let slots = (delay_s * 1e6 / SUBSTEP_US as f64).round() as usize;
        LinearPlant {
            gain: k,
            integrator,
            lags_s,
            delay_s,
            offset_n: 0.0,
            fault_at_us: None,
            t_us: 0,
            x: vec![0.0; n],
            u: 0.0,
            enabled: false,
            line: VecDeque::from(vec![0.0; slots]),
            seq: 0,
        }
    }

    /// The output now (N).
    pub fn output(&self) -> f64 {
        self.offset_n + self.x.last().copied().unwrap_or(0.0)
    }

    /// Phase (rad) and magnitude of the frequency response at `w` (rad/s).
    pub fn response(&self, w: f64) -> (f64, f64) {
        let mut phase = -w * self.delay_s;
        let mut mag = self.gain;
        if self.integrator {
            phase -= PI / 2.0;
            mag /= w;
        }
        for t in &self.lags_s {
            phase -= (w * t).atan();
            mag /= (1.0 + (w * t).powi(2)).sqrt();
        }
        (phase, mag)
    }

    /// The analytic ultimate gain and period: the phase crossover ωu where
    /// the phase is −π (by bisection on the monotonic phase), Ku = 1/|G(jωu)|,
    /// Tu = 2π/ωu.
    pub fn ultimate(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (1e-6f64, 1e6f64);
        for _ in 0..200 {
            let mid = (lo * hi).sqrt();
            if self.response(mid).0 > -PI {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let w = (lo * hi).sqrt();
        (1.0 / self.response(w).1, 2.0 * PI / w)
    }

    fn deriv(&self, x: &[f64], u: f64, dx: &mut [f64]) {
        let mut input = self.gain * u;
        let mut i = 0;
        if self.integrator {
            dx[0] = input;
            input = x[0];
            i = 1;
        }
        for t in &self.lags_s {
            dx[i] = (input - x[i]) / t;
            input = x[i];
            i += 1;
        }
    }

    fn substep(&mut self) {
        let u_now = if self.enabled { self.u } else { 0.0 };
        let u = if self.line.is_empty() {
            u_now
        } else {
            self.line.push_back(u_now);
            self.line.pop_front().unwrap_or(0.0)
        };
        let h = SUBSTEP_US as f64 * 1e-6;
        let n = self.x.len();
        let (mut k1, mut k2, mut k3, mut k4) = (
            [0.0; MAX_STATES],
            [0.0; MAX_STATES],
            [0.0; MAX_STATES],
            [0.0; MAX_STATES],
        );
        let mut tmp = [0.0; MAX_STATES];
        self.deriv(&self.x[..n], u, &mut k1);
        for i in 0..n {
            tmp[i] = self.x[i] + 0.5 * h * k1[i];
        }
        self.deriv(&tmp[..n], u, &mut k2);
        for i in 0..n {
            tmp[i] = self.x[i] + 0.5 * h * k2[i];
        }
        self.deriv(&tmp[..n], u, &mut k3);
        for i in 0..n {
            tmp[i] = self.x[i] + h * k3[i];
        }
        self.deriv(&tmp[..n], u, &mut k4);
        for i in 0..n {
            self.x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.t_us += SUBSTEP_US;
    }
}

impl RigBackend for LinearPlant {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            name: "test-plant",
            lockstep: true,
        }
    }

    fn sync(&mut self, t_us: u64, sink: &mut dyn FnMut(RigEvent)) -> Result<(), BackendError> {
        while self.t_us + SUBSTEP_US <= t_us {
            self.substep();
        }
        if let Some(at) = self.fault_at_us
            && self.t_us >= at
        {
            self.fault_at_us = None;
            sink(RigEvent::Fault(DeviceFault {
                t_us: self.t_us,
                source: FaultSource::Drive,
                code: 0x2310,
                register: 0x03,
            }));
        }
        self.seq = self.seq.wrapping_add(1);
        sink(RigEvent::Quad(QuadLoadSample {
            seq: self.seq,
            t_us: self.t_us,
            force_n: self.output() as f32,
        }));
        Ok(())
    }

    fn command(&mut self, cmd: &ActuatorCommand) -> Result<(), BackendError> {
        self.u = cmd.velocity_mm_s as f64;
        Ok(())
    }

    fn set_enabled(&mut self, enabled: bool) -> Result<(), BackendError> {
        self.enabled = enabled;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn third_order_ultimate_is_analytic() {
        let p = LinearPlant::third_order(2.0, 0.1);
        let (ku, tu) = p.ultimate();
        assert!((ku - 4.0).abs() < 1e-6, "{ku}");
        assert!((tu - 2.0 * PI / (3f64.sqrt() / 0.1)).abs() < 1e-6, "{tu}");
    }

    #[test]
    fn step_response_of_a_lag() {
        let mut p = LinearPlant::fopdt(2.0, 0.1, 0.02);
        p.set_enabled(true).unwrap();
        p.command(&ActuatorCommand {
            seq: 0,
            t_us: 0,
            velocity_mm_s: 1.0,
            torque_nm: 0.0,
        })
        .unwrap();
        p.sync(20_000, &mut |_| {}).unwrap();
        assert!(p.output().abs() < 1e-9, "dead time");
        p.sync(120_000, &mut |_| {}).unwrap();
        assert!(
            (p.output() - 2.0 * (1.0 - (-1f64).exp())).abs() < 1e-3,
            "{}",
            p.output()
        );
    }
}

//! Sensor models: what the load cells and the optical tracker make of the
//! true forces and poses (bandwidth, offset, noise, quantisation, range).

use crate::noise::Gaussian;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of one load-cell channel with its amplifier and ADC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadCellParams {
    /// RMS of the white noise on each sample (N).
    pub noise_rms_n: f64,
    /// Constant offset (zero error) of the channel (N).
    pub offset_n: f64,
    /// First-order bandwidth of cell and amplifier (Hz).
    pub bandwidth_hz: f64,
    /// ADC resolution: samples are rounded to multiples of this (N).
    pub resolution_n: f64,
    /// Measuring range: readings clip at ± this (N).
    pub full_scale_n: f64,
}

impl Default for LoadCellParams {
    /// A 2.2 kN tension cell on a 16-bit ADC, 0.3 N noise, 500 Hz bandwidth.
    fn default() -> Self {
        LoadCellParams {
            noise_rms_n: 0.3,
            offset_n: 0.0,
            bandwidth_hz: 500.0,
            resolution_n: 4400.0 / 65536.0,
            full_scale_n: 2200.0,
        }
    }
}

/// One load-cell channel: a first-order filter updated at the physics rate,
/// sampled at the DAQ rate.
#[derive(Debug, Clone)]
pub struct LoadCell {
    params: LoadCellParams,
    filtered: f64,
    noise: Gaussian,
    /// The filter's gain for the step it was last computed for: the rig
    /// steps at one fixed `dt`, so the `exp` is taken once, not per step.
    gain: (f64, f64),
}

impl LoadCell {
    /// A channel with its own noise stream.
    pub fn new(params: LoadCellParams, noise: Gaussian) -> Self {
        LoadCell {
            params,
            filtered: 0.0,
            noise,
            gain: (f64::NAN, 0.0),
        }
    }

    /// Feed the true value over a physics step of `dt_s`.
    pub fn update(&mut self, true_value: f64, dt_s: f64) {
        if self.gain.0.to_bits() != dt_s.to_bits() {
            self.gain = (dt_s, 1.0 - (-2.0 * PI * self.params.bandwidth_hz * dt_s).exp());
        }
        self.filtered += self.gain.1 * (true_value - self.filtered);
    }

    /// What the channel reads without noise: filtered value + offset (a
    /// tare averages the noise away).
    pub fn noiseless(&self) -> f64 {
        self.filtered + self.params.offset_n
    }

    /// Take one sample: filtered value + offset + noise, quantised and
    /// clipped to the range.
    pub fn sample(&mut self) -> f64 {
        let p = &self.params;
        let raw = self.filtered + p.offset_n + self.noise.sample(p.noise_rms_n);
        let q = if p.resolution_n > 0.0 {
            crate::exact::round(raw / p.resolution_n) * p.resolution_n
        } else {
            raw
        };
        q.clamp(-p.full_scale_n, p.full_scale_n)
    }
}

/// Parameters of the optical tracker's rigid-body solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerParams {
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// RMS noise of each marker coordinate (mm).
    pub marker_noise_mm: f64,
    /// Distance of the array's markers from its origin (mm); sets how marker
    /// noise becomes rotation noise.
    pub array_radius_mm: f64,
    /// Markers per array.
    pub markers: u32,
}

impl Default for TrackerParams {
    /// An Optotrak Certus class tracker: 100 Hz, 0.1 mm marker RMS, four
    /// markers on 50 mm arrays.
    fn default() -> Self {
        TrackerParams {
            rate_hz: 100.0,
            marker_noise_mm: 0.1,
            array_radius_mm: 50.0,
            markers: 4,
        }
    }
}

/// The tracker's view of one marker array: the true pose perturbed as a
/// least-squares fit of noisy markers would be.
#[derive(Debug, Clone)]
pub struct TrackedBody {
    params: TrackerParams,
    noise: Gaussian,
}

impl TrackedBody {
    /// One array with its own noise stream.
    pub fn new(params: TrackerParams, noise: Gaussian) -> Self {
        TrackedBody { params, noise }
    }

    /// The measured pose of a body whose true pose is `truth` (mm), and the
    /// RMS fit error the tracker would report.
    pub fn measure(&mut self, truth: &Isometry3<f64>) -> (Isometry3<f64>, f64) {
        let p = &self.params;
        let n = p.markers.max(3) as f64;
        // Fit of n markers: translation noise shrinks with sqrt(n), rotation
        // noise is marker noise over the lever arm.
        let st = p.marker_noise_mm / n.sqrt();
        let sr = p.marker_noise_mm / (p.array_radius_mm.max(1.0) * n.sqrt());
        let dt = Vector3::new(self.noise.sample(st), self.noise.sample(st), self.noise.sample(st));
        let dr = Vector3::new(self.noise.sample(sr), self.noise.sample(sr), self.noise.sample(sr));
        let rot = UnitQuaternion::from_scaled_axis(dr) * truth.rotation;
        let measured = Isometry3::from_parts((truth.translation.vector + dt).into(), rot);
        // Residual of the fit: the noise not absorbed by the 6 pose DoFs.
        let dof_ratio = ((3.0 * n - 6.0) / (3.0 * n)).max(0.0);
        let rms = p.marker_noise_mm * dof_ratio.sqrt() * (1.0 + 0.1 * self.noise.sample(1.0)).abs();
        (measured, rms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::stream;

    #[test]
    fn filter_settles_and_quantises() {
        let p = LoadCellParams {
            noise_rms_n: 0.0,
            resolution_n: 0.5,
            ..Default::default()
        };
        let mut c = LoadCell::new(p, Gaussian::new(1, stream::QUAD_CELL));
        for _ in 0..4000 {
            c.update(100.3, 250e-6);
        }
        assert_eq!(c.sample(), 100.5);
    }

    #[test]
    fn the_filter_gain_follows_the_step() {
        // The gain is cached per step length; a new `dt` recomputes it, and
        // the result is bit for bit the uncached filter's.
        let p = LoadCellParams {
            noise_rms_n: 0.0,
            resolution_n: 0.0,
            bandwidth_hz: 50.0,
            ..Default::default()
        };
        let mut c = LoadCell::new(p, Gaussian::new(1, stream::QUAD_CELL));
        let mut want = 0.0f64;
        for (i, dt) in [250e-6, 250e-6, 1e-3, 250e-6, 2e-3].into_iter().enumerate() {
            let v = 10.0 * (i + 1) as f64;
            c.update(v, dt);
            want += (1.0 - (-2.0 * PI * 50.0 * dt).exp()) * (v - want);
            assert_eq!(c.noiseless().to_bits(), want.to_bits(), "step {i} (dt {dt})");
        }
    }

    #[test]
    fn bandwidth_lags_a_step() {
        let p = LoadCellParams {
            noise_rms_n: 0.0,
            resolution_n: 0.0,
            bandwidth_hz: 10.0,
            ..Default::default()
        };
        let mut c = LoadCell::new(p, Gaussian::new(1, stream::QUAD_CELL));
        // One time constant (1/(2π·10) s ≈ 15.9 ms) reaches 63 %.
        let steps = (1.0 / (2.0 * PI * 10.0) / 1e-5).round() as usize;
        for _ in 0..steps {
            c.update(1.0, 1e-5);
        }
        assert!((c.sample() - (1.0 - (-1.0f64).exp())).abs() < 1e-3);
    }

    #[test]
    fn clips_at_full_scale() {
        let p = LoadCellParams {
            noise_rms_n: 0.0,
            full_scale_n: 50.0,
            ..Default::default()
        };
        let mut c = LoadCell::new(p, Gaussian::new(1, stream::QUAD_CELL));
        for _ in 0..1000 {
            c.update(1e4, 1e-3);
        }
        assert_eq!(c.sample(), 50.0);
    }

    #[test]
    fn tracker_noise_is_small_and_centred() {
        let mut b = TrackedBody::new(TrackerParams::default(), Gaussian::new(3, stream::TRACKER));
        let truth = Isometry3::translation(10.0, 20.0, 30.0);
        let mut sum = Vector3::zeros();
        for _ in 0..2000 {
            let (m, rms) = b.measure(&truth);
            assert!(rms > 0.0 && rms < 0.5);
            sum += m.translation.vector;
        }
        let mean = sum / 2000.0;
        assert!((mean - truth.translation.vector).norm() < 0.01);
    }
}

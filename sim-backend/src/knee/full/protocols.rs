//! The study's two protocols run on the model alone, with the quadriceps
//! tension imposed directly (no actuator loop): isolated quadriceps loading
//! at fixed flexions and the simple deep knee bend. Used by the tests, the
//! calibration and the baja/alta predictions.

use super::geometry::{GeometryError, KneeGeometry};
use super::model::FullKnee;
use super::params::FullKneeParams;
use crate::knee::{KneeModel, KneeOutputs, VivoTargets};
use std::f64::consts::TAU;
use std::sync::Arc;

/// Isolated quadriceps loading (RIG.md experiment 1).
#[derive(Debug, Clone, PartialEq)]
pub struct IsolatedConfig {
    /// Flexion angles held in turn (degrees).
    pub flexions_deg: Vec<f64>,
    /// Quadriceps cosine minimum and maximum (N).
    pub quad_range_n: (f64, f64),
    /// Period of one quadriceps cycle (s).
    pub period_s: f64,
    /// Cycles per flexion.
    pub cycles: usize,
    /// Tibial compression (N).
    pub compression_n: f64,
    /// Control tick (s).
    pub dt_s: f64,
}

impl Default for IsolatedConfig {
    fn default() -> Self {
        IsolatedConfig {
            flexions_deg: vec![15.0, 30.0, 45.0, 60.0],
            quad_range_n: (100.0, 1000.0),
            period_s: 10.0,
            cycles: 3,
            compression_n: 200.0,
            dt_s: 0.001,
        }
    }
}

/// Result at one flexion, averaged over the cycles' peaks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IsolatedPoint {
    /// Flexion (degrees).
    pub flexion_deg: f64,
    /// P-F force on the patella, patella frame `[ml, ap, si]` (N).
    pub pf_force_n: [f64; 3],
    /// Its magnitude (N).
    pub pf_resultant_n: f64,
    /// Patellar tendon tension (N).
    pub patellar_tendon_n: f64,
    /// T-F compressive load (N).
    pub tf_compression_n: f64,
    /// Quadriceps wrap force (N).
    pub wrap_force_n: f64,
}

fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Run isolated loading; `geo` shares prebuilt geometry if given.
pub fn isolated_loading(
    params: &FullKneeParams,
    geo: Option<Arc<KneeGeometry>>,
    cfg: &IsolatedConfig,
) -> Result<Vec<IsolatedPoint>, GeometryError> {
    let geo = match geo {
        Some(g) => g,
        None => Arc::new(KneeGeometry::parametric(params)?),
    };
    let mut out = Vec::new();
    for &flex in &cfg.flexions_deg {
        let mut knee = FullKnee::with_geometry(params.clone(), geo.clone())?;
        let targets = VivoTargets::study(flex, cfg.compression_n, false);
        let (lo, hi) = cfg.quad_range_n;
        let steps = (cfg.period_s * cfg.cycles as f64 / cfg.dt_s).round() as usize;
        let per = (cfg.period_s / cfg.dt_s).round() as usize;
        let mut acc = [0.0; 6];
        let mut n = 0.0;
        for i in 0..=steps {
            let t = i as f64 * cfg.dt_s;
            let quad = lo + (hi - lo) * 0.5 * (1.0 - (TAU * t / cfg.period_s).cos());
            let o = knee.step(&targets, quad, cfg.dt_s);
            if per > 0 && i % per == per / 2 {
                let d = knee.details();
                acc[0] += o.pf_force_n[0];
                acc[1] += o.pf_force_n[1];
                acc[2] += o.pf_force_n[2];
                acc[3] += o.patellar_tendon_n;
                acc[4] += d.tf_compression_n;
                acc[5] += o.wrap_force_n;
                n += 1.0;
            }
        }
        let n = f64::max(n, 1.0);
        let f = [acc[0] / n, acc[1] / n, acc[2] / n];
        out.push(IsolatedPoint {
            flexion_deg: flex,
            pf_force_n: f,
            pf_resultant_n: norm3(&f),
            patellar_tendon_n: acc[3] / n,
            tf_compression_n: acc[4] / n,
            wrap_force_n: acc[5] / n,
        });
    }
    Ok(out)
}

/// The simple deep knee bend (RIG.md experiment 2).
#[derive(Debug, Clone, PartialEq)]
pub struct DkbConfig {
    /// Peak flexion (degrees; 80 in the study, 120 in the sensitivity runs).
    pub max_flexion_deg: f64,
    /// Cycles.
    pub cycles: usize,
    /// Flexion frequency (Hz).
    pub frequency_hz: f64,
    /// Constant quadriceps force (N).
    pub quad_n: f64,
    /// Tibial compression (N).
    pub compression_n: f64,
    /// Control tick (s).
    pub dt_s: f64,
}

impl Default for DkbConfig {
    fn default() -> Self {
        DkbConfig {
            max_flexion_deg: 80.0,
            cycles: 5,
            frequency_hz: 0.015,
            quad_n: 500.0,
            compression_n: 200.0,
            dt_s: 0.001,
        }
    }
}

/// Direction of motion of a DKB sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Flexion increasing.
    Flexing,
    /// Flexion decreasing.
    Extending,
}

/// One DKB sample: a degree of flexion in one direction, averaged over the
/// steps and cycles that fall in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DkbSample {
    /// Flexion (degrees, the bin centre).
    pub flexion_deg: f64,
    /// Direction of motion.
    pub phase: Phase,
    /// Quadriceps force (N).
    pub quad_force_n: f64,
    /// P-F force on the patella, patella frame `[ml, ap, si]` (N).
    pub pf_force_n: [f64; 3],
    /// Its magnitude (N).
    pub pf_resultant_n: f64,
    /// T-F compressive load (N).
    pub tf_compression_n: f64,
    /// Patellar tendon tension (N).
    pub patellar_tendon_n: f64,
    /// Quadriceps wrap contact force (N).
    pub wrap_force_n: f64,
    /// T-F kinematics (Grood–Suntay, degrees and mm).
    pub tf_kinematics: [f64; 6],
    /// P-F kinematics (Grood–Suntay, degrees and mm).
    pub pf_kinematics: [f64; 6],
    /// Lowest points `[medial, lateral]` in the tibial frame (mm).
    pub lowest_points_mm: [[f64; 3]; 2],
    /// Axial rotation from the averaged lowest points (degrees, + tibia
    /// external; [`crate::knee::axial_rotation_deg`]).
    pub axial_rotation_deg: f64,
    /// Quadriceps path length (mm).
    pub quad_path_mm: f64,
}

const NACC: usize = 1 + 3 + 4 + 12 + 6 + 1;

fn accumulate(acc: &mut [f64; NACC], o: &KneeOutputs, quad: f64, tfc: f64) {
    let mut v = [0.0; NACC];
    v[0] = quad;
    v[1..4].copy_from_slice(&o.pf_force_n);
    v[4] = tfc;
    v[5] = o.patellar_tendon_n;
    v[6] = o.wrap_force_n;
    v[7] = o.quad_path_mm;
    v[8..14].copy_from_slice(&o.tf_kinematics);
    v[14..20].copy_from_slice(&o.pf_kinematics);
    v[20..23].copy_from_slice(&o.lowest_points_mm[0]);
    v[23..26].copy_from_slice(&o.lowest_points_mm[1]);
    for k in 0..NACC - 1 {
        acc[k] += v[k];
    }
    acc[NACC - 1] += 1.0;
}

/// Run the DKB; `geo` shares prebuilt geometry if given. Samples are sorted
/// by phase (flexing first) and flexion.
pub fn deep_knee_bend(
    params: &FullKneeParams,
    geo: Option<Arc<KneeGeometry>>,
    cfg: &DkbConfig,
) -> Result<Vec<DkbSample>, GeometryError> {
    let geo = match geo {
        Some(g) => g,
        None => Arc::new(KneeGeometry::parametric(params)?),
    };
    let mut knee = FullKnee::with_geometry(params.clone(), geo)?;
    let nbins = cfg.max_flexion_deg.round().max(1.0) as usize + 1;
    let mut bins = vec![[[0.0; NACC]; 2]; nbins];
    let period = 1.0 / cfg.frequency_hz;
    let steps = (period * cfg.cycles as f64 / cfg.dt_s).round() as usize;
    for i in 0..=steps {
        let t = i as f64 * cfg.dt_s;
        let w = TAU * cfg.frequency_hz * t;
        let flex = 0.5 * cfg.max_flexion_deg * (1.0 - w.cos());
        let targets = VivoTargets::study(flex, cfg.compression_n, true);
        let o = knee.step(&targets, cfg.quad_n, cfg.dt_s);
        let phase = usize::from(w.sin() < 0.0);
        let b = (flex.round().max(0.0) as usize).min(nbins - 1);
        let tfc = knee.details().tf_compression_n;
        accumulate(&mut bins[b][phase], &o, cfg.quad_n, tfc);
    }
    let mut out = Vec::new();
    for (phase, ph) in [(0usize, Phase::Flexing), (1, Phase::Extending)] {
        for (b, bin) in bins.iter().enumerate() {
            let a = &bin[phase];
            let n = a[NACC - 1];
            if n < 1.0 {
                continue;
            }
            let m = |k: usize| a[k] / n;
            let pf = [m(1), m(2), m(3)];
            let arr6 = |k: usize| [m(k), m(k + 1), m(k + 2), m(k + 3), m(k + 4), m(k + 5)];
            let lowest = [[m(20), m(21), m(22)], [m(23), m(24), m(25)]];
            out.push(DkbSample {
                flexion_deg: b as f64,
                phase: ph,
                quad_force_n: m(0),
                pf_force_n: pf,
                pf_resultant_n: norm3(&pf),
                tf_compression_n: m(4),
                patellar_tendon_n: m(5),
                wrap_force_n: m(6),
                quad_path_mm: m(7),
                tf_kinematics: arr6(8),
                pf_kinematics: arr6(14),
                lowest_points_mm: lowest,
                axial_rotation_deg: crate::knee::axial_rotation_deg(&lowest),
            });
        }
    }
    Ok(out)
}

/// P-F force, T-F compressive load and wrap contact over flexion for a
/// patella height, predicted with the neutral-calibrated parameters (the
/// tendon from their height rule, `protocols_height::tendon_mm`): one DKB
/// with `cycles` cycles. Returns the tendon length (mm) and the samples.
pub fn predict_height(
    height: super::params::PatellaHeight,
    cycles: usize,
    max_flexion_deg: f64,
) -> Result<(f64, Vec<DkbSample>), super::protocols_height::HeightError> {
    let base = FullKneeParams::default();
    let geo = Arc::new(KneeGeometry::parametric(&base)?);
    let params = super::protocols_height::params_for(&base, Some(geo.clone()), height)?;
    let cfg = DkbConfig {
        cycles,
        max_flexion_deg,
        ..DkbConfig::default()
    };
    Ok((params.patellar_tendon_mm, deep_knee_bend(&params, Some(geo), &cfg)?))
}

/// Quadriceps moment arm (mm) at `flexion_deg` in one direction of a DKB,
/// as the study defines it: the quadriceps elongation (change of the strap
/// path) over a 6° window centred on the angle, divided by that flexion
/// change in radians. `None` if the window is not covered.
pub fn quad_moment_arm_mm(samples: &[DkbSample], phase: Phase, flexion_deg: f64) -> Option<f64> {
    let path = |d: f64| {
        samples
            .iter()
            .find(|s| s.phase == phase && (s.flexion_deg - d).abs() < 0.5)
            .map(|s| s.quad_path_mm)
    };
    let lo = path(flexion_deg - 3.0)?;
    let hi = path(flexion_deg + 3.0)?;
    Some((hi - lo) / 6f64.to_radians())
}

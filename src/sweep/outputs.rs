//! A trial's outputs at the problem's angles: its series binned by degree
//! of measured flexion and direction exactly as `kneerig sim dkb` bins
//! them (`study::dkb::analyse`), plus the quadriceps path.
//!
//! Quadriceps elongation at θ is the strap path at θ minus its path at 0°
//! on the flexing branch (mm). The quadriceps moment arm at θ is, as
//! RIG.md defines it, the elongation over a 6° flexion window centred on
//! θ divided by that change of flexion in radians; where the window leaves
//! the DKB's range (θ within 3° of 0 or of the peak) the 6° window is
//! moved inside it (at the peak of a DKB to 120°: 114–120°).

use crate::study::dkb::{Direction, DkbSample, analyse};
use crate::study::series::Sample;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Every output, in table order: P-F kinematics (Grood–Suntay, patella
/// relative to femur) and loads (femur on patella, patella frame), T-F
/// kinematics (tibia relative to femur), T-F S-I (compressive) load,
/// patellar tendon load, quadriceps force, moment arm and elongation, the
/// condyles' lowest points (tibial frame) and the strap's wrap contact
/// force.
pub const OUTPUT_NAMES: &[&str] = &[
    "pf_flexion_deg",
    "pf_varus_deg",
    "pf_internal_deg",
    "pf_ml_mm",
    "pf_ap_mm",
    "pf_si_mm",
    "pf_force_ml_n",
    "pf_force_ap_n",
    "pf_force_si_n",
    "pf_force_resultant_n",
    "tf_flexion_deg",
    "tf_varus_deg",
    "tf_internal_deg",
    "tf_ml_mm",
    "tf_ap_mm",
    "tf_si_mm",
    "tf_si_load_n",
    "patellar_tendon_n",
    "quad_force_n",
    "quad_moment_arm_mm",
    "quad_elongation_mm",
    "lowest_medial_ml_mm",
    "lowest_medial_ap_mm",
    "lowest_medial_si_mm",
    "lowest_lateral_ml_mm",
    "lowest_lateral_ap_mm",
    "lowest_lateral_si_mm",
    "wrap_force_n",
];

/// A trial's outputs at one angle and direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AngleOutputs {
    /// Flexion (degrees).
    pub angle_deg: f64,
    /// `flexing` or `extending`.
    pub direction: String,
    /// Output name → value; an output the run did not reach is absent.
    pub values: BTreeMap<String, f64>,
}

/// Mean strap path per degree and direction.
fn path_bins(series: &[Sample], path_mm: &[f64], nbins: usize) -> Vec<[(f64, u64); 2]> {
    let mut bins = vec![[(0.0, 0u64); 2]; nbins];
    for (s, p) in series.iter().zip(path_mm).filter(|(s, _)| s.running) {
        let Some(phase) = s.phase else { continue };
        let dir = usize::from(phase - phase.floor() >= 0.5);
        let b = (s.flexion_deg.round().max(0.0) as usize).min(nbins - 1);
        bins[b][dir].0 += p;
        bins[b][dir].1 += 1;
    }
    bins
}

fn dir_index(d: Direction) -> usize {
    match d {
        Direction::Flexing => 0,
        Direction::Extending => 1,
    }
}

/// The outputs of a series at `angles` in `directions`; `path_mm` is the
/// strap path of each sample.
pub fn outputs_at(
    series: &[Sample],
    path_mm: &[f64],
    max_flexion_deg: f64,
    angles: &[f64],
    directions: &[Direction],
) -> Vec<AngleOutputs> {
    let samples = analyse(series, max_flexion_deg, Path::new("trial")).unwrap_or_default();
    let nbins = max_flexion_deg.round().max(0.0) as usize + 1;
    let paths = path_bins(series, path_mm, nbins);
    let path = |deg: f64, d: usize| {
        let b = deg.round().max(0.0) as usize;
        paths
            .get(b)
            .map(|x| x[d])
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| s / n as f64)
    };
    let top = (nbins - 1) as f64;
    let mut out = Vec::new();
    for &d in directions {
        let di = dir_index(d);
        for &a in angles {
            let mut v = BTreeMap::new();
            if let Some(s) = samples.iter().find(|s| s.phase == d && s.flexion_deg == a) {
                put_sample(&mut v, s);
            }
            if let (Some(p), Some(p0)) = (path(a, di), path(0.0, 0)) {
                v.insert("quad_elongation_mm".into(), p - p0);
            }
            let lo = (a - 3.0).clamp(0.0, top - 6.0);
            if let (Some(pl), Some(ph)) = (path(lo, di), path(lo + 6.0, di)) {
                v.insert("quad_moment_arm_mm".into(), (ph - pl) / 6f64.to_radians());
            }
            out.push(AngleOutputs {
                angle_deg: a,
                direction: d.name().into(),
                values: v,
            });
        }
    }
    out
}

fn put_sample(v: &mut BTreeMap<String, f64>, s: &DkbSample) {
    let mut put = |k: &str, x: f64| {
        if x.is_finite() {
            v.insert(k.to_string(), x);
        }
    };
    let c = |k: &crate::study::report::Coords| [k.flexion_deg, k.varus_deg, k.internal_deg, k.ml_mm, k.ap_mm, k.si_mm];
    let kin = ["flexion_deg", "varus_deg", "internal_deg", "ml_mm", "ap_mm", "si_mm"];
    for (n, x) in kin.iter().zip(c(&s.pf_kinematics)) {
        put(&format!("pf_{n}"), x);
    }
    for (n, x) in kin.iter().zip(c(&s.tf_kinematics)) {
        put(&format!("tf_{n}"), x);
    }
    let f = &s.pf_force_n;
    put("pf_force_ml_n", f.ml);
    put("pf_force_ap_n", f.ap);
    put("pf_force_si_n", f.si);
    put("pf_force_resultant_n", f.resultant);
    put("tf_si_load_n", s.tf_compression_n);
    put("patellar_tendon_n", s.patellar_tendon_n);
    put("quad_force_n", s.quad_force_n);
    put("wrap_force_n", s.wrap_force_n);
    for (side, p) in [
        ("medial", s.lowest_points.medial_mm),
        ("lateral", s.lowest_points.lateral_mm),
    ] {
        for (axis, x) in ["ml", "ap", "si"].iter().zip(p) {
            put(&format!("lowest_{side}_{axis}_mm"), x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_output_is_produced_and_the_moment_arm_is_the_path_slope() {
        // A flexing sweep 0→40° where the path grows 0.8 mm per degree.
        let mut series = Vec::new();
        let mut path = Vec::new();
        for i in 0..=400 {
            let f = i as f64 * 0.1;
            series.push(Sample {
                running: true,
                phase: Some(0.25),
                flexion_deg: f,
                pf_n: [1.0, 2.0, 3.0],
                tf_compression_n: 100.0,
                ..Sample::default()
            });
            path.push(100.0 + 0.8 * f);
        }
        let out = outputs_at(&series, &path, 40.0, &[20.0, 40.0], &[Direction::Flexing]);
        assert_eq!(out.len(), 2);
        for name in OUTPUT_NAMES {
            assert!(out[0].values.contains_key(*name), "{name}");
        }
        let arm = out[0].values["quad_moment_arm_mm"];
        assert!((arm - 0.8 / 1f64.to_radians()).abs() < 1e-6, "{arm}");
        assert!((out[0].values["quad_elongation_mm"] - 16.0).abs() < 0.3);
        // at the peak the window moves inside the range (its top bin holds
        // only the half degree below the peak)
        assert!((out[1].values["quad_moment_arm_mm"] / arm - 1.0).abs() < 0.1);
    }
}

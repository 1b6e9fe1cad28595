//! `kneerig sim dkb`: the simple deep knee bend (RIG.md experiment 2). One
//! lockstep run; from its recording, every phase-locked sample binned by
//! the VIVO's measured flexion (nearest degree) and by the direction of
//! motion (the VIVO phase: flexing in the first half of each cycle),
//! averaged over all cycles.

use super::StudyError;
use super::execute::{RunContext, completed, run_lockstep};
use super::report::{Coords, LowestPoints, PfForce, RunInfo};
use super::series::{Mean, Sample, read_series};
use super::setup::{self, Patella, StudyRig};
use std::path::Path;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct DkbOptions {
    /// Patella height.
    pub patella: Patella,
    /// Peak flexion (degrees; 80 in the study, 120 in the sensitivity runs).
    pub max_flexion_deg: f64,
    /// Cycles.
    pub cycles: u32,
    /// Flexion cycles per second.
    pub frequency_hz: f64,
}

impl Default for DkbOptions {
    /// The study's protocol: neutral, 0–80°, five cycles at 0.015 Hz.
    fn default() -> Self {
        DkbOptions {
            patella: Patella::Neutral,
            max_flexion_deg: 80.0,
            cycles: 5,
            frequency_hz: setup::DKB_FREQUENCY_HZ,
        }
    }
}

pub use super::report::{Direction, DkbReport, DkbSample};

const N: usize = 26;

fn values(s: &Sample) -> [f64; N] {
    let mut v = [0.0; N];
    v[0] = s.quad_n;
    v[1..4].copy_from_slice(&s.pf_n);
    v[4] = s.tf_compression_n;
    v[5] = s.patellar_tendon_n;
    v[6] = s.wrap_force_n;
    v[7] = s.flexion_deg;
    v[8..14].copy_from_slice(&s.tf_kin);
    v[14..20].copy_from_slice(&s.pf_kin);
    v[20..23].copy_from_slice(&s.lowest_mm[0]);
    v[23..26].copy_from_slice(&s.lowest_mm[1]);
    v
}

/// Bin a run's series; `max_flexion_deg` bounds the bins.
pub fn analyse(series: &[Sample], max_flexion_deg: f64, recording: &Path) -> Result<Vec<DkbSample>, StudyError> {
    let nbins = max_flexion_deg.round().max(0.0) as usize + 1;
    let mut bins = vec![[Mean::<N>::default(); 2]; nbins];
    for s in series.iter().filter(|s| s.running) {
        let Some(phase) = s.phase else { continue };
        let dir = usize::from(phase - phase.floor() >= 0.5);
        let b = (s.flexion_deg.round().max(0.0) as usize).min(nbins - 1);
        bins[b][dir].add(&values(s));
    }
    let mut out = Vec::new();
    for (dir, d) in [(0, Direction::Flexing), (1, Direction::Extending)] {
        for (b, bin) in bins.iter().enumerate() {
            let m = &bin[dir];
            if m.n == 0 {
                continue;
            }
            let v = m.mean();
            let six = |k: usize| [v[k], v[k + 1], v[k + 2], v[k + 3], v[k + 4], v[k + 5]];
            out.push(DkbSample {
                flexion_deg: b as f64,
                phase: d,
                samples_averaged: m.n,
                quad_force_n: v[0],
                pf_force_n: PfForce::new([v[1], v[2], v[3]]),
                tf_compression_n: v[4],
                patellar_tendon_n: v[5],
                wrap_force_n: v[6],
                tf_kinematics: Coords::new(six(8)),
                pf_kinematics: Coords::new(six(14)),
                lowest_points: LowestPoints::new([v[20], v[21], v[22]], [v[23], v[24], v[25]]),
            });
        }
    }
    if out.is_empty() {
        return Err(StudyError::NoData {
            path: recording.to_path_buf(),
            what: "no phase-locked sample (the run never reached `running`)".into(),
        });
    }
    Ok(out)
}

/// Run the DKB per `opts` on `rig`, analysed from its recording; the table
/// is written beside it.
pub fn run_dkb(rig: &StudyRig, opts: &DkbOptions, ctx: &RunContext) -> Result<DkbReport, StudyError> {
    setup::check_common(opts.cycles, opts.frequency_hz)?;
    if !(opts.max_flexion_deg.is_finite() && (10.0..=120.0).contains(&opts.max_flexion_deg)) {
        return Err(StudyError::Option {
            option: "--max-flexion",
            value: opts.max_flexion_deg.to_string(),
            reason: "must be 10–120° (80 in the study, 120 in the sensitivity runs)",
        });
    }
    let cfg = rig.config_for(opts.patella)?;
    let profile = setup::dkb_profile(opts.max_flexion_deg, opts.cycles, opts.frequency_hz, opts.patella);
    let summary = run_lockstep(&cfg, &profile, rig.geometry_for(&cfg)?, ctx)?;
    let runs = vec![RunInfo::new(&profile.profile.name, &summary)];
    let ended_cleanly = completed(&summary);
    let mut report = DkbReport {
        protocol: "dkb",
        patella: opts.patella,
        max_flexion_deg: opts.max_flexion_deg,
        cycles: opts.cycles,
        frequency_hz: opts.frequency_hz,
        quad_setpoint_n: setup::DKB_QUAD_N,
        samples: Vec::new(),
        runs,
        table_csv: None,
    };
    if let Some(path) = summary.recording {
        let series = read_series(&path)?;
        match analyse(&series, opts.max_flexion_deg, &path) {
            Ok(samples) => report.samples = samples,
            // A run that ended early (fault, stop) may hold no sample: the
            // run entry says how it ended, and the command fails.
            Err(e) if !ended_cleanly => {
                tracing::warn!(error = %e, "no samples: the run ended early");
            }
            Err(e) => return Err(e),
        }
        let csv = path.with_extension("dkb.csv");
        super::table::write_dkb_csv(&report, &csv)?;
        report.table_csv = Some(csv);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_names_directions_as_the_json_does() {
        for d in [Direction::Flexing, Direction::Extending] {
            assert_eq!(serde_json::to_value(d).unwrap(), d.name());
        }
    }

    #[test]
    fn samples_bin_by_degree_and_direction() {
        let mk = |phase: f64, flex: f64, si: f64| Sample {
            running: true,
            phase: Some(phase),
            flexion_deg: flex,
            pf_n: [0.0, 100.0, si],
            ..Sample::default()
        };
        let s = [
            mk(0.25, 40.2, 10.0),
            mk(1.25, 39.8, 20.0),
            mk(0.75, 40.1, -30.0),
            Sample {
                running: false,
                ..mk(0.3, 40.0, 1e6)
            },
        ];
        let out = analyse(&s, 80.0, Path::new("d.mcap")).unwrap();
        assert_eq!(out.len(), 2);
        assert_eq!(
            (out[0].phase, out[0].flexion_deg, out[0].samples_averaged),
            (Direction::Flexing, 40.0, 2)
        );
        assert!((out[0].pf_force_n.si - 15.0).abs() < 1e-12);
        assert_eq!(out[1].phase, Direction::Extending);
        assert!((out[1].pf_force_n.si + 30.0).abs() < 1e-12);
    }
}

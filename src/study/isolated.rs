//! `kneerig sim isolated`: isolated quadriceps loading (RIG.md experiment
//! 1). One lockstep run per flexion; from each recording, the P-F cell at
//! the quadriceps peaks (VIVO phase ½ of each cycle, ±1 % of a cycle),
//! averaged per cycle and then over the cycles.

use super::StudyError;
use super::execute::{RunContext, completed, run_lockstep};
use super::parallel::map_in_order;
use super::report::{PfForce, RunInfo};
use super::series::{Mean, Sample, read_series};
use super::setup::{self, Patella, StudyRig};
use crate::config::LoadedConfig;
use sim_backend::knee::full::KneeGeometry;
use std::path::Path;
use std::sync::Arc;

/// Half-width of the window around each quadriceps peak (cycles): ±0.2 s
/// of a 20 s cycle, where the cosine is within 0.1 % of its peak.
pub const PEAK_WINDOW_CYCLES: f64 = 0.01;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct IsolatedOptions {
    /// Flexions held in turn (degrees).
    pub flexions_deg: Vec<f64>,
    /// Patella height.
    pub patella: Patella,
    /// Quadriceps cycles per flexion.
    pub cycles: u32,
    /// Quadriceps cycles per second.
    pub frequency_hz: f64,
}

impl Default for IsolatedOptions {
    /// The study's protocol: 15, 30, 45 and 60°, neutral, three cycles.
    fn default() -> Self {
        IsolatedOptions {
            flexions_deg: vec![15.0, 30.0, 45.0, 60.0],
            patella: Patella::Neutral,
            cycles: 3,
            frequency_hz: setup::ISOLATED_FREQUENCY_HZ,
        }
    }
}

pub use super::report::{IsolatedReport, IsolatedResult};

/// The peaks of one run's series at `flexion_deg`.
pub fn analyse(series: &[Sample], flexion_deg: f64, recording: &Path) -> Result<IsolatedResult, StudyError> {
    let mut cycles: Vec<(i64, Mean<8>)> = Vec::new();
    for s in series.iter().filter(|s| s.running) {
        let Some(phase) = s.phase else { continue };
        let cycle = phase.floor();
        if (phase - cycle - 0.5).abs() > PEAK_WINDOW_CYCLES {
            continue;
        }
        let c = cycle as i64;
        if cycles.last().is_none_or(|(k, _)| *k != c) {
            cycles.push((c, Mean::default()));
        }
        let v = [
            s.pf_n[0],
            s.pf_n[1],
            s.pf_n[2],
            s.quad_n,
            s.patellar_tendon_n,
            s.tf_compression_n,
            s.wrap_force_n,
            s.flexion_deg,
        ];
        if let Some((_, m)) = cycles.last_mut() {
            m.add(&v);
        }
    }
    if cycles.is_empty() {
        return Err(StudyError::NoData {
            path: recording.to_path_buf(),
            what: "no phase-locked sample at a quadriceps peak (did the run reach its first peak?)".into(),
        });
    }
    let mut over = Mean::<8>::default();
    for (_, m) in &cycles {
        over.add(&m.mean());
    }
    let m = over.mean();
    Ok(IsolatedResult {
        flexion_deg,
        measured_flexion_deg: m[7],
        pf_force_n: PfForce::new([m[0], m[1], m[2]]),
        quad_force_n: m[3],
        patellar_tendon_n: m[4],
        tf_compression_n: m[5],
        wrap_force_n: m[6],
        cycles: cycles.len(),
        recording: Some(recording.to_path_buf()),
        quad_rmse_n: f64::NAN,
    })
}

/// Run isolated loading per `opts` on `rig`: one run per flexion (up to
/// `ctx.jobs()` at once), each analysed from its recording; the table is
/// written beside the last one.
pub fn run_isolated(rig: &StudyRig, opts: &IsolatedOptions, ctx: &RunContext) -> Result<IsolatedReport, StudyError> {
    setup::check_common(opts.cycles, opts.frequency_hz)?;
    if opts.flexions_deg.is_empty() {
        return Err(StudyError::Option {
            option: "--flexions",
            value: String::new(),
            reason: "needs at least one flexion",
        });
    }
    if let Some(f) = opts
        .flexions_deg
        .iter()
        .find(|f| !(f.is_finite() && (0.0..=120.0).contains(*f)))
    {
        return Err(StudyError::Option {
            option: "--flexions",
            value: f.to_string(),
            reason: "each flexion must be 0–120°",
        });
    }
    let cfg = rig.config_for(opts.patella)?;
    let geo = rig.geometry_for(&cfg)?;
    // The flexions are independent runs: `ctx.jobs()` of them at once,
    // gathered in the order asked for.
    let outcomes = map_in_order(opts.flexions_deg.len(), ctx.jobs(), |k| {
        run_one(&cfg, &geo, opts, opts.flexions_deg[k], ctx)
    });
    let mut results = Vec::new();
    let mut runs = Vec::new();
    for o in outcomes {
        let (run, result) = o?;
        runs.push(run);
        results.extend(result);
    }
    let mut report = IsolatedReport {
        protocol: "isolated",
        patella: opts.patella,
        quad_range_n: [setup::ISOLATED_QUAD_N.0, setup::ISOLATED_QUAD_N.1],
        cycles: opts.cycles,
        frequency_hz: opts.frequency_hz,
        results,
        runs,
        table_csv: None,
    };
    if let Some(last) = report.runs.last().and_then(|r| r.recording.clone()) {
        let csv = last.with_extension("isolated.csv");
        super::table::write_isolated_csv(&report, &csv)?;
        report.table_csv = Some(csv);
    }
    Ok(report)
}

/// One flexion's run and, when it recorded a peak, its result.
fn run_one(
    cfg: &LoadedConfig,
    geo: &Arc<KneeGeometry>,
    opts: &IsolatedOptions,
    flex: f64,
    ctx: &RunContext,
) -> Result<(RunInfo, Option<IsolatedResult>), StudyError> {
    let profile = setup::isolated_profile(flex, opts.cycles, opts.frequency_hz, opts.patella);
    let summary = run_lockstep(cfg, &profile, geo.clone(), ctx)?;
    let run = RunInfo::new(&profile.profile.name, &summary);
    let Some(path) = summary.recording.clone() else {
        return Ok((run, None));
    };
    let series = read_series(&path)?;
    match analyse(&series, flex, &path) {
        Ok(mut r) => {
            r.quad_rmse_n = summary.quad_rmse_n;
            Ok((run, Some(r)))
        }
        // A run that ended early (fault, stop) may hold no peak: its run
        // entry says how it ended, and the command fails.
        Err(e) if !completed(&summary) => {
            tracing::warn!(error = %e, state = summary.state, "no result at {flex}°: the run ended early");
            Ok((run, None))
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(phase: f64, ap: f64) -> Sample {
        Sample {
            running: true,
            phase: Some(phase),
            pf_n: [1.0, ap, -2.0],
            quad_n: 1000.0,
            ..Sample::default()
        }
    }

    #[test]
    fn peaks_are_averaged_per_cycle_then_over_cycles() {
        // Cycle 0 has two peak samples (100, 200), cycle 1 one (600): the
        // per-cycle means 150 and 600 average to 375.
        let s = [
            sample(0.2, 9999.0),
            sample(0.495, 100.0),
            sample(0.505, 200.0),
            sample(1.5, 600.0),
            sample(1.7, -9999.0),
        ];
        let r = analyse(&s, 30.0, Path::new("x.mcap")).unwrap();
        assert_eq!(r.cycles, 2);
        assert!((r.pf_force_n.ap - 375.0).abs() < 1e-9, "{r:?}");
        assert!((r.pf_force_n.resultant - (1.0f64 + 375.0 * 375.0 + 4.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn no_peak_is_an_error_naming_the_file() {
        let e = analyse(&[sample(0.1, 1.0)], 30.0, Path::new("r.mcap")).unwrap_err();
        assert!(e.to_string().contains("r.mcap"), "{e}");
    }
}

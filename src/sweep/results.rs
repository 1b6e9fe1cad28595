//! A complete sweep's results on disk (`results/` of a sweep folder): the
//! correlations ([`super::analysis`]) as CSV, Markdown and JSON, the
//! per-trial tables, and the heatmaps ([`super::figures`]).

use super::SweepError;
use super::analysis::{Analysis, analyse, correlations_csv, correlations_md, trial_tables};
use super::error::io;
use super::figures::heatmap;
use super::store::ProblemSummary;
use super::trial::TrialResult;
use std::path::Path;

/// Write the analysis and tables of a complete sweep into `dir`
/// (`results/` of a sweep folder), figures included.
pub fn write_results(
    dir: &Path,
    p: &ProblemSummary,
    hash: &str,
    trials: &[TrialResult],
) -> Result<Analysis, SweepError> {
    std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
    let a = analyse(p, hash, trials);
    let w = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(io("writing", &path))
    };
    w("correlations.csv", &correlations_csv(&a))?;
    w("correlations.md", &correlations_md(p, &a))?;
    w(
        "correlations.json",
        &(serde_json::to_string_pretty(&a).unwrap_or_default() + "\n"),
    )?;
    let (ins, outs) = trial_tables(p, trials);
    w("inputs.csv", &ins)?;
    w("outputs.csv", &outs)?;
    let (svg, csv) = heatmap(p, &a, &p.angles_deg);
    w("heatmap.svg", &svg)?;
    w("heatmap.csv", &csv)?;
    if p.all_angles_deg.len() > p.angles_deg.len() {
        let mut all = p.all_angles_deg.clone();
        all.sort_by(f64::total_cmp);
        let (svg, csv) = heatmap(p, &a, &all);
        w("heatmap-all-angles.svg", &svg)?;
        w("heatmap-all-angles.csv", &csv)?;
    }
    Ok(a)
}

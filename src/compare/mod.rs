//! `kneerig compare`: the knee model against the rig, as the study reports
//! it (RIG.md, "Agreement metrics"). Each side is one or more recordings
//! (MCAP from any backend) or tidy CSV files; runs are matched by protocol
//! and condition, aligned as the study aligns them, and compared channel
//! by channel on d = model − experiment; the output is the study's four
//! tables (Markdown, CSV, JSON), its figures (SVG with the CSV of what each
//! draws) and one self-contained `report.html`.
//!
//! - [`channel`] — the channels, units and sign conventions.
//! - [`data`] — the runs compared and their provenance.
//! - [`load`] — recordings read into runs.
//! - [`tidy`] — the tidy CSV format, written (`kneerig export --tidy`) and read.
//! - [`align`] — quadriceps peaks (isolated) and flexion bins (DKB).
//! - [`pair`] — matching experiment and model, aligning each pair.
//! - [`metrics`] — RMSE, nRMSE, ME, STD.
//! - [`tables`] — the four tables.
//! - [`svg`], [`figures`] — the figures.
//! - [`report`] — `report.html`.
//!
//! The module depends on the recording formats only, never on the HTTP
//! server or the study commands (`kneerig bench compare`, which makes its
//! recordings with them, is [`crate::bench::compare`]).

pub mod align;
pub mod channel;
pub mod data;
pub mod error;
pub mod figures;
pub mod load;
pub mod metrics;
pub mod pair;
pub mod report;
pub mod svg;
pub mod tables;
pub mod tidy;

pub use error::CompareError;
pub use load::Input;

use serde::Serialize;
use std::path::{Path, PathBuf};

/// What `kneerig compare --json` prints, and `DIR/tables.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// How each protocol was aligned.
    pub alignment: Alignment,
    /// The metrics' definitions.
    pub metrics: &'static str,
    /// The four tables.
    pub tables: Vec<tables::Table>,
    /// The figures written (SVG and CSV), by id.
    pub figures: Vec<String>,
    /// The experiment's inputs.
    pub experiment: Vec<data::Provenance>,
    /// The model's inputs.
    pub model: Vec<data::Provenance>,
    /// The output folder.
    pub out: PathBuf,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// How each protocol was aligned.
#[derive(Debug, Clone, Serialize)]
pub struct Alignment {
    /// Isolated loading.
    pub isolated: &'static str,
    /// The DKB.
    pub dkb: &'static str,
}

/// Read both sides, compare, write the tables, figures and report into
/// `out`.
pub fn run(experiment: &[Input], model: &[Input], out: &Path, progress: bool) -> Result<CompareReport, CompareError> {
    let e = load::read_inputs(experiment, progress)?;
    let m = load::read_inputs(model, progress)?;
    compare_runs(&e, &m, out)
}

/// `kneerig compare --shadowed FILE`: one shadowed recording read as both
/// sides, the experiment its measured channels and the model its
/// `/shadow/*` predictions; then as [`run`].
pub fn run_shadowed(file: &Input, out: &Path) -> Result<CompareReport, CompareError> {
    let bar = indicatif::ProgressBar::hidden();
    let c = file.condition.as_deref();
    let e = load::read_mcap_side(&file.path, c, &bar, load::Side::Measured)?;
    let m = load::read_mcap_side(&file.path, c, &bar, load::Side::Shadow)?;
    compare_runs(&[e], &[m], out)
}

/// `kneerig export --tidy`: a recording's phase-locked samples in the
/// tidy CSV format this module reads (docs/tidy-csv.md); `condition`
/// names the condition when the profile does not. Returns the rows
/// written.
pub fn export_tidy(path: &Path, out: &Path, condition: Option<&str>) -> Result<u64, CompareError> {
    let input = Input {
        condition: condition.map(str::to_string),
        path: path.to_path_buf(),
    };
    let runs = load::read_inputs(&[input], true)?;
    tidy::write(&runs, out)
}

/// Compare runs already read, and write the outputs into `out`.
pub fn compare_runs(experiment: &[data::Run], model: &[data::Run], out: &Path) -> Result<CompareReport, CompareError> {
    let c = pair::compare(experiment, model)?;
    let tables = tables::tables(&c)?;
    let figs = figures::figures(&c);
    std::fs::create_dir_all(out).map_err(|e| CompareError::io(out, e))?;
    let mut files = tables::write_all(&tables, out)?;
    files.extend(figures::write_all(&figs, out)?);
    let mut report = CompareReport {
        alignment: Alignment {
            isolated: align::ISOLATED_TEXT,
            dkb: align::DKB_TEXT,
        },
        metrics: metrics::TEXT,
        tables,
        figures: figs.iter().map(|f| f.id.to_string()).collect(),
        experiment: c.experiment.clone(),
        model: c.model.clone(),
        out: out.to_path_buf(),
        files: Vec::new(),
    };
    let html = out.join("report.html");
    std::fs::write(&html, report::html(&report.tables, &figs, &c.experiment, &c.model))
        .map_err(|e| CompareError::io(&html, e))?;
    files.push(html);
    let json = out.join("tables.json");
    files.push(json.clone());
    report.files = files;
    let text = serde_json::to_string_pretty(&report).map_err(|e| CompareError::io(&json, e.into()))?;
    std::fs::write(&json, text).map_err(|e| CompareError::io(&json, e))?;
    Ok(report)
}

impl CompareReport {
    /// The tables as Markdown, and where everything went.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        for t in &self.tables {
            s.push_str(&t.markdown());
            s.push('\n');
        }
        s.push_str(&format!(
            "report: {}\nfigures: {}\n",
            self.out.join("report.html").display(),
            self.figures.join(", ")
        ));
        s
    }
}

//! The study's four tables from a [`Comparison`], and their Markdown, CSV
//! and JSON forms:
//!
//! 1. P-F loads (M-L, A-P, S-I) at the quadriceps peaks, isolated loading;
//! 2. T-F and P-F kinematics during the DKB, per patella condition;
//! 3. the condyles' lowest-point translations during the DKB;
//! 4. P-F loads during the DKB.

use super::align;
use super::channel::{self, CHANNELS};
use super::error::CompareError;
use super::metrics::{self, Metrics, metrics};
use super::pair::{Comparison, DkbPair};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A table cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cell {
    /// Text (a condition, an axis, a unit).
    Text(String),
    /// A number (NaN is written `null` in JSON and empty in CSV).
    Num(f64),
}

/// One table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// `table1` … `table4`.
    pub id: &'static str,
    /// Title.
    pub title: String,
    /// What was aligned on what, what the metrics are, the normaliser.
    pub notes: Vec<String>,
    /// Column names (with units).
    pub columns: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Cell>>,
}

fn t(s: impl Into<String>) -> Cell {
    Cell::Text(s.into())
}

fn metric_cells(k: &Metrics) -> [Cell; 5] {
    [
        Cell::Num(k.rmse),
        Cell::Num(k.nrmse_pct),
        Cell::Num(k.me),
        Cell::Num(k.std),
        Cell::Num(k.normaliser),
    ]
}

const METRIC_COLUMNS: [&str; 5] = ["RMSE", "nRMSE (%)", "ME", "STD", "normaliser"];

/// Table 1: P-F loads at the quadriceps peaks, isolated loading.
pub fn table1(c: &Comparison) -> Table {
    let mut columns: Vec<String> = [
        "flexion (deg)",
        "axis",
        "unit",
        "experiment mean",
        "experiment SD",
        "model mean",
        "model SD",
        "cycles (exp/model)",
    ]
    .map(String::from)
    .to_vec();
    columns.extend(METRIC_COLUMNS.map(String::from));
    let mut rows = Vec::new();
    for &i in &channel::PF_FORCE {
        let e: Vec<f64> = c.isolated.iter().map(|p| p.experiment.values[i].mean).collect();
        let m: Vec<f64> = c.isolated.iter().map(|p| p.model.values[i].mean).collect();
        if e.is_empty() {
            break;
        }
        let all = metrics(&e, &m);
        for p in &c.isolated {
            let (x, y) = (p.experiment.values[i], p.model.values[i]);
            // One point per condition: RMSE = |d|, ME = d, STD = 0; the
            // normaliser is that of all angles.
            let mut k = metrics(&[x.mean], &[y.mean]);
            k.normaliser = all.normaliser;
            k.nrmse_pct = 100.0 * k.rmse / k.normaliser;
            let mut row = vec![
                t(&p.condition),
                t(CHANNELS[i].label),
                t(CHANNELS[i].unit),
                Cell::Num(x.mean),
                Cell::Num(x.sd),
                Cell::Num(y.mean),
                Cell::Num(y.sd),
                t(format!("{}/{}", p.experiment.cycles, p.model.cycles)),
            ];
            row.extend(metric_cells(&k));
            rows.push(row);
        }
        let (se, sm) = (align::Stat::of(&e), align::Stat::of(&m));
        let mut row = vec![
            t("all"),
            t(CHANNELS[i].label),
            t(CHANNELS[i].unit),
            Cell::Num(se.mean),
            Cell::Num(se.sd),
            Cell::Num(sm.mean),
            Cell::Num(sm.sd),
            t(format!("{} angles", e.len())),
        ];
        row.extend(metric_cells(&all));
        rows.push(row);
    }
    Table {
        id: "table1",
        title: "Table 1. P-F loads at the quadriceps peaks, isolated loading (force of the femur on the patella, patella frame)".into(),
        notes: vec![
            align::ISOLATED_TEXT.into(),
            metrics::TEXT.into(),
            "Per-angle rows: one pair of means, so RMSE = |d|, ME = d, STD = 0; their normaliser is the range of the experiment's means over all angles. `all` rows: the metrics over the angles; mean and SD columns there are over the angles' means.".into(),
            "Signs: M-L + lateral, A-P + anterior, S-I + superior.".into(),
        ],
        columns,
        rows,
    }
}

fn dkb_table(
    id: &'static str,
    title: &str,
    c: &Comparison,
    channels: &[usize],
    extra: &str,
) -> Result<Table, CompareError> {
    let mut columns: Vec<String> = [
        "condition",
        "channel",
        "unit",
        "bins",
        "flexion from (deg)",
        "flexion to (deg)",
    ]
    .map(String::from)
    .to_vec();
    columns.extend(METRIC_COLUMNS.map(String::from));
    let mut rows = Vec::new();
    for p in &c.dkb {
        let (lo, hi) = range(p);
        for &i in channels {
            let (e, m) = p.paired(i);
            let k = metrics(&e, &m);
            let mut row = vec![
                t(&p.condition),
                t(CHANNELS[i].label),
                t(CHANNELS[i].unit),
                Cell::Num(k.n as f64),
                Cell::Num(lo),
                Cell::Num(hi),
            ];
            row.extend(metric_cells(&k));
            rows.push(row);
        }
    }
    Ok(Table {
        id,
        title: title.into(),
        notes: vec![align::DKB_TEXT.into(), metrics::TEXT.into(), extra.into()],
        columns,
        rows,
    })
}

/// The flexion range of a DKB pair's common bins.
pub fn range(p: &DkbPair) -> (f64, f64) {
    let all = p.common.iter().flatten();
    let lo = all.clone().min().copied().unwrap_or(0) as f64;
    let hi = all.max().copied().unwrap_or(0) as f64;
    (lo, hi)
}

/// All four tables.
pub fn tables(c: &Comparison) -> Result<Vec<Table>, CompareError> {
    let mut kin = channel::TF_KIN.to_vec();
    kin.extend(channel::PF_KIN);
    Ok(vec![
        table1(c),
        dkb_table(
            "table2",
            "Table 2. T-F and P-F kinematics during the DKB (Grood–Suntay; T-F tibia relative to femur, P-F patella relative to femur)",
            c,
            &kin,
            "Rotations F-E, V-V, I-E (deg), translations M-L, A-P, S-I (mm); + flexion, + varus, + internal, + lateral, + anterior, + superior.",
        )?,
        dkb_table(
            "table3",
            "Table 3. Lowest-point translations of the medial and lateral condyles during the DKB (tibial frame)",
            c,
            &channel::LOWEST,
            "M-L + lateral, A-P + anterior, S-I + superior (mm).",
        )?,
        dkb_table(
            "table4",
            "Table 4. P-F loads during the DKB (force of the femur on the patella, patella frame)",
            c,
            &channel::PF_FORCE,
            "M-L + lateral, A-P + anterior, S-I + superior (N).",
        )?,
    ])
}

/// A number as the Markdown table shows it.
pub fn fmt_num(x: f64) -> String {
    if x.is_nan() {
        "–".into()
    } else if x == 0.0 {
        "0".into()
    } else if x.fract() == 0.0 && x.abs() < 1e6 {
        format!("{x:.0}")
    } else if x.abs() >= 1e5 || x.abs() < 1e-3 {
        format!("{x:.2e}")
    } else {
        format!("{x:.3}")
    }
}

fn cell_text(c: &Cell) -> String {
    match c {
        Cell::Text(s) => s.clone(),
        Cell::Num(x) => fmt_num(*x),
    }
}

impl Table {
    /// As Markdown: title, notes, the table.
    pub fn markdown(&self) -> String {
        let mut s = format!("### {}\n\n", self.title);
        for n in &self.notes {
            let _ = writeln!(s, "- {n}");
        }
        if self.rows.is_empty() {
            s.push_str("\n(no pair of runs of this protocol compared)\n");
            return s;
        }
        let _ = writeln!(s, "\n| {} |", self.columns.join(" | "));
        let _ = writeln!(s, "|{}|", vec!["---"; self.columns.len()].join("|"));
        for r in &self.rows {
            let _ = writeln!(s, "| {} |", r.iter().map(cell_text).collect::<Vec<_>>().join(" | "));
        }
        s
    }

    /// As HTML (for the report).
    pub fn html(&self) -> String {
        let mut s = format!("<h3>{}</h3>\n<ul>", esc(&self.title));
        for n in &self.notes {
            let _ = write!(s, "<li>{}</li>", esc(n));
        }
        s.push_str("</ul>\n");
        if self.rows.is_empty() {
            s.push_str("<p>(no pair of runs of this protocol compared)</p>\n");
            return s;
        }
        s.push_str("<table><tr>");
        for c in &self.columns {
            let _ = write!(s, "<th>{}</th>", esc(c));
        }
        s.push_str("</tr>\n");
        for r in &self.rows {
            s.push_str("<tr>");
            for c in r {
                let _ = write!(s, "<td>{}</td>", esc(&cell_text(c)));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</table>\n");
        s
    }

    /// Write as CSV (numbers at full precision, NaN empty).
    pub fn write_csv(&self, path: &Path) -> Result<(), CompareError> {
        let err = |e: csv::Error| CompareError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        };
        let mut w = csv::Writer::from_path(path).map_err(err)?;
        w.write_record(&self.columns).map_err(err)?;
        for r in &self.rows {
            w.write_record(r.iter().map(|c| match c {
                Cell::Text(s) => s.clone(),
                Cell::Num(x) if x.is_nan() => String::new(),
                Cell::Num(x) => x.to_string(),
            }))
            .map_err(err)?;
        }
        w.flush().map_err(|e| CompareError::io(path, e))?;
        Ok(())
    }
}

/// Escape text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Write every table as `DIR/tableN.md` and `DIR/tableN.csv`; returns the
/// files written.
pub fn write_all(tables: &[Table], dir: &Path) -> Result<Vec<PathBuf>, CompareError> {
    let mut out = Vec::new();
    for t in tables {
        let md = dir.join(format!("{}.md", t.id));
        std::fs::write(&md, t.markdown()).map_err(|e| CompareError::io(&md, e))?;
        let csv = dir.join(format!("{}.csv", t.id));
        t.write_csv(&csv)?;
        out.extend([md, csv]);
    }
    Ok(out)
}

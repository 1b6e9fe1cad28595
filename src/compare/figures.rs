//! The study's figures from a [`Comparison`], each an SVG ([`super::svg`])
//! with a tidy CSV of exactly what it draws (`figure, panel, series, side,
//! condition, branch, x, y, y_low, y_high`):
//!
//! - `fig1-pf-force-isolated`: P-F force at the 1000 N quadriceps peak by
//!   flexion angle, experiment and model, ±1 SD error bars;
//! - `fig2-tf-kinematics`: T-F kinematics against flexion (six panels);
//! - `fig3-lowest-point-ap`: A-P translation of each condyle's lowest point;
//! - `fig4-pf-kinematics`: P-F kinematics against flexion (six panels);
//! - `fig5-pf-loads`: P-F loads against flexion;
//! - `fig6-model-tf-loads`: the model's T-F loads (compression, medial,
//!   lateral contact) against flexion.
//!
//! In the DKB figures the experiment is solid with a ±1 SD band and the
//! model dashed, one colour per condition; both branches (flexing,
//! extending) are drawn over the bins both sides cover.

use super::channel::{self, CHANNELS};
use super::error::CompareError;
use super::pair::{Comparison, DkbPair};
use super::svg::{PALETTE, Panel, Series, figure};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem.
    pub id: &'static str,
    /// Title.
    pub title: String,
    /// The SVG.
    pub svg: String,
    /// The tidy CSV of what is drawn.
    pub csv: String,
    /// Distinct series colours drawn (for checking a rendering).
    pub colours: Vec<&'static str>,
    /// Series paths drawn.
    pub series: usize,
}

const CSV_HEADER: &str = "figure,panel,series,side,condition,branch,x,y,y_low,y_high\n";

/// The colour of a DKB condition.
pub fn condition_colour(c: &str, k: usize) -> &'static str {
    match c {
        "baja" => PALETTE[0],
        "neutral" => PALETTE[2],
        "alta" => PALETTE[1],
        _ => PALETTE[3 + k % 3],
    }
}

const FLEXION: &str = "flexion (deg, VIVO measured)";

fn finish(id: &'static str, title: String, panels: Vec<Panel>, cols: usize, csv: String) -> Figure {
    let mut colours: Vec<&'static str> = Vec::new();
    let mut series = 0;
    for s in panels.iter().flat_map(|p| &p.series) {
        if s.lines
            .iter()
            .any(|l| l.iter().any(|(x, y)| x.is_finite() && y.is_finite()))
        {
            series += 1;
            if !colours.contains(&s.colour) {
                colours.push(s.colour);
            }
        }
    }
    Figure {
        id,
        svg: figure(&title, &panels, cols),
        title,
        csv,
        colours,
        series,
    }
}

#[allow(clippy::too_many_arguments)]
fn row(csv: &mut String, fig: &str, panel: &str, series: &str, side: &str, cond: &str, branch: &str, v: [f64; 4]) {
    let q = |s: &str| {
        if s.contains([',', '"']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    let num = |x: f64| if x.is_finite() { x.to_string() } else { String::new() };
    let _ = writeln!(
        csv,
        "{},{},{},{side},{},{branch},{},{},{},{}",
        q(fig),
        q(panel),
        q(series),
        q(cond),
        num(v[0]),
        num(v[1]),
        num(v[2]),
        num(v[3])
    );
}

fn fig1(c: &Comparison) -> Option<Figure> {
    if c.isolated.is_empty() {
        return None;
    }
    let id = "fig1-pf-force-isolated";
    let mut csv = CSV_HEADER.to_string();
    let mut panels = Vec::new();
    for &i in &channel::PF_FORCE {
        let mut series = Vec::new();
        for (k, side) in ["experiment", "model"].into_iter().enumerate() {
            let mut s = Series {
                name: side.into(),
                colour: PALETTE[k],
                dashed: k == 1,
                markers: true,
                ..Series::default()
            };
            let mut line = Vec::new();
            for p in &c.isolated {
                let x = p.condition.parse::<f64>().unwrap_or(f64::NAN);
                let st = if k == 0 {
                    p.experiment.values[i]
                } else {
                    p.model.values[i]
                };
                line.push((x, st.mean));
                s.error_bars.push((x, st.mean - st.sd, st.mean + st.sd));
                row(
                    &mut csv,
                    id,
                    CHANNELS[i].label,
                    side,
                    side,
                    &p.condition,
                    "",
                    [x, st.mean, st.mean - st.sd, st.mean + st.sd],
                );
            }
            s.lines.push(line);
            series.push(s);
        }
        panels.push(Panel {
            title: CHANNELS[i].label.into(),
            x_label: "flexion held (deg)".into(),
            y_label: channel::axis_label(i),
            series,
        });
    }
    Some(finish(
        id,
        "P-F force at the 1000 N quadriceps peak, isolated loading (mean ± 1 SD over cycles)".into(),
        panels,
        3,
        csv,
    ))
}

/// One side's curve of channel `i` over `bins` of each branch: lines and
/// bands, written to the CSV.
#[allow(clippy::too_many_arguments)]
fn curve(
    csv: &mut String,
    fig: &str,
    p: &DkbPair,
    model: bool,
    i: usize,
    k: usize,
    band: bool,
    own_bins: bool,
) -> Series {
    let side = if model { "model" } else { "experiment" };
    let cv = if model { &p.model } else { &p.experiment };
    let mut s = Series {
        name: format!("{} {side}", p.condition),
        colour: condition_colour(&p.condition, k),
        dashed: model,
        ..Series::default()
    };
    for (b, branch) in super::align::Branch::ALL.iter().enumerate() {
        let bins: Vec<i64> = if own_bins {
            cv.branches[b].keys().copied().collect()
        } else {
            p.common[b].clone()
        };
        let mut line = Vec::new();
        let mut bandv = Vec::new();
        for bin in bins {
            let st = cv.branches[b][&bin][i];
            let x = bin as f64;
            line.push((x, st.mean));
            bandv.push((x, st.mean - st.sd, st.mean + st.sd));
            row(
                csv,
                fig,
                CHANNELS[i].label,
                &s.name,
                side,
                &p.condition,
                branch.name(),
                [x, st.mean, st.mean - st.sd, st.mean + st.sd],
            );
        }
        s.lines.push(line);
        if band {
            s.bands.push(bandv);
        }
    }
    s
}

fn dkb_figure(c: &Comparison, id: &'static str, title: &str, channels: &[usize], cols: usize) -> Option<Figure> {
    if c.dkb.is_empty() {
        return None;
    }
    let mut csv = CSV_HEADER.to_string();
    let panels = channels
        .iter()
        .map(|&i| {
            let mut series = Vec::new();
            for (k, p) in c.dkb.iter().enumerate() {
                series.push(curve(&mut csv, id, p, false, i, k, true, false));
                series.push(curve(&mut csv, id, p, true, i, k, false, false));
            }
            Panel {
                title: CHANNELS[i].label.into(),
                x_label: FLEXION.into(),
                y_label: channel::axis_label(i),
                series,
            }
        })
        .collect();
    Some(finish(id, title.into(), panels, cols, csv))
}

fn fig6(c: &Comparison) -> Option<Figure> {
    let id = "fig6-model-tf-loads";
    let with: Vec<(usize, &DkbPair)> = c
        .dkb
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            channel::TF_LOADS.iter().all(|&i| {
                p.model
                    .branches
                    .iter()
                    .flat_map(|b| b.values())
                    .all(|v| v[i].mean.is_finite())
                    && p.model.branches.iter().any(|b| !b.is_empty())
            })
        })
        .collect();
    if with.is_empty() {
        return None;
    }
    let mut csv = CSV_HEADER.to_string();
    let panels = channel::TF_LOADS
        .iter()
        .map(|&i| Panel {
            title: CHANNELS[i].label.into(),
            x_label: FLEXION.into(),
            y_label: channel::axis_label(i),
            series: with
                .iter()
                .map(|(k, p)| {
                    let mut s = curve(&mut csv, id, p, true, i, *k, true, true);
                    s.dashed = false;
                    s
                })
                .collect(),
        })
        .collect();
    Some(finish(
        id,
        "Model T-F loads during the DKB (model truth; mean ± 1 SD over cycles)".into(),
        panels,
        3,
        csv,
    ))
}

/// Every figure there is data for.
pub fn figures(c: &Comparison) -> Vec<Figure> {
    let lp = [channel::LOWEST[1], channel::LOWEST[4]];
    [
        fig1(c),
        dkb_figure(
            c,
            "fig2-tf-kinematics",
            "T-F kinematics during the DKB (experiment solid ± 1 SD, model dashed)",
            &channel::TF_KIN,
            3,
        ),
        dkb_figure(
            c,
            "fig3-lowest-point-ap",
            "A-P translation of the condyles' lowest points during the DKB (experiment solid ± 1 SD, model dashed)",
            &lp,
            2,
        ),
        dkb_figure(
            c,
            "fig4-pf-kinematics",
            "P-F kinematics during the DKB (experiment solid ± 1 SD, model dashed)",
            &channel::PF_KIN,
            3,
        ),
        dkb_figure(
            c,
            "fig5-pf-loads",
            "P-F loads during the DKB (experiment solid ± 1 SD, model dashed)",
            &channel::PF_FORCE,
            3,
        ),
        fig6(c),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Write each figure as `DIR/<id>.svg` and `DIR/<id>.csv`.
pub fn write_all(figs: &[Figure], dir: &Path) -> Result<Vec<PathBuf>, CompareError> {
    let mut out = Vec::new();
    for f in figs {
        for (ext, text) in [("svg", &f.svg), ("csv", &f.csv)] {
            let p = dir.join(format!("{}.{ext}", f.id));
            std::fs::write(&p, text).map_err(|e| CompareError::io(&p, e))?;
            out.push(p);
        }
    }
    Ok(out)
}

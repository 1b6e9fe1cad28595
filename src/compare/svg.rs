//! A small SVG plotter, pure Rust and without fonts (the browser lays out
//! the text): panels on a grid, each with axes, ticks, grid lines, labelled
//! axes, and series drawn as lines (solid or dashed), translucent ±SD bands
//! and error bars; a legend below. Every drawn series is one
//! `<path class="series" data-series="…">` in the colour of its legend
//! entry; bands and error bars are lighter, so a screenshot shows each
//! series' own colour only where its line is.

use std::fmt::Write as _;

/// Series colours (none is grey; axes and text are).
pub const PALETTE: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

/// One series.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Colour (`#rrggbb`).
    pub colour: &'static str,
    /// Dashed line.
    pub dashed: bool,
    /// Polylines (x, y); NaN points break a line.
    pub lines: Vec<Vec<(f64, f64)>>,
    /// Bands (x, low, high), drawn translucent under the lines.
    pub bands: Vec<Vec<(f64, f64, f64)>>,
    /// Error bars (x, low, high).
    pub error_bars: Vec<(f64, f64, f64)>,
    /// Draw a marker at each point.
    pub markers: bool,
}

/// One panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// X axis label (with unit).
    pub x_label: String,
    /// Y axis label (with unit and sign).
    pub y_label: String,
    /// Series.
    pub series: Vec<Series>,
}

const W: f64 = 430.0;
const H: f64 = 300.0;
const ML: f64 = 72.0;
const MR: f64 = 16.0;
const MT: f64 = 28.0;
const MB: f64 = 48.0;

fn nice_step(range: f64) -> f64 {
    let raw = range / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    let f = raw / p;
    let n = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    n * p
}

fn bounds(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut see = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    };
    for s in &p.series {
        for l in &s.lines {
            for &(x, y) in l {
                see(x, y);
            }
        }
        for b in &s.bands {
            for &(x, lo, hi) in b {
                see(x, lo);
                see(x, hi);
            }
        }
        for &(x, lo, hi) in &s.error_bars {
            see(x, lo);
            see(x, hi);
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |a: f64, b: f64| {
        let r = b - a;
        if r <= 1e-12 * a.abs().max(1.0) {
            let h = a.abs().max(1.0) * 0.05;
            (a - h, b + h)
        } else {
            (a - 0.05 * r, b + 0.05 * r)
        }
    };
    (pad(x0, x1), pad(y0, y1))
}

fn esc(s: &str) -> String {
    super::tables::esc(s)
}

fn tick_text(v: f64, step: f64) -> String {
    let digits = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let v = if v.abs() < 1e-9 * step { 0.0 } else { v };
    format!("{v:.digits$}")
}

/// Render `panels` on a grid of `cols` columns under `title`.
pub fn figure(title: &str, panels: &[Panel], cols: usize) -> String {
    let cols = cols.max(1).min(panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    // Legend: unique entries in first-seen order.
    let mut legend: Vec<(&str, &str, bool)> = Vec::new();
    for s in panels.iter().flat_map(|p| &p.series) {
        if !legend
            .iter()
            .any(|l| l.0 == s.name && l.1 == s.colour && l.2 == s.dashed)
        {
            legend.push((&s.name, s.colour, s.dashed));
        }
    }
    let per_row = ((cols as f64 * W) / 260.0).floor().max(1.0) as usize;
    let legend_h = 22.0 * legend.len().div_ceil(per_row) as f64 + 10.0;
    let (fw, fh) = (cols as f64 * W, 34.0 + rows as f64 * H + legend_h);
    let mut o = String::new();
    let _ = writeln!(
        o,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{fw}" height="{fh}" viewBox="0 0 {fw} {fh}" font-family="sans-serif">"#
    );
    let _ = writeln!(o, r#"<rect x="0" y="0" width="{fw}" height="{fh}" fill="white"/>"#);
    let _ = writeln!(
        o,
        r##"<text x="{}" y="22" font-size="16" text-anchor="middle" fill="#000">{}</text>"##,
        fw / 2.0,
        esc(title)
    );
    for (k, p) in panels.iter().enumerate() {
        let (ox, oy) = ((k % cols) as f64 * W, 34.0 + (k / cols) as f64 * H);
        panel(&mut o, p, ox, oy);
    }
    let ly = 34.0 + rows as f64 * H + 8.0;
    for (k, (name, colour, dashed)) in legend.iter().enumerate() {
        let (lx, lyy) = (20.0 + (k % per_row) as f64 * 260.0, ly + 22.0 * (k / per_row) as f64);
        let dash = if *dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = writeln!(
            o,
            r##"<line class="legend" x1="{lx}" y1="{y}" x2="{}" y2="{y}" stroke="{colour}" stroke-width="2"{dash}/><text x="{}" y="{}" font-size="12" fill="#000">{}</text>"##,
            lx + 28.0,
            lx + 34.0,
            lyy + 10.0,
            esc(name),
            y = lyy + 6.0
        );
    }
    o.push_str("</svg>\n");
    o
}

fn panel(o: &mut String, p: &Panel, ox: f64, oy: f64) {
    let ((x0, x1), (y0, y1)) = bounds(p);
    let (pw, ph) = (W - ML - MR, H - MT - MB);
    let sx = |x: f64| ox + ML + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| oy + MT + (1.0 - (y - y0) / (y1 - y0)) * ph;
    let _ = writeln!(
        o,
        r##"<text x="{}" y="{}" font-size="13" text-anchor="middle" fill="#000">{}</text>"##,
        ox + ML + pw / 2.0,
        oy + 18.0,
        esc(&p.title)
    );
    // Grid and ticks.
    let (xs, ys) = (nice_step(x1 - x0), nice_step(y1 - y0));
    let mut v = (x0 / xs).ceil() * xs;
    while v <= x1 + 1e-9 * xs {
        let x = sx(v);
        let _ = writeln!(
            o,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e0e0e0"/><text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle" fill="#333">{}</text>"##,
            oy + MT,
            oy + MT + ph,
            oy + MT + ph + 15.0,
            tick_text(v, xs)
        );
        v += xs;
    }
    let mut v = (y0 / ys).ceil() * ys;
    while v <= y1 + 1e-9 * ys {
        let y = sy(v);
        let _ = writeln!(
            o,
            r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e0e0e0"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end" fill="#333">{}</text>"##,
            ox + ML,
            ox + ML + pw,
            ox + ML - 5.0,
            y + 4.0,
            tick_text(v, ys)
        );
        v += ys;
    }
    let _ = writeln!(
        o,
        r##"<rect x="{:.1}" y="{:.1}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="#000"/>"##,
        ox + ML,
        oy + MT
    );
    let _ = writeln!(
        o,
        r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle" fill="#000">{}</text>"##,
        ox + ML + pw / 2.0,
        oy + H - 10.0,
        esc(&p.x_label)
    );
    let (lx, ly) = (ox + 16.0, oy + MT + ph / 2.0);
    let _ = writeln!(
        o,
        r##"<text x="{lx:.1}" y="{ly:.1}" font-size="11" text-anchor="middle" fill="#000" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"##,
        esc(&p.y_label)
    );
    // Bands, then error bars, then lines.
    for s in &p.series {
        for b in &s.bands {
            let pts: Vec<&(f64, f64, f64)> = b
                .iter()
                .filter(|(x, lo, hi)| x.is_finite() && lo.is_finite() && hi.is_finite())
                .collect();
            if pts.len() < 2 {
                continue;
            }
            let mut d = String::new();
            for (k, (x, _, hi)) in pts.iter().enumerate() {
                let _ = write!(d, "{}{:.2},{:.2}", if k == 0 { "M" } else { "L" }, sx(*x), sy(*hi));
            }
            for (x, lo, _) in pts.iter().rev() {
                let _ = write!(d, "L{:.2},{:.2}", sx(*x), sy(*lo));
            }
            let _ = writeln!(
                o,
                r#"<path class="band" d="{d}Z" fill="{}" fill-opacity="0.18" stroke="none"/>"#,
                s.colour
            );
        }
        for &(x, lo, hi) in &s.error_bars {
            if !(x.is_finite() && lo.is_finite() && hi.is_finite()) {
                continue;
            }
            let (px, a, b) = (sx(x), sy(lo), sy(hi));
            let _ = writeln!(
                o,
                r#"<path class="error-bar" d="M{px:.2},{a:.2}V{b:.2}M{:.2},{a:.2}h8M{:.2},{b:.2}h8" stroke="{}" stroke-opacity="0.6" stroke-width="1.2" fill="none"/>"#,
                px - 4.0,
                px - 4.0,
                s.colour
            );
        }
    }
    for s in &p.series {
        let mut d = String::new();
        for l in &s.lines {
            let mut pen = false;
            for &(x, y) in l {
                if !(x.is_finite() && y.is_finite()) {
                    pen = false;
                    continue;
                }
                let _ = write!(d, "{}{:.2},{:.2}", if pen { "L" } else { "M" }, sx(x), sy(y));
                pen = true;
                if s.markers {
                    let _ = write!(d, "m-3,0h6m-3,-3v6m0,-3");
                }
            }
        }
        if d.is_empty() {
            continue;
        }
        let dash = if s.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = writeln!(
            o,
            r#"<path class="series" data-series="{}" d="{d}" stroke="{}" stroke-width="2.5" fill="none" shape-rendering="crispEdges"{dash}/>"#,
            esc(&s.name),
            s.colour
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_has_one_series_path_per_series_and_a_legend() {
        let s = |name: &str, colour, dashed| Series {
            name: name.into(),
            colour,
            dashed,
            lines: vec![vec![(0.0, 1.0), (1.0, 2.0), (2.0, f64::NAN), (3.0, 1.5)]],
            bands: vec![vec![(0.0, 0.5, 1.5), (1.0, 1.5, 2.5)]],
            ..Series::default()
        };
        let p = Panel {
            title: "T-F A-P".into(),
            x_label: "flexion (deg)".into(),
            y_label: "A-P (mm, + anterior)".into(),
            series: vec![s("exp", PALETTE[0], false), s("model", PALETTE[0], true)],
        };
        let svg = figure("Figure", &[p.clone(), p], 2);
        assert_eq!(svg.matches(r#"class="series""#).count(), 4);
        assert_eq!(svg.matches(r#"class="legend""#).count(), 2);
        assert!(svg.contains("A-P (mm, + anterior)") && svg.ends_with("</svg>\n"));
        assert!(!svg.contains("NaN"));
    }
}

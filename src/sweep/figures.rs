//! Figures as SVG text (no fonts, no rasteriser): the correlation heatmap
//! as the study draws it — rows outputs, columns inputs, one panel per
//! angle, red positive and blue negative (deeper with |r|), white where
//! |r| < 0.6, the slope printed in each coloured cell — with its data as
//! CSV beside it; and the scatter plot of one input against one output.

use super::analysis::{Analysis, R_THRESHOLD, pearson_slope, sig};
use super::store::ProblemSummary;
use std::fmt::Write as _;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Fill colour of a cell with correlation `r`.
pub fn colour(r: Option<f64>) -> String {
    match r {
        Some(r) if r.abs() >= R_THRESHOLD => {
            // 0.6 → light, 1.0 → full.
            let t = ((r.abs() - R_THRESHOLD) / (1.0 - R_THRESHOLD)).clamp(0.0, 1.0);
            let light = (200.0 - 170.0 * t).round() as u8;
            if r > 0.0 {
                format!("rgb(220,{light},{light})")
            } else {
                format!("rgb({light},{light},220)")
            }
        }
        _ => "rgb(255,255,255)".into(),
    }
}

const CELL_W: f64 = 64.0;
const CELL_H: f64 = 18.0;
const LABEL_W: f64 = 170.0;
const HEAD_H: f64 = 150.0;

/// The heatmap of `a` with one panel per angle of `angles` (and per
/// direction), and its CSV.
pub fn heatmap(p: &ProblemSummary, a: &Analysis, angles: &[f64]) -> (String, String) {
    let cols = p.keys.len() as f64;
    let rows = p.outputs.len() as f64;
    let panel_w = cols * CELL_W + 20.0;
    let panels: Vec<(String, f64)> = p
        .directions
        .iter()
        .flat_map(|d| angles.iter().map(move |a| (d.clone(), *a)))
        .collect();
    let width = LABEL_W + panel_w * panels.len() as f64 + 10.0;
    let height = HEAD_H + rows * CELL_H + 40.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="10">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="4" y="14" font-size="12">{}: Pearson r of output (row) on input (column), {} of {} trials; white: |r| &lt; {R_THRESHOLD}; number: slope (output units per input unit)</text>"#,
        esc(&a.name),
        a.ok,
        a.trials
    );
    let mut csv = String::from("direction,angle_deg,output,input,n,r,slope,shown\n");
    for (i, o) in p.outputs.iter().enumerate() {
        let y = HEAD_H + i as f64 * CELL_H + CELL_H * 0.7;
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{y}" text-anchor="end">{}</text>"#,
            LABEL_W - 6.0,
            esc(o)
        );
    }
    for (pi, (d, angle)) in panels.iter().enumerate() {
        let x0 = LABEL_W + pi as f64 * panel_w;
        let _ = writeln!(
            s,
            r#"<text x="{}" y="34" font-size="12" text-anchor="middle">{angle}° ({d})</text>"#,
            x0 + cols * CELL_W / 2.0
        );
        for (j, k) in p.keys.iter().enumerate() {
            let x = x0 + j as f64 * CELL_W + CELL_W / 2.0;
            let _ = writeln!(
                s,
                r#"<text x="{x}" y="{}" transform="rotate(-60 {x} {})">{}</text>"#,
                HEAD_H - 6.0,
                HEAD_H - 6.0,
                esc(k)
            );
        }
        for (i, o) in p.outputs.iter().enumerate() {
            for (j, k) in p.keys.iter().enumerate() {
                let c = a.get(d, *angle, o, k);
                let r = c.and_then(|c| c.r);
                let slope = c.and_then(|c| c.slope);
                let shown = c.is_some_and(|c| c.correlated);
                let (x, y) = (x0 + j as f64 * CELL_W, HEAD_H + i as f64 * CELL_H);
                let _ = writeln!(
                    s,
                    r##"<rect x="{x}" y="{y}" width="{CELL_W}" height="{CELL_H}" fill="{}" stroke="#999" stroke-width="0.5"/>"##,
                    colour(r)
                );
                if shown && let Some(sl) = slope {
                    let _ = writeln!(
                        s,
                        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                        x + CELL_W / 2.0,
                        y + CELL_H * 0.7,
                        sig(sl)
                    );
                }
                let f = |v: Option<f64>| v.map(|x| format!("{x:?}")).unwrap_or_default();
                let _ = writeln!(
                    csv,
                    "{d},{angle},{o},{k},{},{},{},{shown}",
                    c.map_or(0, |c| c.n),
                    f(r),
                    f(slope)
                );
            }
        }
    }
    s.push_str("</svg>\n");
    (s, csv)
}

/// A scatter plot of `y` (output) against `x` (input), with the
/// least-squares line and r in the title.
pub fn scatter(title: &str, xlabel: &str, ylabel: &str, x: &[f64], y: &[f64]) -> String {
    let (w, h, m) = (520.0, 400.0, 60.0);
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.05).max(1e-9);
        (lo - pad, hi + pad)
    };
    let (x0, x1) = range(x);
    let (y0, y1) = range(y);
    let px = |v: f64| m + (v - x0) / (x1 - x0) * (w - 1.5 * m);
    let py = |v: f64| h - m - (v - y0) / (y1 - y0) * (h - 1.5 * m);
    let fit = pearson_slope(x, y);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11">
<rect width="100%" height="100%" fill="white"/>
"#
    );
    let t = match fit {
        Some((r, sl)) => format!("{} (n = {}, r = {r:.3}, slope = {})", esc(title), x.len(), sig(sl)),
        None => format!("{} (n = {}, r undefined)", esc(title), x.len()),
    };
    let _ = writeln!(
        s,
        r#"<text x="{}" y="18" text-anchor="middle" font-size="12">{t}</text>"#,
        w / 2.0
    );
    let _ = writeln!(
        s,
        r#"<rect x="{m}" y="{}" width="{}" height="{}" fill="none" stroke="black"/>"#,
        m / 2.0,
        w - 1.5 * m,
        h - 1.5 * m
    );
    for (v, anchor, xx, yy) in [(x0, "start", m, h - m + 14.0), (x1, "end", w - m / 2.0, h - m + 14.0)] {
        let _ = writeln!(s, r#"<text x="{xx}" y="{yy}" text-anchor="{anchor}">{}</text>"#, sig(v));
    }
    for (v, yy) in [(y0, h - m), (y1, m / 2.0 + 10.0)] {
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{yy}" text-anchor="end">{}</text>"#,
            m - 4.0,
            sig(v)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        w / 2.0,
        h - m / 2.0 + 12.0,
        esc(xlabel)
    );
    let _ = writeln!(
        s,
        r#"<text x="14" y="{}" text-anchor="middle" transform="rotate(-90 14 {})">{}</text>"#,
        h / 2.0,
        h / 2.0,
        esc(ylabel)
    );
    for (a, b) in x.iter().zip(y) {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.2}" cy="{:.2}" r="3" fill="rgb(60,60,60)"/>"#,
            px(*a),
            py(*b)
        );
    }
    if let Some((_, sl)) = fit {
        let mx = x.iter().sum::<f64>() / x.len() as f64;
        let my = y.iter().sum::<f64>() / y.len() as f64;
        let line = |v: f64| my + sl * (v - mx);
        let _ = writeln!(
            s,
            r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="rgb(200,40,40)"/>"#,
            px(x0),
            py(line(x0)),
            px(x1),
            py(line(x1))
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_follow_the_sign_and_the_threshold() {
        assert_eq!(colour(Some(0.59)), "rgb(255,255,255)");
        assert_eq!(colour(None), "rgb(255,255,255)");
        assert!(colour(Some(0.9)).starts_with("rgb(220,"));
        assert!(colour(Some(-0.9)).ends_with(",220)"));
        let s = scatter("t", "x", "y", &[1.0, 2.0, 3.0], &[1.0, 2.5, 2.9]);
        assert_eq!(s.matches("<circle").count(), 3);
        assert!(s.contains("<line"));
    }
}

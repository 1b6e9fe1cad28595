//! Correlations between inputs and outputs: for every direction, angle,
//! output and input, over the trials that succeeded and reached that
//! output, Pearson's r and the least-squares slope (output units per input
//! unit). As in the study, |r| < 0.6 counts as no correlation. Tables as
//! CSV, Markdown and JSON, and the per-trial inputs and outputs as CSV.

use super::store::ProblemSummary;
use super::trial::TrialResult;
use serde::Serialize;
use std::fmt::Write as _;

/// Below this |r| a relation is reported as none.
pub const R_THRESHOLD: f64 = 0.6;

/// Pearson's r and the least-squares slope of `y` on `x`; `None` with
/// fewer than three pairs or when either varies not at all.
pub fn pearson_slope(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len().min(y.len());
    if n < 3 {
        return None;
    }
    let mx = x[..n].iter().sum::<f64>() / n as f64;
    let my = y[..n].iter().sum::<f64>() / n as f64;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        let (dx, dy) = (a - mx, b - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    // Relative to the values' size: a constant output is not a relation.
    let tiny = |s: f64, m: f64| s <= 1e-24 * (n as f64) * m.abs().max(1.0).powi(2);
    if tiny(sxx, mx) || tiny(syy, my) {
        return None;
    }
    Some(((sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0), sxy / sxx))
}

/// One input × output × angle × direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correlation {
    /// `flexing` or `extending`.
    pub direction: String,
    /// Flexion (degrees).
    pub angle_deg: f64,
    /// Output name.
    pub output: String,
    /// Input key.
    pub input: String,
    /// Trials in the statistic.
    pub n: usize,
    /// Pearson's r (`None`: undefined, e.g. a constant output).
    pub r: Option<f64>,
    /// Least-squares slope, output units per input unit.
    pub slope: Option<f64>,
    /// |r| ≥ 0.6.
    pub correlated: bool,
}

/// A failed trial, as the analysis lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failed {
    /// Trial index.
    pub index: usize,
    /// Why.
    pub reason: String,
}

/// The analysis of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Analysis {
    /// Problem name.
    pub name: String,
    /// Sweep hash.
    pub hash: String,
    /// Trials in all.
    pub trials: usize,
    /// Trials in the statistics.
    pub ok: usize,
    /// Trials left out, with their reasons.
    pub failed: Vec<Failed>,
    /// Input keys.
    pub inputs: Vec<String>,
    /// Every correlation, by direction, angle, output, input.
    pub correlations: Vec<Correlation>,
}

impl Analysis {
    /// The correlation of one cell.
    pub fn get(&self, direction: &str, angle: f64, output: &str, input: &str) -> Option<&Correlation> {
        self.correlations
            .iter()
            .find(|c| c.direction == direction && c.angle_deg == angle && c.output == output && c.input == input)
    }
}

/// The (input, output) pairs of one cell over the trials that have it.
pub fn pairs(trials: &[TrialResult], col: usize, direction: &str, angle: f64, output: &str) -> (Vec<f64>, Vec<f64>) {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for t in trials.iter().filter(|t| t.ok()) {
        let v = t
            .outputs
            .iter()
            .find(|o| o.direction == direction && o.angle_deg == angle)
            .and_then(|o| o.values.get(output));
        if let (Some(v), Some(i)) = (v, t.inputs.get(col)) {
            x.push(*i);
            y.push(*v);
        }
    }
    (x, y)
}

/// Analyse `trials` (sorted by index) of the sweep `hash` at every angle
/// kept.
pub fn analyse(p: &ProblemSummary, hash: &str, trials: &[TrialResult]) -> Analysis {
    let mut correlations = Vec::new();
    for d in &p.directions {
        for &a in &p.all_angles_deg {
            for o in &p.outputs {
                for (col, k) in p.keys.iter().enumerate() {
                    let (x, y) = pairs(trials, col, d, a, o);
                    let rs = pearson_slope(&x, &y);
                    correlations.push(Correlation {
                        direction: d.clone(),
                        angle_deg: a,
                        output: o.clone(),
                        input: k.clone(),
                        n: x.len(),
                        r: rs.map(|v| v.0),
                        slope: rs.map(|v| v.1),
                        correlated: rs.is_some_and(|(r, _)| r.abs() >= R_THRESHOLD),
                    });
                }
            }
        }
    }
    Analysis {
        name: p.name.clone(),
        hash: hash.to_string(),
        trials: trials.len(),
        ok: trials.iter().filter(|t| t.ok()).count(),
        failed: trials
            .iter()
            .filter(|t| !t.ok())
            .map(|t| Failed {
                index: t.index,
                reason: t.reason.clone().unwrap_or_default(),
            })
            .collect(),
        inputs: p.keys.clone(),
        correlations,
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:?}")).unwrap_or_default()
}

/// `correlations.csv`.
pub fn correlations_csv(a: &Analysis) -> String {
    let mut s = String::from("direction,angle_deg,output,input,n,r,slope,correlated\n");
    for c in &a.correlations {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            c.direction,
            c.angle_deg,
            c.output,
            c.input,
            c.n,
            opt(c.r),
            opt(c.slope),
            c.correlated
        );
    }
    s
}

/// A number in about four significant figures.
pub fn sig(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// `correlations.md`: per direction and table angle, outputs × inputs,
/// each cell `r (slope)` where |r| ≥ 0.6, else `–`.
pub fn correlations_md(p: &ProblemSummary, a: &Analysis) -> String {
    let mut s = format!(
        "# Sweep `{}` ({}): {} trials, {} in the statistics\n\nCells: Pearson r (least-squares slope, output units per input unit); `–` where |r| < {R_THRESHOLD}.\n",
        a.name, a.hash, a.trials, a.ok
    );
    for d in &p.directions {
        for &angle in &p.angles_deg {
            let _ = write!(s, "\n## {angle}° ({d})\n\n| output |");
            for k in &p.keys {
                let _ = write!(s, " {k} |");
            }
            s.push_str("\n|---|");
            for _ in &p.keys {
                s.push_str("---|");
            }
            s.push('\n');
            for o in &p.outputs {
                let _ = write!(s, "| {o} |");
                for k in &p.keys {
                    let cell = match a.get(d, angle, o, k) {
                        Some(c) if c.correlated => {
                            format!("{:.2} ({})", c.r.unwrap_or(f64::NAN), sig(c.slope.unwrap_or(f64::NAN)))
                        }
                        _ => "–".to_string(),
                    };
                    let _ = write!(s, " {cell} |");
                }
                s.push('\n');
            }
        }
    }
    if !a.failed.is_empty() {
        s.push_str("\n## Failed trials (left out)\n\n");
        for f in &a.failed {
            let _ = writeln!(s, "- trial {}: {}", f.index, f.reason);
        }
    }
    s
}

/// `inputs.csv` (one row per trial) and `outputs.csv` (one row per trial,
/// direction, angle and output).
pub fn trial_tables(p: &ProblemSummary, trials: &[TrialResult]) -> (String, String) {
    let mut i = format!("index,status,{},reason\n", p.keys.join(","));
    let mut o = String::from("index,direction,angle_deg,output,value\n");
    for t in trials {
        let ins: Vec<String> = t.inputs.iter().map(|v| format!("{v:?}")).collect();
        let reason = t.reason.clone().unwrap_or_default().replace(['"', ','], ";");
        let _ = writeln!(i, "{},{},{},{}", t.index, t.status, ins.join(","), reason);
        for a in &t.outputs {
            for (name, v) in &a.values {
                let _ = writeln!(o, "{},{},{},{},{v:?}", t.index, a.direction, a.angle_deg, name);
            }
        }
    }
    (i, o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::design::SplitMix64;
    use crate::sweep::outputs::AngleOutputs;
    use std::collections::BTreeMap;

    fn gauss(r: &mut SplitMix64) -> f64 {
        crate::sweep::design::norm_ppf(r.unit())
    }

    #[test]
    fn a_known_linear_relation_is_recovered_and_an_idle_input_is_none() {
        // y = 3.2·x0 + noise(sd 0.5); x1 has no effect.
        let mut rng = SplitMix64::new(7);
        let p = ProblemSummary {
            name: "synthetic".into(),
            trials: 200,
            keys: vec!["x0".into(), "x1".into()],
            nominal: vec![0.0, 0.0],
            angles_deg: vec![60.0],
            all_angles_deg: vec![60.0],
            directions: vec!["flexing".into()],
            outputs: vec!["y".into()],
        };
        let trials: Vec<TrialResult> = (0..200)
            .map(|i| {
                let x0 = 2.0 * gauss(&mut rng);
                let x1 = 5.0 * gauss(&mut rng);
                let y = 3.2 * x0 + 0.5 * gauss(&mut rng);
                TrialResult {
                    index: i,
                    inputs: vec![x0, x1],
                    status: "ok".into(),
                    reason: None,
                    converged: true,
                    run: None,
                    outputs: vec![AngleOutputs {
                        angle_deg: 60.0,
                        direction: "flexing".into(),
                        values: BTreeMap::from([("y".to_string(), y)]),
                    }],
                    recording: None,
                    wall_time_s: 0.0,
                }
            })
            .collect();
        let a = analyse(&p, "h", &trials);
        let c0 = a.get("flexing", 60.0, "y", "x0").unwrap();
        // r = a·σx / sqrt(a²σx² + σn²) = 6.4 / sqrt(6.4² + 0.25)
        let r_true = 6.4 / (6.4f64.powi(2) + 0.25).sqrt();
        assert!((c0.slope.unwrap() - 3.2).abs() < 0.05, "{c0:?}");
        assert!((c0.r.unwrap() - r_true).abs() < 0.01, "{c0:?}");
        assert!(c0.correlated && c0.n == 200);
        let c1 = a.get("flexing", 60.0, "y", "x1").unwrap();
        assert!(c1.r.unwrap().abs() < R_THRESHOLD && !c1.correlated, "{c1:?}");
        let md = correlations_md(&p, &a);
        assert!(md.contains("| y | 1.00 (3.") && md.contains(") | – |"), "{md}");
    }

    #[test]
    fn constant_outputs_and_failed_trials_give_no_relation() {
        assert_eq!(pearson_slope(&[1.0, 2.0, 3.0], &[5.0, 5.0, 5.0]), None);
        assert_eq!(pearson_slope(&[1.0, 2.0], &[1.0, 2.0]), None);
        let (r, s) = pearson_slope(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap();
        assert!((r - 1.0).abs() < 1e-12 && (s - 2.0).abs() < 1e-12);
    }
}

//! The design: one row per trial, one column per parameter (the problem's
//! order). Made here by Latin-hypercube sampling — for each parameter the
//! unit interval cut into as many equal strata as trials, one uniform
//! sample inside each, the strata shuffled independently per parameter,
//! then the distribution's inverse CDF — from a seeded generator
//! (SplitMix64, so the same seed gives the same design on every machine
//! and version); or read from a matrix made elsewhere (`--design`, e.g.
//! SALib's `salib sample latin`: whitespace- or comma-separated, `#`
//! comments).

use super::SweepError;
use super::problem::{Distribution, Problem};
use std::path::Path;

/// SplitMix64: small, fast, and fixed here, so designs never change with a
/// dependency's version.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in the open interval (0, 1).
    pub fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Uniform in `0..n` (n > 0), without modulo bias worth the name
    /// (multiply-shift).
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// Standard normal CDF.
pub fn norm_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Standard normal inverse CDF for `p` in (0, 1): Acklam's rational
/// approximation refined by one Halley step on `erfc` (full double
/// precision).
pub fn norm_ppf(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let lo = 0.02425;
    let x = if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let e = norm_cdf(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

impl Distribution {
    /// The value at cumulative probability `u` in (0, 1).
    pub fn ppf(&self, u: f64) -> f64 {
        match *self {
            Distribution::Normal { mean, sd } => mean + sd * norm_ppf(u),
            Distribution::Truncnormal { mean, sd, lower, upper } => {
                let (a, b) = (norm_cdf((lower - mean) / sd), norm_cdf((upper - mean) / sd));
                (mean + sd * norm_ppf(a + u * (b - a))).clamp(lower, upper)
            }
            Distribution::Uniform { lower, upper } => lower + u * (upper - lower),
        }
    }

    /// Cumulative probability of `x`.
    pub fn cdf(&self, x: f64) -> f64 {
        match *self {
            Distribution::Normal { mean, sd } => norm_cdf((x - mean) / sd),
            Distribution::Truncnormal { mean, sd, lower, upper } => {
                let (a, b) = (norm_cdf((lower - mean) / sd), norm_cdf((upper - mean) / sd));
                ((norm_cdf((x - mean) / sd) - a) / (b - a)).clamp(0.0, 1.0)
            }
            Distribution::Uniform { lower, upper } => ((x - lower) / (upper - lower)).clamp(0.0, 1.0),
        }
    }
}

/// The Latin hypercube of `problem`: `problem.trials` rows.
pub fn latin_hypercube(problem: &Problem) -> Vec<Vec<f64>> {
    let n = problem.trials;
    let mut rng = SplitMix64::new(problem.seed);
    let mut rows = vec![Vec::with_capacity(problem.parameters.len()); n];
    for p in &problem.parameters {
        let mut strata: Vec<usize> = (0..n).collect();
        // Fisher–Yates.
        for i in (1..n).rev() {
            strata.swap(i, rng.below(i + 1));
        }
        for (row, k) in rows.iter_mut().zip(strata) {
            let u = (k as f64 + rng.unit()) / n as f64;
            row.push(p.distribution.ppf(u));
        }
    }
    rows
}

/// A design matrix read from `path` for `columns` parameters.
pub fn read_design(path: &Path, columns: usize) -> Result<Vec<Vec<f64>>, SweepError> {
    let text = std::fs::read_to_string(path).map_err(super::error::io("reading the design", path))?;
    parse_design(path, &text, columns)
}

/// [`read_design`] of `text`.
pub fn parse_design(path: &Path, text: &str, columns: usize) -> Result<Vec<Vec<f64>>, SweepError> {
    let bad = |reason: String| SweepError::Design {
        path: path.to_path_buf(),
        reason,
    };
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let row = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .enumerate()
            .map(|(j, s)| {
                s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                    bad(format!(
                        "line {}, column {}: `{s}` is not a finite number",
                        i + 1,
                        j + 1
                    ))
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        if row.len() != columns {
            return Err(bad(format!(
                "line {}: {} columns, the problem has {columns} parameters",
                i + 1,
                row.len()
            )));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(bad("no rows".into()));
    }
    Ok(rows)
}

/// The design as written to a sweep folder: a header of keys, then one
/// comma-separated row per trial (shortest round-trip decimals: reading it
/// back gives the same bits).
pub fn design_csv(keys: &[&str], design: &[Vec<f64>]) -> String {
    let mut s = format!("# {}\n", keys.join(","));
    for row in design {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:?}")).collect();
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inverse_cdf_inverts_the_cdf() {
        for p in [1e-9, 1e-4, 0.01, 0.02425, 0.1, 0.3, 0.5, 0.77, 0.975, 0.9999] {
            let x = norm_ppf(p);
            assert!((norm_cdf(x) - p).abs() < 1e-14 * p.max(1e-3), "{p}: {x}");
        }
        assert!((norm_ppf(0.975) - 1.959963984540054).abs() < 1e-12);
    }

    fn study() -> Problem {
        let text = include_str!("../../configs/sweeps/study.toml");
        Problem::parse(Path::new("configs/sweeps/study.toml"), text).unwrap()
    }

    #[test]
    fn the_study_design_is_a_latin_hypercube_of_its_distributions() {
        let p = study();
        let d = latin_hypercube(&p);
        assert_eq!(d.len(), 100);
        let sds = [2.5, 5.0, 3.0, 2.5, 2.5];
        for (j, par) in p.parameters.iter().enumerate() {
            assert_eq!(
                par.distribution,
                Distribution::Normal {
                    mean: par.nominal,
                    sd: sds[j]
                }
            );
            // one value per stratum
            let mut seen = [false; 100];
            for row in &d {
                let k = (par.distribution.cdf(row[j]) * 100.0).floor() as usize;
                assert!(!seen[k], "{}: stratum {k} twice", par.key);
                seen[k] = true;
            }
            // marginal mean and SD within sampling error (LHS is far
            // tighter than these random-sampling bounds)
            let xs: Vec<f64> = d.iter().map(|r| r[j]).collect();
            let m = xs.iter().sum::<f64>() / 100.0;
            let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 99.0).sqrt();
            assert!((m - par.nominal).abs() < 3.0 * sds[j] / 10.0, "{}: mean {m}", par.key);
            assert!((sd / sds[j] - 1.0).abs() < 0.2, "{}: sd {sd}", par.key);
        }
        // the same seed, the same design; another seed, another
        assert_eq!(latin_hypercube(&p), d);
        let mut q = p.clone();
        q.seed += 1;
        assert_ne!(latin_hypercube(&q), d);
    }

    #[test]
    fn bounded_distributions_stay_in_bounds() {
        let t = Distribution::Truncnormal {
            mean: 0.0,
            sd: 1.0,
            lower: -0.5,
            upper: 2.0,
        };
        let u = Distribution::Uniform { lower: 3.0, upper: 4.0 };
        for i in 0..1000 {
            let p = (i as f64 + 0.5) / 1000.0;
            assert!((-0.5..=2.0).contains(&t.ppf(p)));
            assert!((t.cdf(t.ppf(p)) - p).abs() < 1e-9);
            assert!((u.cdf(u.ppf(p)) - p).abs() < 1e-12);
        }
    }

    #[test]
    fn designs_parse_and_name_bad_cells() {
        let d = parse_design(Path::new("d.txt"), "# a b\n1.5 2\n3,4e-1\n", 2).unwrap();
        assert_eq!(d, vec![vec![1.5, 2.0], vec![3.0, 0.4]]);
        let e = parse_design(Path::new("d.txt"), "1 x\n", 2).unwrap_err().to_string();
        assert!(e.contains("line 1, column 2") && e.contains("`x`"), "{e}");
        let e = parse_design(Path::new("d.txt"), "1 2 3\n", 2).unwrap_err().to_string();
        assert!(e.contains("3 columns"), "{e}");
        let csv = design_csv(&["a", "b"], &d);
        assert_eq!(parse_design(Path::new("x"), &csv, 2).unwrap(), d);
    }
}

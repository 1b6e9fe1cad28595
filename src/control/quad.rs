//! The quadriceps force profile the sequencer follows: the force as a
//! function of the VIVO's phase within a cycle (constant, cosine, or a
//! table), read from a profile file's `[quad]` section.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The quadriceps force as a function of phase within a cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum QuadProfile {
    /// Constant force, as in the deep knee bend.
    Constant {
        /// The force (N).
        force_n: f64,
    },
    /// A cosine from `min_n` at phase 0 to `max_n` at phase ½ and back, as
    /// in isolated quadriceps loading.
    Cosine {
        /// Force at the start and end of each cycle (N).
        min_n: f64,
        /// Force at mid-cycle (N).
        max_n: f64,
    },
    /// Piecewise-linear through `[phase, force_n]` points, phases in [0, 1]
    /// ascending; the cycle wraps from the last point to the first.
    Table {
        /// The points.
        points: Vec<[f64; 2]>,
    },
}

impl QuadProfile {
    /// Force and its derivative with respect to phase at `phase` (cycles;
    /// only the fraction matters).
    pub fn eval(&self, phase: f64) -> (f64, f64) {
        let f = phase - phase.floor();
        match self {
            QuadProfile::Constant { force_n } => (*force_n, 0.0),
            QuadProfile::Cosine { min_n, max_n } => {
                let a = 0.5 * (max_n - min_n);
                (
                    min_n + a * (1.0 - (2.0 * PI * f).cos()),
                    a * 2.0 * PI * (2.0 * PI * f).sin(),
                )
            }
            QuadProfile::Table { points } => table(points, f),
        }
    }

    /// Lowest and highest force of the profile.
    pub fn range_n(&self) -> (f64, f64) {
        match self {
            QuadProfile::Constant { force_n } => (*force_n, *force_n),
            QuadProfile::Cosine { min_n, max_n } => (min_n.min(*max_n), min_n.max(*max_n)),
            QuadProfile::Table { points } => points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[1]), hi.max(p[1]))
            }),
        }
    }
}

fn table(points: &[[f64; 2]], f: f64) -> (f64, f64) {
    let n = points.len();
    if n == 1 {
        return (points[0][1], 0.0);
    }
    // Segment [i, i+1], wrapping from the last point to the first + 1 cycle.
    let at = |i: usize| -> (f64, f64) {
        if i < n {
            (points[i][0], points[i][1])
        } else {
            (points[i - n][0] + 1.0, points[i - n][1])
        }
    };
    let x = if f < points[0][0] { f + 1.0 } else { f };
    for i in 0..n {
        let (x0, y0) = at(i);
        let (x1, y1) = at(i + 1);
        if x >= x0 && x <= x1 {
            let slope = if x1 > x0 { (y1 - y0) / (x1 - x0) } else { 0.0 };
            return (y0 + slope * (x - x0), slope);
        }
    }
    (points[n - 1][1], 0.0)
}

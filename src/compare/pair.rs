//! Matching the experiment's runs with the model's by protocol and
//! condition, and aligning each pair ([`super::align`]).

use super::align::{self, Curves, Peaks};
use super::channel::{self, CHANNELS};
use super::data::{Protocol, Provenance, Run};
use super::error::CompareError;
use std::collections::BTreeMap;

/// Isolated loading at one flexion, both sides aligned.
#[derive(Debug, Clone, PartialEq)]
pub struct IsolatedPair {
    /// The condition (flexion held, degrees, as text).
    pub condition: String,
    /// The experiment's peaks.
    pub experiment: Peaks,
    /// The model's peaks.
    pub model: Peaks,
}

/// A DKB at one patella condition, both sides aligned.
#[derive(Debug, Clone, PartialEq)]
pub struct DkbPair {
    /// The condition (patella height).
    pub condition: String,
    /// The experiment's curves.
    pub experiment: Curves,
    /// The model's curves.
    pub model: Curves,
    /// Per branch, the bins both sides hold.
    pub common: [Vec<i64>; 2],
    /// Channels both sides hold.
    pub present: [bool; channel::N],
}

impl DkbPair {
    /// The paired means of channel `i` over both branches' common bins:
    /// (experiment, model).
    pub fn paired(&self, i: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut e, mut m) = (Vec::new(), Vec::new());
        for b in 0..2 {
            for bin in &self.common[b] {
                e.push(self.experiment.branches[b][bin][i].mean);
                m.push(self.model.branches[b][bin][i].mean);
            }
        }
        (e, m)
    }
}

/// Everything compared.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Isolated loading, by ascending flexion.
    pub isolated: Vec<IsolatedPair>,
    /// DKB, by condition (baja, neutral, alta, then others by name).
    pub dkb: Vec<DkbPair>,
    /// The experiment's inputs.
    pub experiment: Vec<Provenance>,
    /// The model's inputs.
    pub model: Vec<Provenance>,
}

type Groups<'a> = BTreeMap<(Protocol, String), Vec<&'a Run>>;

fn group(runs: &[Run]) -> Groups<'_> {
    let mut g: Groups<'_> = BTreeMap::new();
    for r in runs {
        g.entry((r.protocol, r.condition.clone())).or_default().push(r);
    }
    g
}

fn files(runs: &[&Run]) -> String {
    runs.iter()
        .map(|r| r.provenance.file.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn condition_order(c: &str) -> (usize, String) {
    let k = ["baja", "neutral", "alta"].iter().position(|p| *p == c).unwrap_or(3);
    (k, c.to_string())
}

/// The channels each table needs, on each side.
const NEEDED_ISOLATED: [usize; 3] = channel::PF_FORCE;

fn needed_dkb() -> Vec<usize> {
    let mut v = channel::PF_FORCE.to_vec();
    v.extend(channel::TF_KIN);
    v.extend(channel::PF_KIN);
    v.extend(channel::LOWEST);
    v
}

fn check_channels(runs: &[&Run], needed: &[usize]) -> Result<(), CompareError> {
    for r in runs {
        if let Some(&i) = needed.iter().find(|&&i| !r.present[i]) {
            return Err(CompareError::Missing {
                path: r.provenance.file.clone(),
                what: format!(
                    "{} {}: channel `{}` is missing",
                    r.protocol.name(),
                    r.condition,
                    CHANNELS[i].name
                ),
            });
        }
    }
    Ok(())
}

/// Match and align.
pub fn compare(experiment: &[Run], model: &[Run]) -> Result<Comparison, CompareError> {
    let (ge, gm) = (group(experiment), group(model));
    for (side, a, b) in [("model", &ge, &gm), ("experiment", &gm, &ge)] {
        for ((p, c), runs) in a {
            if !b.contains_key(&(*p, c.clone())) {
                let have: Vec<String> = b.keys().map(|(p, c)| format!("{} {c}", p.name())).collect();
                return Err(CompareError::Unmatched(format!(
                    "{} {c} ({}) has no counterpart on the {side} side (it holds: {}); name conditions as CONDITION=FILE",
                    p.name(),
                    files(runs),
                    if have.is_empty() {
                        "nothing".into()
                    } else {
                        have.join(", ")
                    }
                )));
            }
        }
    }
    let mut out = Comparison {
        isolated: Vec::new(),
        dkb: Vec::new(),
        experiment: experiment.iter().map(|r| r.provenance.clone()).collect(),
        model: model.iter().map(|r| r.provenance.clone()).collect(),
    };
    for ((protocol, condition), e) in &ge {
        let m = &gm[&(*protocol, condition.clone())];
        match protocol {
            Protocol::Isolated => {
                check_channels(e, &NEEDED_ISOLATED)?;
                check_channels(m, &NEEDED_ISOLATED)?;
                out.isolated.push(IsolatedPair {
                    condition: condition.clone(),
                    experiment: align::peaks(e),
                    model: align::peaks(m),
                });
            }
            Protocol::Dkb => {
                let needed = needed_dkb();
                check_channels(e, &needed)?;
                check_channels(m, &needed)?;
                let (ce, cm) = (align::curves(e), align::curves(m));
                let common: [Vec<i64>; 2] = std::array::from_fn(|b| {
                    ce.branches[b]
                        .keys()
                        .filter(|k| cm.branches[b].contains_key(k))
                        .copied()
                        .collect()
                });
                if common.iter().all(Vec::is_empty) {
                    return Err(CompareError::NoOverlap {
                        protocol: "dkb",
                        condition: condition.clone(),
                        experiment: files(e),
                        model: files(m),
                    });
                }
                let present = std::array::from_fn(|i| e.iter().all(|r| r.present[i]) && m.iter().all(|r| r.present[i]));
                out.dkb.push(DkbPair {
                    condition: condition.clone(),
                    experiment: ce,
                    model: cm,
                    common,
                    present,
                });
            }
        }
    }
    out.isolated.sort_by(|a, b| {
        let f = |c: &str| c.parse::<f64>().unwrap_or(f64::INFINITY);
        f(&a.condition)
            .total_cmp(&f(&b.condition))
            .then(a.condition.cmp(&b.condition))
    });
    out.dkb.sort_by_key(|p| condition_order(&p.condition));
    Ok(out)
}

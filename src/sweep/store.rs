//! A sweep's folder: `sweep.json` (the manifest: the problem's hash, its
//! resolved summary, the shard), `design.csv`, one `trials/NNNNN.json` per
//! finished trial (written whole, then renamed into place, so a killed
//! sweep leaves no half file), and `results/` once every trial of an
//! unsharded sweep (or of a merge) is in.
//!
//! Running again on the same folder keeps the finished trials (failed
//! ones included: they failed for a reason) and runs the rest; a folder of
//! another problem or design, or of another shard, is refused. Shard K of
//! N holds the trials whose index i has i mod N = K − 1.

use super::SweepError;
use super::error::io;
use super::problem::Problem;
use super::trial::TrialResult;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the analysis needs to know of the problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProblemSummary {
    /// Name.
    pub name: String,
    /// Trials in the whole sweep.
    pub trials: usize,
    /// Parameter keys, in column order.
    pub keys: Vec<String>,
    /// Their nominal values.
    pub nominal: Vec<f64>,
    /// Table angles (degrees).
    pub angles_deg: Vec<f64>,
    /// Every angle kept (degrees).
    pub all_angles_deg: Vec<f64>,
    /// Directions kept.
    pub directions: Vec<String>,
    /// Outputs analysed.
    pub outputs: Vec<String>,
}

impl ProblemSummary {
    /// The summary of `problem` with `trials` rows.
    pub fn of(problem: &Problem) -> Self {
        ProblemSummary {
            name: problem.name.clone(),
            trials: problem.trials,
            keys: problem.parameters.iter().map(|p| p.key.clone()).collect(),
            nominal: problem.parameters.iter().map(|p| p.nominal).collect(),
            angles_deg: problem.angles_deg.clone(),
            all_angles_deg: problem.all_angles_deg.clone(),
            directions: problem.directions.iter().map(|d| d.name().to_string()).collect(),
            outputs: problem.outputs.clone(),
        }
    }
}

/// A shard: K of N (1-based K).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard (1..=n).
    pub k: usize,
    /// Shards in all.
    pub n: usize,
}

impl Shard {
    /// Parse `K/N`.
    pub fn parse(s: &str) -> Result<Self, SweepError> {
        let bad = |reason: &str| SweepError::Option {
            option: "--shard",
            value: s.to_string(),
            reason: reason.to_string(),
        };
        let (k, n) = s.split_once('/').ok_or_else(|| bad("expected K/N, e.g. 3/8"))?;
        let k: usize = k.trim().parse().map_err(|_| bad("K is not a whole number"))?;
        let n: usize = n.trim().parse().map_err(|_| bad("N is not a whole number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(bad("needs 1 ≤ K ≤ N"));
        }
        Ok(Shard { k, n })
    }

    /// Whether trial `i` is this shard's.
    pub fn holds(&self, i: usize) -> bool {
        i % self.n == self.k - 1
    }
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Hash of the resolved problem and the design.
    pub hash: String,
    /// Where the design came from: `latin-hypercube` or the `--design` file.
    pub design_source: String,
    /// The problem.
    pub problem: ProblemSummary,
    /// The shard, if this folder holds one.
    pub shard: Option<Shard>,
    /// kneerig's version.
    pub version: String,
}

impl Manifest {
    /// The trial indices this folder holds.
    pub fn indices(&self) -> Vec<usize> {
        (0..self.problem.trials)
            .filter(|i| self.shard.is_none_or(|s| s.holds(*i)))
            .collect()
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io("writing", &tmp))?;
    std::fs::rename(&tmp, path).map_err(io("renaming into place", path))
}

/// Read the manifest of `dir`.
pub fn read_manifest(dir: &Path) -> Result<Manifest, SweepError> {
    let p = dir.join("sweep.json");
    let text = std::fs::read_to_string(&p).map_err(io("reading the manifest", &p))?;
    serde_json::from_str(&text).map_err(|e| SweepError::Store {
        path: p,
        reason: e.to_string(),
    })
}

/// Open `dir` for `manifest` (creating it, or checking that it is the same
/// sweep and shard) and return the trials already finished there.
pub fn open(dir: &Path, manifest: &Manifest, design_csv: &str) -> Result<BTreeMap<usize, TrialResult>, SweepError> {
    std::fs::create_dir_all(dir.join("trials")).map_err(io("creating", dir))?;
    let mp = dir.join("sweep.json");
    if mp.exists() {
        let old = read_manifest(dir)?;
        if old.hash != manifest.hash {
            return Err(SweepError::Store {
                path: dir.to_path_buf(),
                reason: format!(
                    "holds sweep {} (problem `{}`), not {} (problem `{}`): another problem or design; use another --out",
                    old.hash, old.problem.name, manifest.hash, manifest.problem.name
                ),
            });
        }
        if old.shard != manifest.shard {
            return Err(SweepError::Store {
                path: dir.to_path_buf(),
                reason: format!("holds shard {:?}, not {:?}", old.shard, manifest.shard),
            });
        }
    } else {
        let text = serde_json::to_string_pretty(manifest).unwrap_or_default();
        write_atomic(&dir.join("design.csv"), design_csv.as_bytes())?;
        write_atomic(&mp, text.as_bytes())?;
    }
    load_trials(dir, manifest)
}

/// The finished trials in `dir` that belong to `manifest`.
pub fn load_trials(dir: &Path, manifest: &Manifest) -> Result<BTreeMap<usize, TrialResult>, SweepError> {
    let mut out = BTreeMap::new();
    for i in manifest.indices() {
        let p = trial_path(dir, i);
        let Ok(text) = std::fs::read_to_string(&p) else {
            continue;
        };
        let t: TrialResult = serde_json::from_str(&text).map_err(|e| SweepError::Store {
            path: p.clone(),
            reason: format!("not a trial result: {e}"),
        })?;
        out.insert(i, t);
    }
    Ok(out)
}

/// Where trial `i` is stored.
pub fn trial_path(dir: &Path, i: usize) -> PathBuf {
    dir.join("trials").join(format!("{i:05}.json"))
}

/// Store a finished trial.
pub fn write_trial(dir: &Path, t: &TrialResult) -> Result<(), SweepError> {
    let text = serde_json::to_string_pretty(t).unwrap_or_default();
    write_atomic(&trial_path(dir, t.index), text.as_bytes())
}

/// The shards in `dirs`, checked to be complete and of one sweep, merged
/// into `out` as an unsharded sweep folder: the manifest, the design, and
/// every trial. Returns the manifest and the trials by index.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(Manifest, Vec<TrialResult>), SweepError> {
    let first = dirs.first().ok_or(SweepError::Option {
        option: "sweep merge",
        value: String::new(),
        reason: "give the shards' folders".into(),
    })?;
    let m0 = read_manifest(first)?;
    let mut trials: BTreeMap<usize, TrialResult> = BTreeMap::new();
    for d in dirs {
        let m = read_manifest(d)?;
        if m.hash != m0.hash {
            return Err(SweepError::Store {
                path: d.clone(),
                reason: format!(
                    "is sweep {} (problem `{}`), {} is {} (problem `{}`): not shards of one sweep",
                    m.hash,
                    m.problem.name,
                    first.display(),
                    m0.hash,
                    m0.problem.name
                ),
            });
        }
        let got = load_trials(d, &m)?;
        let missing: Vec<usize> = m.indices().into_iter().filter(|i| !got.contains_key(i)).collect();
        if !missing.is_empty() {
            return Err(SweepError::Store {
                path: d.clone(),
                reason: format!(
                    "shard {:?} is incomplete: {} trial(s) not finished (first: {:?}); run it again to finish it",
                    m.shard,
                    missing.len(),
                    &missing[..missing.len().min(5)]
                ),
            });
        }
        trials.extend(got);
    }
    let absent: Vec<usize> = (0..m0.problem.trials).filter(|i| !trials.contains_key(i)).collect();
    if !absent.is_empty() {
        return Err(SweepError::Store {
            path: out.to_path_buf(),
            reason: format!(
                "the shards given hold {} of {} trials: missing {} (first: {:?}); is a shard's folder left out?",
                trials.len(),
                m0.problem.trials,
                absent.len(),
                &absent[..absent.len().min(5)]
            ),
        });
    }
    let manifest = Manifest { shard: None, ..m0 };
    let design = std::fs::read_to_string(first.join("design.csv")).map_err(io("reading", &first.join("design.csv")))?;
    let existing = open(out, &manifest, &design)?;
    for t in trials.values() {
        if !existing.contains_key(&t.index) {
            write_trial(out, t)?;
        }
    }
    Ok((manifest, trials.into_values().collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_every_trial_once() {
        let shards: Vec<Shard> = (1..=4).map(|k| Shard { k, n: 4 }).collect();
        for i in 0..23 {
            assert_eq!(shards.iter().filter(|s| s.holds(i)).count(), 1);
        }
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { k: 2, n: 4 });
        for bad in ["0/4", "5/4", "x", "1/0"] {
            assert!(Shard::parse(bad).unwrap_err().to_string().contains(bad));
        }
    }
}

//! The problem file (TOML, `docs/sweep.md`): which `[sim.full_knee]` keys
//! are perturbed and how (`normal`, `truncnormal`, `uniform`), the trial
//! count and seed, the protocol (a DKB to a maximum flexion, its cycles,
//! the patella condition as the nominal), the angles and the outputs.
//!
//! A parameter's mean defaults to its nominal value: the key's value in the
//! rig config (built-in `configs/study/full-knee.toml` or `config`) with
//! the patella condition set.

use super::SweepError;
use super::outputs::OUTPUT_NAMES;
use crate::study::dkb::Direction;
use crate::study::{Patella, StudyRig};
use serde::{Deserialize, Serialize};
use sim_backend::knee::full::FullKneeParams;
use std::path::{Path, PathBuf};

/// The problem file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// Name (reports, file names).
    pub name: String,
    /// Trials (rows of the design).
    pub trials: usize,
    /// Seed of the Latin hypercube.
    pub seed: u64,
    /// Rig config, relative to the problem file; default the built-in
    /// study config.
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// The protocol.
    #[serde(default)]
    pub protocol: ProtocolFile,
    /// The outputs.
    pub outputs: OutputsFile,
    /// The perturbed parameters, in the design's column order.
    pub parameters: Vec<ParameterFile>,
}

/// `[protocol]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProtocolFile {
    /// Peak flexion of the DKB (degrees).
    pub max_flexion_deg: f64,
    /// DKB cycles.
    pub cycles: u32,
    /// Flexion cycles per second.
    pub frequency_hz: f64,
    /// The nominal patella condition: `baja`, `neutral`, `alta`.
    pub patella: String,
}

impl Default for ProtocolFile {
    fn default() -> Self {
        ProtocolFile {
            max_flexion_deg: 120.0,
            cycles: 1,
            frequency_hz: crate::study::setup::DKB_FREQUENCY_HZ,
            patella: "neutral".into(),
        }
    }
}

/// `[outputs]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputsFile {
    /// Angles of the tables and the heatmap's panels (degrees).
    pub angles_deg: Vec<f64>,
    /// Further angles kept per trial, for figures (degrees).
    #[serde(default)]
    pub figure_angles_deg: Vec<f64>,
    /// Directions: `flexing`, `extending` (default flexing only).
    #[serde(default)]
    pub directions: Vec<String>,
    /// Outputs analysed (default: all of them).
    #[serde(default)]
    pub names: Vec<String>,
}

/// One `[[parameters]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterFile {
    /// A `[sim.full_knee]` key (dotted for nested tables).
    pub key: String,
    /// `normal`, `truncnormal` or `uniform`.
    pub distribution: String,
    /// Mean (normal, truncnormal; default the nominal value).
    pub mean: Option<f64>,
    /// Standard deviation (normal, truncnormal).
    pub sd: Option<f64>,
    /// Lower bound (truncnormal, uniform).
    pub lower: Option<f64>,
    /// Upper bound (truncnormal, uniform).
    pub upper: Option<f64>,
}

/// A parameter's distribution, resolved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "distribution", rename_all = "lowercase")]
pub enum Distribution {
    /// Normal.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
    /// Normal truncated to `[lower, upper]`.
    Truncnormal {
        /// Mean of the untruncated normal.
        mean: f64,
        /// Its standard deviation (> 0).
        sd: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound (> lower).
        upper: f64,
    },
    /// Uniform on `[lower, upper]`.
    Uniform {
        /// Lower bound.
        lower: f64,
        /// Upper bound (> lower).
        upper: f64,
    },
}

/// One perturbed parameter, resolved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Parameter {
    /// The `[sim.full_knee]` key.
    pub key: String,
    /// Its value in the nominal knee.
    pub nominal: f64,
    /// Its distribution.
    pub distribution: Distribution,
}

/// The problem, resolved against the rig: what the trials and the hash are
/// made of.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// Name.
    pub name: String,
    /// Trials.
    pub trials: usize,
    /// Seed of the Latin hypercube.
    pub seed: u64,
    /// Peak flexion (degrees).
    pub max_flexion_deg: f64,
    /// DKB cycles.
    pub cycles: u32,
    /// Flexion cycles per second.
    pub frequency_hz: f64,
    /// The nominal patella condition.
    pub patella: Patella,
    /// Table angles (degrees, whole).
    pub angles_deg: Vec<f64>,
    /// Every angle kept per trial: the table's, then the figures' (degrees).
    pub all_angles_deg: Vec<f64>,
    /// Directions kept.
    pub directions: Vec<Direction>,
    /// Outputs analysed.
    pub outputs: Vec<String>,
    /// The parameters, in column order.
    pub parameters: Vec<Parameter>,
    /// The rig config's text (part of the hash: the same problem on
    /// another rig is another sweep).
    pub config_text: String,
    /// Where the rig config came from.
    pub config_path: PathBuf,
    /// The problem file's text, as written.
    #[serde(skip)]
    pub text: String,
    /// The rig, nominal knee.
    #[serde(skip)]
    pub rig: Option<StudyRig>,
}

fn bad(path: &Path, reason: impl Into<String>) -> SweepError {
    SweepError::Problem {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// The value of the dotted `key` in `params`, if it is a number.
pub fn get_key(params: &FullKneeParams, key: &str) -> Option<f64> {
    let v = serde_json::to_value(params).ok()?;
    key.split('.').try_fold(&v, |v, k| v.get(k))?.as_f64()
}

/// `params` with the dotted numeric `key` set to `value`, validated.
pub fn set_key(params: &FullKneeParams, key: &str, value: f64) -> Result<FullKneeParams, String> {
    let mut v = serde_json::to_value(params).map_err(|e| e.to_string())?;
    let mut slot = &mut v;
    for k in key.split('.') {
        slot = slot
            .get_mut(k)
            .ok_or_else(|| format!("sim.full_knee has no key `{key}`"))?;
    }
    if !slot.is_number() {
        return Err(format!("sim.full_knee.{key} is not a number"));
    }
    let n = serde_json::Number::from_f64(value).ok_or_else(|| format!("sim.full_knee.{key} = {value}: not finite"))?;
    *slot = serde_json::Value::Number(n);
    let p: FullKneeParams = serde_json::from_value(v).map_err(|e| format!("sim.full_knee.{key} = {value}: {e}"))?;
    p.validate()
        .map_err(|e| format!("sim.full_knee.{key} = {value}: {e}"))?;
    Ok(p)
}

fn direction(path: &Path, s: &str) -> Result<Direction, SweepError> {
    match s {
        "flexing" => Ok(Direction::Flexing),
        "extending" => Ok(Direction::Extending),
        _ => Err(bad(
            path,
            format!("outputs.directions: `{s}` is neither `flexing` nor `extending`"),
        )),
    }
}

impl Problem {
    /// Read and resolve the problem file at `path`.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(super::error::io("reading the problem", path))?;
        Self::parse(path, &text)
    }

    /// Resolve the problem file `text` (read from `path`).
    pub fn parse(path: &Path, text: &str) -> Result<Self, SweepError> {
        let f: ProblemFile = toml::from_str(text).map_err(|e| bad(path, e.to_string()))?;
        let rig = match &f.config {
            Some(c) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(c);
                StudyRig::load(&p)?
            }
            None => StudyRig::builtin()?,
        };
        let patella = <Patella as clap::ValueEnum>::from_str(&f.protocol.patella, false).map_err(|_| {
            bad(
                path,
                format!("protocol.patella = `{}`: baja, neutral or alta", f.protocol.patella),
            )
        })?;
        let nominal = rig.config_for(patella)?;
        let knee = &nominal.config.sim.full_knee;
        if !(1..=100_000).contains(&f.trials) {
            return Err(bad(path, format!("trials = {}: must be 1–100000", f.trials)));
        }
        crate::study::setup::check_common(f.protocol.cycles, f.protocol.frequency_hz)?;
        let maxf = f.protocol.max_flexion_deg;
        if !(maxf.is_finite() && (10.0..=120.0).contains(&maxf)) {
            return Err(bad(path, format!("protocol.max_flexion_deg = {maxf}: must be 10–120")));
        }
        let angle_ok = |a: &f64| a.is_finite() && a.fract() == 0.0 && (0.0..=maxf.floor()).contains(a);
        if f.outputs.angles_deg.is_empty() {
            return Err(bad(path, "outputs.angles_deg: give at least one angle"));
        }
        let mut all = Vec::new();
        for a in f.outputs.angles_deg.iter().chain(&f.outputs.figure_angles_deg) {
            if !angle_ok(a) {
                return Err(bad(
                    path,
                    format!("outputs: angle {a}: whole degrees within 0–{maxf} (the DKB's range)"),
                ));
            }
            if !all.contains(a) {
                all.push(*a);
            }
        }
        let directions = if f.outputs.directions.is_empty() {
            vec![Direction::Flexing]
        } else {
            f.outputs
                .directions
                .iter()
                .map(|d| direction(path, d))
                .collect::<Result<_, _>>()?
        };
        let outputs = if f.outputs.names.is_empty() {
            OUTPUT_NAMES.iter().map(|s| s.to_string()).collect()
        } else {
            for n in &f.outputs.names {
                if !OUTPUT_NAMES.contains(&n.as_str()) {
                    return Err(bad(
                        path,
                        format!(
                            "outputs.names: unknown output `{n}` (known: {})",
                            OUTPUT_NAMES.join(", ")
                        ),
                    ));
                }
            }
            f.outputs.names.clone()
        };
        if f.parameters.is_empty() {
            return Err(bad(path, "no [[parameters]]"));
        }
        let mut parameters: Vec<Parameter> = Vec::new();
        for (i, p) in f.parameters.iter().enumerate() {
            let at = format!("parameters[{i}] ({})", p.key);
            if parameters.iter().any(|q| q.key == p.key) {
                return Err(bad(path, format!("{at}: the key is given twice")));
            }
            let nom = get_key(knee, &p.key)
                .ok_or_else(|| bad(path, format!("{at}: sim.full_knee has no numeric key `{}`", p.key)))?;
            let need = |v: Option<f64>, what: &str| {
                v.filter(|x| x.is_finite())
                    .ok_or_else(|| bad(path, format!("{at}: `{}` needs a finite `{what}`", p.distribution)))
            };
            let mean = p.mean.unwrap_or(nom);
            let distribution = match p.distribution.as_str() {
                "normal" => Distribution::Normal {
                    mean,
                    sd: need(p.sd, "sd")?,
                },
                "truncnormal" => Distribution::Truncnormal {
                    mean,
                    sd: need(p.sd, "sd")?,
                    lower: need(p.lower, "lower")?,
                    upper: need(p.upper, "upper")?,
                },
                "uniform" => Distribution::Uniform {
                    lower: need(p.lower, "lower")?,
                    upper: need(p.upper, "upper")?,
                },
                d => {
                    return Err(bad(
                        path,
                        format!("{at}: distribution `{d}`: normal, truncnormal or uniform"),
                    ));
                }
            };
            match distribution {
                Distribution::Normal { sd, .. } | Distribution::Truncnormal { sd, .. } if sd <= 0.0 => {
                    return Err(bad(path, format!("{at}: sd = {sd}: must be > 0")));
                }
                Distribution::Truncnormal { lower, upper, .. } | Distribution::Uniform { lower, upper }
                    if upper <= lower =>
                {
                    return Err(bad(path, format!("{at}: upper = {upper} must exceed lower = {lower}")));
                }
                _ => {}
            }
            if p.mean.is_some() && matches!(distribution, Distribution::Uniform { .. }) {
                return Err(bad(path, format!("{at}: `uniform` takes lower and upper, not mean")));
            }
            parameters.push(Parameter {
                key: p.key.clone(),
                nominal: nom,
                distribution,
            });
        }
        Ok(Problem {
            name: f.name,
            trials: f.trials,
            seed: f.seed,
            max_flexion_deg: maxf,
            cycles: f.protocol.cycles,
            frequency_hz: f.protocol.frequency_hz,
            patella,
            angles_deg: f.outputs.angles_deg.clone(),
            all_angles_deg: all,
            directions,
            outputs,
            parameters,
            config_text: nominal.text.clone(),
            config_path: nominal.path.clone(),
            text: text.to_string(),
            rig: Some(rig),
        })
    }

    /// Parameter keys, in column order.
    pub fn keys(&self) -> Vec<&str> {
        self.parameters.iter().map(|p| p.key.as_str()).collect()
    }
}

/// FNV-1a (64 bit) of `bytes`, continuing from `h`.
pub fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The sweep's identity: a hash of the resolved problem and of the design
/// (every value's bits), as 16 hex digits.
pub fn sweep_hash(problem: &Problem, design: &[Vec<f64>]) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325;
    h = fnv1a(h, serde_json::to_string(problem).unwrap_or_default().as_bytes());
    for row in design {
        for v in row {
            h = fnv1a(h, &v.to_bits().to_le_bytes());
        }
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: &str = r#"
name = "t"
trials = 10
seed = 1
[outputs]
angles_deg = [15, 60]
[[parameters]]
key = "tuberosity_ap_mm"
distribution = "normal"
sd = 2.5
[[parameters]]
key = "q_angle_deg"
distribution = "uniform"
lower = 0
upper = 10
"#;

    #[test]
    fn means_default_to_the_nominal_knee() {
        let p = Problem::parse(Path::new("p.toml"), P).unwrap();
        let knee = FullKneeParams::default();
        match p.parameters[0].distribution {
            Distribution::Normal { mean, sd } => {
                assert_eq!(sd, 2.5);
                assert_eq!(Some(mean), get_key(&knee, "tuberosity_ap_mm"));
            }
            d => panic!("{d:?}"),
        }
        assert_eq!(p.directions, vec![Direction::Flexing]);
        assert_eq!(p.outputs.len(), OUTPUT_NAMES.len());
    }

    #[test]
    fn bad_keys_and_values_are_named() {
        let e = Problem::parse(Path::new("p.toml"), &P.replace("q_angle_deg", "no_such_key"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no_such_key") && e.contains("p.toml"), "{e}");
        let e = Problem::parse(Path::new("p.toml"), &P.replace("sd = 2.5", "sd = -1"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sd = -1"), "{e}");
        let e = Problem::parse(Path::new("p.toml"), &P.replace("[15, 60]", "[15, 130]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("130"), "{e}");
    }

    #[test]
    fn keys_are_set_and_validated() {
        let k = FullKneeParams::default();
        let p = set_key(&k, "patellar_tendon_mm", 55.0).unwrap();
        assert_eq!(p.patellar_tendon_mm, 55.0);
        assert!(set_key(&k, "nope", 1.0).unwrap_err().contains("nope"));
    }
}

//! The tuning file: the gains a tuning produced, with Ku, Tu, the rule,
//! the method, the conditions of the experiment and where and when it ran.
//! A config refers to one with `[control] tuning = "tuning/sim-30.toml"`
//! (relative to the config's folder); gains set in the config's
//! `[control.pid]` still override the file's, one by one, and the run's
//! metadata says which.

use super::rules::Rule;
use super::settings::Method;
use super::step::StepReport;
use crate::config::{ConfigError, LoadedConfig, parse_toml};
use crate::control::pid::PidParams;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The gains a tuning file supplies, in `[control.pid]`'s names.
pub const TUNED_KEYS: [&str; 4] = ["kp", "ki", "kd", "d_filter_hz"];

/// `[gains]`
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileGains {
    /// Proportional gain ((mm/s)/N).
    pub kp: f64,
    /// Integral gain ((mm/s)/(N·s)).
    pub ki: f64,
    /// Derivative gain ((mm/s)/(N/s)).
    pub kd: f64,
    /// Derivative filter corner (Hz).
    pub d_filter_hz: f64,
    /// Integral time (s), if the rule has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ti_s: Option<f64>,
    /// Derivative time (s), if the rule has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td_s: Option<f64>,
}

/// `[ultimate]`
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UltimatePoint {
    /// Ultimate gain ((mm/s)/N).
    pub ku: f64,
    /// Ultimate period (s).
    pub tu_s: f64,
    /// Cycles the estimate came from.
    pub cycles_used: u32,
    /// Relative spread of the cycles' periods (relay).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_spread: Option<f64>,
    /// Relative spread of the cycles' amplitudes (relay).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_spread: Option<f64>,
}

/// `[experiment]`: the conditions it ran under.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Conditions {
    /// Held flexion (deg).
    pub flexion_deg: f64,
    /// Preload (N).
    pub preload_n: f64,
    /// Band half-width (N).
    pub band_n: f64,
    /// Maximum force (N).
    pub max_force_n: f64,
    /// Relay amplitude (mm/s).
    pub relay_amplitude_mm_s: f64,
    /// Relay hysteresis (N).
    pub hysteresis_n: f64,
    /// Lowest and highest force while the band was armed (N).
    pub force_range_n: [f64; 2],
    /// The chain-compliance feed-forward the loop ran with (mm/N).
    pub ff1: f64,
    /// Loop period (µs).
    pub period_us: u32,
}

/// `[provenance]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// When (RFC 3339, UTC).
    pub date: String,
    /// Backend.
    pub backend: String,
    /// Clock.
    pub clock: String,
    /// Config file of the experiment.
    pub config: String,
    /// Noise seed of a simulated rig.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Software version.
    pub software: String,
    /// Git revision.
    pub git_revision: String,
}

/// A tuning file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningFile {
    /// Rule.
    pub rule: Rule,
    /// Method.
    pub method: Method,
    /// Gains.
    pub gains: FileGains,
    /// Ultimate gain and period.
    pub ultimate: UltimatePoint,
    /// Conditions.
    pub experiment: Conditions,
    /// Provenance.
    pub provenance: Provenance,
    /// Step response on the simulated rig.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_response: Option<StepReport>,
}

impl TuningFile {
    /// Read and parse a tuning file.
    pub fn load(path: &Path) -> Result<(Self, String), ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        let f: TuningFile = parse_toml(path, &text)?;
        Ok((f, text))
    }

    /// The file's text.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# Written by `kneerig tune` ({} method, {} rule) on the {} backend, {}.\n\
             # Refer to it from a config: [control] tuning = \"<path relative to the config>\".\n\n{body}",
            self.method.name(),
            self.rule.name(),
            self.provenance.backend,
            self.provenance.date
        )
    }
}

/// The gains a run uses and where they came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedGains {
    /// The PID the loop runs.
    pub pid: PidParams,
    /// The tuning file in force, if any.
    pub tuning_file: Option<PathBuf>,
    /// Its text.
    pub tuning_text: Option<String>,
    /// Gains of the tuning file overridden by hand in `[control.pid]`.
    pub overridden: Vec<String>,
}

impl ResolvedGains {
    /// `config`, `tuning` or `tuning+hand`.
    pub fn source(&self) -> &'static str {
        match (&self.tuning_file, self.overridden.is_empty()) {
            (None, _) => "config",
            (Some(_), true) => "tuning",
            (Some(_), false) => "tuning+hand",
        }
    }
}

/// The keys set in the config file's `[control.pid]` table.
pub fn pid_keys_in_file(cfg: &LoadedConfig) -> Vec<String> {
    let Ok(table) = cfg.text.parse::<toml::Table>() else {
        return Vec::new();
    };
    table
        .get("control")
        .and_then(|c| c.get("pid"))
        .and_then(|p| p.as_table())
        .map(|p| p.keys().cloned().collect())
        .unwrap_or_default()
}

/// The tuning file a config names, resolved against the config's folder.
pub fn tuning_path(cfg: &LoadedConfig) -> Option<PathBuf> {
    cfg.config.control.tuning.as_ref().map(|p| {
        if p.is_absolute() {
            p.clone()
        } else {
            cfg.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    })
}

/// The gains of a config: `[control.pid]`, with the tuning file's gains in
/// place of those the config does not set by hand.
pub fn resolve_gains(cfg: &LoadedConfig) -> Result<ResolvedGains, ConfigError> {
    let mut pid = cfg.config.control.pid;
    let Some(path) = tuning_path(cfg) else {
        return Ok(ResolvedGains {
            pid,
            tuning_file: None,
            tuning_text: None,
            overridden: Vec::new(),
        });
    };
    let (file, text) = TuningFile::load(&path)?;
    let hand = pid_keys_in_file(cfg);
    let g = file.gains;
    let mut overridden = Vec::new();
    for (key, value) in TUNED_KEYS.iter().zip([g.kp, g.ki, g.kd, g.d_filter_hz]) {
        if hand.iter().any(|k| k == key) {
            overridden.push(key.to_string());
            continue;
        }
        match *key {
            "kp" => pid.kp = value,
            "ki" => pid.ki = value,
            "kd" => pid.kd = value,
            _ => pid.d_filter_hz = value,
        }
    }
    if let Err((key, value, reason)) = pid.validate() {
        return Err(ConfigError::Invalid {
            file: path,
            key: format!("gains.{key}"),
            value: value.to_string(),
            reason: reason.to_string(),
        });
    }
    Ok(ResolvedGains {
        pid,
        tuning_file: Some(path),
        tuning_text: Some(text),
        overridden,
    })
}

//! The tuning file: the gains a tuning produced, with Ku, Tu, the rule,
//! the method, the conditions of the experiment and where and when it ran.
//! A config refers to one with `[control] tuning = "tuning/sim-30.toml"`
//! (relative to the config's folder); gains set in the config's
//! `[control.pid]` still override the file's, one by one, and the run's
//! metadata says which.

use super::rules::Rule;
use super::step::StepReport;
use crate::config::tune::Method;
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
    /// The backend the experiment ran on: `sim` or `hardware`.
    pub backend: String,
    /// `paced` or `lockstep`.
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
    /// The Ziegler–Nichols variant that turned Ku and Tu into `gains`.
    pub rule: Rule,
    /// The experiment that found Ku and Tu.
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tuning() -> TuningFile {
        TuningFile {
            rule: Rule::NoOvershoot,
            method: Method::Relay,
            gains: FileGains {
                kp: 0.35,
                ki: 40.0,
                kd: 0.002,
                d_filter_hz: 200.0,
                ti_s: Some(0.0087),
                td_s: Some(0.0058),
            },
            ultimate: UltimatePoint {
                ku: 1.73,
                tu_s: 0.0173,
                cycles_used: 10,
                period_spread: Some(0.03),
                amplitude_spread: None,
            },
            experiment: Conditions {
                flexion_deg: 30.0,
                preload_n: 300.0,
                band_n: 80.0,
                max_force_n: 600.0,
                relay_amplitude_mm_s: 20.0,
                hysteresis_n: 1.5,
                force_range_n: [280.0, 317.0],
                ff1: 0.004,
                period_us: 1000,
            },
            provenance: Provenance {
                date: "2026-12-12T06:00:00Z".into(),
                backend: "sim".into(),
                clock: "lockstep".into(),
                config: "configs/sim-isolated-30.toml".into(),
                seed: Some(1),
                software: "kneerig test".into(),
                git_revision: "unknown".into(),
            },
            step_response: None,
        }
    }

    fn config(dir: &Path, body: &str) -> LoadedConfig {
        let p = dir.join("c.toml");
        std::fs::write(&p, body).unwrap();
        LoadedConfig::load(&p).unwrap()
    }

    #[test]
    fn round_trip() {
        let t = tuning();
        let text = t.to_toml();
        assert!(text.starts_with("# Written by `kneerig tune`"));
        let back: TuningFile = toml::from_str(&text).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn tuning_file_gains_with_hand_overrides() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("tuning")).unwrap();
        std::fs::write(dir.path().join("tuning/t.toml"), tuning().to_toml()).unwrap();

        let plain = config(dir.path(), "[control.pid]\nkp = 0.4\n");
        let g = resolve_gains(&plain).unwrap();
        assert_eq!((g.source(), g.pid.kp), ("config", 0.4));

        let tuned = config(
            dir.path(),
            "[control]\ntuning = \"tuning/t.toml\"\n[control.pid]\nff1 = 0.003\n",
        );
        let g = resolve_gains(&tuned).unwrap();
        assert_eq!(g.source(), "tuning");
        assert_eq!(
            (g.pid.kp, g.pid.ki, g.pid.kd, g.pid.d_filter_hz),
            (0.35, 40.0, 0.002, 200.0)
        );
        assert_eq!(g.pid.ff1, 0.003, "feed-forward stays the config's");
        assert_eq!(g.tuning_file, Some(dir.path().join("tuning/t.toml")));

        let hand = config(
            dir.path(),
            "[control]\ntuning = \"tuning/t.toml\"\n[control.pid]\nki = 20.0\nkd = 0.0\n",
        );
        let g = resolve_gains(&hand).unwrap();
        assert_eq!(g.source(), "tuning+hand");
        assert_eq!(g.overridden, ["ki", "kd"]);
        assert_eq!((g.pid.kp, g.pid.ki, g.pid.kd), (0.35, 20.0, 0.0));
    }

    #[test]
    fn missing_or_bad_tuning_file_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let c = config(dir.path(), "[control]\ntuning = \"nope.toml\"\n");
        let e = resolve_gains(&c).unwrap_err().to_string();
        assert!(e.contains("nope.toml"), "{e}");
        std::fs::write(
            dir.path().join("bad.toml"),
            tuning().to_toml().replace("kp = 0.35", "kp = -1.0"),
        )
        .unwrap();
        let c = config(dir.path(), "[control]\ntuning = \"bad.toml\"\n");
        let e = resolve_gains(&c).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("gains.kp") && e.contains("-1"),
            "{e}"
        );
    }
}

//! Test profiles: the VIVO program the simulator runs and the quadriceps
//! force profile phase-locked to it, defined against the VIVO's phase
//! (cycles since its program started), not wall time.

use crate::config::{ConfigError, parse_toml};
use serde::{Deserialize, Serialize};
use sim_backend::VivoProgram;
use std::path::{Path, PathBuf};

pub use crate::control::quad::QuadProfile;

/// A profile file: `[vivo]` and `[quad]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Name, used in run ids.
    pub name: String,
    /// What the profile is for.
    #[serde(default)]
    pub description: String,
    /// The program the VIVO runs (in simulation, the simulated VIVO runs it;
    /// on the rig it must match what is loaded on the VIVO).
    pub vivo: VivoProgram,
    /// The quadriceps force profile; absent for manual-mode programs.
    #[serde(default)]
    pub quad: Option<QuadProfile>,
}

/// A profile with where it came from.
#[derive(Debug, Clone)]
pub struct LoadedProfile {
    /// The file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// Parsed and checked.
    pub profile: Profile,
}

impl LoadedProfile {
    /// Read, parse and check a profile file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        let profile: Profile = parse_toml(path, &text)?;
        let invalid = |key: &str, value: String, reason: &str| ConfigError::Invalid {
            file: path.to_path_buf(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        };
        if let Err(sim_backend::ParamError::OutOfRange { key, value, reason }) = profile.vivo.validate() {
            return Err(invalid(key, value.to_string(), reason));
        }
        if let Some(q) = &profile.quad {
            if let QuadProfile::Table { points } = q {
                if points.is_empty() {
                    return Err(invalid("quad.points", "[]".into(), "needs at least one point"));
                }
                for (i, w) in points.windows(2).enumerate() {
                    if w[1][0] <= w[0][0] {
                        return Err(invalid(
                            &format!("quad.points[{}]", i + 1),
                            w[1][0].to_string(),
                            "phases must ascend",
                        ));
                    }
                }
                if let Some(p) = points.iter().find(|p| !(0.0..=1.0).contains(&p[0])) {
                    return Err(invalid("quad.points", p[0].to_string(), "phases must lie in [0, 1]"));
                }
            }
            let (lo, hi) = q.range_n();
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0) {
                return Err(invalid("quad", format!("{lo}..{hi}"), "forces must be finite and ≥ 0"));
            }
        }
        Ok(LoadedProfile {
            path: path.to_path_buf(),
            text,
            profile,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_runs_min_max_min() {
        let q = QuadProfile::Cosine {
            min_n: 100.0,
            max_n: 1000.0,
        };
        assert_eq!(q.eval(0.0).0, 100.0);
        assert!((q.eval(0.5).0 - 1000.0).abs() < 1e-9);
        assert!((q.eval(2.0).0 - 100.0).abs() < 1e-9);
        // Derivative matches a finite difference.
        let h = 1e-6;
        let fd = (q.eval(0.3 + h).0 - q.eval(0.3 - h).0) / (2.0 * h);
        assert!((q.eval(0.3).1 - fd).abs() < 1e-3);
    }

    #[test]
    fn table_interpolates_and_wraps() {
        let q = QuadProfile::Table {
            points: vec![[0.25, 100.0], [0.75, 300.0]],
        };
        assert_eq!(q.eval(0.5), (200.0, 400.0));
        // Wrap segment from 0.75 (300) to 1.25 (100).
        assert!((q.eval(0.0).0 - 200.0).abs() < 1e-9);
        assert!((q.eval(1.0).0 - 200.0).abs() < 1e-9);
    }

    #[test]
    fn shipped_profiles_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/profiles");
        let mut n = 0;
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            LoadedProfile::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
        assert!(n >= 5);
    }

    #[test]
    fn bad_table_names_the_point() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.toml");
        std::fs::write(
            &p,
            "name = \"x\"\n[vivo]\nmotion = { kind = \"hold\", flexion_deg = 30.0 }\nfrequency_hz = 0.1\n\
             [quad]\nkind = \"table\"\npoints = [[0.5, 1.0], [0.2, 2.0]]\n",
        )
        .unwrap();
        let e = LoadedProfile::load(&p).unwrap_err().to_string();
        assert!(e.contains("quad.points[1]") && e.contains("0.2"), "{e}");
    }
}

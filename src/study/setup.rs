//! The study's rig and protocols: the base config (built in, or a file),
//! the patella height, and the profiles (VIVO program + quadriceps
//! profile) of isolated quadriceps loading and the deep knee bend with the
//! boundary conditions of RIG.md.

use super::StudyError;
use crate::config::{BackendKind, ClockMode, LoadedConfig, parse_toml};
use crate::profile::{LoadedProfile, Profile, QuadProfile};
use serde::Serialize;
use sim_backend::knee::full::{KneeGeometry, PatellaHeight};
use sim_backend::params::KneeKind;
use sim_backend::vivo::{VivoProgram, VivoProgramKind};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// Where the built-in config says it came from (recordings, errors).
pub const BUILTIN_PATH: &str = "built-in:configs/study/full-knee.toml";
/// The built-in config's text.
pub const BUILTIN_TEXT: &str = include_str!("../../configs/study/full-knee.toml");

/// Tibial compression held in load control in both protocols (N).
pub const COMPRESSION_N: f64 = 200.0;
/// Time from the rig starting to the VIVO starting its program (s): the
/// preload ramp (250 N/s) reaches the profile's first value within it.
pub const START_DELAY_S: f64 = 3.0;
/// Stepping commands the VIVO announces per cycle.
pub const STEPS_PER_CYCLE: u32 = 1000;
/// Isolated loading: quadriceps cosine minimum and maximum (N).
pub const ISOLATED_QUAD_N: (f64, f64) = (100.0, 1000.0);
/// Isolated loading: cycles per second of the quadriceps cosine (one 20 s
/// cycle, as `configs/profiles/isolated-*.toml`).
pub const ISOLATED_FREQUENCY_HZ: f64 = 0.05;
/// DKB: the constant quadriceps force (N).
pub const DKB_QUAD_N: f64 = 500.0;
/// DKB: flexion frequency (Hz; one cycle ≈ 66.7 s).
pub const DKB_FREQUENCY_HZ: f64 = 0.015;

/// Patella height, set by the patellar tendon's length (the config's
/// `sim.full_knee.patella_heights` says from which of RIG.md's statements).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Patella {
    /// Blackburne–Peel 0.5 (≈ 49 mm tendon; 40 mm with `patella_heights = "tendon_lengths"`).
    Baja,
    /// Blackburne–Peel 0.8, 60 mm tendon.
    #[default]
    Neutral,
    /// Blackburne–Peel 1.0 (≈ 67 mm tendon; 80 mm with `patella_heights = "tendon_lengths"`).
    Alta,
}

impl Patella {
    /// The model's patella height.
    pub fn height(self) -> PatellaHeight {
        match self {
            Patella::Baja => PatellaHeight::Baja,
            Patella::Neutral => PatellaHeight::Neutral,
            Patella::Alta => PatellaHeight::Alta,
        }
    }

    /// Name in file names and outputs.
    pub fn name(self) -> &'static str {
        match self {
            Patella::Baja => "baja",
            Patella::Neutral => "neutral",
            Patella::Alta => "alta",
        }
    }
}

/// The rig the study runs on: a daemon config with the simulated rig and
/// the full knee.
#[derive(Debug, Clone)]
pub struct StudyRig {
    /// The config, as loaded.
    pub base: LoadedConfig,
    /// The base config's implant geometry, built on first use and shared by
    /// every run of the command (the implant surfaces do not change between
    /// angles or patella heights; see [`StudyRig::geometry_for`]).
    geometry: OnceLock<Arc<KneeGeometry>>,
}

impl StudyRig {
    /// The built-in config (`configs/study/full-knee.toml`).
    pub fn builtin() -> Result<Self, StudyError> {
        let path = PathBuf::from(BUILTIN_PATH);
        let config = parse_toml(&path, BUILTIN_TEXT)?;
        let base = LoadedConfig {
            path,
            text: BUILTIN_TEXT.to_string(),
            config,
        };
        base.validate()?;
        Self::from_loaded(base)
    }

    /// A config file (`--config`).
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        Self::from_loaded(LoadedConfig::load(path)?)
    }

    /// `--config FILE` if given, else the built-in config.
    pub fn from_option(path: Option<&Path>) -> Result<Self, StudyError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::builtin(),
        }
    }

    /// Check that `base` is the study's rig: simulated, with the full knee.
    pub fn from_loaded(base: LoadedConfig) -> Result<Self, StudyError> {
        let c = &base.config;
        if c.rig.backend != BackendKind::Sim {
            return Err(StudyError::Rig {
                file: base.path.clone(),
                key: "rig.backend",
                value: c.rig.backend.name().to_string(),
                reason: "the study commands run the simulated rig (\"sim\") on the lockstep clock",
            });
        }
        if c.sim.knee_model != KneeKind::Full {
            return Err(StudyError::Rig {
                file: base.path.clone(),
                key: "sim.knee_model",
                value: format!("{:?}", c.sim.knee_model).to_lowercase(),
                reason: "the study runs on the full knee: set knee_model = \"full\"",
            });
        }
        Ok(StudyRig {
            base,
            geometry: OnceLock::new(),
        })
    }

    /// The config of one run: the base with the patella height set (and
    /// said in the stored config text) and the lockstep clock. Without
    /// condyle arcs in `[kinematics]` the tracker's lowest points use the
    /// simulated implant's own J-curves (`Config::condyles`), as a lab uses
    /// its implant's geometry.
    pub fn config_for(&self, patella: Patella) -> Result<LoadedConfig, StudyError> {
        let mut cfg = self.base.clone();
        let mm = self.tendon_mm(patella)?;
        cfg.config.sim.full_knee.patellar_tendon_mm = mm;
        cfg.config.loop_.clock = ClockMode::Lockstep;
        cfg.text.push_str(&format!(
            "\n# kneerig sim --patella {}: sim.full_knee.patellar_tendon_mm = {mm}, loop.clock = \"lockstep\"\n",
            patella.name()
        ));
        cfg.validate()?;
        Ok(cfg)
    }

    /// The patellar tendon (mm) of `patella` under the base config's
    /// `sim.full_knee.patella_heights` (`protocols_height::tendon_mm`: the
    /// listed 40 / 60 / 80 mm, or the lengths that put the patella where
    /// RIG.md's Blackburne–Peel ratios do, read on the base knee).
    pub fn tendon_mm(&self, patella: Patella) -> Result<f64, StudyError> {
        let p = &self.base.config.sim.full_knee;
        if p.patella_heights == sim_backend::knee::full::HeightRule::TendonLengths {
            return Ok(patella.height().tendon_mm());
        }
        let geo = self.geometry_for(&self.base)?;
        sim_backend::knee::full::protocols_height::tendon_mm(p, Some(geo), patella.height()).map_err(|e| {
            StudyError::Rig {
                file: self.base.path.clone(),
                key: "sim.full_knee.patella_heights",
                value: e.to_string(),
                reason: "the patella height could not be set from the Blackburne–Peel ratio",
            }
        })
    }

    /// The knee geometry of `cfg` (a config from [`StudyRig::config_for`]),
    /// built from the base config's once per command and shared:
    /// `KneeGeometry::for_params` keeps the femoral distance fields, the
    /// insert and the lowest-point index, and remakes only what the
    /// extensor mechanism changes.
    pub fn geometry_for(&self, cfg: &LoadedConfig) -> Result<Arc<KneeGeometry>, StudyError> {
        let built_from = &self.base.config.sim.full_knee;
        let bad = |e: sim_backend::knee::full::GeometryError| StudyError::Rig {
            file: cfg.path.clone(),
            key: "sim.full_knee",
            value: e.to_string(),
            reason: "the knee's geometry could not be built",
        };
        let base = match self.geometry.get() {
            Some(g) => g.clone(),
            None => {
                let g = Arc::new(KneeGeometry::parametric(built_from).map_err(bad)?);
                self.geometry.get_or_init(|| g).clone()
            }
        };
        let p = &cfg.config.sim.full_knee;
        if p == built_from {
            return Ok(base);
        }
        Ok(Arc::new(base.for_params(built_from, p).map_err(bad)?))
    }
}

fn loaded(profile: Profile) -> LoadedProfile {
    let text = toml::to_string(&profile).unwrap_or_default();
    LoadedProfile {
        path: PathBuf::from(format!("built-in:{}.toml", profile.name)),
        text,
        profile,
    }
}

/// Isolated quadriceps loading at `flexion_deg`: flexion held, quadriceps
/// cosine 100 → 1000 → 100 N per cycle, 200 N compression, I-E, Ad-Ab, M-L
/// and A-P at zero load.
pub fn isolated_profile(flexion_deg: f64, cycles: u32, frequency_hz: f64, patella: Patella) -> LoadedProfile {
    let (min_n, max_n) = ISOLATED_QUAD_N;
    loaded(Profile {
        name: format!("study-isolated-{flexion_deg}-{}", patella.name()),
        description: format!(
            "Isolated quadriceps loading at {flexion_deg}°, cosine {min_n}–{max_n} N, {cycles} cycles, {} patella",
            patella.name()
        ),
        vivo: VivoProgram {
            motion: VivoProgramKind::Hold { flexion_deg },
            frequency_hz,
            cycles,
            steps_per_cycle: STEPS_PER_CYCLE,
            compression_n: COMPRESSION_N,
            ie_locked: false,
            start_delay_s: START_DELAY_S,
        },
        quad: Some(QuadProfile::Cosine { min_n, max_n }),
    })
}

/// The simple deep knee bend: flexion cosine 0 → `max_flexion_deg` → 0,
/// constant 500 N quadriceps, 200 N compression, I-E held at 0° in
/// displacement, A-P, M-L and Ad-Ab at zero load.
pub fn dkb_profile(max_flexion_deg: f64, cycles: u32, frequency_hz: f64, patella: Patella) -> LoadedProfile {
    loaded(Profile {
        name: format!("study-dkb-{max_flexion_deg}-{}", patella.name()),
        description: format!(
            "Deep knee bend 0–{max_flexion_deg}°, {frequency_hz} Hz, {cycles} cycles, {DKB_QUAD_N} N quadriceps, {} patella",
            patella.name()
        ),
        vivo: VivoProgram {
            motion: VivoProgramKind::Cosine {
                min_deg: 0.0,
                max_deg: max_flexion_deg,
            },
            frequency_hz,
            cycles,
            steps_per_cycle: STEPS_PER_CYCLE,
            compression_n: COMPRESSION_N,
            ie_locked: true,
            start_delay_s: START_DELAY_S,
        },
        quad: Some(QuadProfile::Constant { force_n: DKB_QUAD_N }),
    })
}

/// Check the options every protocol shares.
pub fn check_common(cycles: u32, frequency_hz: f64) -> Result<(), StudyError> {
    if !(1..=100).contains(&cycles) {
        return Err(StudyError::Option {
            option: "--cycles",
            value: cycles.to_string(),
            reason: "must be 1–100",
        });
    }
    if !(frequency_hz.is_finite() && frequency_hz > 0.0 && frequency_hz <= 1.0) {
        return Err(StudyError::Option {
            option: "--frequency-hz",
            value: frequency_hz.to_string(),
            reason: "must be in (0, 1] Hz (the knee is solved quasi-statically)",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::CondyleParams;

    #[test]
    fn builtin_config_is_the_full_knee_on_lockstep() {
        let rig = StudyRig::builtin().unwrap();
        let cfg = rig.config_for(Patella::Baja).unwrap();
        assert_eq!(cfg.config.sim.knee_model, KneeKind::Full);
        // baja at RIG.md's Blackburne–Peel height (the calibrated set's
        // rule): a tendon between the listed 40 mm and neutral's 60 mm
        let mm = cfg.config.sim.full_knee.patellar_tendon_mm;
        assert!(mm > 45.0 && mm < 55.0, "{mm}");
        assert_eq!(cfg.config.loop_.clock, ClockMode::Lockstep);
        assert!(cfg.text.contains(&format!("patellar_tendon_mm = {mm}")));
        // the listed lengths when the config says so
        let mut listed = rig.base.clone();
        listed.config.sim.full_knee.patella_heights = sim_backend::knee::full::HeightRule::TendonLengths;
        let listed = StudyRig::from_loaded(listed).unwrap();
        assert_eq!(listed.tendon_mm(Patella::Baja).unwrap(), 40.0);
        assert_eq!(listed.tendon_mm(Patella::Alta).unwrap(), 80.0);
        // the tracker's lowest points use the simulated implant's J-curves
        let f = &cfg.config.sim.full_knee.implant.femur;
        assert_eq!(cfg.config.condyles(), CondyleParams::from_parametric(f));
        assert_eq!(cfg.config.condyles().lateral_arcs.len(), 3);
    }

    #[test]
    fn reduced_knee_configs_are_refused_naming_the_key() {
        let mut base = StudyRig::builtin().unwrap().base;
        base.config.sim.knee_model = KneeKind::Reduced;
        let e = StudyRig::from_loaded(base).unwrap_err().to_string();
        assert!(e.contains("sim.knee_model") && e.contains("reduced"), "{e}");
    }

    #[test]
    fn profiles_carry_the_boundary_conditions() {
        let p = dkb_profile(80.0, 5, DKB_FREQUENCY_HZ, Patella::Neutral).profile;
        assert!(p.vivo.ie_locked);
        assert_eq!(p.vivo.compression_n, 200.0);
        assert_eq!(p.vivo.flexion_range_deg(), (0.0, 80.0));
        let i = isolated_profile(45.0, 3, ISOLATED_FREQUENCY_HZ, Patella::Neutral).profile;
        assert!(!i.vivo.ie_locked);
        assert_eq!(i.quad.unwrap().range_n(), (100.0, 1000.0));
        assert!(check_common(0, 0.015).is_err() && check_common(3, 0.0).is_err());
    }
}

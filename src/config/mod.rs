//! The daemon's configuration: one TOML file naming the backend, the loop's
//! timing, the control mode and profile, the PID gains, the limits, the HTTP
//! address, the recording folder and the simulated rig's parameters. Every
//! error names the file, the key and the bad value.

pub mod tune;

use crate::control::pid::PidParams;
use crate::kinematics::CondyleParams;
use serde::{Deserialize, Serialize};
use sim_backend::RigParams;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {file}: {source}")]
    Read {
        /// The config, profile or tuning file, as the caller named it.
        file: PathBuf,
        /// From opening or reading it.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("{file}: key `{key}`: {message}")]
    Parse {
        /// The file the TOML came from.
        file: PathBuf,
        /// Dotted path of the offending key.
        key: String,
        /// The parser's message (with line, column and the offending text).
        message: String,
    },
    /// A value is outside what the daemon accepts.
    #[error("{file}: key `{key}` = {value}: {reason}")]
    Invalid {
        /// The file the value came from.
        file: PathBuf,
        /// Dotted path of the offending key.
        key: String,
        /// The offending value, as written.
        value: String,
        /// What a valid value looks like.
        reason: String,
    },
}

/// Parse `text` (read from `file`) as `T`, naming the key of any error.
pub fn parse_toml<T: serde::de::DeserializeOwned>(file: &Path, text: &str) -> Result<T, ConfigError> {
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        ConfigError::Parse {
            file: file.to_path_buf(),
            key,
            message: e.into_inner().to_string().trim().to_string(),
        }
    })
}

/// Which rig the daemon drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The in-process simulated rig of `sim-backend`.
    #[default]
    Sim,
    /// The physical rig (or the rig emulator) over CAN and serial links,
    /// configured in `[hardware]`.
    Hardware,
}

impl BackendKind {
    /// Name used in status and recordings.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Hardware => "hardware",
        }
    }
}

pub use crate::control::sequencer::ControlMode;
pub use crate::rt::clock::ClockMode;

/// `[rig]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSection {
    /// `sim` (the default) or `hardware`, which then reads `[hardware]`.
    pub backend: BackendKind,
    /// Seed of the simulated rig's noise.
    pub seed: u64,
}

impl Default for RigSection {
    fn default() -> Self {
        RigSection {
            backend: BackendKind::Sim,
            seed: 1,
        }
    }
}

/// `[loop]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopSection {
    /// Loop period (µs); 1000 = 1 kHz.
    pub period_us: u32,
    /// `paced` (the default) or `lockstep`; `--clock` overrides it.
    pub clock: ClockMode,
    /// SCHED_FIFO priority of the loop thread (1–99); 0 keeps normal
    /// scheduling.
    pub priority: i32,
    /// CPU to pin the loop thread to; none by default.
    pub cpu: Option<usize>,
    /// Lock all memory (`mlockall`) before the loop starts.
    pub lock_memory: bool,
    /// Publish status to the API every this many ticks.
    pub status_every_ticks: u32,
    /// A VIVO step later than this many expected step intervals is reported
    /// late.
    pub late_step_factor: f64,
}

impl Default for LoopSection {
    fn default() -> Self {
        LoopSection {
            period_us: 1000,
            clock: ClockMode::Paced,
            priority: 0,
            cpu: None,
            lock_memory: true,
            status_every_ticks: 10,
            late_step_factor: 2.0,
        }
    }
}

/// `[control]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlSection {
    /// Setpoint source.
    pub mode: ControlMode,
    /// Profile file, relative to the config file's folder: the one a run
    /// starts with.
    pub profile: PathBuf,
    /// Further profiles `POST /api/v1/runs` may start, by their `name`.
    pub profiles: Vec<PathBuf>,
    /// Rate of the setpoint ramps at the start and end of a run and between
    /// manual setpoints (N/s).
    pub ramp_n_per_s: f64,
    /// Force the run ramps down to before the actuator is disabled (N).
    pub unload_to_n: f64,
    /// Tuning file whose gains the loop runs with (relative to the config's
    /// folder); gains set in `[control.pid]` override its gains one by one.
    pub tuning: Option<PathBuf>,
    /// PID gains and limits.
    pub pid: PidParams,
}

impl Default for ControlSection {
    fn default() -> Self {
        ControlSection {
            mode: ControlMode::Profile,
            profile: PathBuf::from("profiles/dkb-500.toml"),
            profiles: Vec::new(),
            ramp_n_per_s: 250.0,
            unload_to_n: 20.0,
            tuning: None,
            pid: PidParams::default(),
        }
    }
}

/// `[limits]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsSection {
    /// Highest quadriceps setpoint accepted (N).
    pub quad_max_n: f64,
    /// Lowest quadriceps setpoint accepted (N).
    pub quad_min_n: f64,
}

impl Default for LimitsSection {
    fn default() -> Self {
        LimitsSection {
            quad_max_n: 1100.0,
            quad_min_n: 0.0,
        }
    }
}

/// `[http]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpSection {
    /// Address the API listens on (loopback by default).
    pub addr: SocketAddr,
    /// Bearer token required by every request that changes the rig's state;
    /// required when `addr` is beyond loopback. The environment variable
    /// `KNEERIG_API_TOKEN` overrides it.
    pub token: Option<String>,
    /// Longest a connection may take to send a request's headers, and the
    /// longest it may sit idle between keep-alive requests (ms); then it is
    /// closed.
    pub header_timeout_ms: u64,
    /// Longest a client may take to send a whole request body (ms); then
    /// the request is answered 408 and the connection closed.
    pub body_timeout_ms: u64,
    /// Largest request body accepted (bytes); a larger one is answered 413.
    pub max_body_bytes: usize,
    /// Connections served at once; beyond it the longest-idle connection is
    /// closed to make room, and when none is idle the reserved share takes
    /// the newcomer.
    pub max_connections: usize,
    /// Further connections kept for `POST /api/v1/estop` and
    /// `GET /api/v1/status` once `max_connections` are all busy: one
    /// request each, every other route answered 503.
    pub reserved_connections: usize,
}

impl Default for HttpSection {
    fn default() -> Self {
        HttpSection {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token: None,
            header_timeout_ms: 10_000,
            body_timeout_ms: 10_000,
            max_body_bytes: 65_536,
            max_connections: 256,
            reserved_connections: 16,
        }
    }
}

/// `[recording]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingSection {
    /// Folder recordings are written to (relative to the working directory).
    pub data_dir: PathBuf,
    /// Capacity of the queue between loop and recorder (records).
    pub queue_capacity: usize,
    /// zstd level of the MCAP chunks: 1–19, or −7…−1 for zstd's fast
    /// levels (the default, `recording::recorder::ZSTD_LEVEL`).
    pub zstd_level: i32,
    /// Message encoding of the high-rate channels: `"protobuf"` (the
    /// default: smaller and cheaper to write, see the README's benchmark)
    /// or `"json"`; low-rate channels are JSON either way.
    pub encoding: RecordingEncoding,
}

/// `recording.encoding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordingEncoding {
    /// Protobuf (MCAP `protobuf`, `FileDescriptorSet` schemas).
    #[default]
    Protobuf,
    /// JSON with JSON Schemas.
    Json,
}

impl Default for RecordingSection {
    fn default() -> Self {
        RecordingSection {
            data_dir: PathBuf::from("data"),
            queue_capacity: 65_536,
            zstd_level: crate::recording::recorder::ZSTD_LEVEL,
            encoding: RecordingEncoding::default(),
        }
    }
}

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// `[rig]`
    pub rig: RigSection,
    /// `[loop]`
    #[serde(rename = "loop")]
    pub loop_: LoopSection,
    /// `[control]`
    pub control: ControlSection,
    /// `[limits]`
    pub limits: LimitsSection,
    /// `[http]`
    pub http: HttpSection,
    /// `[recording]`
    pub recording: RecordingSection,
    /// `[kinematics]`: femoral condyle geometry for the lowest points.
    pub kinematics: CondyleParams,
    /// `[sim]`: parameters of the simulated rig.
    pub sim: RigParams,
    /// `[hardware]`: the physical rig's links (hardware backend, emulator).
    pub hardware: crate::hardware::config::HardwareSection,
    /// `[tune]`: the tuning experiment.
    pub tune: tune::TuneSettings,
    /// `[safety]`: the supervisor's limits, deadlines and reactions.
    pub safety: crate::safety::SafetySection,
    /// `[shadow]`: the knee model beside the rig (off by default).
    pub shadow: crate::shadow::ShadowSection,
}

impl Config {
    /// The condyle geometry the tracker's lowest points use: `[kinematics]`
    /// as given, except that a simulated rig carrying the full knee without
    /// condyle arcs takes its implant's own J-curves
    /// ([`CondyleParams::from_parametric`]).
    pub fn condyles(&self) -> CondyleParams {
        let k = &self.kinematics;
        let arcs_given = !(k.medial_arcs.is_empty() && k.lateral_arcs.is_empty());
        if self.rig.backend == BackendKind::Sim
            && self.sim.knee_model == sim_backend::params::KneeKind::Full
            && !arcs_given
        {
            CondyleParams::from_parametric(&self.sim.full_knee.implant.femur)
        } else {
            k.clone()
        }
    }
}

/// A configuration with where it came from.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    /// The file.
    pub path: PathBuf,
    /// Its text, as read (stored in recordings).
    pub text: String,
    /// Parsed and checked.
    pub config: Config,
}

impl LoadedConfig {
    /// Read, parse and check `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        let config: Config = parse_toml(path, &text)?;
        let loaded = LoadedConfig {
            path: path.to_path_buf(),
            text,
            config,
        };
        loaded.validate()?;
        Ok(loaded)
    }

    /// The profile file, resolved against the config's folder.
    pub fn profile_path(&self) -> PathBuf {
        let p = &self.config.control.profile;
        if p.is_absolute() {
            p.clone()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }

    /// The further profiles, resolved against the config's folder.
    pub fn extra_profile_paths(&self) -> Vec<PathBuf> {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        self.config
            .control
            .profiles
            .iter()
            .map(|p| if p.is_absolute() { p.clone() } else { dir.join(p) })
            .collect()
    }

    fn invalid(&self, key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            file: self.path.clone(),
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// Check every range the types do not.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = &self.config;
        let l = &c.loop_;
        if !(100..=100_000).contains(&l.period_us) {
            return Err(self.invalid("loop.period_us", l.period_us, "must be 100–100000 µs"));
        }
        if !(0..=99).contains(&l.priority) {
            return Err(self.invalid(
                "loop.priority",
                l.priority,
                "must be 0 (normal) or a SCHED_FIFO priority 1–99",
            ));
        }
        if l.status_every_ticks == 0 {
            return Err(self.invalid("loop.status_every_ticks", 0, "must be at least 1"));
        }
        if !(l.late_step_factor.is_finite() && l.late_step_factor > 1.0) {
            return Err(self.invalid("loop.late_step_factor", l.late_step_factor, "must exceed 1"));
        }
        let ctl = &c.control;
        if !(ctl.ramp_n_per_s.is_finite() && ctl.ramp_n_per_s > 0.0) {
            return Err(self.invalid("control.ramp_n_per_s", ctl.ramp_n_per_s, "must be positive"));
        }
        if !(ctl.unload_to_n.is_finite() && ctl.unload_to_n >= 0.0) {
            return Err(self.invalid("control.unload_to_n", ctl.unload_to_n, "must be ≥ 0"));
        }
        if let Err((key, value, reason)) = ctl.pid.validate() {
            return Err(self.invalid(&format!("control.pid.{key}"), value, reason));
        }
        if let Err((key, value, reason)) = c.shadow.validate() {
            return Err(self.invalid(&format!("shadow.{key}"), value, reason));
        }
        if let Err((key, value, reason)) = c.kinematics.validate() {
            return Err(self.invalid(&format!("kinematics.{key}"), value, reason));
        }
        let lim = &c.limits;
        if !(lim.quad_min_n.is_finite() && lim.quad_min_n >= 0.0) {
            return Err(self.invalid("limits.quad_min_n", lim.quad_min_n, "must be ≥ 0"));
        }
        if !(lim.quad_max_n.is_finite() && lim.quad_max_n > lim.quad_min_n) {
            return Err(self.invalid("limits.quad_max_n", lim.quad_max_n, "must exceed limits.quad_min_n"));
        }
        let h = &c.http;
        for (key, v) in [
            ("http.header_timeout_ms", h.header_timeout_ms),
            ("http.body_timeout_ms", h.body_timeout_ms),
        ] {
            if !(100..=600_000).contains(&v) {
                return Err(self.invalid(key, v, "must be 100–600000 ms"));
            }
        }
        if !(64..=16 << 20).contains(&h.max_body_bytes) {
            return Err(self.invalid("http.max_body_bytes", h.max_body_bytes, "must be 64 B–16 MiB"));
        }
        if !(1..=65_536).contains(&h.max_connections) {
            return Err(self.invalid("http.max_connections", h.max_connections, "must be 1–65536"));
        }
        if !(1..=4096).contains(&h.reserved_connections) {
            return Err(self.invalid("http.reserved_connections", h.reserved_connections, "must be 1–4096"));
        }
        if c.recording.queue_capacity < 1024 {
            return Err(self.invalid(
                "recording.queue_capacity",
                c.recording.queue_capacity,
                "must be at least 1024",
            ));
        }
        if !(-7..=19).contains(&c.recording.zstd_level) || c.recording.zstd_level == 0 {
            return Err(self.invalid(
                "recording.zstd_level",
                c.recording.zstd_level,
                "must be 1–19 or −7…−1 (zstd's fast levels)",
            ));
        }
        if let Err((key, value, reason)) = c.tune.validate() {
            return Err(self.invalid(&format!("tune.{key}"), value, reason));
        }
        match c.sim.validate() {
            Ok(()) => {}
            Err(sim_backend::ParamError::OutOfRange { key, value, reason }) => {
                // The full knee names its fields without the table prefix.
                let key = if key.starts_with("sim.") {
                    key.to_string()
                } else {
                    format!("sim.full_knee.{key}")
                };
                return Err(self.invalid(&key, value, reason));
            }
            Err(sim_backend::ParamError::Model(why)) => return Err(self.invalid("sim", "", why)),
        }
        if let Err((key, value, reason)) = c.hardware.validate() {
            return Err(self.invalid(&key, value, reason));
        }
        if c.rig.backend == BackendKind::Hardware
            && let Err((key, value, reason)) = c.hardware.validate_period(l.period_us)
        {
            return Err(self.invalid(&key, value, reason));
        }
        if let Err((key, value, reason)) = c.safety.validate() {
            return Err(self.invalid(&key, value, reason));
        }
        if c.safety.quad_max_n <= lim.quad_max_n {
            return Err(self.invalid(
                "safety.quad_max_n",
                c.safety.quad_max_n,
                format!(
                    "must exceed limits.quad_max_n = {} (the highest setpoint accepted)",
                    lim.quad_max_n
                ),
            ));
        }
        if !c.sim.faults.is_empty() && c.rig.backend != BackendKind::Sim {
            return Err(self.invalid(
                "sim.faults",
                format!("{} faults", c.sim.faults.len()),
                "fault injection needs rig.backend = \"sim\"",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_str(text: &str) -> Result<LoadedConfig, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, text).unwrap();
        LoadedConfig::load(&p)
    }

    #[test]
    fn defaults_run() {
        let c = load_str("").unwrap();
        assert_eq!(c.config.loop_.period_us, 1000);
        assert_eq!(c.config.http.addr.to_string(), "127.0.0.1:8080");
    }

    #[test]
    fn type_errors_name_file_and_key() {
        let e = load_str("[control.pid]\nkp = \"fast\"\n").unwrap_err().to_string();
        assert!(e.contains("c.toml"), "{e}");
        assert!(e.contains("control.pid.kp"), "{e}");
        assert!(e.contains("fast"), "{e}");
    }

    #[test]
    fn unknown_keys_are_errors() {
        let e = load_str("[loop]\nperiod = 5\n").unwrap_err().to_string();
        assert!(e.contains("period"), "{e}");
    }

    #[test]
    fn range_errors_name_key_and_value() {
        let e = load_str("[loop]\nperiod_us = 5\n").unwrap_err().to_string();
        assert!(e.contains("loop.period_us") && e.contains("= 5"), "{e}");
        let e = load_str("[sim.drive]\nscrew_lead_mm = -1.0\n").unwrap_err().to_string();
        assert!(e.contains("sim.drive.screw_lead_mm") && e.contains("-1"), "{e}");
        let e = load_str("[[kinematics.medial_arcs]]\ncentre_yz_mm = [0.0, 14.0]\nradius_mm = -39.0\nto_deg = 8.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("kinematics.medial_arcs[0].radius_mm") && e.contains("-39"),
            "{e}"
        );
    }

    #[test]
    fn the_full_simulated_knee_lends_its_condyles_to_the_lowest_points() {
        let c = load_str("[sim]\nknee_model = \"full\"\n").unwrap().config;
        assert_eq!(
            c.condyles(),
            CondyleParams::from_parametric(&c.sim.full_knee.implant.femur)
        );
        // the reduced knee, or arcs given, keep `[kinematics]` as written
        let c = load_str("[sim]\nknee_model = \"reduced\"\n").unwrap().config;
        assert_eq!(c.condyles(), c.kinematics);
        let c = load_str(
            "[sim]\nknee_model = \"full\"\n[[kinematics.medial_arcs]]\ncentre_yz_mm = [0.0, 14.0]\nradius_mm = 39.0\nto_deg = 140.0\n",
        )
        .unwrap()
        .config;
        assert_eq!(c.condyles(), c.kinematics);
    }
}

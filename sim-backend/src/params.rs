//! The simulated rig's parameters: rates and latencies, and the physical
//! parameters of each part. Every field has a default that runs; a TOML
//! `[sim]` table overrides any of them, unknown keys are errors.

use crate::chain::ChainParams;
use crate::drive::DriveParams;
use crate::faults::FaultSpec;
use crate::knee::full::FullKneeParams;
use crate::knee::reduced::ReducedKneeParams;
use crate::sensors::{LoadCellParams, TrackerParams};
use serde::{Deserialize, Serialize};

pub use crate::error::ParamError;

/// Which knee model the rig carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KneeKind {
    /// The reduced sagittal extensor mechanism of [`crate::knee::reduced`].
    #[default]
    Reduced,
    /// The full contact model of [`crate::knee::full`].
    Full,
}

/// All parameters of the simulated rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigParams {
    /// Physics step of the drive train and strap chain (µs).
    pub physics_dt_us: u64,
    /// Step of the knee model (µs), a multiple of `physics_dt_us`.
    pub knee_dt_us: u64,
    /// Latency from the daemon sending an actuator command to the drive
    /// acting on it, as on the CAN bus (µs).
    pub command_latency_us: u64,
    /// Sample rate of the DAQ board: uniaxial and triaxial cells (Hz).
    pub daq_rate_hz: f64,
    /// Rate of the VIVO's state messages (Hz).
    pub vivo_state_rate_hz: f64,
    /// Drive train.
    pub drive: DriveParams,
    /// Strap chain.
    pub chain: ChainParams,
    /// Uniaxial quadriceps load cell.
    pub quad_cell: LoadCellParams,
    /// Each axis of the triaxial P-F cell.
    pub pf_cell: LoadCellParams,
    /// Each force axis of the tibial load cell (moments use the same noise
    /// scaled to N·m over 0.1 m).
    pub tibial_cell: LoadCellParams,
    /// Optical tracker.
    pub tracker: TrackerParams,
    /// Which knee model.
    pub knee_model: KneeKind,
    /// Parameters of the reduced knee.
    pub reduced_knee: ReducedKneeParams,
    /// Parameters of the full knee.
    pub full_knee: FullKneeParams,
    /// Faults to inject (`[[sim.faults]]`), see [`crate::faults`].
    pub faults: Vec<FaultSpec>,
}

impl Default for RigParams {
    fn default() -> Self {
        RigParams {
            physics_dt_us: 250,
            knee_dt_us: 1000,
            command_latency_us: 1000,
            daq_rate_hz: 1000.0,
            vivo_state_rate_hz: 100.0,
            drive: DriveParams::default(),
            chain: ChainParams::default(),
            quad_cell: LoadCellParams::default(),
            pf_cell: LoadCellParams {
                noise_rms_n: 0.5,
                full_scale_n: 5000.0,
                ..LoadCellParams::default()
            },
            tibial_cell: LoadCellParams {
                noise_rms_n: 1.0,
                full_scale_n: 5000.0,
                bandwidth_hz: 200.0,
                ..LoadCellParams::default()
            },
            tracker: TrackerParams::default(),
            knee_model: KneeKind::default(),
            reduced_knee: ReducedKneeParams::default(),
            full_knee: FullKneeParams::default(),
            faults: Vec::new(),
        }
    }
}

impl RigParams {
    /// Check every range and the numerical stability bounds.
    pub fn validate(&self) -> Result<(), ParamError> {
        let dt = self.physics_dt_us;
        ParamError::require(
            "sim.physics_dt_us",
            dt as f64,
            (10..=5000).contains(&dt),
            "must be 10–5000 µs",
        )?;
        ParamError::require(
            "sim.knee_dt_us",
            self.knee_dt_us as f64,
            self.knee_dt_us >= dt && self.knee_dt_us.is_multiple_of(dt),
            "must be a multiple of sim.physics_dt_us",
        )?;
        ParamError::require(
            "sim.command_latency_us",
            self.command_latency_us as f64,
            self.command_latency_us <= 100_000,
            "must be at most 100 ms",
        )?;
        for (key, rate) in [
            ("sim.daq_rate_hz", self.daq_rate_hz),
            ("sim.vivo_state_rate_hz", self.vivo_state_rate_hz),
            ("sim.tracker.rate_hz", self.tracker.rate_hz),
        ] {
            ParamError::require(
                key,
                rate,
                rate.is_finite() && rate > 0.0 && rate <= 100_000.0,
                "must be 0–100 kHz",
            )?;
        }
        ParamError::require(
            "sim.faults",
            self.faults.len() as f64,
            self.faults.len() <= crate::faults::MAX_FAULTS,
            "at most 32 faults",
        )?;
        for f in &self.faults {
            f.validate()?;
        }
        self.drive.validate(dt as f64 * 1e-6)?;
        self.chain.validate()?;
        self.reduced_knee.validate()?;
        self.full_knee.validate().map_err(|e| match e {
            crate::knee::full::ParamError::OutOfRange { name, value, why } => ParamError::OutOfRange {
                key: name,
                value,
                reason: why,
            },
        })
    }
}

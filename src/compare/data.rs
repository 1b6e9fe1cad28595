//! The data a comparison works on: a [`Run`] (one protocol and condition,
//! a series of phase-locked [`Sample`]s with every channel of
//! [`super::channel`]) and where it came from ([`Provenance`]). Both inputs
//! ([`super::load`] for recordings, [`super::tidy`] for CSV) produce them.

use super::channel::N;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A protocol of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// Isolated quadriceps loading, flexion held.
    Isolated,
    /// The deep knee bend.
    Dkb,
}

impl Protocol {
    /// Its name in the tidy CSV and the tables.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Isolated => "isolated",
            Protocol::Dkb => "dkb",
        }
    }

    /// From its name.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim() {
            "isolated" => Some(Protocol::Isolated),
            "dkb" => Some(Protocol::Dkb),
            _ => None,
        }
    }
}

/// Where a run came from.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Provenance {
    /// The file.
    pub file: PathBuf,
    /// `mcap` or `tidy-csv`.
    pub format: &'static str,
    /// The recording's run id (MCAP metadata `run_id`).
    pub run_id: Option<String>,
    /// The git revision of the software that recorded it.
    pub git_revision: Option<String>,
    /// SHA-256 of the `config.toml` attachment (hex), or of the CSV file.
    pub config_hash: Option<String>,
    /// Backend (`sim`, `hardware`).
    pub backend: Option<String>,
    /// The profile run.
    pub profile: Option<String>,
}

/// One instant of a phase-locked run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time (s; rig time in a recording).
    pub time_s: f64,
    /// Cycle (the whole part of the VIVO phase, from 0).
    pub cycle: u32,
    /// The VIVO's measured flexion (degrees).
    pub flexion_deg: f64,
    /// Every channel, in [`super::channel::CHANNELS`] order (NaN where not recorded).
    pub values: [f64; N],
}

/// One run: a protocol and condition, its samples, where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Where it came from.
    pub provenance: Provenance,
    /// Its protocol.
    pub protocol: Protocol,
    /// Its condition: the flexion held (`"15"`) for isolated loading, the
    /// patella height (`"baja"`, `"neutral"`, `"alta"`) for the DKB.
    pub condition: String,
    /// Samples in time order; every present channel is finite in each.
    pub samples: Vec<Sample>,
    /// Which channels the run holds.
    pub present: [bool; N],
}

impl Run {
    /// Build a run from raw samples: the present channels are those finite
    /// in the last sample; samples lacking any of them (before its first
    /// message) are dropped.
    pub fn new(provenance: Provenance, protocol: Protocol, condition: String, mut samples: Vec<Sample>) -> Self {
        let mut present = [false; N];
        if let Some(last) = samples.last() {
            for (p, v) in present.iter_mut().zip(&last.values) {
                *p = v.is_finite();
            }
        }
        samples.retain(|s| s.flexion_deg.is_finite() && (0..N).all(|i| !present[i] || s.values[i].is_finite()));
        Run {
            provenance,
            protocol,
            condition,
            samples,
            present,
        }
    }

    /// Cycles held.
    pub fn cycles(&self) -> Vec<u32> {
        let mut c: Vec<u32> = self.samples.iter().map(|s| s.cycle).collect();
        c.dedup();
        c.sort_unstable();
        c.dedup();
        c
    }
}

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

//! `[shadow]`: whether the knee model shadows the rig, which knee it is, how
//! far behind it may fall, and the divergence bounds and reaction.

use serde::{Deserialize, Serialize};
use sim_backend::knee::full::FullKneeParams;

/// What happens when a channel leaves its bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reaction {
    /// A warning (log, status, `/metrics`, an event in the recording) only.
    #[default]
    Warn,
    /// Also stop the run as `POST /runs/current/stop` would (actuator off,
    /// recording finished).
    Stop,
    /// Also raise the daemon's e-stop latch.
    Estop,
}

impl Reaction {
    /// Name in status and logs.
    pub fn name(self) -> &'static str {
        match self {
            Reaction::Warn => "warn",
            Reaction::Stop => "stop",
            Reaction::Estop => "estop",
        }
    }
}

/// One channel group's bounds: the running RMSE over the window and the
/// instantaneous difference, both in the channels' unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    /// Largest running RMSE over `shadow.window_s`.
    pub rmse: f64,
    /// Largest instantaneous |measured − predicted|.
    pub abs: f64,
}

/// Bounds per channel group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bounds {
    /// P-F cell axes (N).
    pub pf_force_n: Bound,
    /// Tibial moments in the displacement-controlled axes (N·m).
    pub tibial_moment_nm: Bound,
    /// Joint angles of the T-F and P-F kinematics (degrees).
    pub angle_deg: Bound,
    /// Joint translations and lowest points (mm).
    pub translation_mm: Bound,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds {
            pf_force_n: Bound { rmse: 60.0, abs: 150.0 },
            tibial_moment_nm: Bound { rmse: 4.0, abs: 10.0 },
            angle_deg: Bound { rmse: 3.0, abs: 8.0 },
            translation_mm: Bound { rmse: 3.0, abs: 8.0 },
        }
    }
}

/// `[shadow]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowSection {
    /// Run the shadow (`kneerig run --shadow` turns it on for one run).
    pub enabled: bool,
    /// The shadow's knee; `None` takes `[sim.full_knee]` (for the emulator,
    /// the knee it carries unless this says otherwise).
    pub knee: Option<FullKneeParams>,
    /// Capacity of the loop → shadow queue (ticks). On the paced clock a
    /// full queue drops the tick (counted); on the lockstep clock the loop
    /// waits.
    pub queue_capacity: usize,
    /// Capacity of the shadow → recorder queue (records).
    pub record_capacity: usize,
    /// Queued ticks beyond which the shadow skips to the newest (says so in
    /// the log and counts them).
    pub max_backlog: usize,
    /// Rig time between divergence evaluations and recorded predictions (ms).
    pub eval_period_ms: f64,
    /// Window of the running RMSE (s).
    pub window_s: f64,
    /// Consecutive evaluations out of bounds before a channel warns.
    pub persist: u32,
    /// Divergence bounds per channel group.
    pub bounds: Bounds,
    /// What a divergence does beyond warning.
    pub reaction: Reaction,
}

impl Default for ShadowSection {
    fn default() -> Self {
        ShadowSection {
            enabled: false,
            knee: None,
            queue_capacity: 4096,
            record_capacity: 16_384,
            max_backlog: 2000,
            eval_period_ms: 10.0,
            window_s: 1.0,
            persist: 3,
            bounds: Bounds::default(),
            reaction: Reaction::Warn,
        }
    }
}

impl ShadowSection {
    /// The first value out of range: key (below `shadow.`), value, reason.
    pub fn validate(&self) -> Result<(), (String, f64, &'static str)> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((k.to_string(), v, "must be positive"))
            }
        };
        pos("queue_capacity", self.queue_capacity as f64)?;
        pos("record_capacity", self.record_capacity as f64)?;
        pos("max_backlog", self.max_backlog as f64)?;
        pos("eval_period_ms", self.eval_period_ms)?;
        pos("window_s", self.window_s)?;
        pos("persist", self.persist as f64)?;
        if self.window_s * 1000.0 < self.eval_period_ms {
            return Err((
                "window_s".into(),
                self.window_s,
                "must hold at least one evaluation period",
            ));
        }
        let b = &self.bounds;
        for (k, v) in [
            ("bounds.pf_force_n", b.pf_force_n),
            ("bounds.tibial_moment_nm", b.tibial_moment_nm),
            ("bounds.angle_deg", b.angle_deg),
            ("bounds.translation_mm", b.translation_mm),
        ] {
            pos(&format!("{k}.rmse"), v.rmse)?;
            pos(&format!("{k}.abs"), v.abs)?;
        }
        if let Some(k) = &self.knee
            && let Err(sim_backend::knee::full::ParamError::OutOfRange { name, value, why }) = k.validate()
        {
            return Err((format!("knee.{name}"), value, why));
        }
        Ok(())
    }
}

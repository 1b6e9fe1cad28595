//! What the shadow shows while it runs: a snapshot the shadow thread
//! publishes after each evaluation (behind a mutex that only the shadow
//! thread and API readers take: the loop never touches it), as the
//! `"shadow"` object of `GET /api/v1/status` and as `/metrics` lines.

use super::config::Reaction;
use super::divergence::{CHANNELS, ChannelFigures, N};
use serde_json::{Value, json};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// The first warning of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstWarning {
    /// Index into [`CHANNELS`].
    pub channel: usize,
    /// Rig time (µs).
    pub t_us: u64,
    /// The VIVO cycle then (whole part of its phase).
    pub cycle: Option<u32>,
}

/// The shadow's state as of its last evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowSnapshot {
    /// `starting`, `running`, `finished`.
    pub state: &'static str,
    /// Rig time of the last tick the model took (µs).
    pub rig_time_us: u64,
    /// Ticks the model took.
    pub inputs: u64,
    /// Ticks skipped to catch up (paced clock), and the episodes.
    pub skipped: u64,
    /// Times the shadow fell behind by more than `shadow.max_backlog`.
    pub behind: u64,
    /// Divergence evaluations.
    pub evaluations: u64,
    /// Warnings raised, all channels.
    pub warnings: u64,
    /// The first warning, if any.
    pub first_warning: Option<FirstWarning>,
    /// Whether the model lost its equilibrium at its last step.
    pub model_lost: bool,
    /// Mean and largest model cost per tick (µs of the shadow thread).
    pub step_cost_us: (f64, f64),
    /// Every channel's figures.
    pub channels: [ChannelFigures; N],
    /// Bounds per channel (rmse, abs).
    pub bounds: [(f64, f64); N],
    /// The configured reaction.
    pub reaction: Reaction,
}

impl Default for ShadowSnapshot {
    fn default() -> Self {
        ShadowSnapshot {
            state: "starting",
            rig_time_us: 0,
            inputs: 0,
            skipped: 0,
            behind: 0,
            evaluations: 0,
            warnings: 0,
            first_warning: None,
            model_lost: false,
            step_cost_us: (0.0, 0.0),
            channels: [ChannelFigures::default(); N],
            bounds: [(0.0, 0.0); N],
            reaction: Reaction::Warn,
        }
    }
}

/// Shared between the shadow thread (writer) and the API (readers).
#[derive(Debug, Default)]
pub struct ShadowMonitor {
    snapshot: Mutex<ShadowSnapshot>,
    /// Ticks the loop dropped on a full queue (paced clock), counted by the
    /// loop's feed.
    pub loop_dropped: AtomicU64,
    /// While set, the shadow drains its queue without stepping the model
    /// (`kneerig bench shadow`'s windows without the shadow's load).
    pub paused: std::sync::atomic::AtomicBool,
}

impl ShadowMonitor {
    /// Publish a snapshot.
    pub fn publish(&self, s: &ShadowSnapshot) {
        if let Ok(mut g) = self.snapshot.lock() {
            *g = *s;
        }
    }

    /// The latest snapshot.
    pub fn snapshot(&self) -> ShadowSnapshot {
        self.snapshot.lock().map(|g| *g).unwrap_or_default()
    }

    /// The `"shadow"` object of the status.
    pub fn json(&self) -> Value {
        let s = self.snapshot();
        let channels: serde_json::Map<String, Value> = CHANNELS
            .iter()
            .zip(s.channels.iter().zip(s.bounds))
            .map(|((name, _), (f, (rmse_b, abs_b)))| {
                (
                    name.to_string(),
                    json!({
                        "measured": finite(f.measured),
                        "predicted": finite(f.predicted),
                        "diff": finite(f.diff),
                        "rmse": finite(f.rmse),
                        "bound_rmse": rmse_b,
                        "bound_abs": abs_b,
                        "warning": f.warning,
                        "warnings": f.warnings,
                    }),
                )
            })
            .collect();
        let diverging: Vec<&str> = CHANNELS
            .iter()
            .zip(&s.channels)
            .filter(|(_, f)| f.warning)
            .map(|((n, _), _)| *n)
            .collect();
        json!({
            "state": s.state,
            "rig_time_s": s.rig_time_us as f64 * 1e-6,
            "inputs": s.inputs,
            "loop_dropped": self.loop_dropped.load(Ordering::Relaxed),
            "skipped": s.skipped,
            "behind": s.behind,
            "evaluations": s.evaluations,
            "warnings": s.warnings,
            "diverging": diverging,
            "first_warning": s.first_warning.map(|w| json!({
                "channel": CHANNELS[w.channel].0,
                "rig_time_s": w.t_us as f64 * 1e-6,
                "cycle": w.cycle,
            })),
            "model_lost": s.model_lost,
            "step_cost_us": {"mean": s.step_cost_us.0, "max": s.step_cost_us.1},
            "reaction": s.reaction.name(),
            "channels": channels,
        })
    }

    /// Prometheus text lines of the shadow.
    pub fn metrics(&self) -> String {
        let s = self.snapshot();
        let mut out = String::new();
        let mut one = |name: &str, kind: &str, help: &str, value: f64| {
            out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n"));
        };
        one(
            "kneerig_shadow_inputs_total",
            "counter",
            "Ticks the shadow model took.",
            s.inputs as f64,
        );
        one(
            "kneerig_shadow_loop_dropped_total",
            "counter",
            "Ticks the loop dropped on a full shadow queue.",
            self.loop_dropped.load(Ordering::Relaxed) as f64,
        );
        one(
            "kneerig_shadow_skipped_total",
            "counter",
            "Ticks the shadow skipped to catch up.",
            s.skipped as f64,
        );
        one(
            "kneerig_shadow_warnings_total",
            "counter",
            "Divergence warnings, all channels.",
            s.warnings as f64,
        );
        one(
            "kneerig_shadow_step_cost_max_seconds",
            "gauge",
            "Largest model cost of one tick.",
            s.step_cost_us.1 * 1e-6,
        );
        for (name, help, pick) in [
            (
                "kneerig_shadow_rmse",
                "Running RMSE of measured against predicted, per channel (its unit).",
                (|f: &ChannelFigures| f.rmse) as fn(&ChannelFigures) -> f64,
            ),
            (
                "kneerig_shadow_diff",
                "Measured minus predicted, per channel (its unit).",
                |f: &ChannelFigures| f.diff,
            ),
            (
                "kneerig_shadow_diverging",
                "1 while the channel is out of its bounds.",
                |f: &ChannelFigures| f.warning as u8 as f64,
            ),
        ] {
            out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} gauge\n"));
            for ((ch, _), f) in CHANNELS.iter().zip(&s.channels) {
                let v = pick(f);
                if v.is_finite() {
                    out.push_str(&format!("{name}{{channel=\"{ch}\"}} {v}\n"));
                }
            }
        }
        out
    }
}

fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

//! The supervisor's vocabulary: its states, the transition records of the
//! `/supervisor` channel, the fault log, the status snapshot, and what the
//! loop and the supervisor tell each other each tick. All `Copy`, no heap.

use super::cause::{FaultCause, Reaction};
use crate::control::sequencer::RunState;
use serde::Serialize;

/// Faults kept in the log of a run.
pub const FAULT_LOG: usize = 16;

/// `safe_by` of a fault whose safe state the drive's statusword confirmed.
pub const SAFE_BY_STATUSWORD: &str = "the drive's statusword showed it disabled";
/// `safe_by` after a lost drive link, once the link is back.
pub const SAFE_BY_LINK_RETURN: &str =
    "the drive's guarding deadline passed with its link lost; the link's return showed the drive disabled";
/// `safe_by` after a lost drive link that did not come back in the run.
pub const SAFE_BY_UNCONFIRMED_LINK: &str =
    "not confirmed: the drive's link was lost; its own guarding (heartbeat consumer) disables it";
/// `safe_by` of a ramp-down.
pub const SAFE_BY_HOLD: &str = "the force reached the hold";

/// The supervisor's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SupervisorState {
    /// Drive disabled, nothing latched.
    #[default]
    Idle,
    /// Drive enabled, waiting for the VIVO (preload).
    Armed,
    /// Drive enabled, the run going on.
    Running,
    /// A fault: the force ramps down to the safe hold.
    Holding,
    /// A fault: drive disabled; latched until reset.
    Faulted,
    /// The e-stop: drive disabled; latched until reset.
    Estopped,
}

impl SupervisorState {
    /// Name in status and records.
    pub fn name(self) -> &'static str {
        self.name_const()
    }

    /// [`SupervisorState::name`] in const context.
    pub const fn name_const(self) -> &'static str {
        match self {
            SupervisorState::Idle => "idle",
            SupervisorState::Armed => "armed",
            SupervisorState::Running => "running",
            SupervisorState::Holding => "holding",
            SupervisorState::Faulted => "faulted",
            SupervisorState::Estopped => "estopped",
        }
    }

    /// Whether a fault is latched.
    pub fn latched(self) -> bool {
        matches!(
            self,
            SupervisorState::Holding | SupervisorState::Faulted | SupervisorState::Estopped
        )
    }
}

/// One state transition, as recorded on `/supervisor`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SupervisorRecord {
    /// Rig time (µs).
    pub t_us: u64,
    /// State before.
    pub from: SupervisorState,
    /// State after.
    pub to: SupervisorState,
    /// Why: a fault cause's name or `run_started`, `vivo_started`,
    /// `run_ended`, `stopped`, `hold_complete`, `reset`, `reset_refused`.
    pub cause: &'static str,
    /// The reaction taken.
    pub reaction: Reaction,
    /// The value that tripped it (N, mm, mm/s, deg or ms over; 0 if none).
    pub value: f64,
}

/// One fault of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultLogEntry {
    /// The cause.
    pub cause: FaultCause,
    /// When it was detected (µs).
    pub detected_at_us: u64,
    /// The reaction.
    pub reaction: Reaction,
    /// When the rig was safe: force at the hold (ramp) or drive confirmed
    /// disabled (disable); `None` if never confirmed.
    pub safe_at_us: Option<u64>,
    /// How the safe state was confirmed (or why it could not be).
    pub safe_by: Option<&'static str>,
    /// The value that tripped it.
    pub value: f64,
}

/// What the loop must do this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Carry on.
    None,
    /// Ramp the force down to the safe hold.
    RampDown,
    /// Disable the drive now.
    Disable,
}

/// What the loop tells the supervisor each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickInput {
    /// The run's state before this tick's sequencer step.
    pub run_state: RunState,
    /// The last setpoint (N).
    pub setpoint_n: f64,
    /// Whether the VIVO has finished its program.
    pub vivo_finished: bool,
}

/// The supervisor as status shows it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SupervisorStatus {
    /// State.
    pub state: SupervisorState,
    /// The latched cause.
    pub cause: Option<FaultCause>,
    /// Its reaction.
    pub reaction: Reaction,
    /// Causes present now (bit set of [`FaultCause::bit`]).
    pub active: u32,
    /// When the latched fault was detected (µs).
    pub detected_at_us: Option<u64>,
    /// When the rig was safe again (µs).
    pub safe_at_us: Option<u64>,
    /// Faults so far.
    pub faults: u32,
    /// Resets accepted.
    pub resets: u32,
    /// Resets refused.
    pub resets_refused: u32,
    /// The cause that refused the last refused reset.
    pub last_refusal: Option<FaultCause>,
}

/// Facts of the run the supervisor needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorSetup {
    /// The VIVO profile's flexion range (deg).
    pub flexion_range_deg: (f64, f64),
    /// A step later than this after the last one is overdue (µs).
    pub step_deadline_us: u64,
}

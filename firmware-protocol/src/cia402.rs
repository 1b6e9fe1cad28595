//! The CiA 402 drive state machine as pure logic: controlword commands,
//! statusword → state decoding with the standard's masks, and the next
//! controlword on the way to "operation enabled" (`SPEC.md` §5). No I/O.
//!
//! ```
//! use firmware_protocol::cia402::{next_controlword, BringUp, State};
//!
//! // One step of the daemon's bring-up loop: statusword 0x0250 is
//! // "switch on disabled", so the next controlword is shutdown (0x0006).
//! let state = State::from_statusword(0x0250).unwrap();
//! assert_eq!(state, State::SwitchOnDisabled);
//! assert_eq!(next_controlword(state, 0x0000), BringUp::Send(0x0006));
//! assert_eq!(next_controlword(State::OperationEnabled, 0x000F), BringUp::Done);
//! ```

use crate::messages::DriveMode;

/// Controlword (0x6040) commands of the device control state machine
/// (bits 0..3 and 7; bits 4..6, 8 are mode-specific and left 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Command {
    /// Shutdown, 0x0006 (transitions 2, 6, 8).
    Shutdown,
    /// Switch on, 0x0007 (transition 3).
    SwitchOn,
    /// Disable operation, 0x0007 (transition 5).
    DisableOperation,
    /// Enable operation, 0x000F (transitions 4, 16; "switch on + enable").
    EnableOperation,
    /// Disable voltage, 0x0000 (transitions 7, 9, 10, 12).
    DisableVoltage,
    /// Quick stop, 0x0002 (transitions 7, 10, 11).
    QuickStop,
    /// Fault reset, 0x0080: acts on the rising edge of bit 7 (transition 15).
    FaultReset,
}

/// Controlword bits.
pub mod controlword {
    /// Switch on.
    pub const SWITCH_ON: u16 = 1 << 0;
    /// Enable voltage.
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    /// Quick stop (active low).
    pub const QUICK_STOP: u16 = 1 << 2;
    /// Enable operation.
    pub const ENABLE_OPERATION: u16 = 1 << 3;
    /// Fault reset (rising edge).
    pub const FAULT_RESET: u16 = 1 << 7;
    /// Halt.
    pub const HALT: u16 = 1 << 8;
}

impl Command {
    /// The controlword value.
    pub const fn controlword(self) -> u16 {
        match self {
            Command::Shutdown => 0x0006,
            Command::SwitchOn | Command::DisableOperation => 0x0007,
            Command::EnableOperation => 0x000F,
            Command::DisableVoltage => 0x0000,
            Command::QuickStop => 0x0002,
            Command::FaultReset => 0x0080,
        }
    }
}

/// States of the CiA 402 device control state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum State {
    /// Not ready to switch on: `xxxx xxxx x0xx 0000` (mask 0x004F → 0x0000).
    NotReadyToSwitchOn,
    /// Switch on disabled: `x1xx 0000` (0x004F → 0x0040).
    SwitchOnDisabled,
    /// Ready to switch on: `x01x 0001` (0x006F → 0x0021).
    ReadyToSwitchOn,
    /// Switched on: `x01x 0011` (0x006F → 0x0023).
    SwitchedOn,
    /// Operation enabled: `x01x 0111` (0x006F → 0x0027).
    OperationEnabled,
    /// Quick stop active: `x00x 0111` (0x006F → 0x0007).
    QuickStopActive,
    /// Fault reaction active: `x0xx 1111` (0x004F → 0x000F).
    FaultReactionActive,
    /// Fault: `x0xx 1000` (0x004F → 0x0008).
    Fault,
}

impl State {
    /// Decodes the statusword (0x6041); `None` for a bit pattern the
    /// standard does not define.
    pub const fn from_statusword(sw: u16) -> Option<State> {
        match sw & 0x004F {
            0x0000 => return Some(State::NotReadyToSwitchOn),
            0x0040 => return Some(State::SwitchOnDisabled),
            0x000F => return Some(State::FaultReactionActive),
            0x0008 => return Some(State::Fault),
            _ => {}
        }
        match sw & 0x006F {
            0x0021 => Some(State::ReadyToSwitchOn),
            0x0023 => Some(State::SwitchedOn),
            0x0027 => Some(State::OperationEnabled),
            0x0007 => Some(State::QuickStopActive),
            _ => None,
        }
    }

    /// The canonical statusword bits 0..6 of this state (the pattern with
    /// every `x` 0 except "voltage enabled" (bit 4) in the powered states).
    pub const fn statusword(self) -> u16 {
        match self {
            State::NotReadyToSwitchOn => 0x0000,
            State::SwitchOnDisabled => 0x0040,
            State::ReadyToSwitchOn => 0x0021,
            State::SwitchedOn => 0x0033,
            State::OperationEnabled => 0x0037,
            State::QuickStopActive => 0x0017,
            State::FaultReactionActive => 0x001F,
            State::Fault => 0x0008,
        }
    }

    /// Whether the drive is in one of the fault states.
    pub const fn is_fault(self) -> bool {
        matches!(self, State::Fault | State::FaultReactionActive)
    }

    /// The standard's name.
    pub const fn name(self) -> &'static str {
        match self {
            State::NotReadyToSwitchOn => "not ready to switch on",
            State::SwitchOnDisabled => "switch on disabled",
            State::ReadyToSwitchOn => "ready to switch on",
            State::SwitchedOn => "switched on",
            State::OperationEnabled => "operation enabled",
            State::QuickStopActive => "quick stop active",
            State::FaultReactionActive => "fault reaction active",
            State::Fault => "fault",
        }
    }
}

impl core::fmt::Display for State {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// One step of bring-up towards "operation enabled".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum BringUp {
    /// Write this controlword and wait for the statusword to change.
    Send(u16),
    /// The drive is changing state by itself (not ready to switch on, fault
    /// reaction active): keep the last controlword and wait.
    Wait,
    /// Operation enabled: keep sending enable operation (0x000F).
    Done,
}

/// The next controlword on the way from `state` to "operation enabled",
/// given the controlword last written (`last_controlword`, to make the
/// fault reset a rising edge of bit 7). Bring-up is a loop: read the
/// statusword, decode it with [`State::from_statusword`], call this, write
/// the controlword, until [`BringUp::Done`].
///
/// Path: fault → (0x0080, after a 0x0000 if bit 7 was already set) →
/// switch on disabled → 0x0006 → ready to switch on → 0x0007 → switched on →
/// 0x000F → operation enabled. From quick stop active it disables voltage
/// (0x0000) and takes the same path.
pub const fn next_controlword(state: State, last_controlword: u16) -> BringUp {
    match state {
        State::NotReadyToSwitchOn | State::FaultReactionActive => BringUp::Wait,
        State::Fault => {
            if last_controlword & controlword::FAULT_RESET != 0 {
                BringUp::Send(Command::DisableVoltage.controlword())
            } else {
                BringUp::Send(Command::FaultReset.controlword())
            }
        }
        State::SwitchOnDisabled => BringUp::Send(Command::Shutdown.controlword()),
        State::ReadyToSwitchOn => BringUp::Send(Command::SwitchOn.controlword()),
        State::SwitchedOn => BringUp::Send(Command::EnableOperation.controlword()),
        State::QuickStopActive => BringUp::Send(Command::DisableVoltage.controlword()),
        State::OperationEnabled => BringUp::Done,
    }
}

/// The transitions of the device control state machine (CiA 402-2,
/// figure "state machine", and `SPEC.md` §5): number, from, to, and what
/// triggers it. `None` as the source of 0 is the power-on; 13 leaves any
/// state. Automatic transitions (0, 1, 12 after a stop, 13, 14) are the
/// drive's own.
pub const TRANSITIONS: [(u8, Option<State>, State, &str); 17] = [
    (0, None, State::NotReadyToSwitchOn, "power on / reset (automatic)"),
    (
        1,
        Some(State::NotReadyToSwitchOn),
        State::SwitchOnDisabled,
        "self-test done (automatic)",
    ),
    (
        2,
        Some(State::SwitchOnDisabled),
        State::ReadyToSwitchOn,
        "shutdown 0x0006",
    ),
    (
        3,
        Some(State::ReadyToSwitchOn),
        State::SwitchedOn,
        "switch on 0x0007 (3+4: 0x000F)",
    ),
    (
        4,
        Some(State::SwitchedOn),
        State::OperationEnabled,
        "enable operation 0x000F",
    ),
    (
        5,
        Some(State::OperationEnabled),
        State::SwitchedOn,
        "disable operation 0x0007 (0x605C)",
    ),
    (6, Some(State::SwitchedOn), State::ReadyToSwitchOn, "shutdown 0x0006"),
    (
        7,
        Some(State::ReadyToSwitchOn),
        State::SwitchOnDisabled,
        "disable voltage 0x0000 or quick stop 0x0002",
    ),
    (
        8,
        Some(State::OperationEnabled),
        State::ReadyToSwitchOn,
        "shutdown 0x0006 (0x605B)",
    ),
    (
        9,
        Some(State::OperationEnabled),
        State::SwitchOnDisabled,
        "disable voltage 0x0000",
    ),
    (
        10,
        Some(State::SwitchedOn),
        State::SwitchOnDisabled,
        "disable voltage 0x0000 or quick stop 0x0002",
    ),
    (
        11,
        Some(State::OperationEnabled),
        State::QuickStopActive,
        "quick stop 0x0002 (0x605A)",
    ),
    (
        12,
        Some(State::QuickStopActive),
        State::SwitchOnDisabled,
        "disable voltage 0x0000, or stop done with 0x605A 1..3",
    ),
    (
        13,
        None,
        State::FaultReactionActive,
        "fault (automatic, from any state)",
    ),
    (
        14,
        Some(State::FaultReactionActive),
        State::Fault,
        "fault reaction done (automatic, 0x605E)",
    ),
    (
        15,
        Some(State::Fault),
        State::SwitchOnDisabled,
        "fault reset: rising edge of bit 7",
    ),
    (
        16,
        Some(State::QuickStopActive),
        State::OperationEnabled,
        "enable operation 0x000F, with 0x605A 5..8",
    ),
];

/// The quick stop option code (0x605A) the standard gives as default:
/// 2, slow down on the quick stop ramp, then *switch on disabled*.
pub const DEFAULT_QUICK_STOP_OPTION: i16 = 2;

/// Whether a drive with quick stop option code `code` (0x605A) stays in
/// *quick stop active* once stopped (5..8; transition 16 possible) rather
/// than going on to *switch on disabled* (0..4, transition 12).
pub const fn quick_stop_holds(code: i16) -> bool {
    matches!(code, 5..=8)
}

/// The state a drive following the standard moves to when it receives
/// controlword `cw` in `state` (`None`: no transition defined, the drive
/// stays), with the default quick stop option code. See
/// [`transition_with`].
pub const fn transition(state: State, prev_cw: u16, cw: u16) -> Option<State> {
    transition_with(state, prev_cw, cw, DEFAULT_QUICK_STOP_OPTION)
}

/// The state a drive following the standard ([`TRANSITIONS`]) moves to when
/// it receives controlword `cw` in `state`, its quick stop option code
/// (0x605A) being `quick_stop_option` (it decides whether transition 16
/// exists). `None`: no transition defined, the drive stays. Automatic
/// transitions (0, 1, 12 after a stop, 13, 14) are not included; a drive
/// that ramps before a transition (0x605A/B/C option codes) reports the
/// target state once stopped. `prev_cw` makes fault reset edge-triggered.
/// 0x000F in *ready to switch on* is transitions 3 + 4 at once.
pub const fn transition_with(state: State, prev_cw: u16, cw: u16, quick_stop_option: i16) -> Option<State> {
    let fault_reset_edge = cw & 0x80 != 0 && prev_cw & 0x80 == 0;
    // Command decoding per CiA 402 Table (bits 7, 3, 2, 1, 0).
    let shutdown = cw & 0x87 == 0x06;
    let switch_on = cw & 0x8F == 0x07;
    let enable = cw & 0x8F == 0x0F;
    let disable_voltage = cw & 0x82 == 0x00;
    let quick_stop = cw & 0x86 == 0x02;
    match state {
        State::Fault => {
            if fault_reset_edge {
                Some(State::SwitchOnDisabled) // 15
            } else {
                None
            }
        }
        State::SwitchOnDisabled => {
            if shutdown {
                Some(State::ReadyToSwitchOn) // 2
            } else {
                None
            }
        }
        State::ReadyToSwitchOn => {
            if switch_on {
                Some(State::SwitchedOn) // 3
            } else if enable {
                Some(State::OperationEnabled) // 3 + 4
            } else if disable_voltage || quick_stop {
                Some(State::SwitchOnDisabled) // 7
            } else {
                None
            }
        }
        State::SwitchedOn => {
            if enable {
                Some(State::OperationEnabled) // 4
            } else if shutdown {
                Some(State::ReadyToSwitchOn) // 6
            } else if disable_voltage || quick_stop {
                Some(State::SwitchOnDisabled) // 10
            } else {
                None
            }
        }
        State::OperationEnabled => {
            if switch_on {
                Some(State::SwitchedOn) // 5
            } else if shutdown {
                Some(State::ReadyToSwitchOn) // 8
            } else if disable_voltage {
                Some(State::SwitchOnDisabled) // 9
            } else if quick_stop {
                Some(State::QuickStopActive) // 11
            } else {
                None
            }
        }
        State::QuickStopActive => {
            if disable_voltage {
                Some(State::SwitchOnDisabled) // 12
            } else if enable && quick_stop_holds(quick_stop_option) {
                Some(State::OperationEnabled) // 16
            } else {
                None
            }
        }
        State::NotReadyToSwitchOn | State::FaultReactionActive => None,
    }
}

impl DriveMode {
    /// The mode with object 0x6060 value `v`, if the daemon supports it.
    pub const fn from_code(v: i8) -> Option<DriveMode> {
        Some(match v {
            3 => DriveMode::ProfileVelocity,
            4 => DriveMode::ProfileTorque,
            9 => DriveMode::CyclicSyncVelocity,
            10 => DriveMode::CyclicSyncTorque,
            _ => return None,
        })
    }

    /// The object 0x6060 value.
    pub const fn code(self) -> i8 {
        self as i8
    }

    /// Whether the mode is one of the cyclic synchronous modes (which
    /// interpolate over 0x60C2).
    pub const fn is_cyclic(self) -> bool {
        matches!(self, DriveMode::CyclicSyncVelocity | DriveMode::CyclicSyncTorque)
    }

    /// Whether the mode takes a velocity target (0x60FF) rather than a
    /// torque target (0x6071).
    pub const fn is_velocity(self) -> bool {
        matches!(self, DriveMode::ProfileVelocity | DriveMode::CyclicSyncVelocity)
    }
}

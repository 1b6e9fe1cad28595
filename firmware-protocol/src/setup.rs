//! The drive's bring-up writes beyond the PDO mapping (`SPEC.md` §4.9): the
//! cycle objects (0x1006 communication cycle period, 0x60C2 interpolation
//! time period) from the loop period, and the stop reactions (option codes
//! 0x605A/B/C/E and the ramps 0x6084/0x6085). Pure: each list is the SDO
//! writes in order, which the master sends and then reads back.
//!
//! ```
//! use firmware_protocol::setup::{cycle_config, CycleError};
//! use firmware_protocol::DriveMode;
//!
//! // 1 ms in cyclic synchronous velocity: 0x1006 = 1000 µs, 0x60C2 = 1 × 10⁻³ s.
//! let w = cycle_config(1000, DriveMode::CyclicSyncVelocity).unwrap();
//! assert_eq!(w.len(), 3);
//! // 1.5 ms cannot be a whole number of milliseconds.
//! assert_eq!(
//!     cycle_config(1500, DriveMode::CyclicSyncVelocity),
//!     Err(CycleError::NotWholeMilliseconds { period_us: 1500 })
//! );
//! ```

use crate::messages::DriveMode;
use crate::od;
use crate::sdo::{SdoData, SdoRequest};

/// Sub-index of 0x60C2: interpolation time period value (UNSIGNED8).
pub const INTERPOLATION_PERIOD_VALUE: u8 = 1;
/// Sub-index of 0x60C2: interpolation time index (INTEGER8, period =
/// value × 10^index s).
pub const INTERPOLATION_PERIOD_INDEX: u8 = 2;
/// The time index written: milliseconds (10⁻³ s), the only one some drives
/// (Kollmorgen AKD) accept for the cyclic synchronous modes.
pub const INTERPOLATION_INDEX_MS: i8 = -3;

/// A loop period the drive cannot follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CycleError {
    /// A cyclic synchronous mode needs 0x60C2 in whole milliseconds.
    NotWholeMilliseconds {
        /// The loop period (µs).
        period_us: u32,
    },
    /// More milliseconds than 0x60C2:01 (UNSIGNED8) holds.
    TooLong {
        /// The loop period (µs).
        period_us: u32,
    },
    /// Zero.
    Zero,
}

impl core::error::Error for CycleError {}

impl core::fmt::Display for CycleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CycleError::NotWholeMilliseconds { period_us } => write!(
                f,
                "interpolation time period 0x60C2 = {period_us} µs is not a whole number of milliseconds \
                 (0x60C2:02 = -3, as the cyclic synchronous modes need)"
            ),
            CycleError::TooLong { period_us } => write!(
                f,
                "interpolation time period 0x60C2:01 = {} ms exceeds 255 (UNSIGNED8)",
                period_us / 1000
            ),
            CycleError::Zero => f.write_str("communication cycle period 0x1006 = 0 µs"),
        }
    }
}

/// The most cycle writes [`cycle_config`] gives.
pub const CYCLE_CONFIG_MAX: usize = 3;

/// The cycle writes for loop period `period_us` in `mode`, in order:
/// 0x1006:00 = period (µs, UNSIGNED32); in the cyclic synchronous modes
/// also 0x60C2:01 = period in ms (UNSIGNED8) and 0x60C2:02 = −3. Profile
/// modes interpolate nothing, so they get 0x1006 only (any period).
pub fn cycle_config(period_us: u32, mode: DriveMode) -> Result<heapless_list::List<CYCLE_CONFIG_MAX>, CycleError> {
    if period_us == 0 {
        return Err(CycleError::Zero);
    }
    let mut out = heapless_list::List::new();
    out.push(SdoRequest::write(
        od::COMMUNICATION_CYCLE_PERIOD,
        0,
        SdoData::u32(period_us),
    ));
    if mode.is_cyclic() {
        if !period_us.is_multiple_of(1000) {
            return Err(CycleError::NotWholeMilliseconds { period_us });
        }
        let ms = period_us / 1000;
        if ms > u8::MAX as u32 {
            return Err(CycleError::TooLong { period_us });
        }
        out.push(SdoRequest::write(
            od::INTERPOLATION_TIME_PERIOD,
            INTERPOLATION_PERIOD_VALUE,
            SdoData::u8(ms as u8),
        ));
        out.push(SdoRequest::write(
            od::INTERPOLATION_TIME_PERIOD,
            INTERPOLATION_PERIOD_INDEX,
            SdoData::i8(INTERPOLATION_INDEX_MS),
        ));
    }
    Ok(out)
}

/// The drive's own stop reactions (CiA 402 option codes, INTEGER16) and
/// ramps (UNSIGNED32, velocity units per second), as written at bring-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StopCodes {
    /// 0x605A quick stop option code.
    pub quick_stop: i16,
    /// 0x605B shutdown option code (0 or 1).
    pub shutdown: i16,
    /// 0x605C disable operation option code (0 or 1).
    pub disable_operation: i16,
    /// 0x605E fault reaction option code (0, 1 or 2).
    pub fault_reaction: i16,
    /// 0x6084 profile deceleration: the slow-down ramp (velocity units/s).
    pub profile_deceleration: u32,
    /// 0x6085 quick stop deceleration (velocity units/s).
    pub quick_stop_deceleration: u32,
}

impl StopCodes {
    /// Whether every code is one the daemon uses (`SPEC.md` §4.9): 0x605A
    /// 0..3, 5..7; 0x605B and 0x605C 0, 1; 0x605E 0..2; both ramps
    /// non-zero. CiA 402 also defines the voltage limit (0x605A 4, 8;
    /// 0x605E 4), 0x605E 3 (current limit) and negative
    /// manufacturer-specific codes: refused here too. `Err((index,
    /// value))` names the first that is not.
    pub fn check(&self) -> Result<(), (u16, i32)> {
        if !matches!(self.quick_stop, 0..=3 | 5..=7) {
            return Err((od::QUICK_STOP_OPTION_CODE, self.quick_stop as i32));
        }
        if !matches!(self.shutdown, 0 | 1) {
            return Err((od::SHUTDOWN_OPTION_CODE, self.shutdown as i32));
        }
        if !matches!(self.disable_operation, 0 | 1) {
            return Err((od::DISABLE_OPERATION_OPTION_CODE, self.disable_operation as i32));
        }
        if !matches!(self.fault_reaction, 0..=2) {
            return Err((od::FAULT_REACTION_OPTION_CODE, self.fault_reaction as i32));
        }
        if self.profile_deceleration == 0 {
            return Err((od::PROFILE_DECELERATION, 0));
        }
        if self.quick_stop_deceleration == 0 {
            return Err((od::QUICK_STOP_DECELERATION, 0));
        }
        Ok(())
    }

    /// The writes, in order: 0x605A, 0x605B, 0x605C, 0x605E, 0x6084, 0x6085 (sub 0).
    pub fn writes(&self) -> [SdoRequest; 6] {
        [
            SdoRequest::write(od::QUICK_STOP_OPTION_CODE, 0, SdoData::i16(self.quick_stop)),
            SdoRequest::write(od::SHUTDOWN_OPTION_CODE, 0, SdoData::i16(self.shutdown)),
            SdoRequest::write(
                od::DISABLE_OPERATION_OPTION_CODE,
                0,
                SdoData::i16(self.disable_operation),
            ),
            SdoRequest::write(od::FAULT_REACTION_OPTION_CODE, 0, SdoData::i16(self.fault_reaction)),
            SdoRequest::write(od::PROFILE_DECELERATION, 0, SdoData::u32(self.profile_deceleration)),
            SdoRequest::write(
                od::QUICK_STOP_DECELERATION,
                0,
                SdoData::u32(self.quick_stop_deceleration),
            ),
        ]
    }
}

/// A fixed-capacity list without allocation (the crate is `no_std`).
pub mod heapless_list {
    use crate::sdo::SdoRequest;

    /// Up to `N` SDO requests, in order.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct List<const N: usize> {
        items: [SdoRequest; N],
        len: usize,
    }

    impl<const N: usize> List<N> {
        /// Empty.
        pub const fn new() -> Self {
            List {
                items: [SdoRequest::read(0, 0); N],
                len: 0,
            }
        }

        /// Append (ignored when full: callers size `N` for their worst case).
        pub fn push(&mut self, r: SdoRequest) {
            if let Some(slot) = self.items.get_mut(self.len) {
                *slot = r;
                self.len += 1;
            }
        }

        /// The requests.
        pub fn as_slice(&self) -> &[SdoRequest] {
            &self.items[..self.len]
        }

        /// How many.
        pub const fn len(&self) -> usize {
            self.len
        }

        /// None.
        pub const fn is_empty(&self) -> bool {
            self.len == 0
        }
    }

    impl<const N: usize> Default for List<N> {
        fn default() -> Self {
            Self::new()
        }
    }
}

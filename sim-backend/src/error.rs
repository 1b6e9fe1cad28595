//! The error every part's parameter check returns: a value outside its
//! range, named by its `[sim]` config key. Its own module so that each part
//! (drive, chain, faults, knees, VIVO) and [`crate::params`], which gathers
//! their parameters, all depend on it and not on each other.

/// A parameter outside its valid range, named by its config key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The value of `key` is not acceptable.
    #[error("sim parameter `{key}` = {value}: {reason}")]
    OutOfRange {
        /// Config key, e.g. `sim.drive.screw_lead_mm`.
        key: &'static str,
        /// The offending value.
        value: f64,
        /// What a valid value looks like.
        reason: &'static str,
    },
    /// The knee model could not be built from its parameters.
    #[error("sim knee model: {0}")]
    Model(String),
}

impl ParamError {
    /// `Ok` when `ok`, else the error for `key` = `value`.
    pub fn require(key: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), ParamError> {
        if ok {
            Ok(())
        } else {
            Err(ParamError::OutOfRange { key, value, reason })
        }
    }
}

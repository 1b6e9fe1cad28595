//! The sweep's errors: each names the bad value and where it came from.

use std::path::PathBuf;

/// A sweep failure.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The problem file cannot be read or parsed.
    #[error("{path}: {reason}")]
    Problem {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        reason: String,
    },
    /// A design file (`--design`) cannot be used.
    #[error("design {path}: {reason}")]
    Design {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the row and column.
        reason: String,
    },
    /// A sweep folder cannot be used.
    #[error("sweep folder {path}: {reason}")]
    Store {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A command-line option is out of range.
    #[error("{option} {value}: {reason}")]
    Option {
        /// The option.
        option: &'static str,
        /// Its value.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// Reading or writing a file.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The study's rig could not be set up.
    #[error(transparent)]
    Study(#[from] crate::study::StudyError),
}

/// An `Io` error maker for `map_err`.
pub fn io(what: &'static str, path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SweepError {
    let path = path.to_path_buf();
    move |source| SweepError::Io { what, path, source }
}

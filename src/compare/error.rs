//! Errors of the comparison, each naming the file and what is missing or
//! wrong in it.

use std::path::PathBuf;

/// A comparison that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A recording could not be read.
    #[error("recording {path}: {reason}")]
    Recording {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A tidy CSV row is malformed.
    #[error("{path}, line {line}: {reason}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// Line number (1 = header).
        line: u64,
        /// Why.
        reason: String,
    },
    /// An input lacks what the comparison needs.
    #[error("{path}: {what}")]
    Missing {
        /// The file.
        path: PathBuf,
        /// What is missing (a channel, a condition, cycles).
        what: String,
    },
    /// The two sides cannot be matched.
    #[error("cannot match experiment and model: {0}")]
    Unmatched(String),
    /// The two sides share no flexion range.
    #[error("{protocol} {condition}: no overlap in flexion between {experiment} and {model}")]
    NoOverlap {
        /// Protocol.
        protocol: &'static str,
        /// Condition.
        condition: String,
        /// The experiment's file(s).
        experiment: String,
        /// The model's file(s).
        model: String,
    },
    /// A command-line input is malformed.
    #[error("input `{input}`: {reason}")]
    Input {
        /// The argument.
        input: String,
        /// Why.
        reason: String,
    },
}

impl CompareError {
    /// An I/O error on `path`.
    pub fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        CompareError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

//! Errors of the study commands, each naming the bad value and where it
//! came from.

use crate::config::ConfigError;
use crate::run::DaemonError;
use std::path::PathBuf;

/// A study command that cannot run or whose recording cannot be analysed.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The config could not be read or is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A run could not be prepared or run.
    #[error(transparent)]
    Daemon(#[from] DaemonError),
    /// The config does not describe the study's rig.
    #[error("{file}: key `{key}` = {value}: {reason}")]
    Rig {
        /// The config file.
        file: PathBuf,
        /// Dotted key.
        key: &'static str,
        /// The value found.
        value: String,
        /// What the study needs.
        reason: &'static str,
    },
    /// A command-line option is out of range.
    #[error("option `{option}` = {value}: {reason}")]
    Option {
        /// The option.
        option: &'static str,
        /// The value given.
        value: String,
        /// What a valid value looks like.
        reason: &'static str,
    },
    /// A recording could not be read back.
    #[error("reading recording {path}: {reason}")]
    Recording {
        /// The run's MCAP file.
        path: PathBuf,
        /// The file system's or the MCAP reader's message, or the topic
        /// whose message did not decode.
        reason: String,
    },
    /// A recording holds none of the samples an analysis needs.
    #[error("recording {path}: {what}")]
    NoData {
        /// The run's MCAP file.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
    /// A results table could not be written.
    #[error("writing {path}: {source}")]
    Csv {
        /// Beside the recording: `*.dkb.csv` or `*.isolated.csv`.
        path: PathBuf,
        /// From the CSV writer.
        source: csv::Error,
    },
}

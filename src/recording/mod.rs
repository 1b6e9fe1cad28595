//! The run's recording: the record types and their MCAP channels, the
//! recorder thread that writes them, the channels derived from the tracker
//! and the model while recording, and `inspect`/`export`/`recover` for
//! files already written.

pub mod derived;
pub mod mcaptools;
pub mod record;
pub mod recorder;

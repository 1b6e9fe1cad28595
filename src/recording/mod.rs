//! The run's recording: the record types and their MCAP channels, the
//! recorder thread that writes them, the channels derived from the tracker
//! and the model while recording, and `inspect`/`export`/`recover` for
//! files already written, in either message encoding (protobuf for the
//! high-rate channels, or JSON). [`chunked`] is the recorder's own MCAP
//! writer (one zstd call per chunk), [`chunks`] a fast reader of finished
//! files; [`batch`] the columnar batches the high-rate channels are
//! recorded in.

pub mod batch;
pub mod chunked;
pub mod chunks;
pub mod decode;
pub mod derived;
pub mod mcaptools;
pub mod pb;
pub mod proto;
pub mod record;
pub mod recorder;
pub mod samples;

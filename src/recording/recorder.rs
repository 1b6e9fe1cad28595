//! The recorder: a thread that drains the loop's records from a wait-free
//! bounded queue and writes them to an MCAP file (zstd chunks; protobuf
//! messages for the high-rate channels, most in batches of samples
//! ([`super::batch`]) and JSON with JSON Schemas for the
//! rest, or JSON throughout: [`RecorderOptions::encoding`]), with the run's metadata and the config and profile
//! as attachments, so a recording alone says how it was made.
//!
//! The loop never waits for the recorder on the paced clock: a full queue
//! drops the record and counts it. On the lockstep clock rig time is the
//! loop's to set, so the loop waits for room instead and nothing is lost.
//! The file is finished when the loop's end of the queue goes away,
//! whichever way the loop ended.

use crate::kinematics::CondyleParams;
use crate::recording::batch;
use crate::recording::chunked::ChunkedWriter;
use crate::recording::derived::{Derived, Deriver};
use crate::recording::proto::{self, Encoding};
use crate::recording::record::{CHANNELS, Record, json_schema};
use mcap::{Compression, WriteOptions};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A recorder failure.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be created.
    #[error("cannot create recording {path}: {source}")]
    Create {
        /// `<data dir>/<run id>.mcap`.
        path: PathBuf,
        /// From creating the folder or the file.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("writing recording {path}: {source}")]
    Mcap {
        /// The recording being written.
        path: PathBuf,
        /// From the MCAP writer (I/O or encoding).
        source: mcap::McapError,
    },
    /// The recorder thread panicked.
    #[error("the recorder thread of {0} panicked")]
    Panicked(PathBuf),
}

/// The git revision the binary was built from (`build.rs`), for the
/// recording's metadata and the tuning file's provenance.
pub const GIT_REVISION: &str = env!("KNEERIG_GIT_REVISION");

/// What a recording says about its run.
#[derive(Debug, Clone, Default)]
pub struct RunMetadata {
    /// Key-value metadata, stored as the MCAP metadata record `kneerig.run`.
    pub fields: BTreeMap<String, String>,
    /// Attachments: name, media type, bytes.
    pub attachments: Vec<(String, String, Vec<u8>)>,
}

/// Counters shared with the status API.
#[derive(Debug, Default)]
pub struct RecorderCounters {
    /// Messages written to the file.
    pub written: AtomicU64,
    /// Failed writes; the first is logged, and [`Recorder::finish`]
    /// returns it as the recording's error.
    pub errors: AtomicU64,
}

/// The loop's end of the queue.
pub struct RecordSink {
    producer: Option<rtrb::Producer<Record>>,
    blocking: bool,
    /// Records handed to the queue.
    pub pushed: u64,
    /// Records dropped because the queue was full.
    pub dropped: u64,
}

impl std::fmt::Debug for RecordSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordSink")
            .field("pushed", &self.pushed)
            .field("dropped", &self.dropped)
            .finish()
    }
}

/// How long a blocking (lockstep) sink sleeps on a full queue before trying
/// again: the recorder drains hundreds of records meanwhile.
const FULL_QUEUE_WAIT: Duration = Duration::from_micros(200);

impl RecordSink {
    /// A sink that records nothing (benchmarks without a recording).
    pub fn disabled() -> Self {
        RecordSink {
            producer: None,
            blocking: false,
            pushed: 0,
            dropped: 0,
        }
    }

    /// A sink feeding `producer`, for a consumer of the loop's records in
    /// the same process (the sweep's unrecorded trials): it waits on a full
    /// queue if `blocking` (lockstep), else drops and counts.
    pub fn to_queue(producer: rtrb::Producer<Record>, blocking: bool) -> Self {
        RecordSink {
            producer: Some(producer),
            blocking,
            pushed: 0,
            dropped: 0,
        }
    }

    /// Queue one record; never allocates. On a full queue, waits if the sink
    /// is blocking (lockstep), else drops and counts.
    pub fn push(&mut self, record: Record) {
        let Some(p) = self.producer.as_mut() else { return };
        let mut r = record;
        loop {
            match p.push(r) {
                Ok(()) => {
                    self.pushed += 1;
                    return;
                }
                Err(rtrb::PushError::Full(back)) => {
                    if !self.blocking || p.is_abandoned() {
                        self.dropped += 1;
                        return;
                    }
                    r = back;
                    // Lockstep only: wait for the recorder to drain part of
                    // the queue, asleep rather than spinning on a core it
                    // could use.
                    std::thread::sleep(FULL_QUEUE_WAIT);
                }
            }
        }
    }
}

/// Per-channel message counts of a finished recording.
#[derive(Debug, Clone, Default)]
pub struct RecordingSummary {
    /// The finished MCAP file.
    pub path: PathBuf,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Total messages.
    pub messages: u64,
}

/// The recorder thread.
#[derive(Debug)]
pub struct Recorder {
    path: PathBuf,
    thread: JoinHandle<Result<RecordingSummary, RecorderError>>,
    /// Updated by the writer thread while the run goes; the status API
    /// reads them.
    pub counters: Arc<RecorderCounters>,
}

impl Recorder {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Wait for the recorder to drain and finish the file. The loop's
    /// [`RecordSink`] must have been dropped, or this waits for it.
    pub fn finish(self) -> Result<RecordingSummary, RecorderError> {
        self.thread
            .join()
            .map_err(|_| RecorderError::Panicked(self.path.clone()))?
    }
}

/// How a recording is written.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// Queue capacity (records).
    pub capacity: usize,
    /// zstd level of the chunks (negative: zstd's fast levels).
    pub zstd_level: i32,
    /// Whether the loop waits for room (lockstep) instead of dropping.
    pub blocking: bool,
    /// Condyle geometry for the derived lowest points.
    pub condyles: CondyleParams,
    /// Message encoding (`recording.encoding`).
    pub encoding: Encoding,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            capacity: 1 << 16,
            zstd_level: ZSTD_LEVEL,
            blocking: true,
            condyles: CondyleParams::default(),
            encoding: Encoding::default(),
        }
    }
}

/// The chunks' zstd level: fast level 6 (`--fast=6`). With batches of
/// [`batch::BATCH_SAMPLES`] a five-cycle DKB's file is 28.0 MB at −6 (27.9
/// at −5, 29.7 at −7, too close to a third of the 89.8 MB JSON one), and
/// −6 takes 2 % fewer of the recorder's instructions than −5 and 6.5 %
/// fewer than −3 (README, benchmark).
pub const ZSTD_LEVEL: i32 = -6;

/// How long the recorder sleeps on empty queues. Every wake-up is a
/// context switch, on the loop's own core when they share one (`bench dkb
/// --cpu 1`), and the loop's caches refill after it: at 500 µs the
/// wake-ups alone cost the lockstep loop about 0.2 µs per tick. A queue of
/// 65 536 records holds some 40 ms of the lockstep loop's records.
const IDLE_WAIT: Duration = Duration::from_millis(5);
/// The sleep instead when the last wake-up drained more than a quarter of
/// the smaller queue: a small `recording.queue_capacity` is not left to
/// fill (the lockstep loop would wait on it).
const BUSY_WAIT: Duration = Duration::from_micros(500);

/// Flush a chunk to disk at least this often, so a crash loses at most this
/// much of the run.
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// The MCAP header's profile of every recording.
const PROFILE: &str = "kneerig";
/// The MCAP header's library of every recording.
const LIBRARY: &str = concat!("kneerig ", env!("CARGO_PKG_VERSION"));
/// Uncompressed bytes a chunk holds before it is closed (and closed at
/// least every [`FLUSH_EVERY`] anyway).
const CHUNK_SIZE: usize = 1 << 20;

/// How the files `recover` rebuilds are written, as the recorder writes
/// its own ([`ChunkedWriter`]): zstd chunks of 1 MiB at `zstd_level`,
/// compressed on the writing thread, chunk and data-section CRCs, and **no message
/// indexes**. A message index is 16 bytes per message, uncompressed: a
/// third of a five-cycle DKB's file (27.7 of 81.6 MB). The chunk indexes
/// in the summary still say where each chunk is and what time it spans;
/// readers scan a chunk's records (the MCAP spec makes message indexes
/// optional; `mcap`'s readers, python's and Foxglove read such files).
pub fn write_options(zstd_level: i32) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        // `mcap::Writer` takes no fast level: at least level 1.
        .compression_level(zstd_level.max(1) as u32)
        // Compress in the recorder thread itself: zstd's worker threads
        // (one per physical CPU by default) cost more CPU in hand-offs and
        // locks than they save at level 1 (`kneerig bench dkb`).
        .compression_threads(0)
        .chunk_size(Some(CHUNK_SIZE as u64))
        .emit_message_indexes(false)
        .profile(PROFILE)
        .library(LIBRARY)
}

/// Create the file at `path` and start recording into it.
pub fn start(path: &Path, meta: RunMetadata, opts: RecorderOptions) -> Result<(RecordSink, Recorder), RecorderError> {
    start_with_side(path, meta, opts, 0).map(|(sink, rec, _)| (sink, rec))
}

/// [`start`], with a second queue of `side_capacity` records (0: none) that
/// the recorder thread drains too, for a producer beside the loop (the
/// shadow model's thread). The file is finished once both ends are gone.
pub fn start_with_side(
    path: &Path,
    meta: RunMetadata,
    opts: RecorderOptions,
    side_capacity: usize,
) -> Result<(RecordSink, Recorder, Option<RecordSink>), RecorderError> {
    let RecorderOptions {
        capacity,
        zstd_level,
        blocking,
        condyles,
        encoding,
    } = opts;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| RecorderError::Create {
            path: path.to_path_buf(),
            source,
        })?;
    }
    let file = File::create_new(path).map_err(|source| RecorderError::Create {
        path: path.to_path_buf(),
        source,
    })?;
    let mcap_err = |source| RecorderError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let io_err = |e: std::io::Error| mcap_err(mcap::McapError::Io(e));
    let mut w = ChunkedWriter::new(
        BufWriter::with_capacity(1 << 16, file),
        PROFILE,
        LIBRARY,
        zstd_level,
        CHUNK_SIZE,
    )
    .map_err(io_err)?;
    let mut ids = Vec::with_capacity(CHANNELS.len());
    let mut protobuf = Vec::with_capacity(CHANNELS.len());
    let plans = batch::own_plans();
    let mut batchers = Vec::with_capacity(CHANNELS.len());
    for (topic, schema) in CHANNELS {
        let pb = encoding.protobuf_for(schema);
        // The high-rate channels are written in batches of samples.
        let batched = batch::batch_of(schema).filter(|_| pb);
        batchers.push(batched.and_then(|b| plans.iter().find(|p| p.batch == b).cloned().map(batch::Batcher::new)));
        let sid = if let Some(b) = batched {
            w.add_schema(b, "protobuf", proto::DESCRIPTOR_SET)
        } else if pb {
            w.add_schema(schema, "protobuf", proto::DESCRIPTOR_SET)
        } else {
            let data = serde_json::to_vec(&json_schema(schema)).expect("schemas serialise");
            w.add_schema(schema, "jsonschema", &data)
        }
        .map_err(io_err)?;
        let message_encoding = if pb { "protobuf" } else { "json" };
        ids.push(
            w.add_channel(sid, topic, message_encoding, &BTreeMap::new())
                .map_err(io_err)?,
        );
        protobuf.push(pb);
    }
    w.write_metadata("kneerig.run", &meta.fields).map_err(io_err)?;
    for (name, media_type, data) in meta.attachments {
        w.attach(&name, &media_type, 0, 0, &data).map_err(io_err)?;
    }

    let (producer, mut consumer) = rtrb::RingBuffer::<Record>::new(capacity);
    let (side_sink, mut side) = if side_capacity > 0 {
        let (p, c) = rtrb::RingBuffer::<Record>::new(side_capacity);
        (Some(RecordSink::to_queue(p, blocking)), Some(c))
    } else {
        (None, None)
    };
    let side_cap = if side_capacity > 0 { side_capacity } else { capacity };
    let counters = Arc::new(RecorderCounters::default());
    let c = counters.clone();
    let p = path.to_path_buf();
    let thread = std::thread::Builder::new()
        .name("recorder".into())
        .spawn(move || {
            let mcap_err = |source| RecorderError::Mcap {
                path: p.clone(),
                source,
            };
            let mut buf = Vec::with_capacity(1024);
            let mut out = Out {
                seq: vec![0u32; CHANNELS.len()],
                ids,
                counters: c,
                unpublished: 0,
                first_error: None,
                order: 0,
                global_order: encoding == Encoding::Protobuf,
                samples: vec![0u64; CHANNELS.len()],
                batchers,
                batch_buf: Vec::with_capacity(4096),
            };
            let mut deriver = Deriver::with_encoding(condyles, encoding);
            let mut last_flush = Instant::now();
            // Records drained since the last sleep, against a quarter of
            // the smaller queue.
            let (mut since_sleep, busy) = (0u64, (capacity.min(side_cap) / 4) as u64);
            loop {
                let mut drained = 0u64;
                loop {
                    // The loop's queue first, then the side queue's; up to
                    // 4096 records at a time, read where they lie.
                    let q = if !consumer.is_empty() {
                        &mut consumer
                    } else if let Some(s) = side.as_mut().filter(|s| !s.is_empty()) {
                        s
                    } else {
                        break;
                    };
                    let Ok(chunk) = q.read_chunk(q.slots().min(4096)) else {
                        break;
                    };
                    let (a, b) = chunk.as_slices();
                    for r in a.iter().chain(b) {
                        let (ch, t_us) = r.channel();
                        if let Record::Event(e) = r {
                            log_event(e);
                        }
                        if let Record::Supervisor(t) = r {
                            log_transition(t);
                        }
                        if protobuf[ch] {
                            // A protobuf channel never gets JSON: a record its
                            // encoder does not know is an error, not a fallback.
                            if !out.write_record(&mut w, ch, t_us, r, &mut buf) {
                                out.fail(mcap::McapError::Io(std::io::Error::other(format!(
                                    "no protobuf encoder for a record of channel {}",
                                    CHANNELS[ch].0
                                ))));
                            }
                        } else {
                            match r.write_json(&mut buf) {
                                Ok(()) => out.write(&mut w, ch, t_us, &buf),
                                Err(e) => out.fail(mcap::McapError::Io(std::io::Error::other(e))),
                            }
                        }
                        deriver.derive(r, &mut |ch, t, payload| match payload {
                            Ok(Derived::Bytes(bytes)) => out.write(&mut w, ch, t, bytes),
                            Ok(Derived::Sample(d)) => {
                                if !out.write_record(&mut w, ch, t, d, &mut buf) {
                                    out.fail(mcap::McapError::Io(std::io::Error::other(format!(
                                        "no protobuf encoder for a derived sample of channel {}",
                                        CHANNELS[ch].0
                                    ))));
                                }
                            }
                            Err(e) => out.fail(mcap::McapError::Io(std::io::Error::other(e))),
                        });
                    }
                    drained += chunk.len() as u64;
                    chunk.commit_all();
                    out.publish();
                    if last_flush.elapsed() >= FLUSH_EVERY {
                        break;
                    }
                }
                if last_flush.elapsed() >= FLUSH_EVERY {
                    // Close the chunk and put it on disk: a crash after this
                    // loses at most the next second of the run.
                    out.close_batches(&mut w);
                    if let Err(e) = w.flush() {
                        out.fail(mcap::McapError::Io(e));
                    }
                    last_flush = Instant::now();
                }
                if drained == 0 {
                    let side_done = side.as_ref().is_none_or(|s| s.is_abandoned() && s.is_empty());
                    if consumer.is_abandoned() && consumer.is_empty() && side_done {
                        break;
                    }
                    std::thread::sleep(if since_sleep > busy { BUSY_WAIT } else { IDLE_WAIT });
                    since_sleep = 0;
                }
                since_sleep += drained;
            }
            out.close_batches(&mut w);
            out.publish();
            let first_error = out.first_error;
            w.finish().map_err(|e| mcap_err(mcap::McapError::Io(e)))?;
            if let Some(e) = first_error {
                return Err(mcap_err(e));
            }
            // Samples per channel (a batch holds several).
            let mut counts = BTreeMap::new();
            let messages = out.samples.iter().sum();
            for (i, &n) in out.samples.iter().enumerate() {
                if n > 0 {
                    counts.insert(CHANNELS[i].0.to_string(), n);
                }
            }
            Ok(RecordingSummary {
                path: p,
                counts,
                messages,
            })
        })
        .map_err(|source| RecorderError::Create {
            path: path.to_path_buf(),
            source,
        })?;
    Ok((
        RecordSink {
            producer: Some(producer),
            blocking,
            pushed: 0,
            dropped: 0,
        },
        Recorder {
            path: path.to_path_buf(),
            thread,
            counters,
        },
        side_sink,
    ))
}

/// Writes messages to known channels, counting and remembering failures.
struct Out {
    seq: Vec<u32>,
    ids: Vec<u16>,
    counters: Arc<RecorderCounters>,
    /// Messages written and not yet added to `counters` (one atomic add
    /// per batch of records drained, not one per message).
    unpublished: u64,
    first_error: Option<mcap::McapError>,
    /// Messages (samples) written so far, every channel.
    order: u64,
    /// A message's MCAP sequence is its `order` (protobuf recordings, whose
    /// batches' samples carry theirs), else its number on its channel.
    global_order: bool,
    /// Samples per channel.
    samples: Vec<u64>,
    /// The open batch of each batched channel.
    batchers: Vec<Option<batch::Batcher>>,
    batch_buf: Vec<u8>,
}

impl Out {
    /// Write record `r` of protobuf channel `ch`: straight into the
    /// columns of its open batch if the channel is batched (no message in
    /// between), else encoded into `buf` as its own message; `false`, with
    /// nothing written, if `r` has no protobuf form.
    fn write_record<W: std::io::Write>(
        &mut self,
        w: &mut ChunkedWriter<W>,
        ch: usize,
        t_us: u64,
        r: &Record,
        buf: &mut Vec<u8>,
    ) -> bool {
        let order = self.order + 1;
        let pushed = match self.batchers[ch].as_mut() {
            Some(b) => b
                .push_flat(t_us * 1000, order, |row| proto::encode_into(r, row))
                .unwrap_or_else(|| b.push_with(t_us * 1000, order, |c| proto::encode_into(r, c)))
                .map(|added| (added, b.len() >= batch::BATCH_SAMPLES)),
            None => {
                if !proto::encode_record(r, buf) {
                    return false;
                }
                self.write(w, ch, t_us, buf);
                return true;
            }
        };
        match pushed {
            Ok((false, _)) => return false,
            Ok((true, full)) => {
                self.seq[ch] = self.seq[ch].wrapping_add(1);
                self.order = order;
                self.samples[ch] += 1;
                self.unpublished += 1;
                if full {
                    self.close_batch(w, ch);
                }
            }
            Err(e) => self.fail(mcap::McapError::Io(std::io::Error::other(e))),
        }
        true
    }

    fn write<W: std::io::Write>(&mut self, w: &mut ChunkedWriter<W>, ch: usize, t_us: u64, data: &[u8]) {
        self.seq[ch] = self.seq[ch].wrapping_add(1);
        self.order += 1;
        self.samples[ch] += 1;
        let t_ns = t_us * 1000;
        if let Some(b) = self.batchers[ch].as_mut() {
            let pushed = b.push(t_ns, self.order, data);
            let full = b.len() >= batch::BATCH_SAMPLES;
            match pushed {
                Ok(()) => {
                    self.unpublished += 1;
                }
                Err(e) => self.fail(mcap::McapError::Io(std::io::Error::other(e))),
            }
            if full {
                self.close_batch(w, ch);
            }
            return;
        }
        let seq = if self.global_order {
            self.order as u32
        } else {
            self.seq[ch]
        };
        match w.write_message(self.ids[ch], seq, t_ns, t_ns, data) {
            Ok(()) => {
                self.unpublished += 1;
            }
            Err(e) => self.fail(mcap::McapError::Io(e)),
        }
    }

    /// Write channel `ch`'s open batch, if it holds a sample: its first
    /// sample's log time and order are the message's.
    fn close_batch<W: std::io::Write>(&mut self, w: &mut ChunkedWriter<W>, ch: usize) {
        let Some(b) = self.batchers[ch].as_mut() else { return };
        if let Some((t_ns, order)) = b.close(&mut self.batch_buf)
            && let Err(e) = w.write_message(self.ids[ch], order as u32, t_ns, t_ns, &self.batch_buf)
        {
            self.fail(mcap::McapError::Io(e));
        }
    }

    /// Write every open batch (before a chunk is flushed, and at the end).
    fn close_batches<W: std::io::Write>(&mut self, w: &mut ChunkedWriter<W>) {
        for ch in 0..self.batchers.len() {
            self.close_batch(w, ch);
        }
    }

    /// Add the messages written since the last call to the counters.
    fn publish(&mut self) {
        if self.unpublished > 0 {
            self.counters.written.fetch_add(self.unpublished, Ordering::Relaxed);
            self.unpublished = 0;
        }
    }

    fn fail(&mut self, e: mcap::McapError) {
        self.counters.errors.fetch_add(1, Ordering::Relaxed);
        if self.first_error.is_none() {
            tracing::error!(error = %e, "recording write failed; later records may be lost");
            self.first_error = Some(e);
        }
    }
}

/// Supervisor transitions reach the log here too.
fn log_transition(t: &crate::safety::SupervisorRecord) {
    let t_s = t.t_us as f64 * 1e-6;
    let (from, to, reaction) = (t.from.name(), t.to.name(), t.reaction.name());
    if t.to.latched() || t.cause == "reset_refused" {
        tracing::warn!(
            rig_time_s = t_s,
            from,
            to,
            cause = t.cause,
            reaction,
            value = t.value,
            "supervisor"
        );
    } else {
        tracing::info!(
            rig_time_s = t_s,
            from,
            to,
            cause = t.cause,
            reaction,
            value = t.value,
            "supervisor"
        );
    }
}

/// The recorder is where loop events reach the log: the loop itself never
/// formats or writes text.
fn log_event(e: &crate::recording::record::EventRecord) {
    let t_s = e.t_us as f64 * 1e-6;
    if e.kind.is_warning() {
        tracing::warn!(rig_time_s = t_s, kind = ?e.kind, state = e.state.name(), value = e.value, "loop event");
    } else {
        tracing::info!(rig_time_s = t_s, kind = ?e.kind, state = e.state.name(), value = e.value, "loop event");
    }
}

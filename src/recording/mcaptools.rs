//! Tools over recordings: `inspect` (channels, counts, time range,
//! metadata), `export` (one CSV per channel, for spreadsheets, MATLAB or
//! pandas; or the tidy CSV `kneerig compare` reads; either message encoding) and `recover` (a file cut short by a crash or power loss, rebuilt
//! up to its last complete chunk).

use crate::recording::decode::Decoder;
use indicatif::{ProgressBar, ProgressStyle};
use mcap::records::Record;
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A recording tool failure.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The recording read, or the file written.
        path: PathBuf,
        /// From the file system.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP.
    #[error("{path}: {source}")]
    Mcap {
        /// The recording.
        path: PathBuf,
        /// From the MCAP reader: where the file stops making sense.
        source: mcap::McapError,
    },
    /// A CSV file could not be written.
    #[error("{path}: {source}")]
    Csv {
        /// One channel's CSV file.
        path: PathBuf,
        /// From the CSV writer.
        source: csv::Error,
    },
    /// Nothing could be recovered.
    #[error("{0}: no complete record after the header; nothing to recover")]
    Empty(PathBuf),
}

fn read(path: &Path) -> Result<Vec<u8>, ToolError> {
    std::fs::read(path).map_err(|source| ToolError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Per-channel facts.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages (samples: a batch counts those it holds).
    pub messages: u64,
    /// First message time (s).
    pub first_s: Option<f64>,
    /// Last message time (s).
    pub last_s: Option<f64>,
}

/// What `inspect` reports.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Inspection {
    /// The file.
    pub path: PathBuf,
    /// Bytes.
    pub bytes: u64,
    /// Whether the file was finished (has its summary section).
    pub finalised: bool,
    /// Channels by topic.
    pub channels: Vec<ChannelInfo>,
    /// Total messages.
    pub messages: u64,
    /// Time range (s).
    pub time_range_s: Option<(f64, f64)>,
    /// Metadata records: name → key → value.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachment names.
    pub attachments: Vec<String>,
}

/// Scan every record of `bytes` in order, through chunks, stopping at the
/// first one that cannot be read; `f` sees each. Returns the error that
/// stopped the scan, if any.
fn scan<'a>(bytes: &'a [u8], mut f: impl FnMut(Record<'a>)) -> Option<mcap::McapError> {
    let opts = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
    let it = match mcap::read::ChunkFlattener::new_with_options(bytes, opts) {
        Ok(it) => it,
        Err(e) => return Some(e),
    };
    for r in it {
        match r {
            Ok(r) => f(r),
            Err(e) => return Some(e),
        }
    }
    None
}

/// Inspect a recording (finished or not).
pub fn inspect(path: &Path) -> Result<Inspection, ToolError> {
    let bytes = read(path)?;
    let finalised = matches!(mcap::Summary::read(&bytes), Ok(Some(_)));
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut chans: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut out = Inspection {
        path: path.to_path_buf(),
        bytes: bytes.len() as u64,
        finalised,
        ..Default::default()
    };
    let err = scan(&bytes, |r| match r {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        Record::Channel(c) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            chans.entry(c.id).or_insert(ChannelInfo {
                topic: c.topic,
                schema,
                encoding: c.message_encoding,
                ..Default::default()
            });
        }
        Record::Message { header, data } => {
            if let Some(c) = chans.get_mut(&header.channel_id) {
                // A batch counts its samples, from its first to its last.
                let (n, first, last) = if crate::recording::batch::sample_of(&c.schema).is_some() {
                    crate::recording::batch::times(&data).unwrap_or((1, header.log_time, header.log_time))
                } else {
                    (1, header.log_time, header.log_time)
                };
                let (a, b) = (first as f64 * 1e-9, last as f64 * 1e-9);
                c.messages += n;
                c.first_s = Some(c.first_s.map_or(a, |f| f.min(a)));
                c.last_s = Some(c.last_s.map_or(b, |l| l.max(b)));
            }
        }
        Record::Metadata(m) => {
            out.metadata.insert(m.name, m.metadata);
        }
        Record::Attachment { header, .. } => out.attachments.push(header.name),
        _ => {}
    });
    if let (Some(e), true) = (err, finalised) {
        return Err(ToolError::Mcap {
            path: path.to_path_buf(),
            source: e,
        });
    }
    out.channels = chans.into_values().collect();
    out.channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    out.messages = out.channels.iter().map(|c| c.messages).sum();
    let firsts = out.channels.iter().filter_map(|c| c.first_s);
    let lasts = out.channels.iter().filter_map(|c| c.last_s);
    if let (Some(a), Some(b)) = (firsts.reduce(f64::min), lasts.reduce(f64::max)) {
        out.time_range_s = Some((a, b));
    }
    Ok(out)
}

/// Flatten a JSON value into dotted columns.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        Value::String(s) => out.push((prefix.to_string(), s.clone())),
        Value::Null => out.push((prefix.to_string(), String::new())),
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        ProgressBar::new(len)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} messages ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(what.to_string());
    bar
}

/// Export every channel to `dir/<topic>.csv` (slashes become underscores):
/// a `log_time_s` column, then the message's fields flattened to dotted
/// names. Returns the files written with their row counts.
pub fn export_csv(path: &Path, dir: &Path) -> Result<Vec<(PathBuf, u64)>, ToolError> {
    let info = inspect(path)?;
    let bytes = read(path)?;
    std::fs::create_dir_all(dir).map_err(|source| ToolError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    struct Sheet {
        path: PathBuf,
        writer: csv::Writer<std::fs::File>,
        columns: Vec<String>,
        rows: u64,
    }
    let mut sheets: BTreeMap<String, Sheet> = BTreeMap::new();
    let bar = progress(info.messages, "exporting");
    let mut failure = None;
    let mut row = Vec::new();
    let mut decoder = Decoder::new();
    let mut fatal = None;
    // One row per sample (batches expanded); a file cut short gives what it
    // holds up to the damage.
    let read = crate::recording::samples::for_each_sample(
        &bytes,
        |_| true,
        true,
        |channel, log_time, data| {
            bar.inc(1);
            let topic = channel.topic.clone();
            let value: Value = decoder.value_of(channel, data).unwrap_or(Value::Null);
            row.clear();
            flatten("", &value, &mut row);
            if !sheets.contains_key(&topic) {
                let name = topic.trim_start_matches('/').replace('/', "_");
                let p = dir.join(format!("{name}.csv"));
                let writer = match csv::Writer::from_path(&p) {
                    Ok(w) => w,
                    Err(source) => {
                        fatal = Some(ToolError::Csv { path: p, source });
                        return Err(());
                    }
                };
                let columns: Vec<String> = row.iter().map(|(k, _)| k.clone()).collect();
                let mut s = Sheet {
                    path: p,
                    writer,
                    columns,
                    rows: 0,
                };
                let mut header = vec!["log_time_s".to_string()];
                header.extend(s.columns.iter().cloned());
                if let Err(e) = s.writer.write_record(&header) {
                    failure = Some((s.path.clone(), e));
                }
                sheets.insert(topic.clone(), s);
            }
            let s = sheets.get_mut(&topic).expect("sheet just made");
            let lookup: BTreeMap<&str, &str> = row.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
            let mut rec = vec![format!("{:.6}", log_time as f64 * 1e-9)];
            rec.extend(
                s.columns
                    .iter()
                    .map(|c| lookup.get(c.as_str()).map_or(String::new(), |v| v.to_string())),
            );
            if let Err(e) = s.writer.write_record(&rec) {
                failure.get_or_insert((s.path.clone(), e));
            }
            s.rows += 1;
            Ok(())
        },
        |_| (),
    );
    if let Some(e) = fatal {
        return Err(e);
    }
    if read.is_err() {
        // A batch that does not expand: the file is damaged past what a
        // crash leaves.
        return Err(ToolError::Mcap {
            path: path.to_path_buf(),
            source: mcap::McapError::UnexpectedEof,
        });
    }
    bar.finish_and_clear();
    if let Some((path, source)) = failure {
        return Err(ToolError::Csv { path, source });
    }
    let mut out = Vec::new();
    for (_, mut s) in sheets {
        s.writer.flush().map_err(|source| ToolError::Io {
            path: s.path.clone(),
            source,
        })?;
        out.push((s.path, s.rows));
    }
    Ok(out)
}

/// What `recover` rebuilt.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Recovery {
    /// The rebuilt file.
    pub out: PathBuf,
    /// Messages recovered.
    pub messages: u64,
    /// Time of the last message recovered (s).
    pub last_time_s: Option<f64>,
    /// Why the scan stopped (the damage), if it did before the end.
    pub stopped_at: Option<String>,
}

/// Rebuild `path` (a recording cut short) into `out`: every schema, channel,
/// message, metadata record and attachment up to the last complete chunk.
pub fn recover(path: &Path, out: &Path) -> Result<Recovery, ToolError> {
    let bytes = read(path)?;
    let mcap_err = |source| ToolError::Mcap {
        path: out.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(out).map_err(|source| ToolError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut w =
        crate::recording::recorder::write_options(crate::recording::recorder::RecorderOptions::default().zstd_level)
            .create(std::io::BufWriter::new(file))
            .map_err(mcap_err)?;
    let mut messages = 0u64;
    let mut last = None;
    let mut failure = None;
    let bar = progress(0, "recovering");
    let stopped = scan(&bytes, |r| {
        if failure.is_some() {
            return;
        }
        let res = match r {
            Record::Schema { header, data } => w
                .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                .map(|_| ()),
            Record::Channel(c) => w
                .add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                .map(|_| ()),
            Record::Message { header, data } => {
                messages += 1;
                bar.inc(1);
                last = Some(header.log_time as f64 * 1e-9);
                w.write_to_known_channel(&header, &data)
            }
            Record::Metadata(m) => w.write_metadata(&m),
            Record::Attachment { header, data, .. } => w.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            }),
            _ => Ok(()),
        };
        if let Err(e) = res {
            failure = Some(e);
        }
    });
    bar.finish_and_clear();
    if let Some(e) = failure {
        return Err(mcap_err(e));
    }
    w.finish().map_err(mcap_err)?;
    if messages == 0 {
        return Err(ToolError::Empty(path.to_path_buf()));
    }
    let _ = std::io::stderr().flush();
    Ok(Recovery {
        out: out.to_path_buf(),
        messages,
        last_time_s: last,
        stopped_at: stopped.map(|e| e.to_string()),
    })
}

//! The recorder's MCAP writer: standard MCAP (header, schemas and channels
//! in the data section, zstd chunks of messages, metadata and attachments,
//! and a summary with schemas, channels, statistics, chunk, attachment and
//! metadata indexes, summary offsets and CRCs), built for one thread
//! writing many small messages.
//!
//! A message is appended to an in-memory chunk buffer with one copy; the
//! chunk is compressed once, when it holds `chunk_size` bytes or on
//! [`ChunkedWriter::flush`], with one zstd context reused for the whole
//! file, and its CRC taken over the buffer in one pass. (`mcap::Writer`
//! streams every record field through its CRC and zstd's streaming call,
//! about seven calls per message; that was half the recorder's zstd time.)
//! Like the recordings before, no message indexes are written (see
//! [`super::recorder::write_options`]). Every write returns the
//! `io::Error` of the file.

use std::collections::BTreeMap;
use std::io::{self, Write};

const MAGIC: &[u8] = &[0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Little-endian MCAP field encoding into a byte buffer.
trait Put {
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    fn str(&mut self, s: &str);
    fn string_map(&mut self, m: &BTreeMap<String, String>);
}

impl Put for Vec<u8> {
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.extend_from_slice(s.as_bytes());
    }
    fn string_map(&mut self, m: &BTreeMap<String, String>) {
        let len: usize = m.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
        self.u32(len as u32);
        for (k, v) in m {
            self.str(k);
            self.str(v);
        }
    }
}

/// A record: opcode, length, `body`.
fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = Vec::with_capacity(9 + body.len());
    r.push(opcode);
    r.u64(body.len() as u64);
    r.extend_from_slice(body);
    r
}

/// What a finished file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WrittenSummary {
    /// Messages in the file.
    pub messages: u64,
    /// Messages per channel id.
    pub channel_message_counts: BTreeMap<u16, u64>,
    /// Chunks in the file.
    pub chunks: u32,
}

struct ChunkIndex {
    start: u64,
    end: u64,
    offset: u64,
    length: u64,
    compressed: u64,
    uncompressed: u64,
}

/// Writes one MCAP file to `W` (a buffered file).
pub struct ChunkedWriter<W: Write> {
    out: W,
    /// Bytes written so far (the file's offset).
    pos: u64,
    data_crc: crc32fast::Hasher,
    /// Records of the open chunk, uncompressed.
    chunk: Vec<u8>,
    /// Log-time bounds of the open chunk's messages.
    chunk_times: Option<(u64, u64)>,
    chunk_size: usize,
    zstd: zstd::bulk::Compressor<'static>,
    compressed: Vec<u8>,
    /// Schema and channel records, repeated in the summary.
    schemas: Vec<Vec<u8>>,
    channels: Vec<Vec<u8>>,
    chunk_indexes: Vec<ChunkIndex>,
    attachment_indexes: Vec<Vec<u8>>,
    metadata_indexes: Vec<Vec<u8>>,
    counts: BTreeMap<u16, u64>,
    times: Option<(u64, u64)>,
}

impl<W: Write> ChunkedWriter<W> {
    /// Start a file on `out`: magic and header (`profile`, `library`);
    /// chunks of about `chunk_size` uncompressed bytes at zstd `level`.
    pub fn new(out: W, profile: &str, library: &str, level: i32, chunk_size: usize) -> io::Result<Self> {
        let mut w = ChunkedWriter {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            chunk: Vec::with_capacity(chunk_size + (64 << 10)),
            chunk_times: None,
            chunk_size,
            zstd: zstd::bulk::Compressor::new(level)?,
            compressed: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            counts: BTreeMap::new(),
            times: None,
        };
        w.raw(MAGIC)?;
        let mut h = Vec::new();
        h.str(profile);
        h.str(library);
        w.raw(&record(op::HEADER, &h))?;
        Ok(w)
    }

    /// Write `bytes` to the data section.
    fn raw(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Add a schema (ids from 1); written at once, outside any chunk.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = self.schemas.len() as u16 + 1;
        let mut b = Vec::with_capacity(16 + name.len() + encoding.len() + data.len());
        b.u16(id);
        b.str(name);
        b.str(encoding);
        b.u32(data.len() as u32);
        b.extend_from_slice(data);
        let r = record(op::SCHEMA, &b);
        self.raw(&r)?;
        self.schemas.push(r);
        Ok(id)
    }

    /// Add a channel of schema `schema_id` (ids from 0); written at once.
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        let id = self.channels.len() as u16;
        let mut b = Vec::new();
        b.u16(id);
        b.u16(schema_id);
        b.str(topic);
        b.str(message_encoding);
        b.string_map(metadata);
        let r = record(op::CHANNEL, &b);
        self.raw(&r)?;
        self.channels.push(r);
        Ok(id)
    }

    /// Append one message to the open chunk (closing it once full).
    pub fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        let c = &mut self.chunk;
        c.push(op::MESSAGE);
        c.u64(22 + data.len() as u64);
        c.u16(channel_id);
        c.u32(sequence);
        c.u64(log_time);
        c.u64(publish_time);
        c.extend_from_slice(data);
        self.chunk_times = Some(match self.chunk_times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        *self.counts.entry(channel_id).or_insert(0) += 1;
        if self.chunk.len() >= self.chunk_size {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Compress and write the open chunk, if it holds anything.
    fn close_chunk(&mut self) -> io::Result<()> {
        let Some((start, end)) = self.chunk_times.take() else {
            return Ok(());
        };
        let bound = zstd::zstd_safe::compress_bound(self.chunk.len());
        self.compressed.clear();
        self.compressed.reserve(bound);
        self.zstd.compress_to_buffer(&self.chunk, &mut self.compressed)?;
        let crc = crc32fast::hash(&self.chunk);
        let mut h = Vec::with_capacity(64);
        h.u64(start);
        h.u64(end);
        h.u64(self.chunk.len() as u64);
        h.u32(crc);
        h.str("zstd");
        h.u64(self.compressed.len() as u64);
        let offset = self.pos;
        let length = 9 + h.len() as u64 + self.compressed.len() as u64;
        let mut head = vec![op::CHUNK];
        head.u64(length - 9);
        head.extend_from_slice(&h);
        self.raw(&head)?;
        let data = std::mem::take(&mut self.compressed);
        let r = self.raw(&data);
        self.compressed = data;
        r?;
        self.chunk_indexes.push(ChunkIndex {
            start,
            end,
            offset,
            length,
            compressed: self.compressed.len() as u64,
            uncompressed: self.chunk.len() as u64,
        });
        self.times = Some(match self.times {
            None => (start, end),
            Some((a, b)) => (a.min(start), b.max(end)),
        });
        self.chunk.clear();
        Ok(())
    }

    /// Close the open chunk and flush the file: what was written so far
    /// is on disk (as far as the OS is concerned) and `recover` finds it.
    pub fn flush(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.out.flush()
    }

    /// A metadata record (after closing the open chunk).
    pub fn write_metadata(&mut self, name: &str, metadata: &BTreeMap<String, String>) -> io::Result<()> {
        self.close_chunk()?;
        let mut b = Vec::new();
        b.str(name);
        b.string_map(metadata);
        let r = record(op::METADATA, &b);
        let mut idx = Vec::new();
        idx.u64(self.pos);
        idx.u64(r.len() as u64);
        idx.str(name);
        self.raw(&r)?;
        self.metadata_indexes.push(record(op::METADATA_INDEX, &idx));
        Ok(())
    }

    /// An attachment (after closing the open chunk).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time: u64,
        create_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        self.close_chunk()?;
        let mut b = Vec::with_capacity(40 + name.len() + media_type.len() + data.len());
        b.u64(log_time);
        b.u64(create_time);
        b.str(name);
        b.str(media_type);
        b.u64(data.len() as u64);
        b.extend_from_slice(data);
        let crc = crc32fast::hash(&b);
        b.u32(crc);
        let r = record(op::ATTACHMENT, &b);
        let mut idx = Vec::new();
        idx.u64(self.pos);
        idx.u64(r.len() as u64);
        idx.u64(log_time);
        idx.u64(create_time);
        idx.u64(data.len() as u64);
        idx.str(name);
        idx.str(media_type);
        self.raw(&r)?;
        self.attachment_indexes.push(record(op::ATTACHMENT_INDEX, &idx));
        Ok(())
    }

    /// Close the last chunk, write the data end, the summary, the footer
    /// and the closing magic, and flush.
    pub fn finish(mut self) -> io::Result<WrittenSummary> {
        self.close_chunk()?;
        let mut end = Vec::new();
        end.u32(self.data_crc.clone().finalize());
        let data_end = record(op::DATA_END, &end);
        self.out.write_all(&data_end)?;
        self.pos += data_end.len() as u64;

        let summary_start = self.pos;
        let mut summary: Vec<u8> = Vec::new();
        let mut offsets: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |summary: &mut Vec<u8>, opcode: u8, records: &mut dyn Iterator<Item = Vec<u8>>| {
            let start = summary.len();
            for r in records {
                summary.extend_from_slice(&r);
            }
            if summary.len() > start {
                offsets.push((opcode, summary_start + start as u64, (summary.len() - start) as u64));
            }
        };
        group(&mut summary, op::SCHEMA, &mut self.schemas.iter().cloned());
        group(&mut summary, op::CHANNEL, &mut self.channels.iter().cloned());
        let (t0, t1) = self.times.unwrap_or((0, 0));
        let messages: u64 = self.counts.values().sum();
        let mut st = Vec::new();
        st.u64(messages);
        st.u16(self.schemas.len() as u16);
        st.u32(self.channels.len() as u32);
        st.u32(self.attachment_indexes.len() as u32);
        st.u32(self.metadata_indexes.len() as u32);
        st.u32(self.chunk_indexes.len() as u32);
        st.u64(t0);
        st.u64(t1);
        st.u32((self.counts.len() * 10) as u32);
        for (id, n) in &self.counts {
            st.u16(*id);
            st.u64(*n);
        }
        group(
            &mut summary,
            op::STATISTICS,
            &mut std::iter::once(record(op::STATISTICS, &st)),
        );
        let chunk_indexes = self.chunk_indexes.iter().map(|c| {
            let mut b = Vec::with_capacity(80);
            b.u64(c.start);
            b.u64(c.end);
            b.u64(c.offset);
            b.u64(c.length);
            b.u32(0); // no message index offsets
            b.u64(0); // message index length
            b.str("zstd");
            b.u64(c.compressed);
            b.u64(c.uncompressed);
            record(op::CHUNK_INDEX, &b)
        });
        group(
            &mut summary,
            op::CHUNK_INDEX,
            &mut chunk_indexes.collect::<Vec<_>>().into_iter(),
        );
        group(
            &mut summary,
            op::ATTACHMENT_INDEX,
            &mut self.attachment_indexes.iter().cloned(),
        );
        group(
            &mut summary,
            op::METADATA_INDEX,
            &mut self.metadata_indexes.iter().cloned(),
        );
        let summary_offset_start = summary_start + summary.len() as u64;
        for (opcode, start, length) in &offsets {
            let mut b = vec![*opcode];
            b.u64(*start);
            b.u64(*length);
            summary.extend_from_slice(&record(op::SUMMARY_OFFSET, &b));
        }
        // The footer's CRC covers the summary and the footer up to itself.
        summary.push(op::FOOTER);
        summary.u64(20);
        summary.u64(summary_start);
        summary.u64(summary_offset_start);
        let crc = crc32fast::hash(&summary);
        summary.u32(crc);
        summary.extend_from_slice(MAGIC);
        self.out.write_all(&summary)?;
        self.out.flush()?;
        Ok(WrittenSummary {
            messages,
            channel_message_counts: self.counts,
            chunks: self.chunk_indexes.len() as u32,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file with two chunks, metadata and an attachment, read back by
    /// the `mcap` crate (records, summary, CRCs).
    #[test]
    fn mcap_reads_what_it_writes_with_every_crc_checked() {
        let mut bytes = Vec::new();
        let mut w = ChunkedWriter::new(&mut bytes, "kneerig", "test", 1, 4096).unwrap();
        let s = w.add_schema("kneerig.Test", "jsonschema", b"{}").unwrap();
        let a = w.add_channel(s, "/a", "json", &BTreeMap::new()).unwrap();
        let b = w
            .add_channel(s, "/b", "json", &BTreeMap::from([("k".into(), "v".into())]))
            .unwrap();
        w.write_metadata("kneerig.run", &BTreeMap::from([("x".into(), "1".into())]))
            .unwrap();
        w.attach("config.toml", "application/toml", 0, 0, b"a = 1").unwrap();
        for k in 0..1000u32 {
            let ch = if k % 3 == 0 { b } else { a };
            let data = format!("{{\"k\": {k}}}");
            w.write_message(ch, k, 1000 * k as u64, 1000 * k as u64 + 1, data.as_bytes())
                .unwrap();
            if k == 500 {
                w.flush().unwrap();
            }
        }
        let written = w.finish().unwrap();
        assert_eq!(written.messages, 1000);
        assert!(written.chunks >= 3, "{written:?}");

        let checked = enumset::enum_set!(mcap::read::Options::ValidateChunkCrcs);
        let msgs: Vec<_> = mcap::MessageStream::new_with_options(&bytes, checked)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(msgs.len(), 1000);
        for (k, m) in msgs.iter().enumerate() {
            assert_eq!(
                (m.sequence, m.log_time, m.publish_time),
                (k as u32, 1000 * k as u64, 1000 * k as u64 + 1)
            );
            assert_eq!(m.channel.topic, if k % 3 == 0 { "/b" } else { "/a" });
            assert_eq!(m.data.as_ref(), format!("{{\"k\": {k}}}").as_bytes());
        }
        assert_eq!(msgs[0].channel.metadata.get("k").map(String::as_str), Some("v"));
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!((stats.message_count, stats.chunk_count), (1000, written.chunks));
        assert_eq!(stats.channel_message_counts.get(&b), Some(&334));
        assert_eq!((stats.message_start_time, stats.message_end_time), (0, 999_000));
        assert_eq!(summary.chunk_indexes.len(), written.chunks as usize);
        assert_eq!(summary.attachment_indexes.len(), 1);
        assert_eq!(summary.metadata_indexes.len(), 1);
        let att = mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).unwrap();
        assert_eq!(att.data.as_ref(), b"a = 1");
        let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
        assert_eq!(meta.metadata.get("x").map(String::as_str), Some("1"));
        // The data section's and the summary's CRCs hold (the footer is the
        // last 29 bytes before the closing magic, the data end the 13 before
        // the summary).
        for r in mcap::read::LinearReader::new(&bytes).unwrap() {
            r.unwrap();
        }
        let footer = bytes.len() - 8 - 29;
        let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
        let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
        let summary_start = u64_at(footer + 9) as usize;
        assert_eq!(u32_at(footer + 25), crc32fast::hash(&bytes[summary_start..footer + 25]));
        let data_end = summary_start - 13;
        assert_eq!(bytes[data_end], op::DATA_END);
        assert_eq!(u32_at(data_end + 9), crc32fast::hash(&bytes[..data_end]));
        for c in &summary.chunk_indexes {
            assert_eq!(summary.stream_chunk(&bytes, c).unwrap().count(), {
                let n = (c.message_end_time - c.message_start_time) / 1000 + 1;
                n as usize
            });
        }
    }
}

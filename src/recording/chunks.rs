//! Reading every message of a finished recording in file order, fast: the
//! data section's chunks are decompressed on a helper thread one chunk
//! ahead of the caller, and their message records are handed over in
//! place (no copy, no allocation per message), with the channels of the
//! file's summary.
//!
//! A file this cannot read that way (no summary, a message outside any
//! chunk, a compression other than zstd or none, a record cut short) gives
//! `Ok(false)` before any message is handed over, and the caller reads it
//! with `mcap::MessageStream` instead, which says what is wrong with it.

use mcap::Channel;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::mpsc::sync_channel;

const MESSAGE: u8 = 0x05;
const CHUNK: u8 = 0x06;
const DATA_END: u8 = 0x0F;

/// One record at `at` of `bytes`: opcode and body, or `None` if cut short.
fn record(bytes: &[u8], at: usize) -> Option<(u8, &[u8], usize)> {
    let op = *bytes.get(at)?;
    let len = u64::from_le_bytes(bytes.get(at + 1..at + 9)?.try_into().ok()?) as usize;
    let body = bytes.get(at + 9..(at + 9).checked_add(len)?)?;
    Some((op, body, at + 9 + len))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// A chunk's compression, uncompressed size and compressed records.
fn chunk_parts(body: &[u8]) -> Option<(&[u8], usize, &[u8])> {
    let uncompressed = u64_at(body, 16)? as usize;
    let name_len = u32_at(body, 28)? as usize;
    let name = body.get(32..32 + name_len)?;
    let at = 32 + name_len;
    let len = u64_at(body, at)? as usize;
    let records = body.get(at + 8..(at + 8).checked_add(len)?)?;
    Some((name, uncompressed, records))
}

/// Hand every message of `bytes` (a whole MCAP file), in file order, to
/// `f(channel, log_time_ns, sequence, data)`; `Ok(false)` (nothing handed over) when
/// the file is not one this reads (see the module's doc). `f`'s first
/// error ends the read and is returned; so is a chunk that does not
/// decompress.
pub fn for_each_message<E>(
    bytes: &[u8],
    mut f: impl FnMut(&Channel<'static>, u64, u32, &[u8]) -> Result<(), E>,
    bad: impl Fn(String) -> E,
) -> Result<bool, E> {
    let Ok(Some(summary)) = mcap::Summary::read(bytes) else {
        return Ok(false);
    };
    let channels: HashMap<u16, Arc<Channel<'static>>> = summary.channels;
    // The data section's top-level records: chunks only carry messages.
    let mut chunks = Vec::new();
    let mut at = 8;
    loop {
        let Some((op, body, next)) = record(bytes, at) else {
            return Ok(false);
        };
        match op {
            MESSAGE => return Ok(false),
            CHUNK => {
                let Some((name, uncompressed, records)) = chunk_parts(body) else {
                    return Ok(false);
                };
                if !(name == b"zstd" || name.is_empty()) {
                    return Ok(false);
                }
                chunks.push((name.is_empty(), uncompressed, records));
            }
            DATA_END => break,
            _ => {}
        }
        at = next;
    }
    std::thread::scope(|s| {
        let (tx, rx) = sync_channel::<Result<Vec<u8>, String>>(1);
        let chunks = &chunks;
        s.spawn(move || {
            let mut z = zstd::bulk::Decompressor::new().ok();
            for &(plain, uncompressed, records) in chunks {
                let out = if plain {
                    Ok(records.to_vec())
                } else {
                    match z.as_mut() {
                        Some(z) => z
                            .decompress(records, uncompressed)
                            .map_err(|e| format!("chunk does not decompress: {e}")),
                        None => Err("no zstd decompressor".to_string()),
                    }
                };
                let failed = out.is_err();
                if tx.send(out).is_err() || failed {
                    return;
                }
            }
        });
        for chunk in rx {
            let chunk = chunk.map_err(&bad)?;
            let mut at = 0;
            while at < chunk.len() {
                let (op, body, next) = record(&chunk, at).ok_or_else(|| bad("a chunk's record is cut short".into()))?;
                if op == MESSAGE {
                    let id = body
                        .get(0..2)
                        .map(|b| u16::from_le_bytes([b[0], b[1]]))
                        .ok_or_else(|| bad("a message record is cut short".into()))?;
                    let log_time = u64_at(body, 6).ok_or_else(|| bad("a message record is cut short".into()))?;
                    let sequence = u32_at(body, 2).ok_or_else(|| bad("a message record is cut short".into()))?;
                    let channel = channels
                        .get(&id)
                        .ok_or_else(|| bad(format!("a message on channel {id}, which the summary does not name")))?;
                    let data = body
                        .get(22..)
                        .ok_or_else(|| bad("a message record is cut short".into()))?;
                    f(channel, log_time, sequence, data)?;
                }
                at = next;
            }
        }
        Ok(true)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Topic, log time, sequence, payload.
    type Msg = (String, u64, u32, Vec<u8>);

    /// Messages as `mcap::MessageStream` reads them.
    fn reference(bytes: &[u8]) -> Vec<Msg> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.sequence, m.data.to_vec())
            })
            .collect()
    }

    fn fast(bytes: &[u8]) -> Option<Vec<Msg>> {
        let mut out = Vec::new();
        let read = for_each_message(
            bytes,
            |c, t, q, d| {
                out.push((c.topic.clone(), t, q, d.to_vec()));
                Ok::<(), String>(())
            },
            |e| e,
        )
        .unwrap();
        read.then_some(out)
    }

    fn mcap_file(chunks: bool) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .use_chunks(chunks)
            .chunk_size(Some(2048))
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let s = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, "/x", "json", &BTreeMap::new()).unwrap();
        for k in 0..500u64 {
            let header = mcap::records::MessageHeader {
                channel_id: c,
                sequence: k as u32,
                log_time: k,
                publish_time: k,
            };
            w.write_to_known_channel(&header, format!("{k}").as_bytes()).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn chunked_files_read_as_the_message_stream_reads_them_others_are_left_to_it() {
        // the recorder's writer
        let mut bytes = Vec::new();
        let mut w = crate::recording::chunked::ChunkedWriter::new(&mut bytes, "p", "l", 1, 1500).unwrap();
        let s = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let a = w.add_channel(s, "/a", "json", &BTreeMap::new()).unwrap();
        let b = w.add_channel(s, "/b", "json", &BTreeMap::new()).unwrap();
        for k in 0..700u64 {
            w.write_message(
                if k % 2 == 0 { a } else { b },
                k as u32,
                k,
                k,
                format!("{k}").as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
        let want = reference(&bytes);
        assert_eq!(want.len(), 700);
        assert_eq!(fast(&bytes), Some(want));
        // mcap's own writer, chunked
        let chunked = mcap_file(true);
        assert_eq!(fast(&chunked), Some(reference(&chunked)));
        // messages outside chunks, or a file cut short: left to the stream
        assert_eq!(fast(&mcap_file(false)), None);
        assert_eq!(fast(&bytes[..bytes.len() / 2]), None);
    }
}

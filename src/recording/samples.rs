//! Reading a recording sample by sample, whatever its encoding: every
//! message of the kept topics in file order, a batch
//! ([`super::batch`]) expanded into its samples (each a message of the
//! sample schema, on a view of its channel whose schema is the sample's),
//! and, in a recording with batches, everything put back in the order the
//! recorder wrote it (the `order` of each sample, the MCAP sequence of the
//! other messages): the order of the same recording made one message per
//! sample, so readers that hold the latest value of each channel see what
//! they saw before batches.

use super::batch::{self, Plan};
use mcap::{Channel, Schema};
use std::collections::HashMap;
use std::sync::Arc;

/// Offset of a view's schema id over its batch schema's (so a decoder that
/// sees both keeps them apart).
const VIEW_SCHEMA_ID: u16 = 0x8000;

/// One sample or message, its payload in the arena.
struct Entry {
    order: u64,
    log_time: u64,
    view: usize,
    start: usize,
    end: usize,
}

struct Views {
    /// Channel id → (view index, plan if batched).
    by_id: HashMap<u16, (usize, Option<Plan>)>,
    views: Vec<Arc<Channel<'static>>>,
}

impl Views {
    fn get(&mut self, channel: &Channel<'_>) -> Result<&(usize, Option<Plan>), String> {
        if !self.by_id.contains_key(&channel.id) {
            let schema = channel.schema.as_ref();
            let batch = schema
                .filter(|s| s.encoding == "protobuf" && channel.message_encoding == "protobuf")
                .and_then(|s| batch::sample_of(&s.name).map(|sample| (s, sample)));
            let (view, plan) = match batch {
                Some((s, sample)) => {
                    let pool = prost_reflect::DescriptorPool::decode(s.data.as_ref())
                        .map_err(|e| format!("schema {}: {e}", s.name))?;
                    let plan = Plan::new(&pool, &s.name).map_err(|e| e.to_string())?;
                    let view = Channel {
                        id: channel.id,
                        topic: channel.topic.clone(),
                        schema: Some(Arc::new(Schema {
                            id: VIEW_SCHEMA_ID | s.id,
                            name: sample.to_string(),
                            encoding: "protobuf".into(),
                            data: std::borrow::Cow::Owned(s.data.to_vec()),
                        })),
                        message_encoding: "protobuf".into(),
                        metadata: channel.metadata.clone(),
                    };
                    (view, Some(plan))
                }
                None => (owned(channel), None),
            };
            self.views.push(Arc::new(view));
            self.by_id.insert(channel.id, (self.views.len() - 1, plan));
        }
        Ok(&self.by_id[&channel.id])
    }
}

fn owned(c: &Channel<'_>) -> Channel<'static> {
    Channel {
        id: c.id,
        topic: c.topic.clone(),
        schema: c.schema.as_ref().map(|s| {
            Arc::new(Schema {
                id: s.id,
                name: s.name.clone(),
                encoding: s.encoding.clone(),
                data: std::borrow::Cow::Owned(s.data.to_vec()),
            })
        }),
        message_encoding: c.message_encoding.clone(),
        metadata: c.metadata.clone(),
    }
}

/// Hand every sample of `bytes` (an MCAP file) on a topic `keep` accepts
/// to `f(channel, log_time_ns, payload)`, in the order the recorder wrote
/// them (see the module's doc). A file cut short or damaged: an error,
/// unless `lenient`, which hands over what was read up to the damage. `f`'s
/// first error ends the read and is returned.
pub fn for_each_sample<E>(
    bytes: &[u8],
    keep: impl Fn(&str) -> bool,
    lenient: bool,
    mut f: impl FnMut(&Channel<'static>, u64, &[u8]) -> Result<(), E>,
    bad: impl Fn(String) -> E,
) -> Result<(), E> {
    let mut views = Views {
        by_id: HashMap::new(),
        views: Vec::new(),
    };
    let mut arena: Vec<u8> = Vec::new();
    let mut entries: Vec<Entry> = Vec::new();
    let mut batched = false;
    let mut buf = Vec::new();
    let mut one = |channel: &Channel<'_>, log_time: u64, sequence: u32, data: &[u8]| -> Result<(), String> {
        if !keep(&channel.topic) {
            return Ok(());
        }
        let (view, plan) = views.get(channel)?;
        let view = *view;
        match plan {
            Some(plan) => {
                batched = true;
                batch::expand(plan, data, &mut buf, |t, order, s| {
                    let start = arena.len();
                    arena.extend_from_slice(s);
                    entries.push(Entry {
                        order,
                        log_time: t,
                        view,
                        start,
                        end: arena.len(),
                    });
                })
                .map_err(|e| format!("a batch on {}: {e}", channel.topic))?;
            }
            None => {
                let start = arena.len();
                arena.extend_from_slice(data);
                entries.push(Entry {
                    order: u64::from(sequence),
                    log_time,
                    view,
                    start,
                    end: arena.len(),
                });
            }
        }
        Ok(())
    };
    let fast = super::chunks::for_each_message(bytes, |c, t, q, d| one(c, t, q, d), |e| e).map_err(&bad)?;
    if !fast {
        let opts = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
        let stream = mcap::MessageStream::new_with_options(bytes, opts).map_err(|e| bad(e.to_string()))?;
        for m in stream {
            let m = match m {
                Ok(m) => m,
                Err(_) if lenient => break,
                Err(e) => return Err(bad(e.to_string())),
            };
            one(&m.channel, m.log_time, m.sequence, &m.data).map_err(&bad)?;
        }
    }
    if batched {
        // Stable: a message of another recorder (sequence 0) keeps its place
        // among its equals.
        entries.sort_by_key(|e| e.order);
    }
    for e in &entries {
        f(&views.views[e.view], e.log_time, &arena[e.start..e.end])?;
    }
    Ok(())
}

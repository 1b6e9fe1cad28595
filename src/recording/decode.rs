//! Reading messages back whatever their encoding: a JSON payload is used as
//! it is; a protobuf payload is decoded with the descriptor set its schema
//! record carries and written as the JSON the JSON encoding would have
//! recorded (the proto field names, enum value names, 64-bit integers as
//! numbers, fields at their default written out). Every reader of
//! recordings (inspect/export, the study, compare, sweep, the tests) goes
//! through here, after [`super::samples`] has expanded the batches into
//! one message per sample.
//!
//! `foxglove.FrameTransform`'s `timestamp` (a `google.protobuf.Timestamp`)
//! reads as the JSON encoding's `{"sec", "nsec"}`, and a NaN or infinite
//! float as `null`, as the JSON encoding writes it. Fields the protobuf
//! encoding records at float precision read as those floats.

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage};
use serde_json::Value;
use std::collections::HashMap;

/// A message that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// A protobuf schema record whose descriptor set does not parse, or
    /// does not define the schema's message.
    #[error("schema {schema}: {reason}")]
    Schema {
        /// The schema's name.
        schema: String,
        /// What is wrong with its data.
        reason: String,
    },
    /// A message on a channel no channel record announced.
    #[error("message on unknown channel {0}")]
    UnknownChannel(u16),
    /// A payload that does not decode with its schema.
    #[error("message of {schema}: {reason}")]
    Message {
        /// The schema's name.
        schema: String,
        /// From the protobuf or JSON decoder.
        reason: String,
    },
}

/// The descriptor of a protobuf schema, or `None` for JSON.
type Form = Option<MessageDescriptor>;

/// Per-recording decoding state: the schemas and channels seen so far.
#[derive(Debug, Default)]
pub struct Decoder {
    schemas: HashMap<u16, Form>,
    channels: HashMap<u16, Form>,
    /// Descriptor pools already built, by their schema data.
    pools: HashMap<Vec<u8>, DescriptorPool>,
    buf: Vec<u8>,
}

impl Decoder {
    /// A decoder that knows no schema yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Register a schema record. Schemas encoded `protobuf` are read as a
    /// `FileDescriptorSet` defining the message `name`; any other encoding
    /// is taken for JSON.
    pub fn add_schema(&mut self, id: u16, name: &str, encoding: &str, data: &[u8]) -> Result<(), DecodeError> {
        let form = if encoding == "protobuf" {
            let bad = |reason: String| DecodeError::Schema {
                schema: name.to_string(),
                reason,
            };
            if !self.pools.contains_key(data) {
                let pool = DescriptorPool::decode(data).map_err(|e| bad(e.to_string()))?;
                self.pools.insert(data.to_vec(), pool);
            }
            let pool = &self.pools[data];
            Some(
                pool.get_message_by_name(name)
                    .ok_or_else(|| bad("its descriptor set does not define it".into()))?,
            )
        } else {
            None
        };
        self.schemas.insert(id, form);
        Ok(())
    }

    /// Register a channel record. Its payloads are protobuf when its
    /// message encoding is `protobuf` and its schema is known.
    pub fn add_channel(&mut self, id: u16, schema_id: u16, message_encoding: &str) {
        let form = match message_encoding {
            "protobuf" => self.schemas.get(&schema_id).cloned().flatten(),
            _ => None,
        };
        self.channels.insert(id, form);
    }

    fn register(&mut self, channel: &mcap::Channel) -> Result<(), DecodeError> {
        if self.channels.contains_key(&channel.id) {
            return Ok(());
        }
        let schema_id = match &channel.schema {
            Some(s) => {
                self.add_schema(s.id, &s.name, &s.encoding, &s.data)?;
                s.id
            }
            None => 0,
        };
        self.add_channel(channel.id, schema_id, &channel.message_encoding);
        Ok(())
    }

    /// The JSON of a message on channel `channel_id` (registered), written
    /// into `out` (cleared first).
    pub fn json_into(&mut self, channel_id: u16, data: &[u8], out: &mut Vec<u8>) -> Result<(), DecodeError> {
        out.clear();
        match self.channels.get(&channel_id) {
            None => Err(DecodeError::UnknownChannel(channel_id)),
            Some(None) => {
                out.extend_from_slice(data);
                Ok(())
            }
            Some(Some(desc)) => protobuf_json(desc, data, out),
        }
    }

    /// The JSON of a message read with `mcap::MessageStream` (its channel
    /// carries its schema): `data` itself for JSON channels.
    pub fn json<'a>(&'a mut self, channel: &mcap::Channel, data: &'a [u8]) -> Result<&'a [u8], DecodeError> {
        self.register(channel)?;
        match self.channels.get(&channel.id) {
            Some(Some(desc)) => {
                let desc = desc.clone();
                protobuf_json(&desc, data, &mut self.buf)?;
                Ok(&self.buf)
            }
            _ => Ok(data),
        }
    }

    /// A message of `schema` read into `T` from its JSON (see [`Decoder::json`]).
    pub fn decode<T: serde::de::DeserializeOwned>(
        &mut self,
        channel: &mcap::Channel,
        data: &[u8],
    ) -> Result<T, DecodeError> {
        let schema = channel.schema.as_ref().map_or("", |s| s.name.as_str()).to_string();
        let json = self.json(channel, data)?;
        serde_json::from_slice(json).map_err(|e| DecodeError::Message {
            schema,
            reason: e.to_string(),
        })
    }

    /// A message as a JSON value, with every field of its schema present:
    /// an unset `optional` field of a protobuf message is `null`, as the
    /// JSON encoding writes it.
    pub fn value(&mut self, channel_id: u16, data: &[u8]) -> Result<Value, DecodeError> {
        let mut out = std::mem::take(&mut self.buf);
        let res = self.json_into(channel_id, data, &mut out);
        let v = res.and_then(|()| {
            serde_json::from_slice::<Value>(&out).map_err(|e| DecodeError::Message {
                schema: format!("channel {channel_id}"),
                reason: e.to_string(),
            })
        });
        self.buf = out;
        let mut v = v?;
        if let (Some(Some(desc)), Value::Object(m)) = (self.channels.get(&channel_id), &mut v) {
            for f in desc.fields() {
                m.entry(f.name().to_string()).or_insert(Value::Null);
            }
        }
        Ok(v)
    }
}

impl Decoder {
    /// [`Decoder::value`] of a message read with `mcap::MessageStream`.
    pub fn value_of(&mut self, channel: &mcap::Channel, data: &[u8]) -> Result<Value, DecodeError> {
        self.register(channel)?;
        self.value(channel.id, data)
    }
}

fn protobuf_json(desc: &MessageDescriptor, data: &[u8], out: &mut Vec<u8>) -> Result<(), DecodeError> {
    let bad = |reason: String| DecodeError::Message {
        schema: desc.full_name().to_string(),
        reason,
    };
    out.clear();
    let msg = DynamicMessage::decode(desc.clone(), data).map_err(|e| bad(e.to_string()))?;
    write_message(&msg, out).map_err(|e| bad(e.to_string()))
}

/// JSON names of fields of messages kneerig records in someone else's
/// schema: the JSON encoding writes `google.protobuf.Timestamp` (in
/// `foxglove.FrameTransform`) as `{"sec", "nsec"}`.
fn json_name<'a>(message: &str, field: &'a str) -> &'a str {
    match (message, field) {
        ("google.protobuf.Timestamp", "seconds") => "sec",
        ("google.protobuf.Timestamp", "nanos") => "nsec",
        _ => field,
    }
}

/// `msg` as the JSON the JSON encoding writes: every field of the schema
/// under its proto name (an unset field with presence as `null`, any other
/// at its default), enums by value name, 64-bit integers as numbers, and a
/// non-finite float as `null` (as `serde_json` writes it).
fn write_message(msg: &DynamicMessage, out: &mut Vec<u8>) -> serde_json::Result<()> {
    let desc = msg.descriptor();
    out.push(b'{');
    for (k, f) in desc.fields().enumerate() {
        if k > 0 {
            out.push(b',');
        }
        serde_json::to_writer(&mut *out, json_name(desc.full_name(), f.name()))?;
        out.push(b':');
        if f.supports_presence() && !f.is_list() && !msg.has_field(&f) && f.kind().as_message().is_none() {
            out.extend_from_slice(b"null");
            continue;
        }
        write_value(&msg.get_field(&f), &f, out)?;
    }
    out.push(b'}');
    Ok(())
}

fn write_value(
    v: &prost_reflect::Value,
    f: &prost_reflect::FieldDescriptor,
    out: &mut Vec<u8>,
) -> serde_json::Result<()> {
    use prost_reflect::Value as V;
    match v {
        V::Bool(x) => serde_json::to_writer(&mut *out, x),
        V::I32(x) => serde_json::to_writer(&mut *out, x),
        V::I64(x) => serde_json::to_writer(&mut *out, x),
        V::U32(x) => serde_json::to_writer(&mut *out, x),
        V::U64(x) => serde_json::to_writer(&mut *out, x),
        V::F32(x) => serde_json::to_writer(&mut *out, x),
        V::F64(x) => serde_json::to_writer(&mut *out, x),
        V::String(x) => serde_json::to_writer(&mut *out, x),
        V::Bytes(x) => serde_json::to_writer(&mut *out, x.as_ref()),
        V::EnumNumber(n) => match f.kind().as_enum().and_then(|e| e.get_value(*n)) {
            Some(e) => serde_json::to_writer(&mut *out, e.name()),
            None => serde_json::to_writer(&mut *out, n),
        },
        V::Message(m) => write_message(m, out),
        V::List(items) => {
            out.push(b'[');
            for (k, x) in items.iter().enumerate() {
                if k > 0 {
                    out.push(b',');
                }
                write_value(x, f, out)?;
            }
            out.push(b']');
            Ok(())
        }
        // No kneerig schema has a map field; written as an object of its
        // entries all the same.
        V::Map(m) => {
            out.push(b'{');
            for (k, (key, x)) in m.iter().enumerate() {
                if k > 0 {
                    out.push(b',');
                }
                let key = match key {
                    prost_reflect::MapKey::String(s) => s.clone(),
                    other => format!("{other:?}"),
                };
                serde_json::to_writer(&mut *out, &key)?;
                out.push(b':');
                let value_field = f.kind().as_message().map(|m| m.map_entry_value_field());
                match value_field {
                    Some(vf) => write_value(x, &vf, out)?,
                    None => write_value(x, f, out)?,
                }
            }
            out.push(b'}');
            Ok(())
        }
    }
}

/// Every sample of `bytes` (an MCAP file, finished or not) on topics that
/// `keep` accepts, as (topic, log time ns, JSON value as [`Decoder::value`]
/// gives it), batches expanded, in the order the recorder wrote them
/// ([`super::samples`]): for
/// tests and tools that look at a recording as JSON.
pub fn json_messages(bytes: &[u8], keep: impl Fn(&str) -> bool) -> Result<Vec<(String, u64, Value)>, String> {
    let mut d = Decoder::new();
    let mut out = Vec::new();
    super::samples::for_each_sample(
        bytes,
        keep,
        false,
        |channel, log_time, data| {
            let v = d.value_of(channel, data).map_err(|e| e.to_string())?;
            out.push((channel.topic.clone(), log_time, v));
            Ok(())
        },
        |e| e,
    )?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::proto::{self, DESCRIPTOR_SET};
    use crate::recording::record::{ControlRecord, Record};

    fn decoder() -> Decoder {
        let mut d = Decoder::new();
        d.add_schema(1, "kneerig.Control", "protobuf", DESCRIPTOR_SET).unwrap();
        d.add_schema(2, "foxglove.FrameTransform", "protobuf", DESCRIPTOR_SET)
            .unwrap();
        d.add_channel(10, 1, "protobuf");
        d.add_channel(20, 2, "protobuf");
        d
    }

    #[test]
    fn a_nan_reads_as_null_and_an_unset_optional_as_null() {
        let r = Record::Control(ControlRecord {
            measured_n: f64::NAN,
            setpoint_n: 12.5,
            ..ControlRecord::default()
        });
        let mut buf = Vec::new();
        assert!(proto::encode_record(&r, &mut buf));
        let v = decoder().value(10, &buf).unwrap();
        assert_eq!(v["measured_n"], Value::Null, "{v}");
        assert_eq!(v["phase"], Value::Null, "{v}");
        assert_eq!(v["setpoint_n"], 12.5);
        assert_eq!(v["state"], "preload");
        // As the JSON encoding writes the same record.
        let mut json = Vec::new();
        r.write_json(&mut json).unwrap();
        let j: Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(j["measured_n"], Value::Null);
    }

    #[test]
    fn the_tf_stamp_reads_as_sec_and_nsec() {
        let mut buf = Vec::new();
        proto::frame_transform(
            &mut buf,
            2_000_300,
            "tracker",
            "tibia",
            [0.001, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        );
        let v = decoder().value(20, &buf).unwrap();
        assert_eq!(v["timestamp"], serde_json::json!({"sec": 2, "nsec": 300_000}), "{v}");
        assert_eq!(v["child_frame_id"], "tibia");
        assert_eq!(v["translation"]["x"], 0.001);
        assert_eq!(v["rotation"]["w"], 1.0);
    }

    #[test]
    fn every_run_state_reads_back_by_its_name() {
        // `Control.State` must list the states in `RunState::ALL` order.
        for st in crate::control::sequencer::RunState::ALL {
            let r = Record::Control(ControlRecord {
                state: st,
                ..ControlRecord::default()
            });
            let mut buf = Vec::new();
            assert!(proto::encode_record(&r, &mut buf));
            let v = decoder().value(10, &buf).unwrap();
            assert_eq!(v["state"], st.name(), "{st:?}: {v}");
        }
    }
}

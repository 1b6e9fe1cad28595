//! Re-encodes the high-rate channels of one recording in candidate layouts
//! and prints the bytes each takes once compressed as the recorder
//! compresses (the channel's message records in chunks of 1 MiB, zstd
//! level 1 unless a candidate says otherwise), per channel:
//!
//! - `a`: the recording's own messages (one sample each);
//! - `bN`: N samples per message, columnar: one packed column per field,
//!   log times and integers delta-coded (zig-zag varints), floats as
//!   packed floats (doubles where the recording has doubles);
//! - `cN`: `bN` with the columns whose source quantises stored as
//!   delta-coded integers of that resolution (a batch that is not exactly
//!   on the grid keeps its floats);
//! - `cN-z3`, `cN-4M`: `cN` at zstd level 3, or in 4 MiB chunks.
//!
//! `cargo run --release --example recording_layouts -- FILE.mcap`

use kneerig::recording::decode::Decoder;
use kneerig::recording::pb::{bytes as packed, varint};
use serde_json::Value;
use std::collections::BTreeMap;

/// One column of a channel: its values in sample order.
#[derive(Default)]
struct Column {
    ints: Vec<i64>,
    floats: Vec<f64>,
    /// The recording stores it as a double.
    double: bool,
    kind: Kind,
}

#[derive(Default, Clone, Copy, PartialEq)]
enum Kind {
    #[default]
    Int,
    Float,
}

#[derive(Default)]
struct Channel {
    log_ns: Vec<u64>,
    /// Each sample's place among every message of the file.
    order: Vec<u64>,
    raw: Vec<Vec<u8>>,
    columns: BTreeMap<String, Column>,
    /// Strings (enum names, frame ids) numbered per column.
    dict: BTreeMap<String, i64>,
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                flatten(&format!("{prefix}.{k}"), x, out);
            }
        }
        Value::Array(a) => {
            for (k, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{k}]"), x, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

const HIGH_RATE: &[&str] = &[
    "/quad/load",
    "/pf/load",
    "/vivo/state",
    "/vivo/step",
    "/tracker/femur",
    "/tracker/tibia",
    "/tracker/patella",
    "/drive/feedback",
    "/control",
    "/sim/truth",
    "/tf",
    "/kinematics/tibiofemoral",
    "/kinematics/patellofemoral",
    "/kinematics/lowest_points",
];

/// The wire resolution of a column whose source quantises (see
/// `firmware-protocol/src/pdo.rs` and the simulated cells).
fn resolution(topic: &str, col: &str) -> Option<f64> {
    match (topic, col) {
        ("/pf/load", ".ml_n" | ".ap_n" | ".si_n") => Some(0.1),
        ("/vivo/step", ".flexion_cmd_deg") => Some(0.01),
        // The simulated cells' 16-bit ADC over 4400 N (the DAQ's serial
        // message carries a float).
        ("/quad/load", ".force_n") | ("/control", ".measured_n") => Some(4400.0 / 65536.0),
        ("/vivo/state", c) if c.starts_with(".tibial_load.f") => Some(4400.0 / 65536.0),
        ("/vivo/state", c) if c.starts_with(".tibial_load.m") => Some(440.0 / 65536.0),
        _ => None,
    }
}

/// `values` onto `col` delta-coded as zigzag varints (`sint64`), the first
/// from 0.
fn deltas(col: &mut Vec<u8>, values: impl Iterator<Item = i64>) {
    let mut prev = 0i64;
    for v in values {
        let d = v - prev;
        varint(col, ((d << 1) ^ (d >> 63)) as u64);
        prev = v;
    }
}

/// One batch of samples `r` of `ch` as a columnar message.
fn batch(topic: &str, ch: &Channel, r: std::ops::Range<usize>, quantise: bool, fallbacks: &mut u64) -> Vec<u8> {
    let mut b = Vec::new();
    let mut col = Vec::new();
    let mut field = 1;
    // log times and orders: the first absolute, then deltas
    deltas(&mut col, r.clone().map(|k| ch.log_ns[k] as i64));
    packed(&mut b, field, &col);
    field += 1;
    col.clear();
    deltas(&mut col, r.clone().map(|k| ch.order[k] as i64));
    packed(&mut b, field, &col);
    for (name, c) in &ch.columns {
        field += 1;
        col.clear();
        match c.kind {
            Kind::Int => deltas(&mut col, r.clone().map(|k| c.ints[k])),
            Kind::Float => {
                let res = resolution(topic, name).filter(|_| quantise);
                let q: Option<Vec<i64>> = res.and_then(|res| {
                    r.clone()
                        .map(|k| {
                            let v = c.floats[k];
                            let q = (v / res).round();
                            ((q * res) as f32 == v as f32 && q.abs() < 1e9).then_some(q as i64)
                        })
                        .collect()
                });
                if res.is_some() && q.is_none() {
                    *fallbacks += 1;
                }
                match q {
                    Some(q) => deltas(&mut col, q.into_iter()),
                    None => {
                        for k in r.clone() {
                            if c.double {
                                col.extend_from_slice(&c.floats[k].to_le_bytes());
                            } else {
                                col.extend_from_slice(&(c.floats[k] as f32).to_le_bytes());
                            }
                        }
                    }
                }
            }
        }
        packed(&mut b, field, &col);
    }
    b
}

/// Message records of `payloads` compressed in chunks of `chunk` bytes.
fn compressed(payloads: &[(u64, Vec<u8>)], level: i32, chunk: usize) -> usize {
    let mut z = zstd::bulk::Compressor::new(level).unwrap();
    let mut buf = Vec::new();
    let mut total = 0;
    let mut flush = |buf: &mut Vec<u8>| {
        if !buf.is_empty() {
            total += z.compress(buf).unwrap().len() + 60;
            buf.clear();
        }
    };
    for (t, p) in payloads {
        buf.push(0x05);
        buf.extend_from_slice(&(22 + p.len() as u64).to_le_bytes());
        buf.extend_from_slice(&0u16.to_le_bytes());
        buf.extend_from_slice(&0u32.to_le_bytes());
        buf.extend_from_slice(&t.to_le_bytes());
        buf.extend_from_slice(&t.to_le_bytes());
        buf.extend_from_slice(p);
        if buf.len() >= chunk {
            flush(&mut buf);
        }
    }
    flush(&mut buf);
    total
}

fn main() {
    let path = std::env::args().nth(1).expect("usage: recording_layouts FILE.mcap");
    let bytes = std::fs::read(&path).expect("read the recording");
    let mut channels: BTreeMap<String, Channel> = BTreeMap::new();
    let mut d = Decoder::new();
    // Every message in file order: (topic, log time, payload), for the
    // whole-file candidates.
    let mut all: Vec<(String, u64, Vec<u8>)> = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        let topic = m.channel.topic.clone();
        all.push((topic.clone(), m.log_time, m.data.to_vec()));
        if !HIGH_RATE.contains(&topic.as_str()) {
            continue;
        }
        let double_tf = topic == "/tf";
        let v = d.value_of(&m.channel, &m.data).expect("decodes");
        let mut leaves = Vec::new();
        flatten("", &v, &mut leaves);
        let ch = channels.entry(topic.clone()).or_default();
        ch.log_ns.push(m.log_time);
        ch.order.push(all.len() as u64);
        ch.raw.push(m.data.to_vec());
        for (name, x) in leaves {
            let n_dict = ch.dict.len() as i64;
            let c = ch.columns.entry(name.clone()).or_default();
            match &x {
                Value::Number(n) if n.is_f64() => {
                    c.kind = Kind::Float;
                    c.floats.push(n.as_f64().unwrap());
                    c.ints.push(0);
                }
                Value::Number(n) => {
                    let i = n.as_i64().unwrap_or(n.as_u64().unwrap_or(0) as i64);
                    c.ints.push(i);
                    c.floats.push(i as f64);
                }
                Value::Bool(b) => {
                    c.ints.push(i64::from(*b));
                    c.floats.push(f64::from(u8::from(*b)));
                }
                Value::String(s) => {
                    let id = *ch.dict.entry(s.clone()).or_insert(n_dict);
                    let c = ch.columns.get_mut(&name).unwrap();
                    c.ints.push(id);
                    c.floats.push(id as f64);
                }
                Value::Null => {
                    c.kind = Kind::Float;
                    c.floats.push(f64::NAN);
                    c.ints.push(0);
                }
                _ => {}
            }
            let c = ch.columns.get_mut(&name).unwrap();
            c.double = (double_tf && (name.starts_with(".translation") || name.starts_with(".rotation")))
                || (topic == "/control" && name == ".phase");
        }
    }
    // A column that was ever a float is a float throughout (an integer-valued
    // float prints without a fraction only as an integer).
    for ch in channels.values_mut() {
        for c in ch.columns.values_mut() {
            if c.kind == Kind::Float {
                for (f, i) in c.floats.iter_mut().zip(&c.ints) {
                    if f.is_nan() && *i != 0 {
                        *f = *i as f64;
                    }
                }
            }
        }
    }
    let candidates: Vec<(String, usize, bool, i32, usize)> = vec![
        ("a".into(), 1, false, 1, 1 << 20),
        ("b10".into(), 10, false, 1, 1 << 20),
        ("b20".into(), 20, false, 1, 1 << 20),
        ("b100".into(), 100, false, 1, 1 << 20),
        ("c10".into(), 10, true, 1, 1 << 20),
        ("c20".into(), 20, true, 1, 1 << 20),
        ("c100".into(), 100, true, 1, 1 << 20),
        ("c20-z3".into(), 20, true, 3, 1 << 20),
        ("c20-4M".into(), 20, true, 1, 4 << 20),
    ];
    print!("{:<28} {:>9}", "channel (MB)", "messages");
    for c in &candidates {
        print!(" {:>8}", c.0);
    }
    println!();
    let mut totals = vec![0usize; candidates.len()];
    let mut fallbacks = 0u64;
    for (topic, ch) in &channels {
        print!("{topic:<28} {:>9}", ch.log_ns.len());
        for (k, (name, n, quantise, level, chunk)) in candidates.iter().enumerate() {
            let payloads: Vec<(u64, Vec<u8>)> = if name == "a" {
                ch.log_ns.iter().copied().zip(ch.raw.iter().cloned()).collect()
            } else {
                (0..ch.log_ns.len())
                    .step_by(*n)
                    .map(|s| {
                        let e = (s + n).min(ch.log_ns.len());
                        (ch.log_ns[s], batch(topic, ch, s..e, *quantise, &mut fallbacks))
                    })
                    .collect()
            };
            let z = compressed(&payloads, *level, *chunk);
            totals[k] += z;
            print!(" {:>8.2}", z as f64 / 1e6);
        }
        println!();
    }
    print!("{:<28} {:>9}", "total", "");
    for t in &totals {
        print!(" {:>8.2}", *t as f64 / 1e6);
    }
    println!();
    println!("batches kept as floats (off the grid): {fallbacks}");
    println!();
    println!("whole file, the channels' messages interleaved as the recorder writes them (MB):");
    // /tf stays one message per sample (Foxglove shows it).
    let whole: Vec<(&str, usize, bool, i32, usize)> = vec![
        ("a", 1, false, 1, 1 << 20),
        ("b10", 10, false, 1, 1 << 20),
        ("b20", 20, false, 1, 1 << 20),
        ("b30", 30, false, 1, 1 << 20),
        ("b50", 50, false, 1, 1 << 20),
        ("b100", 100, false, 1, 1 << 20),
        ("c20", 20, true, 1, 1 << 20),
        ("c50", 50, true, 1, 1 << 20),
        ("b20-z3", 20, false, 3, 1 << 20),
        ("b20-4M", 20, false, 1, 4 << 20),
        ("b50-z3", 50, false, 3, 1 << 20),
    ];
    for (name, n, quantise, level, chunk) in whole {
        let mut next: BTreeMap<&str, usize> = BTreeMap::new();
        let mut open: BTreeMap<&str, usize> = BTreeMap::new();
        let mut out: Vec<(u64, Vec<u8>)> = Vec::new();
        let mut fb = 0;
        for (topic, t, data) in &all {
            let batched = name != "a" && topic != "/tf" && channels.contains_key(topic.as_str());
            if !batched {
                out.push((*t, data.clone()));
                continue;
            }
            let ch = &channels[topic.as_str()];
            let k = next.entry(topic).or_insert(0);
            let start = *open.entry(topic).or_insert(*k);
            *k += 1;
            if *k - start == n || *k == ch.log_ns.len() {
                out.push((ch.log_ns[start], batch(topic, ch, start..*k, quantise, &mut fb)));
                open.insert(topic, *k);
            }
        }
        println!("{name:<8} {:>8.2}", compressed(&out, level, chunk) as f64 / 1e6);
    }
}

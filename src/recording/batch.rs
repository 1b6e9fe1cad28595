//! Batches of samples: the columnar messages (`kneerig.XBatch`,
//! `proto/kneerig/recording.proto`) that carry up to [`BATCH_SAMPLES`]
//! samples of one high-rate channel, written from the samples' own
//! protobuf encoding ([`Batcher`]) and expanded back into it ([`expand`]),
//! sample for sample, so every reader sees one message per sample as the
//! JSON encoding records it.
//!
//! A [`Plan`] maps the sample message's fields (depth first, nested
//! messages flattened as `outer__inner`) to the batch's columns; it is
//! built from the descriptors, so the `.proto` file is the only place the
//! layout is written down.

use crate::recording::pb::{self, Wire, WireError};
use prost_reflect::{DescriptorPool, Kind as PKind, MessageDescriptor};

/// Samples per batch (1 s of a 1 kHz channel; every batch is closed at a
/// chunk flush anyway, at least once a second).
/// Fewer, longer batches are smaller and cheaper to write: the five-cycle
/// DKB's file at zstd −3 is 27.9 MB at 50, 26.9 at 100, 26.3 at 200, 25.9
/// at 400 and 25.6 at 1000, and the recorder's instructions per tick fall
/// by 9 % from 50 to 400 and 1 % more to 1000 (`examples/recorder_replay`).
pub const BATCH_SAMPLES: usize = 1000;

/// The sample schemas recorded in batches, and their batch schemas.
pub const BATCHED: &[(&str, &str)] = &[
    ("kneerig.QuadLoadSample", "kneerig.QuadLoadBatch"),
    ("kneerig.PfLoadSample", "kneerig.PfLoadBatch"),
    ("kneerig.VivoState", "kneerig.VivoStateBatch"),
    ("kneerig.TrackerFrame", "kneerig.TrackerFrameBatch"),
    ("kneerig.DriveFeedback", "kneerig.DriveFeedbackBatch"),
    ("kneerig.Control", "kneerig.ControlBatch"),
    ("kneerig.SimTruth", "kneerig.SimTruthBatch"),
    ("kneerig.JointKinematics", "kneerig.JointKinematicsBatch"),
    ("kneerig.LowestPoints", "kneerig.LowestPointsBatch"),
];

/// The batch schema of sample schema `sample`, if it is batched.
pub fn batch_of(sample: &str) -> Option<&'static str> {
    BATCHED.iter().find(|(s, _)| *s == sample).map(|(_, b)| *b)
}

/// The sample schema of batch schema `batch`, if it is one.
pub fn sample_of(batch: &str) -> Option<&'static str> {
    BATCHED.iter().find(|(_, b)| *b == batch).map(|(s, _)| *s)
}

/// How a column holds a sample's field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Col {
    /// An integer, delta-coded `sint64`.
    Delta,
    /// An enum or bool, packed as it is.
    Varint,
    /// A `float` (NaN when absent, if the field has presence).
    Float,
    /// A `double` (NaN when absent, if the field has presence).
    Double,
    /// A `repeated float`: the samples' vectors one after the other.
    Floats,
    /// A `string`, one element per sample.
    Str,
}

impl Col {
    /// Bytes per value of a column stored in byte planes.
    fn width(self) -> Option<usize> {
        match self {
            Col::Float | Col::Floats => Some(4),
            Col::Double => Some(8),
            _ => None,
        }
    }
}

/// Append `values` (values of `w` bytes, one after another) to `out` in
/// byte planes: byte `j` of value `k` of `n` at `j·n + k`
/// (`proto/kneerig/recording.proto`). `values.len()` is a multiple of `w`.
pub fn to_planes(out: &mut Vec<u8>, values: &[u8], w: usize) {
    let n = values.len() / w;
    let start = out.len();
    out.resize(start + n * w, 0);
    let dst = &mut out[start..];
    if w == 4 {
        // The recorder's case (floats), without bounds checks.
        let (p0, rest) = dst.split_at_mut(n);
        let (p1, rest) = rest.split_at_mut(n);
        let (p2, p3) = rest.split_at_mut(n);
        for ((((v, a), b), c), d) in values.chunks_exact(4).zip(p0).zip(p1).zip(p2).zip(p3) {
            (*a, *b, *c, *d) = (v[0], v[1], v[2], v[3]);
        }
        return;
    }
    for (k, v) in values.chunks_exact(w).enumerate() {
        for (j, &b) in v.iter().enumerate() {
            dst[j * n + k] = b;
        }
    }
}

/// The values of byte planes `planes` (of values of `w` bytes) one after
/// another, into `out` (cleared first); `None` if the length is not a
/// multiple of `w`.
pub fn from_planes(out: &mut Vec<u8>, planes: &[u8], w: usize) -> Option<()> {
    if !planes.len().is_multiple_of(w) {
        return None;
    }
    let n = planes.len() / w;
    out.clear();
    out.resize(planes.len(), 0);
    for (j, plane) in planes.chunks_exact(n.max(1)).enumerate() {
        for (k, &b) in plane.iter().enumerate() {
            out[k * w + j] = b;
        }
    }
    Some(())
}

#[derive(Debug, Clone)]
struct Leaf {
    /// The batch column's field number.
    column: u32,
    col: Col,
    /// The sample field has presence (`optional`).
    presence: bool,
}

/// A field of the sample message.
#[derive(Debug, Clone)]
enum Node {
    /// A scalar field: (sample field number, leaf index).
    Leaf(u32, usize),
    /// A nested message: (sample field number, its fields).
    Message(u32, Level),
}

/// One level of the sample message: its fields in field order, and where
/// each field number's node is.
#[derive(Debug, Clone)]
struct Level {
    nodes: Vec<Node>,
    /// Index into `nodes` by field number ([`NO_NODE`]: no such field).
    by_field: Vec<u8>,
}

/// `Level::by_field`'s mark of a field number the level does not have.
const NO_NODE: u8 = u8::MAX;

/// The layout of one batch schema over its sample schema.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sample message's full name.
    pub sample: String,
    /// The batch message's full name.
    pub batch: String,
    top: Level,
    leaves: Vec<Leaf>,
    /// For a flat sample message (top-level integers, enums, bools, floats
    /// and doubles only, numbers below 64): each leaf's field number. Its
    /// batches keep a row of values per sample ([`Batcher::push_flat`]).
    flat: Option<Vec<u32>>,
}

/// A batch schema that does not fit its sample schema.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("batch schema {batch}: {reason}")]
pub struct PlanError {
    /// The batch schema.
    pub batch: String,
    /// What does not fit.
    pub reason: String,
}

/// Columns a batch may have besides its log times and orders (a push
/// marks the columns it wrote in a `u64`, so at most 64).
const MAX_COLUMNS: usize = 32;

const LOG_TIME: u32 = 1;
const ORDER: u32 = 2;

impl Plan {
    /// The plan of `batch` (a name in [`BATCHED`]) from `pool`, which
    /// defines it and its sample message.
    pub fn new(pool: &DescriptorPool, batch: &str) -> Result<Plan, PlanError> {
        let bad = |reason: String| PlanError {
            batch: batch.to_string(),
            reason,
        };
        let sample = sample_of(batch).ok_or_else(|| bad("not a batch schema".into()))?;
        let bd = pool
            .get_message_by_name(batch)
            .ok_or_else(|| bad("not in the descriptor set".into()))?;
        let sd = pool
            .get_message_by_name(sample)
            .ok_or_else(|| bad(format!("its sample schema {sample} is not in the descriptor set")))?;
        for (n, name) in [(LOG_TIME, "log_time_ns"), (ORDER, "order")] {
            let ok = bd
                .get_field(n)
                .is_some_and(|f| f.name() == name && f.is_list() && f.kind() == PKind::Sint64);
            if !ok {
                return Err(bad(format!("field {n} is not `repeated sint64 {name}`")));
            }
        }
        let mut leaves = Vec::new();
        let top = walk(&sd, &bd, "", &mut leaves).map_err(bad)?;
        if leaves.len() > MAX_COLUMNS {
            return Err(bad(format!("{} columns, more than {MAX_COLUMNS}", leaves.len())));
        }
        if bd.fields().count() != leaves.len() + 2 {
            return Err(bad(format!(
                "{} fields, {} columns of {sample} and the two of every batch",
                bd.fields().count(),
                leaves.len()
            )));
        }
        let flat = top
            .nodes
            .iter()
            .enumerate()
            .map(|(j, n)| match n {
                Node::Leaf(k, i) if *i == j && *k < 64 && !matches!(leaves[*i].col, Col::Str | Col::Floats) => Some(*k),
                _ => None,
            })
            .collect::<Option<Vec<u32>>>()
            .filter(|f| f.len() == leaves.len());
        Ok(Plan {
            sample: sample.to_string(),
            batch: batch.to_string(),
            top,
            leaves,
            flat,
        })
    }
}

fn walk(sd: &MessageDescriptor, bd: &MessageDescriptor, prefix: &str, leaves: &mut Vec<Leaf>) -> Result<Level, String> {
    let mut nodes = Vec::new();
    for f in sd.fields() {
        let name = format!("{prefix}{}", f.name());
        if let PKind::Message(m) = f.kind() {
            if f.is_list() {
                return Err(format!("{name}: a repeated message has no column form"));
            }
            nodes.push(Node::Message(f.number(), walk(&m, bd, &format!("{name}__"), leaves)?));
            continue;
        }
        let col = match (f.kind(), f.is_list()) {
            (PKind::Float, true) => Col::Floats,
            (_, true) => return Err(format!("{name}: only repeated floats have a column form")),
            (PKind::Uint32 | PKind::Uint64, _) => Col::Delta,
            (PKind::Bool | PKind::Enum(_), _) => Col::Varint,
            (PKind::Float, _) => Col::Float,
            (PKind::Double, _) => Col::Double,
            (PKind::String, _) => Col::Str,
            (k, _) => return Err(format!("{name}: a {k:?} field has no column form")),
        };
        let column = bd.get_field_by_name(&name).ok_or_else(|| format!("no column {name}"))?;
        let want = match col {
            Col::Delta => column.kind() == PKind::Sint64 && column.is_list(),
            // Byte planes (`planes`).
            Col::Float | Col::Double | Col::Floats => column.kind() == PKind::Bytes && !column.is_list(),
            _ => column.kind() == f.kind() && column.is_list(),
        };
        if !want {
            return Err(format!(
                "column {name} is not the column form of the sample's field (`bytes` for a float or double, a \
                 repeated field of its type else)"
            ));
        }
        nodes.push(Node::Leaf(f.number(), leaves.len()));
        leaves.push(Leaf {
            column: column.number(),
            col,
            presence: f.supports_presence(),
        });
    }
    let mut by_field = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        let (Node::Leaf(k, _) | Node::Message(k, _)) = n;
        let k = *k as usize;
        if k > 1024 || i >= usize::from(NO_NODE) {
            return Err(format!("field number {k} of {prefix}: too large for the column plan"));
        }
        if by_field.len() <= k {
            by_field.resize(k + 1, NO_NODE);
        }
        by_field[k] = i as u8;
    }
    Ok(Level { nodes, by_field })
}

/// The plans of every batch schema of `proto/` (the recorder's own).
pub fn own_plans() -> Vec<Plan> {
    let pool =
        DescriptorPool::decode(crate::recording::proto::DESCRIPTOR_SET).expect("the built-in descriptor set decodes");
    BATCHED
        .iter()
        .map(|(_, b)| Plan::new(&pool, b).expect("the built-in batch schemas fit their samples"))
        .collect()
}

fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

/// Builds one channel's batch from its samples' protobuf encoding; reused
/// batch after batch, so it allocates nothing once its columns have grown.
///
/// A push stores each value where it will be coded, and the coding is
/// done at [`Batcher::close`], column by column: a `float` or `double`
/// goes straight into its byte planes (a block of `width × stride` bytes,
/// byte `j` of sample `n` at `j·stride + n`, copied out as it is when the
/// batch holds `stride` samples), an integer, enum or bool into a block of
/// `stride` values that are delta- and varint-coded at the close, as are
/// the samples' log times and orders. A flat plan's batch (the loop's
/// 1 kHz channels) keeps a row of values per sample instead, appended as
/// the encoder wrote them into a [`Row`] ([`Batcher::push_flat`]), and its
/// columns are gathered from the rows at the close: per field, one store
/// on the recorder's hot path and a tight loop at the close.
#[derive(Debug, Clone)]
pub struct Batcher {
    plan: Plan,
    /// The columns written as bytes as they come (strings, `repeated
    /// float`).
    cols: Vec<Vec<u8>>,
    /// The plane blocks of the `float` and `double` columns (empty for the
    /// others).
    planes: Vec<Vec<u8>>,
    /// The value blocks of the integer, enum and bool columns (empty for
    /// the others).
    ints: Vec<Vec<u64>>,
    /// The samples' log times (ns) and orders.
    times: Vec<u64>,
    orders: Vec<u64>,
    /// Samples a block holds (grows if a batch is not closed at
    /// [`BATCH_SAMPLES`]).
    stride: usize,
    n: usize,
    /// Where the close codes a column before its length is known.
    scratch: Vec<u8>,
    /// A flat plan's samples, a row of values (integers, floats' and
    /// doubles' bits) per sample in leaf order; `planes` and `ints` are then
    /// one sample's blocks, a row's way in for [`Batcher::push_with`].
    rows: Option<Vec<u64>>,
    /// The row [`Batcher::push_flat`] fills.
    row: Row,
    /// A flat plan's row of defaults: each leaf's [`row_default`] in the
    /// slot of its number, what a row holds for a field its encoder left
    /// out.
    defaults: [u64; 64],
    /// One column of the rows, gathered at the close.
    gather: Vec<u64>,
}

/// One sample of a flat message as its encoder writes it: each field's
/// value (integer, or a float's or double's bits) in the slot of its
/// number, under the wire format's rules (a zero, a `None` left out).
#[derive(Debug, Clone)]
pub struct Row {
    vals: [u64; 64],
    /// Slots written.
    set: u64,
    /// A slot was written twice.
    twice: bool,
    /// A field a row does not hold (a string, a repeated or nested field,
    /// a number from 64 up) was written.
    other: bool,
}

impl Row {
    #[inline]
    fn put(&mut self, field: u32, v: u64) {
        if field >= 64 {
            self.other = true;
            return;
        }
        let bit = 1u64 << field;
        self.twice |= self.set & bit != 0;
        self.set |= bit;
        self.vals[field as usize] = v;
    }
}

impl pb::Out for Row {
    #[inline]
    fn uint(&mut self, field: u32, v: u64) {
        if v != 0 {
            self.put(field, v);
        }
    }
    #[inline]
    fn float(&mut self, field: u32, v: f32) {
        if v.to_bits() != 0 {
            self.put(field, u64::from(v.to_bits()));
        }
    }
    #[inline]
    fn double(&mut self, field: u32, v: f64) {
        if v.to_bits() != 0 {
            self.put(field, v.to_bits());
        }
    }
    #[inline]
    fn optional_double(&mut self, field: u32, v: Option<f64>) {
        if let Some(v) = v {
            self.put(field, v.to_bits());
        }
    }
    #[inline]
    fn optional_float(&mut self, field: u32, v: Option<f32>) {
        if let Some(v) = v {
            self.put(field, u64::from(v.to_bits()));
        }
    }
    fn floats(&mut self, _field: u32, _v: &[f32]) {
        self.other = true;
    }
    fn string(&mut self, _field: u32, _v: &str) {
        self.other = true;
    }
    fn message(&mut self, _field: u32, _body: impl FnOnce(&mut Self)) {
        self.other = true;
    }
}

/// The value a flat plan's row holds for a leaf left out: its default (NaN
/// if it has presence), as `put_leaf` gives it.
fn row_default(leaf: &Leaf) -> u64 {
    match leaf.col {
        Col::Float if leaf.presence => u64::from(f32::NAN.to_bits()),
        Col::Double if leaf.presence => f64::NAN.to_bits(),
        _ => 0,
    }
}

impl Batcher {
    /// An empty batch of `plan`.
    pub fn new(plan: Plan) -> Self {
        let flat = plan.flat.is_some();
        Self::with_rows(plan, flat)
    }

    /// An empty batch of `plan`, keeping rows (a flat plan's way; only a
    /// flat plan can) or not.
    fn with_rows(plan: Plan, rows: bool) -> Self {
        let k = plan.leaves.len();
        let rows = (rows && plan.flat.is_some()).then(|| Vec::with_capacity(k * BATCH_SAMPLES));
        // A flat plan's blocks hold one sample.
        let stride = if rows.is_some() { 1 } else { BATCH_SAMPLES };
        let planes = plan
            .leaves
            .iter()
            .map(|l| vec![0u8; plane_width(l.col) * stride])
            .collect();
        let ints = plan
            .leaves
            .iter()
            .map(|l| vec![0u64; if is_int(l.col) { stride } else { 0 }])
            .collect();
        let mut defaults = [0u64; 64];
        if let Some(flat) = &plan.flat {
            for (&f, leaf) in flat.iter().zip(&plan.leaves) {
                defaults[f as usize] = row_default(leaf);
            }
        }
        Batcher {
            defaults,
            plan,
            cols: vec![Vec::new(); k],
            planes,
            ints,
            times: vec![0; BATCH_SAMPLES],
            orders: vec![0; BATCH_SAMPLES],
            stride,
            n: 0,
            scratch: Vec::with_capacity(1024),
            rows,
            gather: Vec::with_capacity(BATCH_SAMPLES),
            row: Row {
                vals: [0; 64],
                set: 0,
                twice: false,
                other: false,
            },
        }
    }

    /// Samples in the open batch.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the open batch holds no sample.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Add one sample (`sample`: its protobuf message) logged at `log_ns`,
    /// the recording's `order`-th message.
    pub fn push(&mut self, log_ns: u64, order: u64, sample: &[u8]) -> Result<(), WireError> {
        let mut read = Ok(());
        self.push_with(log_ns, order, |c| {
            read = c.replay(sample);
            true
        })?;
        read
    }

    /// Add one record's sample of a flat plan: `encode` writes its fields
    /// into a [`Row`] (`proto::encode_into`), a slot per field number, and
    /// the row is appended as it is; the columns are made from the rows at
    /// the close. The batch is bit for bit the one [`Batcher::push_with`]
    /// builds. `None`, with nothing added, if the plan is not flat (use
    /// [`Batcher::push_with`]); `Some(Ok(false))`, with nothing added, if
    /// `encode` has no fields for it; an error if it wrote a field twice
    /// or one a flat sample does not have.
    pub fn push_flat(
        &mut self,
        log_ns: u64,
        order: u64,
        encode: impl FnOnce(&mut Row) -> bool,
    ) -> Option<Result<bool, WireError>> {
        self.rows.as_ref()?;
        if self.n == self.times.len() {
            self.grow();
        }
        let row = &mut self.row;
        row.set = 0;
        row.twice = false;
        row.other = false;
        if !encode(row) {
            return Some(Ok(false));
        }
        if row.twice || row.other {
            return Some(Err(WireError {
                at: 0,
                what: "each field of a flat sample once (the recorder's encoders write a field once)",
            }));
        }
        let (Some(rows), Some(flat)) = (self.rows.as_mut(), self.plan.flat.as_deref()) else {
            return Some(Err(WireError {
                at: 0,
                what: "rows of a plan that is not flat",
            }));
        };
        // A slot the encoder left out holds its leaf's default.
        let (set, vals, defaults) = (row.set, &row.vals, &self.defaults);
        rows.extend(flat.iter().map(|&k| {
            let k = k as usize & 63;
            if set >> k & 1 != 0 { vals[k] } else { defaults[k] }
        }));
        self.times[self.n] = log_ns;
        self.orders[self.n] = order;
        self.n += 1;
        Some(Ok(true))
    }

    /// Add one record's sample straight into the columns: `encode` writes
    /// its fields into them (`proto::encode_into`) under the wire
    /// format's rules, with no message in between; the batch is bit for
    /// bit the one [`Batcher::push`] of the encoded sample builds.
    /// `Ok(false)`, with nothing added, if `encode` has no fields for it.
    pub fn push_with(
        &mut self,
        log_ns: u64,
        order: u64,
        encode: impl FnOnce(&mut Columns<'_>) -> bool,
    ) -> Result<bool, WireError> {
        if self.n == self.times.len() {
            self.grow();
        }
        let flat = self.rows.is_some();
        let Batcher {
            plan,
            cols,
            planes,
            ints,
            stride,
            n,
            ..
        } = self;
        // A flat plan's sample goes into its one-sample blocks first.
        let n = if flat { 0 } else { *n };
        let mut c = Columns {
            level: &plan.top,
            leaves: &plan.leaves,
            cols,
            planes,
            ints,
            stride: *stride,
            n,
            seen: 0,
            twice: false,
        };
        if !encode(&mut c) {
            return Ok(false);
        }
        let (seen, twice) = (c.seen, c.twice);
        if twice {
            return Err(WireError {
                at: 0,
                what: "each field once in a sample (the recorder's encoders write a field once)",
            });
        }
        // The fields the encoder left out (at their default), lowest first.
        let mut missing = !seen & ((1u64 << plan.leaves.len()) - 1);
        while missing != 0 {
            let i = missing.trailing_zeros() as usize;
            let at = Slot {
                plane: &mut planes[i],
                ints: &mut ints[i],
                stride: *stride,
                n,
            };
            put_leaf(&plan.leaves[i], &mut cols[i], at, None);
            missing &= missing - 1;
        }
        if let Some(rows) = self.rows.as_mut() {
            for ((leaf, p), v) in self.plan.leaves.iter().zip(&self.planes).zip(&self.ints) {
                rows.push(match leaf.col {
                    Col::Float => u64::from(u32::from_le_bytes(p[..4].try_into().expect("4 bytes"))),
                    Col::Double => u64::from_le_bytes(p[..8].try_into().expect("8 bytes")),
                    _ => v[0],
                });
            }
        }
        self.times[self.n] = log_ns;
        self.orders[self.n] = order;
        self.n += 1;
        Ok(true)
    }

    /// Twice the samples per block, the planes moved to their new places
    /// (a batch not closed at [`BATCH_SAMPLES`]).
    fn grow(&mut self) {
        let len = self.times.len() * 2;
        self.times.resize(len, 0);
        self.orders.resize(len, 0);
        if self.rows.is_some() {
            // Rows grow as they come; the one-sample blocks stay.
            return;
        }
        let (old, new) = (self.stride, self.stride * 2);
        for (l, p) in self.plan.leaves.iter().zip(&mut self.planes) {
            let w = plane_width(l.col);
            let mut q = vec![0u8; w * new];
            for j in 0..w {
                q[j * new..j * new + old].copy_from_slice(&p[j * old..(j + 1) * old]);
            }
            *p = q;
        }
        for v in self.ints.iter_mut().filter(|v| !v.is_empty()) {
            v.resize(new, 0);
        }
        self.stride = new;
    }

    /// Close the batch: its message into `out` (cleared first), and its
    /// first sample's log time and order; `None` (and `out` untouched) if
    /// it holds no sample.
    pub fn close(&mut self, out: &mut Vec<u8>) -> Option<(u64, u64)> {
        let (n, stride) = (self.n, self.stride);
        if n == 0 {
            return None;
        }
        let first = (self.times[0], self.orders[0]);
        out.clear();
        let scratch = &mut self.scratch;
        put_deltas(out, scratch, LOG_TIME, &self.times[..n]);
        put_deltas(out, scratch, ORDER, &self.orders[..n]);
        if let Some(rows) = self.rows.as_mut() {
            close_rows(out, scratch, &mut self.gather, &self.plan.leaves, rows, n);
            rows.clear();
            self.n = 0;
            return Some(first);
        }
        for (((leaf, c), p), v) in self
            .plan
            .leaves
            .iter()
            .zip(&mut self.cols)
            .zip(&self.planes)
            .zip(&self.ints)
        {
            match leaf.col {
                Col::Float | Col::Double => {
                    // Every sample has a value (its default if left out).
                    let w = plane_width(leaf.col);
                    pb::key_len(out, leaf.column, w * n);
                    if n == stride {
                        out.extend_from_slice(p);
                    } else {
                        for plane in p.chunks_exact(stride) {
                            out.extend_from_slice(&plane[..n]);
                        }
                    }
                }
                Col::Floats => {
                    if !c.is_empty() {
                        pb::key_len(out, leaf.column, c.len());
                        to_planes(out, c, 4);
                    }
                }
                Col::Str => out.extend_from_slice(c),
                Col::Delta => put_deltas(out, scratch, leaf.column, &v[..n]),
                Col::Varint => put_varints(out, scratch, leaf.column, &v[..n]),
            }
            c.clear();
        }
        self.n = 0;
        Some(first)
    }
}

/// A flat plan's columns from its `n` rows (`leaves.len()` values each),
/// column after column in leaf order, as the blocks of the other plans
/// give them.
fn close_rows(
    out: &mut Vec<u8>,
    scratch: &mut Vec<u8>,
    gather: &mut Vec<u64>,
    leaves: &[Leaf],
    rows: &[u64],
    n: usize,
) {
    let width = leaves.len();
    for (c, leaf) in leaves.iter().enumerate() {
        gather.clear();
        gather.extend(rows.chunks_exact(width).map(|r| r[c]));
        match leaf.col {
            Col::Float | Col::Double => {
                let w = plane_width(leaf.col);
                pb::key_len(out, leaf.column, w * n);
                for j in 0..w {
                    out.extend(gather.iter().map(|&v| (v >> (8 * j)) as u8));
                }
            }
            Col::Delta => put_deltas(out, scratch, leaf.column, gather),
            _ => put_varints(out, scratch, leaf.column, gather),
        }
    }
}

/// `values` as a packed `sint64` field `field` of their differences
/// (zigzag varints, the first from 0), coded in `scratch` first.
fn put_deltas(out: &mut Vec<u8>, scratch: &mut Vec<u8>, field: u32, values: &[u64]) {
    let buf = room(scratch, values.len());
    let (mut at, mut prev) = (0, 0i64);
    for &x in values {
        at = varint_at(buf, at, zigzag((x as i64).wrapping_sub(prev)));
        prev = x as i64;
    }
    pb::key_len(out, field, at);
    out.extend_from_slice(&buf[..at]);
}

/// `values` as a packed varint field `field`, coded in `scratch` first.
fn put_varints(out: &mut Vec<u8>, scratch: &mut Vec<u8>, field: u32, values: &[u64]) {
    let buf = room(scratch, values.len());
    let mut at = 0;
    for &v in values {
        at = varint_at(buf, at, v);
    }
    pb::key_len(out, field, at);
    out.extend_from_slice(&buf[..at]);
}

/// `scratch` as a buffer with room for `n` varints (it keeps its length
/// from close to close, so it is only zeroed when it grows).
fn room(scratch: &mut Vec<u8>, n: usize) -> &mut [u8] {
    let need = n * 10;
    if scratch.len() < need {
        scratch.resize(need, 0);
    }
    scratch
}

/// Code `v` as a varint at `buf[at..]` (room for ten bytes) and return
/// where it ends: `pb::varint`'s bytes, with an index in a slice instead
/// of a push per byte.
#[inline]
fn varint_at(buf: &mut [u8], mut at: usize, mut v: u64) -> usize {
    while v >= 0x80 {
        buf[at] = (v as u8) | 0x80;
        v >>= 7;
        at += 1;
    }
    buf[at] = v as u8;
    at + 1
}

/// Bytes per sample of a column written into byte planes as it goes
/// (`float`, `double`); 0 for the others.
fn plane_width(col: Col) -> usize {
    match col {
        Col::Float => 4,
        Col::Double => 8,
        _ => 0,
    }
}

/// Whether a column's values are kept as integers until the close.
fn is_int(col: Col) -> bool {
    matches!(col, Col::Delta | Col::Varint)
}

/// Where a sample's value of a plane or integer column goes: sample `n` of
/// blocks `stride` values long.
struct Slot<'p> {
    plane: &'p mut [u8],
    ints: &'p mut [u64],
    stride: usize,
    n: usize,
}

impl Slot<'_> {
    /// Byte `j` of `bytes` to byte `j` of the sample in plane `j`.
    #[inline]
    fn put<const W: usize>(self, bytes: [u8; W]) {
        let Slot { plane, stride, n, .. } = self;
        for (j, b) in bytes.into_iter().enumerate() {
            plane[j * stride + n] = b;
        }
    }

    /// The sample's integer.
    #[inline]
    fn int(self, v: u64) {
        self.ints[self.n] = v;
    }
}

/// One sample's fields going straight into a batch's columns
/// ([`Batcher::push_with`]): an encoder's field calls, by field number,
/// through nested messages, to their leaves.
pub struct Columns<'a> {
    /// The message level being written (the sample, or a nested message).
    level: &'a Level,
    leaves: &'a [Leaf],
    cols: &'a mut [Vec<u8>],
    planes: &'a mut [Vec<u8>],
    ints: &'a mut [Vec<u64>],
    stride: usize,
    /// The sample's index in the batch.
    n: usize,
    /// Leaves written.
    seen: u64,
    /// A leaf was written twice.
    twice: bool,
}

impl<'a> Columns<'a> {
    /// The node of field `k` at this level, if the plan has it.
    #[inline]
    fn find(&self, k: u32) -> Option<&'a Node> {
        let level = self.level;
        let i = *level.by_field.get(k as usize)?;
        level.nodes.get(usize::from(i))
    }

    /// The leaf of field `k` at this level, marked written.
    #[inline]
    fn leaf(&mut self, k: u32) -> Option<usize> {
        match self.find(k) {
            Some(Node::Leaf(_, i)) => {
                let bit = 1u64 << *i;
                self.twice |= self.seen & bit != 0;
                self.seen |= bit;
                Some(*i)
            }
            _ => None,
        }
    }

    /// Sample `n`'s place in column `i`'s blocks.
    #[inline]
    fn slot(&mut self, i: usize) -> Slot<'_> {
        Slot {
            plane: &mut self.planes[i],
            ints: &mut self.ints[i],
            stride: self.stride,
            n: self.n,
        }
    }

    /// Value `v` of leaf `i`, through `put_leaf`.
    fn put_at(&mut self, i: usize, v: Wire<'_>) {
        let at = Slot {
            plane: &mut self.planes[i],
            ints: &mut self.ints[i],
            stride: self.stride,
            n: self.n,
        };
        put_leaf(&self.leaves[i], &mut self.cols[i], at, Some(v));
    }

    #[inline]
    fn put(&mut self, k: u32, v: Wire<'_>) {
        if let Some(i) = self.leaf(k) {
            self.put_at(i, v);
        }
    }

    /// A float or double `v` (`bytes`, little-endian) of field `k`: into
    /// its planes when the column is a `col` (the encoders' case; the
    /// bytes `put_leaf` writes), else through `put_leaf`. One
    /// well-predicted compare instead of `put_leaf`'s dispatch on the
    /// column and the wire type, per field of every sample.
    #[inline]
    fn fixed<const W: usize>(&mut self, k: u32, col: Col, bytes: [u8; W], v: Wire<'_>) {
        if let Some(i) = self.leaf(k) {
            if self.leaves[i].col == col {
                self.slot(i).put(bytes);
            } else {
                self.put_at(i, v);
            }
        }
    }

    /// `body` on the nested message of field `k` (a message the plan does
    /// not have: its fields go nowhere).
    fn within<R>(&mut self, k: u32, body: impl FnOnce(&mut Self) -> R) -> R {
        let level = self.level;
        self.level = match self.find(k) {
            Some(Node::Message(_, sub)) => sub,
            _ => &EMPTY_LEVEL,
        };
        let r = body(self);
        self.level = level;
        r
    }

    /// A sample's protobuf message `data` into the columns, field by field
    /// as its encoder wrote it.
    fn replay(&mut self, data: &[u8]) -> Result<(), WireError> {
        for f in pb::fields(data) {
            let (k, v) = f?;
            match (self.find(k), v) {
                (Some(Node::Message(..)), Wire::Len(b)) => self.within(k, |c| c.replay(b))?,
                (Some(Node::Leaf(..)), v) => self.put(k, v),
                _ => {}
            }
        }
        Ok(())
    }
}

impl pb::Out for Columns<'_> {
    #[inline]
    fn uint(&mut self, field: u32, v: u64) {
        // A zero is left out as the wire format leaves it out (its column
        // gets the default when the sample ends).
        if v != 0
            && let Some(i) = self.leaf(field)
        {
            if is_int(self.leaves[i].col) {
                // `put_leaf`'s integer case, without its dispatch.
                self.slot(i).int(v);
            } else {
                self.put_at(i, Wire::Varint(v));
            }
        }
    }
    #[inline]
    fn float(&mut self, field: u32, v: f32) {
        if v.to_bits() != 0 {
            self.fixed(field, Col::Float, v.to_le_bytes(), Wire::Fixed32(v.to_bits()));
        }
    }
    #[inline]
    fn double(&mut self, field: u32, v: f64) {
        if v.to_bits() != 0 {
            self.fixed(field, Col::Double, v.to_le_bytes(), Wire::Fixed64(v.to_bits()));
        }
    }
    fn optional_double(&mut self, field: u32, v: Option<f64>) {
        if let Some(v) = v {
            self.fixed(field, Col::Double, v.to_le_bytes(), Wire::Fixed64(v.to_bits()));
        }
    }
    fn optional_float(&mut self, field: u32, v: Option<f32>) {
        if let Some(v) = v {
            self.fixed(field, Col::Float, v.to_le_bytes(), Wire::Fixed32(v.to_bits()));
        }
    }
    fn floats(&mut self, field: u32, v: &[f32]) {
        if v.is_empty() {
            return;
        }
        if let Some(i) = self.leaf(field)
            && self.leaves[i].col == Col::Floats
        {
            let c = &mut self.cols[i];
            for x in v {
                c.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    fn string(&mut self, field: u32, v: &str) {
        if !v.is_empty() {
            self.put(field, Wire::Len(v.as_bytes()));
        }
    }
    fn message(&mut self, field: u32, body: impl FnOnce(&mut Self)) {
        self.within(field, body)
    }
}

/// The level of a message the plan does not have.
static EMPTY_LEVEL: Level = Level {
    nodes: Vec::new(),
    by_field: Vec::new(),
};

/// One sample's value of `leaf` (`None`: the field left out, its default)
/// appended to its column `c`, or put in its blocks at `at` (`float`,
/// `double`, integers).
#[inline]
fn put_leaf(leaf: &Leaf, c: &mut Vec<u8>, at: Slot<'_>, v: Option<Wire<'_>>) {
    match leaf.col {
        Col::Delta | Col::Varint => at.int(v.map_or(0, Wire::uint)),
        Col::Float => {
            let bits = match v {
                Some(Wire::Fixed32(b)) => b,
                _ if leaf.presence => f32::NAN.to_bits(),
                _ => 0,
            };
            at.put(bits.to_le_bytes());
        }
        Col::Double => {
            let bits = match v {
                Some(Wire::Fixed64(b)) => b,
                _ if leaf.presence => f64::NAN.to_bits(),
                _ => 0,
            };
            at.put(bits.to_le_bytes());
        }
        Col::Floats => {
            if let Some(Wire::Len(b)) = v {
                c.extend_from_slice(b);
            }
        }
        Col::Str => {
            let s = v.map_or(&[][..], Wire::bytes);
            pb::varint(c, u64::from(leaf.column << 3 | 2));
            pb::varint(c, s.len() as u64);
            c.extend_from_slice(s);
        }
    }
}

/// A column of a batch being expanded: its bytes and a cursor.
#[derive(Default, Clone, Copy)]
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    prev: i64,
    /// Bytes per sample (fixed-width columns).
    width: usize,
}

/// Expand `batch` (a message of `plan`'s batch schema) into its samples:
/// `f(log_ns, order, sample)` with each sample's protobuf message as the
/// recorder encodes it one sample a message (fields at their default left
/// out, a NaN of an `optional` field as no field).
pub fn expand(
    plan: &Plan,
    batch: &[u8],
    buf: &mut Vec<u8>,
    mut f: impl FnMut(u64, u64, &[u8]),
) -> Result<(), WireError> {
    let mut times: &[u8] = &[];
    let mut orders: &[u8] = &[];
    let mut raw: Vec<&[u8]> = vec![&[]; plan.leaves.len()];
    let mut strings: Vec<Vec<&[u8]>> = vec![Vec::new(); plan.leaves.len()];
    for field in pb::fields(batch) {
        let (k, v) = field?;
        match k {
            LOG_TIME => times = v.bytes(),
            ORDER => orders = v.bytes(),
            _ => {
                if let Some(i) = plan.leaves.iter().position(|l| l.column == k) {
                    if plan.leaves[i].col == Col::Str {
                        strings[i].push(v.bytes());
                    } else {
                        raw[i] = v.bytes();
                    }
                }
            }
        }
    }
    // The byte-plane columns back as values one after another.
    let mut values: Vec<Vec<u8>> = vec![Vec::new(); plan.leaves.len()];
    for ((l, r), v) in plan.leaves.iter().zip(&raw).zip(&mut values) {
        if let Some(w) = l.col.width() {
            from_planes(v, r, w).ok_or(WireError {
                at: 0,
                what: "a float or double column whose length is not a whole number of values",
            })?;
        }
    }
    let mut cols: Vec<Cursor<'_>> = plan
        .leaves
        .iter()
        .zip(&raw)
        .zip(&values)
        .map(|((l, r), v)| Cursor {
            bytes: if l.col.width().is_some() { v } else { r },
            ..Cursor::default()
        })
        .collect();
    let mut log = Vec::with_capacity(BATCH_SAMPLES);
    let (mut at, mut prev) = (0, 0i64);
    while at < times.len() {
        prev = prev.wrapping_add(unzigzag(pb::read_varint(times, &mut at)?));
        log.push(prev as u64);
    }
    let n = log.len();
    let short = |what| WireError { at: 0, what };
    for (c, l) in cols.iter_mut().zip(&plan.leaves) {
        c.width = match l.col {
            Col::Float => 4,
            Col::Double => 8,
            Col::Floats => c.bytes.len() / n.max(1),
            _ => 0,
        };
        if c.width > 0 && c.bytes.len() != c.width * n {
            return Err(short("a column of another length than the batch's log times"));
        }
    }
    let (mut at, mut order) = (0, 0i64);
    for (k, &t) in log.iter().enumerate() {
        order = order.wrapping_add(unzigzag(pb::read_varint(orders, &mut at)?));
        buf.clear();
        write_sample(&plan.top.nodes, &plan.leaves, &mut cols, &strings, k, buf)?;
        f(t, order as u64, buf);
    }
    Ok(())
}

/// The next sample's bytes of a fixed-width column.
fn fixed<'a>(c: &mut Cursor<'a>) -> &'a [u8] {
    let s = &c.bytes[c.at..c.at + c.width];
    c.at += c.width;
    s
}

fn write_sample(
    nodes: &[Node],
    leaves: &[Leaf],
    cols: &mut [Cursor<'_>],
    strings: &[Vec<&[u8]>],
    k: usize,
    b: &mut Vec<u8>,
) -> Result<(), WireError> {
    let mut err = None;
    for n in nodes {
        match n {
            Node::Message(num, sub) => pb::message(b, *num, |b| {
                if let Err(e) = write_sample(&sub.nodes, leaves, cols, strings, k, b) {
                    err = Some(e);
                }
            }),
            Node::Leaf(num, i) => {
                let (l, c) = (&leaves[*i], &mut cols[*i]);
                match l.col {
                    Col::Delta => {
                        c.prev = c.prev.wrapping_add(unzigzag(pb::read_varint(c.bytes, &mut c.at)?));
                        pb::uint(b, *num, c.prev as u64);
                    }
                    Col::Varint => pb::uint(b, *num, pb::read_varint(c.bytes, &mut c.at)?),
                    Col::Float => {
                        let v = f32::from_le_bytes(fixed(c).try_into().expect("4 bytes"));
                        if l.presence {
                            pb::optional_float(b, *num, (!v.is_nan()).then_some(v));
                        } else {
                            pb::float(b, *num, v);
                        }
                    }
                    Col::Double => {
                        let v = f64::from_le_bytes(fixed(c).try_into().expect("8 bytes"));
                        if l.presence {
                            pb::optional_double(b, *num, (!v.is_nan()).then_some(v));
                        } else {
                            pb::double(b, *num, v);
                        }
                    }
                    Col::Floats => {
                        pb::bytes(b, *num, fixed(c));
                    }
                    Col::Str => {
                        let s = strings[*i].get(k).ok_or(WireError {
                            at: 0,
                            what: "a string column shorter than the batch",
                        })?;
                        pb::bytes(b, *num, s);
                    }
                }
            }
        }
    }
    err.map_or(Ok(()), Err)
}

/// A batch's sample count and its first and last samples' log times (ns),
/// from its `log_time_ns` column alone (for `inspect`).
pub fn times(batch: &[u8]) -> Result<(u64, u64, u64), WireError> {
    for field in pb::fields(batch) {
        let (k, v) = field?;
        if k == LOG_TIME {
            let b = v.bytes();
            let (mut at, mut t, mut n, mut first) = (0, 0i64, 0u64, None);
            while at < b.len() {
                t = t.wrapping_add(unzigzag(pb::read_varint(b, &mut at)?));
                first.get_or_insert(t as u64);
                n += 1;
            }
            return Ok((n, first.unwrap_or(0), t as u64));
        }
    }
    Ok((0, 0, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::proto;
    use crate::recording::record::{ControlRecord, Record};

    #[test]
    fn every_batch_schema_fits_its_sample_schema() {
        let plans = own_plans();
        assert_eq!(plans.len(), BATCHED.len());
        for p in &plans {
            assert!(!p.leaves.is_empty(), "{}", p.batch);
        }
    }

    /// The records of every batched schema, written straight into the
    /// columns, make the same batch, byte for byte, as their encoded
    /// messages pushed one by one (defaults, −0.0, NaN, unset optionals,
    /// empty and full vectors, nested messages).
    #[test]
    fn records_into_the_columns_make_the_batch_their_messages_make() {
        use crate::backend::{RigEvent, Truth};
        use crate::recording::record::{ShadowKinematics, ShadowLowest, ShadowRecord};
        use firmware_protocol::{
            DriveFeedback, JointCoords, PfLoadSample, Pose, QuadLoadSample, RigidBody, TrackerFrame, VivoState, Wrench,
        };
        let f = |k: u64, x: f64| {
            if k.is_multiple_of(3) {
                -0.0
            } else if k == 4 {
                f32::NAN
            } else {
                (x * k as f64) as f32
            }
        };
        let coords = |k: u64| JointCoords {
            flexion_deg: f(k, 1.5),
            varus_deg: 0.0,
            internal_deg: f(k, -0.25),
            ml_mm: f(k, 2.0),
            ap_mm: f(k, -3.0),
            si_mm: f(k, 0.125),
        };
        let records = |k: u64| -> Vec<Record> {
            let t_us = 1000 * k + 7;
            vec![
                Record::Rig(
                    RigEvent::Quad(QuadLoadSample {
                        seq: k as u32,
                        t_us,
                        force_n: f(k, 100.0),
                    }),
                    t_us,
                ),
                Record::Rig(
                    RigEvent::Pf(PfLoadSample {
                        seq: 0,
                        t_us,
                        ml_n: f(k, 1.0),
                        ap_n: f(k, 2.0),
                        si_n: 0.0,
                    }),
                    t_us,
                ),
                Record::Rig(
                    RigEvent::Vivo(VivoState {
                        seq: k as u32,
                        t_us,
                        tibial_load: Wrench {
                            fx_n: f(k, 1.0),
                            fz_n: f(k, -200.0),
                            ..Wrench::default()
                        },
                        kinematics: coords(k),
                    }),
                    t_us,
                ),
                Record::Rig(
                    RigEvent::Tracker(TrackerFrame {
                        frame: k as u32,
                        t_us,
                        body: RigidBody::ALL[(k % 3) as usize],
                        visible: k != 2,
                        pose: Pose {
                            q_wxyz: [1.0, 0.0, f(k, 0.01), 0.0],
                            t_mm: [f(k, 10.0), 0.0, -5.0],
                        },
                        rms_mm: f(k, 0.05),
                    }),
                    t_us,
                ),
                Record::Rig(
                    RigEvent::Drive(DriveFeedback {
                        t_us,
                        position_mm: f(k, 3.0),
                        velocity_mm_s: f(k, -1.0),
                        torque_nm: 0.0,
                        statusword: if k == 1 { 0 } else { 0x0637 },
                    }),
                    t_us,
                ),
                Record::Control(ControlRecord {
                    t_us,
                    tick: k,
                    phase: (k % 2 == 1).then_some(0.1 * k as f64),
                    setpoint_n: 10.0 - 3.0 * k as f64,
                    measured_n: if k == 4 { f64::NAN } else { -0.0 },
                    saturated: k == 2,
                    enabled: k > 1,
                    ..ControlRecord::default()
                }),
                Record::Truth(Truth {
                    t_us,
                    quad_tension_n: 100.0 * k as f64,
                    pf_force_n: [0.0, -1.0, k as f64],
                    tf_compression_n: k.is_multiple_of(2).then_some(200.0),
                    ..Truth::default()
                }),
                Record::Shadow(ShadowRecord::TfKinematics(ShadowKinematics {
                    t_us,
                    frame: k as u32,
                    body: if k == 3 { "" } else { "tibia" },
                    relative_to: "femur",
                    coords: coords(k),
                })),
                Record::Shadow(ShadowRecord::Lowest(ShadowLowest {
                    t_us,
                    frame: k as u32,
                    medial_mm: [1.0, -0.0, k as f64],
                    lateral_mm: [0.0; 3],
                    axial_rotation_deg: -(k as f64),
                })),
            ]
        };
        let plans = own_plans();
        let schema = |r: &Record| -> &'static str {
            match r {
                Record::Rig(RigEvent::Quad(_), _) => "kneerig.QuadLoadBatch",
                Record::Rig(RigEvent::Pf(_), _) => "kneerig.PfLoadBatch",
                Record::Rig(RigEvent::Vivo(_), _) => "kneerig.VivoStateBatch",
                Record::Rig(RigEvent::Tracker(_), _) => "kneerig.TrackerFrameBatch",
                Record::Rig(RigEvent::Drive(_), _) => "kneerig.DriveFeedbackBatch",
                Record::Control(_) => "kneerig.ControlBatch",
                Record::Truth(_) => "kneerig.SimTruthBatch",
                Record::Shadow(ShadowRecord::TfKinematics(_)) => "kneerig.JointKinematicsBatch",
                _ => "kneerig.LowestPointsBatch",
            }
        };
        let (mut tested, mut flat) = (std::collections::BTreeSet::new(), std::collections::BTreeSet::new());
        for i in 0..records(0).len() {
            let name = schema(&records(0)[i]);
            let plan = plans.iter().find(|p| p.batch == name).unwrap().clone();
            let (mut direct, mut via_wire) = (Batcher::new(plan.clone()), Batcher::new(plan.clone()));
            // A flat plan's rows, filled by `push_flat` (the recorder's
            // way), against its samples in blocks as the other plans keep
            // them.
            let (mut rows, mut blocks) = (Batcher::new(plan.clone()), Batcher::with_rows(plan.clone(), false));
            for k in 0..7u64 {
                let r = records(k).swap_remove(i);
                let mut m = Vec::new();
                assert!(proto::encode_record(&r, &mut m));
                via_wire.push(k * 10, k, &m).unwrap();
                assert!(direct.push_with(k * 10, k, |c| proto::encode_into(&r, c)).unwrap());
                assert!(blocks.push_with(k * 10, k, |c| proto::encode_into(&r, c)).unwrap());
                match rows.push_flat(k * 10, k, |row| proto::encode_into(&r, row)) {
                    Some(added) => assert!(added.unwrap()),
                    None => assert!(rows.push_with(k * 10, k, |c| proto::encode_into(&r, c)).unwrap()),
                }
            }
            let (mut a, mut b, mut c, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            assert_eq!(direct.close(&mut a), via_wire.close(&mut b));
            assert_eq!(a, b, "{name}");
            assert_eq!(rows.close(&mut c), blocks.close(&mut d));
            assert_eq!(c, d, "{name}: rows and blocks");
            assert_eq!(a, c, "{name}");
            if plan.flat.is_some() {
                flat.insert(name);
            }
            tested.insert(name);
        }
        assert_eq!(tested.len(), BATCHED.len(), "every batched schema: {tested:?}");
        // The loop's 1 kHz channels are flat (the recorder's fast way).
        for name in [
            "kneerig.QuadLoadBatch",
            "kneerig.PfLoadBatch",
            "kneerig.DriveFeedbackBatch",
            "kneerig.ControlBatch",
        ] {
            assert!(flat.contains(name), "{name} is not flat: {flat:?}");
        }
        // A record without a protobuf form adds nothing.
        let plan = plans
            .iter()
            .find(|p| p.batch == "kneerig.ControlBatch")
            .unwrap()
            .clone();
        let mut b = Batcher::new(plan);
        let ev = Record::Timing(Default::default());
        assert!(!b.push_with(0, 0, |c| proto::encode_into(&ev, c)).unwrap());
        assert!(b.is_empty());
    }

    /// Byte planes: byte `j` of value `k` of `n` at `j·n + k`, for floats
    /// and doubles, and back.
    #[test]
    fn byte_planes_put_byte_j_of_value_k_at_j_n_plus_k() {
        let floats: Vec<u8> = (0u8..12).collect();
        let mut out = vec![0xAA];
        to_planes(&mut out, &floats, 4);
        assert_eq!(out, [0xAA, 0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11]);
        let mut back = Vec::new();
        from_planes(&mut back, &out[1..], 4).unwrap();
        assert_eq!(back, floats);
        let doubles: Vec<u8> = (0u8..16).collect();
        let mut out = Vec::new();
        to_planes(&mut out, &doubles, 8);
        assert_eq!(out, [0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15]);
        from_planes(&mut back, &out, 8).unwrap();
        assert_eq!(back, doubles);
        assert!(from_planes(&mut back, &[1, 2, 3], 4).is_none());
        from_planes(&mut back, &[], 4).unwrap();
        assert!(back.is_empty());
    }

    /// A closed batch holds its float and double columns in byte planes
    /// (what `tests/recording_protobuf.py` reads back by the `.proto`'s
    /// rules), its integer columns delta-coded.
    #[test]
    fn a_closed_batch_holds_its_float_columns_in_byte_planes() {
        let plan = own_plans()
            .into_iter()
            .find(|p| p.batch == "kneerig.ControlBatch")
            .unwrap();
        let mut b = Batcher::new(plan);
        let (setpoints, phases) = ([1.5f32, -2.25, 1e-3], [Some(0.25f64), None, Some(-7.0)]);
        for k in 0..3 {
            let r = Record::Control(ControlRecord {
                t_us: 1000 * k as u64,
                tick: k as u64,
                phase: phases[k],
                setpoint_n: f64::from(setpoints[k]),
                ..ControlRecord::default()
            });
            assert!(b.push_with(k as u64, k as u64, |c| proto::encode_into(&r, c)).unwrap());
        }
        let mut msg = Vec::new();
        b.close(&mut msg).unwrap();
        let column = |n: u32| {
            pb::fields(&msg)
                .map(|f| f.unwrap())
                .find(|(k, _)| *k == n)
                .map(|(_, v)| v.bytes().to_vec())
                .unwrap()
        };
        // `setpoint_n` (7): float planes.
        let values: Vec<[u8; 4]> = setpoints.iter().map(|v| v.to_le_bytes()).collect();
        let planes: Vec<u8> = (0..4).flat_map(|j| values.iter().map(move |v| v[j])).collect();
        assert_eq!(column(7), planes);
        // `phase` (6): double planes, NaN for the absent one.
        let values: Vec<[u8; 8]> = phases.iter().map(|p| p.unwrap_or(f64::NAN).to_le_bytes()).collect();
        let planes: Vec<u8> = (0..8).flat_map(|j| values.iter().map(move |v| v[j])).collect();
        assert_eq!(column(6), planes);
        // `tick` (4): delta-coded sint64, 0, 1, 1 (zigzag 0, 2, 2).
        assert_eq!(column(4), [0, 2, 2]);
    }

    /// Samples through a batch come back byte for byte as their own
    /// messages, with their log times and orders (an unset optional, a NaN,
    /// a −0.0 and defaults included).
    #[test]
    fn a_batch_expands_to_the_samples_it_was_built_from() {
        let plan = own_plans()
            .into_iter()
            .find(|p| p.batch == "kneerig.ControlBatch")
            .unwrap();
        let mut b = Batcher::new(plan.clone());
        let mut want = Vec::new();
        for k in 0..7u64 {
            let r = Record::Control(ControlRecord {
                t_us: 1000 * k,
                tick: k,
                phase: (k % 3 != 0).then_some(0.1 * k as f64),
                setpoint_n: 10.0 - 3.0 * k as f64,
                measured_n: if k == 4 { f64::NAN } else { -0.0 },
                saturated: k == 2,
                ..ControlRecord::default()
            });
            let mut m = Vec::new();
            assert!(proto::encode_record(&r, &mut m));
            b.push(1_000_000 * k + 5, 3 * k + 1, &m).unwrap();
            want.push((1_000_000 * k + 5, 3 * k + 1, m));
        }
        let mut msg = Vec::new();
        assert_eq!(b.close(&mut msg), Some((5, 1)));
        assert!(b.is_empty() && b.close(&mut Vec::new()).is_none());
        let mut got = Vec::new();
        expand(&plan, &msg, &mut Vec::new(), |t, o, s| got.push((t, o, s.to_vec()))).unwrap();
        assert_eq!(got, want);
        assert_eq!(times(&msg).unwrap(), (7, 5, 6_000_005));
        // A batch reused after close starts afresh.
        b.push(9, 9, &want[3].2).unwrap();
        b.close(&mut msg);
        let mut again = Vec::new();
        expand(&plan, &msg, &mut Vec::new(), |t, o, s| again.push((t, o, s.to_vec()))).unwrap();
        assert_eq!(again, vec![(9, 9, want[3].2.clone())]);
    }

    #[test]
    fn batches_of_a_full_block_and_beyond_expand_to_their_samples() {
        // In blocks (a plan that is not flat): 7 samples, planes copied
        // plane by plane out of a block of BATCH_SAMPLES; BATCH_SAMPLES,
        // the block as it is; more, the blocks grown while the batch stays
        // open. In rows (`/control`'s flat plan, the recorder's way), the
        // same samples.
        let plan = own_plans()
            .into_iter()
            .find(|p| p.batch == "kneerig.ControlBatch")
            .unwrap();
        assert!(plan.flat.is_some());
        for (mut b, how) in [
            (Batcher::with_rows(plan.clone(), false), "blocks"),
            (Batcher::new(plan.clone()), "rows"),
        ] {
            batch_sizes_expand_to_their_samples(&plan, &mut b, how);
        }
    }

    fn batch_sizes_expand_to_their_samples(plan: &Plan, b: &mut Batcher, how: &str) {
        for n in [7, BATCH_SAMPLES, 2 * BATCH_SAMPLES + 3, 1] {
            let mut want = Vec::new();
            for k in 0..n as u64 {
                let r = Record::Control(ControlRecord {
                    t_us: 1000 * k + 17,
                    tick: k * k,
                    phase: (k % 3 != 0).then_some(0.1 * k as f64),
                    setpoint_n: 10.0 - 3.0 * k as f64,
                    measured_n: 1e5 / (k as f64 + 0.5),
                    p: -(k as f64),
                    saturated: k % 5 == 2,
                    ..ControlRecord::default()
                });
                let mut m = Vec::new();
                assert!(proto::encode_record(&r, &mut m));
                // Fields straight into the columns, as the recorder does.
                assert!(
                    b.push_with(1_000_000 * k, 2 * k + 1, |c| proto::encode_into(&r, c))
                        .unwrap()
                );
                want.push((1_000_000 * k, 2 * k + 1, m));
            }
            let mut msg = Vec::new();
            assert_eq!(b.close(&mut msg), Some((0, 1)), "{n} samples in {how}");
            let mut got = Vec::new();
            expand(plan, &msg, &mut Vec::new(), |t, o, s| got.push((t, o, s.to_vec()))).unwrap();
            assert_eq!(got.len(), n, "{how}");
            assert!(got == want, "{n} samples in {how} expand to other samples");
        }
    }
}

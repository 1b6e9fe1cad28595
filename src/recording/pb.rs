//! The protobuf wire format, written straight into a reused buffer: keys,
//! varints, fixed-width floats, packed repeated floats, strings and nested
//! messages. Fields at their proto3 default are left out, as every protobuf
//! library does; fields with presence (`optional`) are written when set.
//! Nothing here allocates once the buffer has grown to the largest message.
//! [`fields`] reads the wire format back, for readers that know their
//! schema's field numbers.

const VARINT: u32 = 0;
const FIXED64: u32 = 1;
const LEN: u32 = 2;
const FIXED32: u32 = 5;

/// Append `v` as a base-128 varint.
#[inline]
pub fn varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

fn key(buf: &mut Vec<u8>, field: u32, wire: u32) {
    varint(buf, u64::from((field << 3) | wire));
}

/// An unsigned integer or enum field (`uint32`, `uint64`, enums).
pub fn uint(buf: &mut Vec<u8>, field: u32, v: u64) {
    if v != 0 {
        key(buf, field, VARINT);
        varint(buf, v);
    }
}

/// An `int64`/`int32` field (two's complement varint, ten bytes if negative).
pub fn int(buf: &mut Vec<u8>, field: u32, v: i64) {
    uint(buf, field, v as u64);
}

/// A `bool` field.
pub fn boolean(buf: &mut Vec<u8>, field: u32, v: bool) {
    uint(buf, field, u64::from(v));
}

/// A `float` field (+0.0 is the default and left out; −0.0 is written).
pub fn float(buf: &mut Vec<u8>, field: u32, v: f32) {
    if v.to_bits() != 0 {
        key(buf, field, FIXED32);
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

/// A `double` field (+0.0 left out).
pub fn double(buf: &mut Vec<u8>, field: u32, v: f64) {
    if v.to_bits() != 0 {
        key(buf, field, FIXED64);
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

/// An `optional double` field: written whenever it is `Some`.
pub fn optional_double(buf: &mut Vec<u8>, field: u32, v: Option<f64>) {
    if let Some(v) = v {
        key(buf, field, FIXED64);
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

/// An `optional float` field: written whenever it is `Some`.
pub fn optional_float(buf: &mut Vec<u8>, field: u32, v: Option<f32>) {
    if let Some(v) = v {
        key(buf, field, FIXED32);
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

/// A packed `repeated float` field.
pub fn floats(buf: &mut Vec<u8>, field: u32, v: &[f32]) {
    if !v.is_empty() {
        key(buf, field, LEN);
        varint(buf, 4 * v.len() as u64);
        for x in v {
            buf.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// A packed `repeated double` field.
pub fn doubles(buf: &mut Vec<u8>, field: u32, v: &[f64]) {
    if !v.is_empty() {
        key(buf, field, LEN);
        varint(buf, 8 * v.len() as u64);
        for x in v {
            buf.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// A `string` field.
pub fn string(buf: &mut Vec<u8>, field: u32, v: &str) {
    bytes(buf, field, v.as_bytes())
}

/// A length-delimited field of `v` as it is (a string's bytes, a packed
/// field's body); left out when empty.
pub fn bytes(buf: &mut Vec<u8>, field: u32, v: &[u8]) {
    if !v.is_empty() {
        key(buf, field, LEN);
        varint(buf, v.len() as u64);
        buf.extend_from_slice(v);
    }
}

/// The key and length of a length-delimited field of `len` bytes, which
/// the caller appends next.
pub fn key_len(buf: &mut Vec<u8>, field: u32, len: usize) {
    key(buf, field, LEN);
    varint(buf, len as u64);
}

/// A nested message field, always written (present even when empty): `body`
/// appends the message's fields, then its length is put in front of them.
pub fn message(buf: &mut Vec<u8>, field: u32, body: impl FnOnce(&mut Vec<u8>)) {
    key(buf, field, LEN);
    let at = buf.len();
    buf.push(0);
    body(buf);
    let n = buf.len() - at - 1;
    if n < 0x80 {
        buf[at] = n as u8;
    } else {
        // Rare (no nested message of a recording is this long): the length
        // needs more than one byte, so the body moves up.
        let mut len = [0u8; 10];
        let mut k = 0;
        let mut v = n as u64;
        while v >= 0x80 {
            len[k] = (v as u8) | 0x80;
            v >>= 7;
            k += 1;
        }
        len[k] = v as u8;
        buf.splice(at..at + 1, len[..=k].iter().copied());
    }
}

/// Where a message's fields go: the wire format ([`Vec<u8>`], the free
/// functions above) or a batch's columns
/// ([`crate::recording::batch::Columns`], no wire format in between). The
/// recorder's encoders are written once against this, so both get the
/// same fields under the same rules (defaults left out, `optional` fields
/// when set).
pub trait Out {
    /// An unsigned integer or enum field.
    fn uint(&mut self, field: u32, v: u64);
    /// A `float` field.
    fn float(&mut self, field: u32, v: f32);
    /// A `double` field.
    fn double(&mut self, field: u32, v: f64);
    /// An `optional double` field.
    fn optional_double(&mut self, field: u32, v: Option<f64>);
    /// An `optional float` field.
    fn optional_float(&mut self, field: u32, v: Option<f32>);
    /// A packed `repeated float` field.
    fn floats(&mut self, field: u32, v: &[f32]);
    /// A `string` field.
    fn string(&mut self, field: u32, v: &str);
    /// A nested message field: `body` writes its fields.
    fn message(&mut self, field: u32, body: impl FnOnce(&mut Self));
    /// An `int64`/`int32` field.
    fn int(&mut self, field: u32, v: i64) {
        self.uint(field, v as u64)
    }
    /// A `bool` field.
    fn boolean(&mut self, field: u32, v: bool) {
        self.uint(field, u64::from(v))
    }
}

impl Out for Vec<u8> {
    fn uint(&mut self, field: u32, v: u64) {
        uint(self, field, v)
    }
    fn float(&mut self, field: u32, v: f32) {
        float(self, field, v)
    }
    fn double(&mut self, field: u32, v: f64) {
        double(self, field, v)
    }
    fn optional_double(&mut self, field: u32, v: Option<f64>) {
        optional_double(self, field, v)
    }
    fn optional_float(&mut self, field: u32, v: Option<f32>) {
        optional_float(self, field, v)
    }
    fn floats(&mut self, field: u32, v: &[f32]) {
        floats(self, field, v)
    }
    fn string(&mut self, field: u32, v: &str) {
        string(self, field, v)
    }
    fn message(&mut self, field: u32, body: impl FnOnce(&mut Self)) {
        message(self, field, body)
    }
}

/// A payload that is not protobuf wire format.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed protobuf at byte {at}: {what}")]
pub struct WireError {
    /// Offset in the message.
    pub at: usize,
    /// What was expected there.
    pub what: &'static str,
}

/// One field's value as it is on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wire<'a> {
    /// Varint (integers, enums, bools).
    Varint(u64),
    /// 8 bytes (`double`, `fixed64`).
    Fixed64(u64),
    /// 4 bytes (`float`, `fixed32`).
    Fixed32(u32),
    /// Length-delimited (strings, nested messages, packed repeated fields).
    Len(&'a [u8]),
}

impl<'a> Wire<'a> {
    /// The value as a number: a `double`, a `float` or an integer (so a
    /// field read as `f64` survives a schema moving it between `float` and
    /// `double`); NaN for a length-delimited value.
    pub fn num(self) -> f64 {
        match self {
            Wire::Varint(v) => v as f64,
            Wire::Fixed64(v) => f64::from_bits(v),
            Wire::Fixed32(v) => f64::from(f32::from_bits(v)),
            Wire::Len(_) => f64::NAN,
        }
    }

    /// The value as an unsigned integer (0 for a non-varint).
    pub fn uint(self) -> u64 {
        match self {
            Wire::Varint(v) => v,
            _ => 0,
        }
    }

    /// A length-delimited value's bytes, borrowed from the message (empty
    /// for a scalar).
    pub fn bytes(self) -> &'a [u8] {
        match self {
            Wire::Len(b) => b,
            _ => &[],
        }
    }
}

/// The base-128 varint of `b` at `*at`, `*at` moved past it.
pub fn read_varint(b: &[u8], at: &mut usize) -> Result<u64, WireError> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let Some(&x) = b.get(*at) else {
            return Err(WireError {
                at: *at,
                what: "a varint cut short",
            });
        };
        *at += 1;
        v |= u64::from(x & 0x7f) << shift;
        if x < 0x80 {
            return Ok(v);
        }
    }
    Err(WireError {
        at: *at,
        what: "a varint longer than ten bytes",
    })
}

/// The fields of one message, in wire order: `(field number, value)`. The
/// reader's counterpart of the writers above, for readers that know their
/// schema (the study's series) and need no descriptor.
#[derive(Debug, Clone)]
pub struct Fields<'a> {
    buf: &'a [u8],
    at: usize,
}

/// Iterate over the fields of `buf`.
pub fn fields(buf: &[u8]) -> Fields<'_> {
    Fields { buf, at: 0 }
}

impl Fields<'_> {
    fn varint(&mut self) -> Result<u64, WireError> {
        read_varint(self.buf, &mut self.at)
    }

    fn take(&mut self, n: usize) -> Result<&[u8], WireError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or(WireError {
                at: self.at,
                what: "a field cut short",
            })?;
        let s = &self.buf[self.at..end];
        self.at = end;
        Ok(s)
    }
}

impl<'a> Iterator for Fields<'a> {
    type Item = Result<(u32, Wire<'a>), WireError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.at >= self.buf.len() {
            return None;
        }
        let buf: &'a [u8] = self.buf;
        let r = (|| {
            let key = self.varint()?;
            let field = (key >> 3) as u32;
            let v = match (key & 7) as u32 {
                VARINT => Wire::Varint(self.varint()?),
                FIXED64 => Wire::Fixed64(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes"))),
                FIXED32 => Wire::Fixed32(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes"))),
                LEN => {
                    let n = self.varint()? as usize;
                    let start = self.at;
                    self.take(n)?;
                    Wire::Len(&buf[start..start + n])
                }
                _ => {
                    return Err(WireError {
                        at: self.at,
                        what: "a wire type other than varint, 64-bit, length-delimited or 32-bit",
                    });
                }
            };
            Ok((field, v))
        })();
        if r.is_err() {
            // Stop after the first error.
            self.at = self.buf.len();
        }
        Some(r)
    }
}

/// The numbers of a repeated `double` or `float` field into `out` (from
/// index `*n`, which it advances): packed (`bytes` from [`Wire::Len`], 8
/// bytes each if `double`, else 4) or one element per occurrence. Elements
/// beyond `out` are ignored.
pub fn read_repeated(v: Wire<'_>, double: bool, out: &mut [f64], n: &mut usize) {
    match v {
        Wire::Len(b) if double => {
            for c in b.chunks_exact(8) {
                if let Some(o) = out.get_mut(*n) {
                    *o = f64::from_le_bytes(c.try_into().expect("8 bytes"));
                }
                *n += 1;
            }
        }
        Wire::Len(b) => {
            for c in b.chunks_exact(4) {
                if let Some(o) = out.get_mut(*n) {
                    *o = f64::from(f32::from_le_bytes(c.try_into().expect("4 bytes")));
                }
                *n += 1;
            }
        }
        other => {
            if let Some(o) = out.get_mut(*n) {
                *o = other.num();
            }
            *n += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_and_keys_follow_the_wire_format() {
        let mut b = Vec::new();
        uint(&mut b, 1, 150);
        assert_eq!(b, [0x08, 0x96, 0x01]);
        b.clear();
        uint(&mut b, 2, 0);
        boolean(&mut b, 3, false);
        float(&mut b, 4, 0.0);
        assert!(b.is_empty(), "defaults are left out");
        float(&mut b, 4, -0.0);
        assert_eq!(b, [0x25, 0, 0, 0, 0x80]);
    }

    #[test]
    fn long_nested_messages_get_a_longer_length() {
        let mut b = Vec::new();
        message(&mut b, 1, |b| b.extend(std::iter::repeat_n(7u8, 300)));
        assert_eq!(&b[..3], [0x0a, 0xac, 0x02]);
        assert_eq!(b.len(), 303);
        b.clear();
        message(&mut b, 1, |_| {});
        assert_eq!(b, [0x0a, 0x00]);
    }

    #[test]
    fn fields_read_back_what_was_written() {
        let mut b = Vec::new();
        uint(&mut b, 1, 150);
        float(&mut b, 2, 1.5);
        double(&mut b, 3, -2.25);
        doubles(&mut b, 4, &[1.0, 2.0]);
        message(&mut b, 5, |b| floats(b, 1, &[3.0]));
        let got: Vec<_> = fields(&b).collect::<Result<_, _>>().unwrap();
        assert_eq!(got[0], (1, Wire::Varint(150)));
        assert_eq!((got[1].0, got[1].1.num()), (2, 1.5));
        assert_eq!((got[2].0, got[2].1.num()), (3, -2.25));
        let (mut out, mut n) = ([0.0; 3], 0);
        read_repeated(got[3].1, true, &mut out, &mut n);
        assert_eq!((out, n), ([1.0, 2.0, 0.0], 2));
        let inner: Vec<_> = fields(got[4].1.bytes()).collect::<Result<_, _>>().unwrap();
        let (mut one, mut k) = ([0.0; 1], 0);
        read_repeated(inner[0].1, false, &mut one, &mut k);
        assert_eq!(one, [3.0]);
        assert!(
            fields(&b[..b.len() - 1]).any(|f| f.is_err()),
            "a cut message is an error"
        );
    }
}

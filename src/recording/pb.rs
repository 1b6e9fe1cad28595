//! The protobuf wire format, written straight into a reused buffer: keys,
//! varints, fixed-width floats, packed repeated floats, strings and nested
//! messages. Fields at their proto3 default are left out, as every protobuf
//! library does; fields with presence (`optional`) are written when set.
//! Nothing here allocates once the buffer has grown to the largest message.

const VARINT: u32 = 0;
const FIXED64: u32 = 1;
const LEN: u32 = 2;
const FIXED32: u32 = 5;

/// Append `v` as a base-128 varint.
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
    if !v.is_empty() {
        key(buf, field, LEN);
        varint(buf, v.len() as u64);
        buf.extend_from_slice(v.as_bytes());
    }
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
}

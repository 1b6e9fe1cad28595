//! Reference CRC-32C and COBS written from their definitions, independent
//! of the crates the library uses, so that golden vectors check the library
//! against the specification rather than against itself.
#![allow(dead_code)]

/// Bitwise CRC-32C: reflected polynomial 0x82F63B78 (0x1EDC6F41 reversed),
/// init and xorout 0xFFFFFFFF.
pub fn ref_crc32c(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    crc ^ 0xFFFF_FFFF
}

/// COBS as in Cheshire & Baker: each zero-free run of up to 254 bytes is
/// preceded by its length + 1.
pub fn ref_cobs(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut block = Vec::new();
    for &b in data {
        if b == 0 {
            out.push(block.len() as u8 + 1);
            out.append(&mut block);
        } else {
            block.push(b);
            if block.len() == 254 {
                out.push(0xFF);
                out.append(&mut block);
            }
        }
    }
    out.push(block.len() as u8 + 1);
    out.extend_from_slice(&block);
    out
}

/// Parses `"01 0a ff"`.
pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).expect("hex byte"))
        .collect()
}

/// The wire bytes of a raw frame (header + payload, no CRC): CRC appended,
/// stuffed, delimited — all by the reference implementations.
pub fn wire_of(raw: &[u8]) -> Vec<u8> {
    let mut full = raw.to_vec();
    full.extend_from_slice(&ref_crc32c(raw).to_le_bytes());
    let mut w = ref_cobs(&full);
    w.push(0);
    w
}

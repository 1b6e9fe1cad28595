//! Bounds-checked little- and big-endian cursors over byte slices: the one
//! place where payload bytes are read and written, so that no codec indexes a
//! slice directly and no input can make a decoder panic.

/// A read or write ran past the end of its buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct OutOfBounds;

/// Reads fields in order from a byte slice.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    /// The next `N` bytes.
    pub(crate) fn array<const N: usize>(&mut self) -> Result<[u8; N], OutOfBounds> {
        let end = self.pos.checked_add(N).ok_or(OutOfBounds)?;
        let s = self.buf.get(self.pos..end).ok_or(OutOfBounds)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        self.pos = end;
        Ok(a)
    }

    /// The next `n` bytes as a slice.
    pub(crate) fn slice(&mut self, n: usize) -> Result<&'a [u8], OutOfBounds> {
        let end = self.pos.checked_add(n).ok_or(OutOfBounds)?;
        let s = self.buf.get(self.pos..end).ok_or(OutOfBounds)?;
        self.pos = end;
        Ok(s)
    }

    pub(crate) fn u8(&mut self) -> Result<u8, OutOfBounds> {
        Ok(self.array::<1>()?[0])
    }
    pub(crate) fn u16_le(&mut self) -> Result<u16, OutOfBounds> {
        Ok(u16::from_le_bytes(self.array()?))
    }
    pub(crate) fn i16_le(&mut self) -> Result<i16, OutOfBounds> {
        Ok(i16::from_le_bytes(self.array()?))
    }
    pub(crate) fn u32_le(&mut self) -> Result<u32, OutOfBounds> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    pub(crate) fn i32_le(&mut self) -> Result<i32, OutOfBounds> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    pub(crate) fn u64_le(&mut self) -> Result<u64, OutOfBounds> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    pub(crate) fn f32_le(&mut self) -> Result<f32, OutOfBounds> {
        Ok(f32::from_le_bytes(self.array()?))
    }
    pub(crate) fn u16_be(&mut self) -> Result<u16, OutOfBounds> {
        Ok(u16::from_be_bytes(self.array()?))
    }
    pub(crate) fn u32_be(&mut self) -> Result<u32, OutOfBounds> {
        Ok(u32::from_be_bytes(self.array()?))
    }
}

/// Writes fields in order into a byte slice.
pub(crate) struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    /// A writer at the start of `buf`.
    pub(crate) fn new(buf: &'a mut [u8]) -> Self {
        Writer { buf, pos: 0 }
    }

    /// Bytes written so far.
    pub(crate) fn len(&self) -> usize {
        self.pos
    }

    pub(crate) fn bytes(&mut self, b: &[u8]) -> Result<(), OutOfBounds> {
        let end = self.pos.checked_add(b.len()).ok_or(OutOfBounds)?;
        self.buf.get_mut(self.pos..end).ok_or(OutOfBounds)?.copy_from_slice(b);
        self.pos = end;
        Ok(())
    }
    pub(crate) fn u8(&mut self, v: u8) -> Result<(), OutOfBounds> {
        self.bytes(&[v])
    }
    pub(crate) fn u16_le(&mut self, v: u16) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_le_bytes())
    }
    pub(crate) fn u32_le(&mut self, v: u32) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_le_bytes())
    }
    pub(crate) fn u64_le(&mut self, v: u64) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_le_bytes())
    }
    pub(crate) fn f32_le(&mut self, v: f32) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_le_bytes())
    }
    pub(crate) fn u16_be(&mut self, v: u16) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_be_bytes())
    }
    pub(crate) fn u32_be(&mut self, v: u32) -> Result<(), OutOfBounds> {
        self.bytes(&v.to_be_bytes())
    }
}

/// Rounds to the nearest integer (halves away from zero) and saturates to
/// the `i32` range; NaN gives 0. (`f64::round` needs `std`.)
pub(crate) fn round_i32(x: f64) -> i32 {
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    r as i32
}

/// As [`round_i32`], for `i16`.
pub(crate) fn round_i16(x: f64) -> i16 {
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    r as i16
}

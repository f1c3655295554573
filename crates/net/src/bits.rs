//! Bit-level writer and reader (most significant bit first).

use crate::error::{DecodeError, DecodeResult};

/// Appends bits to a byte vector.
#[derive(Debug, Default, Clone)]
pub struct BitWriter {
    bytes: Vec<u8>,
    bit: u32,
}

impl BitWriter {
    /// An empty writer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes the low `n` bits of `v` (n ≤ 32).
    pub fn write(&mut self, v: u32, n: u32) {
        for k in (0..n.min(32)).rev() {
            if self.bit == 0 {
                self.bytes.push(0);
            }
            let b = (v >> k) & 1;
            if let Some(last) = self.bytes.last_mut() {
                *last |= (b as u8) << (7 - self.bit);
            }
            self.bit = (self.bit + 1) % 8;
        }
    }

    /// Writes one bit.
    pub fn flag(&mut self, b: bool) {
        self.write(u32::from(b), 1);
    }

    /// Writes a signed value with an order-`k` exponential-Golomb code of its zig-zag form
    /// (small magnitudes take few bits).
    pub fn signed_golomb(&mut self, v: i32, k: u32) {
        let z = ((v << 1) ^ (v >> 31)) as u32; // zig-zag
        let x = u64::from(z) + (1u64 << k);
        let len = 64 - x.leading_zeros(); // bits of x
        let prefix = len - 1 - k;
        self.write(0, prefix); // `prefix` zeros, then x in `len` bits
        for i in (0..len).rev() {
            self.write(((x >> i) & 1) as u32, 1);
        }
    }

    /// The bytes written (the last one zero-padded).
    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Reads bits from a byte slice.
#[derive(Debug, Clone)]
pub struct BitReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> BitReader<'a> {
    /// Reads `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        BitReader { bytes, pos: 0 }
    }

    /// Reads `n` bits (n ≤ 32).
    pub fn read(&mut self, n: u32) -> DecodeResult<u32> {
        if n > 32 || self.pos + n as usize > self.bytes.len() * 8 {
            return Err(DecodeError::Truncated { at_bit: self.pos });
        }
        let mut v = 0u32;
        for _ in 0..n {
            let byte = self.bytes[self.pos / 8];
            v = (v << 1) | u32::from((byte >> (7 - self.pos % 8)) & 1);
            self.pos += 1;
        }
        Ok(v)
    }

    /// Reads one bit.
    pub fn flag(&mut self) -> DecodeResult<bool> {
        Ok(self.read(1)? == 1)
    }

    /// Reads a value written by [`BitWriter::signed_golomb`].
    pub fn signed_golomb(&mut self, k: u32) -> DecodeResult<i32> {
        let mut prefix = 0;
        while !self.flag()? {
            prefix += 1;
            if prefix > 32 {
                return Err(DecodeError::Malformed { what: "exp-Golomb prefix too long", at_bit: self.pos });
            }
        }
        let rest = self.read(prefix + k)? as u64;
        let x = (1u64 << (prefix + k)) | rest;
        let z = x - (1u64 << k);
        if z > u32::MAX as u64 {
            return Err(DecodeError::Malformed { what: "exp-Golomb value out of range", at_bit: self.pos });
        }
        let z = z as u32;
        Ok(((z >> 1) as i32) ^ -((z & 1) as i32))
    }

    /// Bits consumed so far.
    pub fn position(&self) -> usize {
        self.pos
    }
}

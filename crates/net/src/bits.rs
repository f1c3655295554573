//! Bit-level writer and reader (most significant bit first). Both work a machine word at a
//! time rather than bit by bit: every client decodes each other participant's pose at the
//! send rate (a 100-person room: about 6,000 poses a second per client), so this is the
//! codec's inner loop.

use crate::error::{DecodeError, DecodeResult};

/// Appends bits to a byte vector.
#[derive(Debug, Default, Clone)]
pub struct BitWriter {
    bytes: Vec<u8>,
    /// Bits not yet in `bytes`: the low `pending` bits of `acc` (fewer than 8 between calls).
    acc: u64,
    pending: u32,
}

impl BitWriter {
    /// An empty writer.
    pub fn new() -> Self {
        BitWriter { bytes: Vec::with_capacity(64), acc: 0, pending: 0 }
    }

    /// Writes the low `n` bits of `v` (n ≤ 32; larger `n` is taken as 32).
    pub fn write(&mut self, v: u32, n: u32) {
        let n = n.min(32);
        if n == 0 {
            return;
        }
        // At most 7 + 32 bits are pending here, so the shift keeps them all.
        self.acc = (self.acc << n) | (u64::from(v) & ((1u64 << n) - 1));
        self.pending += n;
        while self.pending >= 8 {
            self.pending -= 8;
            self.bytes.push((self.acc >> self.pending) as u8);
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
        if len > 32 {
            self.write((x >> 32) as u32, len - 32);
            self.write(x as u32, 32);
        } else {
            self.write(x as u32, len);
        }
    }

    /// The bytes written (the last one zero-padded).
    pub fn finish(mut self) -> Vec<u8> {
        if self.pending > 0 {
            self.bytes.push((self.acc << (8 - self.pending)) as u8);
        }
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

    /// The 40 bits from the byte holding bit `pos` on (zeros past the end).
    fn window(&self) -> u64 {
        let start = self.pos / 8;
        match self.bytes.get(start..start + 5) {
            Some(b) => b.iter().fold(0u64, |w, &x| (w << 8) | u64::from(x)),
            None => (0..5).fold(0u64, |w, k| (w << 8) | u64::from(self.bytes.get(start + k).copied().unwrap_or(0))),
        }
    }

    /// Reads `n` bits (n ≤ 32).
    pub fn read(&mut self, n: u32) -> DecodeResult<u32> {
        if n > 32 || self.pos + n as usize > self.bytes.len() * 8 {
            return Err(DecodeError::Truncated { at_bit: self.pos });
        }
        if n == 0 {
            return Ok(0);
        }
        // The bit offset in the first byte is at most 7, so 7 + 32 bits fit the window.
        let shift = 40 - (self.pos % 8) as u32 - n;
        let v = (self.window() >> shift) & ((1u64 << n) - 1);
        self.pos += n as usize;
        Ok(v as u32)
    }

    /// Reads one bit.
    pub fn flag(&mut self) -> DecodeResult<bool> {
        let byte = *self.bytes.get(self.pos / 8).ok_or(DecodeError::Truncated { at_bit: self.pos })?;
        let bit = (byte >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Ok(bit == 1)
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
        // `prefix + k` bits follow; more than 32 only for values no encoder writes.
        let rest = match prefix + k {
            n if n > 32 => (u64::from(self.read(n - 32)?) << 32) | u64::from(self.read(32)?),
            n => u64::from(self.read(n)?),
        };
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The writer's bytes, made one bit at a time (the plain definition of the format).
    fn bit_by_bit(fields: &[(u32, u32)]) -> Vec<u8> {
        let bits: Vec<bool> = fields.iter().flat_map(|&(v, n)| (0..n).rev().map(move |k| (v >> k) & 1 == 1)).collect();
        bits.chunks(8).map(|c| c.iter().enumerate().fold(0u8, |b, (i, &x)| b | (u8::from(x) << (7 - i)))).collect()
    }

    proptest! {
        #[test]
        fn fields_round_trip_and_match_the_bitwise_format(fields in prop::collection::vec((any::<u32>(), 0u32..=32), 0..40)) {
            let fields: Vec<(u32, u32)> =
                fields.into_iter().map(|(v, n)| (if n == 32 { v } else { v & ((1 << n) - 1) }, n)).collect();
            let mut w = BitWriter::new();
            for &(v, n) in &fields {
                w.write(v, n);
            }
            let bytes = w.finish();
            prop_assert_eq!(&bytes, &bit_by_bit(&fields));
            let mut r = BitReader::new(&bytes);
            for &(v, n) in &fields {
                prop_assert_eq!(r.read(n).expect("in range"), v);
            }
            // Only the last byte's padding is left.
            prop_assert!(bytes.len() * 8 - r.position() < 8);
        }

        #[test]
        fn golomb_codes_round_trip(values in prop::collection::vec((any::<i32>(), 0u32..=4), 0..30)) {
            let mut w = BitWriter::new();
            for &(v, k) in &values {
                w.signed_golomb(v, k);
                w.flag(v < 0);
            }
            let bytes = w.finish();
            let mut r = BitReader::new(&bytes);
            for &(v, k) in &values {
                prop_assert_eq!(r.signed_golomb(k).expect("decodes"), v);
                prop_assert_eq!(r.flag().expect("flag"), v < 0);
            }
        }
    }

    #[test]
    fn reads_past_the_end_are_truncated() {
        let mut r = BitReader::new(&[0b1010_0000]);
        assert_eq!(r.read(3).ok(), Some(0b101));
        assert!(matches!(r.read(6), Err(DecodeError::Truncated { at_bit: 3 })));
        assert_eq!(r.read(5).ok(), Some(0));
        assert!(matches!(r.flag(), Err(DecodeError::Truncated { at_bit: 8 })));
        // A prefix of zeros running off the end.
        assert!(BitReader::new(&[0, 0]).signed_golomb(2).is_err());
        assert!(BitReader::new(&[0; 8]).signed_golomb(2).is_err());
        assert!(BitReader::new(&[]).read(33).is_err());
    }
}

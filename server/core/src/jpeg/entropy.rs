//! Huffman decoding of a baseline scan: the bit reader (byte stuffing, markers, restarts) and
//! one block's coefficients, dequantised. Most codes resolve in one table lookup of the next
//! `FAST_BITS` (10) bits; an AC code with its value bits inside those resolves to the
//! coefficient at once.

use super::header::ZIGZAG;

const FAST_BITS: u32 = 10;
const FAST_SIZE: usize = 1 << FAST_BITS;

/// A Huffman table, canonical codes of 1 to 16 bits.
#[derive(Debug, Clone)]
pub struct HuffmanTable {
    /// Next `FAST_BITS` bits to `(length << 8) | symbol`; 0 where the code is longer.
    fast: Box<[u16; FAST_SIZE]>,
    /// Read as an AC table: next `FAST_BITS` bits to `(value << 8) | (run << 4) | bits used`, 0
    /// where not resolvable in them (or an end of block, a zero run of 16).
    fast_ac: Box<[i16; FAST_SIZE]>,
    /// Largest code of each length, left-aligned in 16 bits (exclusive bound), for the slow path.
    max_code: [u32; 18],
    /// Index of each length's first symbol minus its first code.
    delta: [i32; 17],
    symbols: Vec<u8>,
}

impl HuffmanTable {
    /// Builds the table from the DHT counts per length and symbols.
    pub fn new(counts: &[u8; 16], symbols: &[u8]) -> Result<Self, String> {
        let mut fast = Box::new([0u16; FAST_SIZE]);
        let mut max_code = [0u32; 18];
        let mut delta = [0i32; 17];
        let mut code: u32 = 0;
        let mut k = 0usize;
        for len in 1..=16usize {
            let n = usize::from(counts[len - 1]);
            delta[len] = k as i32 - code as i32;
            for _ in 0..n {
                // More codes of this length than fit: a broken table, refused before it is
                // written past its end (the `camera_jpeg` fuzz target's first find).
                if code >= (1 << len) {
                    return Err(format!("a Huffman table with more codes of {len} bits than fit"));
                }
                if len <= FAST_BITS as usize {
                    let shift = FAST_BITS as usize - len;
                    let first = (code as usize) << shift;
                    for slot in &mut fast[first..first + (1 << shift)] {
                        *slot = ((len as u16) << 8) | u16::from(symbols[k]);
                    }
                }
                code += 1;
                k += 1;
            }
            max_code[len] = code << (16 - len);
            code <<= 1;
        }
        max_code[17] = u32::MAX;
        let fast_ac = fast_ac(&fast);
        Ok(HuffmanTable { fast, fast_ac, max_code, delta, symbols: symbols.to_vec() })
    }
}

/// The AC lookup of a table's `fast` one (built for DC tables too, where it is never read: a
/// kilobyte, against a branch per block).
fn fast_ac(fast: &[u16; FAST_SIZE]) -> Box<[i16; FAST_SIZE]> {
    let mut out = Box::new([0i16; FAST_SIZE]);
    for (bits, slot) in out.iter_mut().enumerate() {
        let entry = fast[bits];
        if entry == 0 {
            continue;
        }
        let (len, rs) = (u32::from(entry >> 8), entry & 0xFF);
        let (run, size) = (u32::from(rs >> 4), u32::from(rs & 15));
        if size == 0 || len + size > FAST_BITS {
            continue;
        }
        let raw = ((bits as u32) >> (FAST_BITS - len - size)) & ((1 << size) - 1);
        let value = extend(raw, size);
        // Values of up to 8 bits signed fit beside the run and length in an i16.
        if (-128..128).contains(&value) {
            *slot = ((value << 8) | ((run as i32) << 4) | (len + size) as i32) as i16;
        }
    }
    out
}

/// The JPEG sign extension: `size` bits of `raw` to a signed coefficient.
#[inline(always)]
fn extend(raw: u32, size: u32) -> i32 {
    if size == 0 {
        0
    } else if raw < (1 << (size - 1)) {
        raw as i32 - (1 << size) + 1
    } else {
        raw as i32
    }
}

/// Reads the entropy-coded bytes MSB first, removing stuffed zeros; at a marker it feeds zeros.
#[derive(Clone, Copy)]
pub struct BitReader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Valid bits, left-aligned.
    buf: u64,
    bits: u32,
    /// A marker was met: no more data until a restart.
    at_marker: bool,
}

impl<'a> BitReader<'a> {
    /// Starts at `pos` of `data`.
    pub fn new(data: &'a [u8], pos: usize) -> Self {
        BitReader { data, pos, buf: 0, bits: 0, at_marker: false }
    }

    /// Tops the buffer up to at least 57 bits when it holds fewer than 32, the most one
    /// coefficient takes (a 16-bit code and 16 value bits).
    #[inline(always)]
    fn refill(&mut self) {
        if self.bits >= 32 {
            return;
        }
        if let Some(chunk) = self.data.get(self.pos..self.pos + 8) {
            let x = u64::from_be_bytes(chunk.try_into().unwrap_or([0; 8]));
            // No 0xFF among the eight: take whole bytes with no stuffing to undo.
            let inv = !x;
            if (inv.wrapping_sub(0x0101_0101_0101_0101) & !inv & 0x8080_8080_8080_8080) == 0 {
                let n = (64 - self.bits) / 8;
                self.buf |= (x >> (64 - 8 * n)) << (64 - self.bits - 8 * n);
                self.bits += 8 * n;
                self.pos += n as usize;
                return;
            }
        }
        while self.bits <= 56 {
            let byte = self.next_byte();
            self.buf |= u64::from(byte) << (56 - self.bits);
            self.bits += 8;
        }
    }

    fn next_byte(&mut self) -> u8 {
        if self.at_marker {
            return 0;
        }
        match self.data.get(self.pos) {
            None => 0,
            Some(&0xFF) => match self.data.get(self.pos + 1) {
                Some(0x00) => {
                    self.pos += 2;
                    0xFF
                }
                _ => {
                    self.at_marker = true;
                    0
                }
            },
            Some(&b) => {
                self.pos += 1;
                b
            }
        }
    }

    #[inline(always)]
    fn peek(&self, n: u32) -> u32 {
        (self.buf >> (64 - n)) as u32
    }

    #[inline(always)]
    fn consume(&mut self, n: u32) {
        self.buf <<= n;
        self.bits = self.bits.saturating_sub(n);
    }

    #[inline(always)]
    fn receive_extend(&mut self, size: u32) -> i32 {
        if size == 0 {
            return 0;
        }
        let raw = self.peek(size);
        self.consume(size);
        extend(raw, size)
    }

    #[inline(always)]
    fn decode(&mut self, table: &HuffmanTable) -> Result<u8, &'static str> {
        let entry = table.fast[self.peek(FAST_BITS) as usize & (FAST_SIZE - 1)];
        if entry != 0 {
            self.consume(u32::from(entry >> 8));
            return Ok(entry as u8);
        }
        let code = self.peek(16);
        let mut len = FAST_BITS as usize + 1;
        while code >= table.max_code[len] {
            len += 1;
        }
        if len > 16 {
            return Err("a Huffman code that is in no table");
        }
        let index = ((code >> (16 - len)) as i32 + table.delta[len]) as usize;
        self.consume(len as u32);
        table.symbols.get(index).copied().ok_or("a Huffman code past its table's symbols")
    }

    /// At a restart: drops the bits left and moves past the next RSTn marker.
    pub fn restart(&mut self) -> Result<(), String> {
        self.buf = 0;
        self.bits = 0;
        self.at_marker = false;
        // Resynchronise on the next restart marker, wherever it is, as libjpeg does.
        while self.pos + 1 < self.data.len() {
            if self.data[self.pos] == 0xFF && (0xD0..=0xD7).contains(&self.data[self.pos + 1]) {
                self.pos += 2;
                return Ok(());
            }
            self.pos += 1;
        }
        Err("a restart marker is missing".into())
    }

    /// Decodes one block into `out` (natural order, dequantised; `out` must be zero on entry),
    /// updating the DC prediction. Returns the zig-zag index of its last coefficient decoded
    /// (0: the DC alone).
    #[inline(always)]
    pub fn block(
        &mut self,
        dc: &HuffmanTable,
        ac: &HuffmanTable,
        quant: &[i32; 64],
        prediction: &mut i32,
        out: &mut [i32; 64],
    ) -> Result<usize, &'static str> {
        // On a local copy, so the buffer and counts stay in registers through the block.
        let mut r = *self;
        let result = r.block_local(dc, ac, quant, prediction, out);
        *self = r;
        result
    }

    #[inline(always)]
    fn block_local(
        &mut self,
        dc: &HuffmanTable,
        ac: &HuffmanTable,
        quant: &[i32; 64],
        prediction: &mut i32,
        out: &mut [i32; 64],
    ) -> Result<usize, &'static str> {
        self.refill();
        let size = u32::from(self.decode(dc)?);
        if size > 16 {
            return Err("a DC difference of more than 16 bits");
        }
        *prediction = prediction.wrapping_add(self.receive_extend(size));
        out[0] = clamp_coefficient(*prediction).wrapping_mul(quant[0]);
        let fast_ac = &ac.fast_ac;
        let mut k = 1usize;
        let mut last = 0;
        while k < 64 {
            self.refill();
            let fast = fast_ac[self.peek(FAST_BITS) as usize & (FAST_SIZE - 1)];
            if fast != 0 {
                k += ((fast >> 4) & 15) as usize;
                self.consume((fast & 15) as u32);
                if k > 63 {
                    return Err("an AC run past the end of its block");
                }
                let natural = ZIGZAG[k & 63] & 63;
                out[natural] = i32::from(fast >> 8).wrapping_mul(quant[natural]);
                last = k;
                k += 1;
                continue;
            }
            let rs = self.decode(ac)?;
            let (run, size) = (usize::from(rs >> 4), u32::from(rs & 15));
            if size == 0 {
                if run != 15 {
                    break; // end of block
                }
                k += 16;
                continue;
            }
            k += run;
            if k > 63 {
                return Err("an AC run past the end of its block");
            }
            let natural = ZIGZAG[k & 63] & 63;
            out[natural] = clamp_coefficient(self.receive_extend(size)).wrapping_mul(quant[natural]);
            last = k;
            k += 1;
        }
        Ok(last)
    }
}

/// Coefficients held to 16 bits, as libjpeg's are: a real stream's fit, a crafted one's cannot
/// overflow the dequantisation.
#[inline(always)]
fn clamp_coefficient(c: i32) -> i32 {
    c.clamp(-32768, 32767)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_with_more_codes_than_its_lengths_hold_is_refused() {
        // Three codes of one bit, and 600 of 9 bits, cannot exist.
        let mut counts = [0u8; 16];
        counts[0] = 3;
        assert!(HuffmanTable::new(&counts, &[1, 2, 3]).is_err());
        let mut counts = [0u8; 16];
        counts[8] = 255;
        counts[7] = 255;
        counts[6] = 255;
        let symbols = vec![0u8; 765];
        assert!(HuffmanTable::new(&counts, &symbols).is_err());
        // A full one-bit table (two codes) is fine.
        let mut counts = [0u8; 16];
        counts[0] = 2;
        assert!(HuffmanTable::new(&counts, &[0, 1]).is_ok());
    }
}

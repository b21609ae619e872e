//! Mask payloads: one bit per pixel, rows padded to whole bytes, most significant bit first,
//! then zlib. Packing first makes zlib's input 8x smaller, which on 791x711 masks cuts the
//! server's cost per mask from milliseconds to a fraction of one.

use std::io::{Read, Write};

/// Why a mask payload could not be decoded.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MaskError {
    /// The zlib stream is corrupt.
    #[error("mask is not valid zlib: {0}")]
    Zlib(String),
    /// The announced size is empty or larger than any camera's.
    #[error("mask of {width}x{height} refused: each side must be 1 to {MAX_MASK_SIDE} pixels")]
    Dimensions {
        /// Announced width.
        width: u32,
        /// Announced height.
        height: u32,
    },
    /// The inflated size does not match width and height.
    #[error("mask inflates to {got} bytes, expected {want} for {width}x{height} at 1 bit per pixel")]
    Size {
        /// Bytes inflated.
        got: usize,
        /// Bytes expected.
        want: usize,
        /// Announced width.
        width: u32,
        /// Announced height.
        height: u32,
    },
}

/// The largest side of a mask a decoder accepts: the sizes come from the message, and a
/// decoder must not allocate what a corrupt or hostile one claims.
pub const MAX_MASK_SIDE: u32 = 16_384;

/// Bytes per packed row.
pub fn packed_row_bytes(width: u32) -> usize {
    (width as usize).div_ceil(8)
}

/// Packs a mask (non-zero = set, one byte per pixel, row-major) and zlib-compresses it.
pub fn encode_mask(pixels: &[u8], width: u32, height: u32) -> Vec<u8> {
    let stride = packed_row_bytes(width);
    let mut packed = vec![0u8; stride * height as usize];
    for (row, out) in pixels.chunks_exact(width as usize).zip(packed.chunks_exact_mut(stride)) {
        for (chunk, byte) in row.chunks(8).zip(out.iter_mut()) {
            let mut b = 0u8;
            for (i, &p) in chunk.iter().enumerate() {
                b |= u8::from(p != 0) << (7 - i);
            }
            *byte = b;
        }
    }
    let mut enc =
        flate2::write::ZlibEncoder::new(Vec::with_capacity(packed.len() / 8 + 64), flate2::Compression::fast());
    // Writing into a Vec cannot fail.
    let _ = enc.write_all(&packed);
    enc.finish().unwrap_or_default()
}

/// Inflates and unpacks a mask into one byte per pixel (0 or 255).
pub fn decode_mask(zlib: &[u8], width: u32, height: u32) -> Result<Vec<u8>, MaskError> {
    if !(1..=MAX_MASK_SIDE).contains(&width) || !(1..=MAX_MASK_SIDE).contains(&height) {
        return Err(MaskError::Dimensions { width, height });
    }
    let stride = packed_row_bytes(width);
    let want = stride * height as usize;
    // zlib inflates at most about 1032:1; a short payload cannot claim a huge buffer.
    let mut packed = Vec::with_capacity(want.min(zlib.len().saturating_mul(1032)));
    flate2::read::ZlibDecoder::new(zlib)
        .take(want as u64 + 1)
        .read_to_end(&mut packed)
        .map_err(|e| MaskError::Zlib(e.to_string()))?;
    if packed.len() != want {
        return Err(MaskError::Size { got: packed.len(), want, width, height });
    }
    let mut out = vec![0u8; width as usize * height as usize];
    for (row, src) in out.chunks_exact_mut(width as usize).zip(packed.chunks_exact(stride)) {
        for (x, p) in row.iter_mut().enumerate() {
            *p = if src[x / 8] >> (7 - x % 8) & 1 == 1 { 255 } else { 0 };
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_odd_widths() {
        for (w, h) in [(1u32, 1u32), (7, 3), (8, 2), (9, 5), (791, 13)] {
            let px: Vec<u8> = (0..w * h).map(|i| if (i * 7919) % 5 < 2 { 255 } else { 0 }).collect();
            let z = encode_mask(&px, w, h);
            assert_eq!(decode_mask(&z, w, h).unwrap(), px, "{w}x{h}");
        }
    }

    #[test]
    fn wrong_size_and_garbage_are_errors() {
        let z = encode_mask(&[255; 64], 8, 8);
        assert!(matches!(decode_mask(&z, 16, 8), Err(MaskError::Size { got: 8, want: 16, .. })));
        assert!(matches!(decode_mask(b"nope", 8, 8), Err(MaskError::Zlib(_))));
        // Sizes a message claims are bounded before anything is allocated.
        assert!(matches!(decode_mask(&z, 0, 8), Err(MaskError::Dimensions { .. })));
        assert!(matches!(decode_mask(&z, u32::MAX, u32::MAX), Err(MaskError::Dimensions { .. })));
    }
}

//! Packed YUYV (4:2:2, BT.601 studio range, what UVC cameras send uncompressed) to RGB.

use crate::frame::RgbImage;

/// Converts a `width` x `height` YUYV frame with `stride` bytes per row (0: packed); `None`
/// when the bytes are short of the frame.
pub fn yuyv_to_rgb(bytes: &[u8], width: u32, height: u32, stride: usize) -> Option<RgbImage> {
    let (w, h) = (width as usize, height as usize);
    let stride = if stride == 0 { w * 2 } else { stride };
    if w % 2 != 0 || stride < w * 2 || bytes.len() < stride * h.saturating_sub(1) + w * 2 {
        return None;
    }
    let mut data = vec![0u8; w * h * 3];
    for (row, out) in data.chunks_exact_mut(w * 3).enumerate() {
        let src = &bytes[row * stride..row * stride + w * 2];
        for (quad, px) in src.chunks_exact(4).zip(out.chunks_exact_mut(6)) {
            let (u, v) = (i32::from(quad[1]) - 128, i32::from(quad[3]) - 128);
            let (r, g, b) = (409 * v, -100 * u - 208 * v, 516 * u);
            for (k, y) in [quad[0], quad[2]].into_iter().enumerate() {
                let c = 298 * (i32::from(y) - 16) + 128;
                px[k * 3] = ((c + r) >> 8).clamp(0, 255) as u8;
                px[k * 3 + 1] = ((c + g) >> 8).clamp(0, 255) as u8;
                px[k * 3 + 2] = ((c + b) >> 8).clamp(0, 255) as u8;
            }
        }
    }
    RgbImage::from_raw(width, height, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// BT.601 studio range in floating point, the reference.
    fn reference(y: u8, u: u8, v: u8) -> [f64; 3] {
        let (y, u, v) = (1.164 * (f64::from(y) - 16.0), f64::from(u) - 128.0, f64::from(v) - 128.0);
        [y + 1.596 * v, y - 0.392 * u - 0.813 * v, y + 2.017 * u].map(|c| c.clamp(0.0, 255.0))
    }

    #[test]
    fn matches_the_floating_point_conversion_within_one_level() {
        // Every Y, U and V: one row per luma level, a pixel pair per chroma pair (the pair's
        // second pixel one level brighter, so each quad's two lumas are both checked).
        let chroma: Vec<(u8, u8)> = (0..=255u8).flat_map(|u| (0..=255u8).map(move |v| (u, v))).collect();
        let w = (chroma.len() * 2) as u32;
        for y in 0..=255u8 {
            let y2 = y.saturating_add(1);
            let bytes: Vec<u8> = chroma.iter().flat_map(|&(u, v)| [y, u, y2, v]).collect();
            let img = yuyv_to_rgb(&bytes, w, 1, 0).unwrap();
            for (pair, &(u, v)) in img.data.chunks_exact(6).zip(&chroma) {
                for (px, e) in pair.chunks_exact(3).zip([reference(y, u, v), reference(y2, u, v)]) {
                    for k in 0..3 {
                        let off = (f64::from(px[k]) - e[k]).abs();
                        assert!(off <= 1.0, "Y {y} U {u} V {v}: {px:?} vs {e:?}");
                    }
                }
            }
        }
        assert_eq!(&yuyv_to_rgb(&[16, 128, 235, 128], 2, 1, 0).unwrap().data, &[0, 0, 0, 255, 255, 255]);
    }

    #[test]
    fn honours_the_stride_and_refuses_short_frames() {
        // Two rows of 2 pixels, each row padded to 8 bytes.
        let bytes = [16, 128, 16, 128, 9, 9, 9, 9, 235, 128, 235, 128];
        let img = yuyv_to_rgb(&bytes, 2, 2, 8).unwrap();
        assert_eq!(img.data, [0, 0, 0, 0, 0, 0, 255, 255, 255, 255, 255, 255]);
        assert!(yuyv_to_rgb(&bytes[..10], 2, 2, 8).is_none());
        assert!(yuyv_to_rgb(&bytes, 3, 1, 0).is_none(), "odd widths are not YUYV");
    }
}

//! The baseline scan, MCU row by MCU row: every block is entropy-decoded (the bit stream has to
//! be read through), but only the blocks of a wanted region are transformed, upsampled and
//! converted to RGB, each MCU row while its samples are still in cache.

use super::entropy::BitReader;
use super::header::{self, BaselineError, Header};
use super::idct;
use crate::frame::{CropRect, RgbImage};

/// Pixel bounds `[x0, x1) x [y0, y1)` of the region, within the picture.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// One component's samples for the last few MCU rows decoded (a ring of `slots` MCU rows), the
/// region's MCU columns only (with one more each side when the chroma is interpolated).
struct Plane {
    samples: Vec<u8>,
    stride: usize,
    /// Sample rows per MCU row.
    band_rows: usize,
    slots: usize,
}

impl Plane {
    /// Sample row `row` of the picture (it must be in the ring), from the band's first column.
    #[inline(always)]
    fn row(&self, row: usize) -> &[u8] {
        let at = ((row / self.band_rows) % self.slots * self.band_rows + row % self.band_rows) * self.stride;
        &self.samples[at..at + self.stride]
    }
}

/// Decodes `bytes`; with a `region`, only its pixels are written (the rest are black) and no MCU
/// row below it is read. Pixels inside the region are identical to a whole decode's.
pub fn decode(bytes: &[u8], region: Option<CropRect>, max_side: usize) -> Result<RgbImage, BaselineError> {
    let h = header::read(bytes, max_side)?;
    let (w, ht) = (h.width, h.height);
    let bounds = match region {
        None => Bounds { x0: 0, y0: 0, x1: w, y1: ht },
        Some(r) => {
            let x0 = (r.x as usize).min(w);
            let y0 = (r.y as usize).min(ht);
            Bounds { x0, y0, x1: (x0 + r.width as usize).min(w), y1: (y0 + r.height as usize).min(ht) }
        }
    };
    let mut image = RgbImage::new(w as u32, ht as u32);
    if bounds.x0 < bounds.x1 && bounds.y0 < bounds.y1 {
        scan(&h, bytes, bounds, &mut image).map_err(BaselineError::Corrupt)?;
    }
    Ok(image)
}

fn scan(h: &Header, bytes: &[u8], b: Bounds, image: &mut RgbImage) -> Result<(), String> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: `scan_avx2` needs only AVX2, which this CPU was just seen to have.
        return unsafe { scan_avx2(h, bytes, b, image) };
    }
    scan_body(h, bytes, b, image)
}

/// The scan compiled for AVX2: the transforms' 32-bit multiplies of eight lanes are one
/// instruction there, and a dozen without SSE4.1, which baseline x86-64 lacks.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scan_avx2(h: &Header, bytes: &[u8], b: Bounds, image: &mut RgbImage) -> Result<(), String> {
    scan_body(h, bytes, b, image)
}

#[inline(always)]
fn scan_body(h: &Header, bytes: &[u8], b: Bounds, image: &mut RgbImage) -> Result<(), String> {
    let (hmax, vmax) = (h.components[0].h, h.components[0].v);
    let (mcu_w, mcu_h) = (8 * hmax, 8 * vmax);
    let mcus_x = h.width.div_ceil(mcu_w);
    let mcus_y = h.height.div_ceil(mcu_h);
    // Interpolated chroma reads a sample beyond the region each way it is subsampled: one more
    // MCU column each side, one more MCU row above and below, transformed but not output.
    let (wide, tall) = (h.components.len() == 3 && hmax == 2, h.components.len() == 3 && vmax == 2);
    let (c0, c1) = (b.x0 / mcu_w, b.x1.div_ceil(mcu_w));
    let (c0, c1) = if wide { (c0.saturating_sub(1), (c1 + 1).min(mcus_x)) } else { (c0, c1) };
    let (r0, r1) = (b.y0 / mcu_h, b.y1.div_ceil(mcu_h));
    let last_row = if tall { (r1 + 1).min(mcus_y) } else { r1 };
    let mut planes: Vec<Plane> = h
        .components
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let stride = (c1 - c0) * c.h * 8;
            // An MCU row is output once the next is decoded: two in the ring, three for the
            // chroma, whose rows above and below are read too.
            let slots = if i == 0 { 2 } else { 3 };
            Plane { samples: vec![0; stride * c.v * 8 * slots], stride, band_rows: c.v * 8, slots }
        })
        .collect();
    let tables: Vec<_> = h
        .components
        .iter()
        .map(|c| (h.dc[c.td].as_ref(), h.ac[c.ta].as_ref(), &h.quant[c.tq]))
        .map(|(dc, ac, q)| Ok((dc.ok_or("no DC table")?, ac.ok_or("no AC table")?, q)))
        .collect::<Result<_, String>>()?;
    let mut reader = BitReader::new(bytes, h.scan_start);
    let mut predictions = vec![0i32; h.components.len()];
    let mut coefficients = [0i32; 64];
    let mut mcu = 0usize;
    let mut rows = RowBuffers::new(h, b, c0 * 8);
    let first_decoded = if tall { r0.saturating_sub(1) } else { r0 };
    for row in 0..last_row {
        for col in 0..mcus_x {
            if h.restart_interval > 0 && mcu > 0 && mcu.is_multiple_of(h.restart_interval) {
                reader.restart()?;
                predictions.iter_mut().for_each(|p| *p = 0);
            }
            mcu += 1;
            let wanted = row >= first_decoded && (c0..c1).contains(&col);
            for (ci, c) in h.components.iter().enumerate() {
                let (dc, ac, quant) = tables[ci];
                for by in 0..c.v {
                    for bx in 0..c.h {
                        let last = reader
                            .block(dc, ac, quant, &mut predictions[ci], &mut coefficients)
                            .map_err(String::from)?;
                        if wanted {
                            let plane = &mut planes[ci];
                            let slot = row % plane.slots * plane.band_rows;
                            let at = (slot + by * 8) * plane.stride + ((col - c0) * c.h + bx) * 8;
                            if last > 0 {
                                // The first ten zig-zag positions are the top-left 4x4.
                                idct::idct(&coefficients, &mut plane.samples[at..], plane.stride, last < 10);
                            } else {
                                let v = idct::dc_only(coefficients[0]);
                                for r in 0..8 {
                                    plane.samples[at + r * plane.stride..][..8].fill(v);
                                }
                            }
                        }
                        coefficients = [0; 64];
                    }
                }
            }
        }
        // The MCU row before this one has its chroma rows below it now.
        let done = if tall { row.checked_sub(1) } else { Some(row) };
        if let Some(m) = done.filter(|m| (r0..r1).contains(m)) {
            rows.convert_mcu_row(h, &planes, b, image, m);
        }
    }
    // The last MCU row, when no row below it was decoded (the picture's last).
    if tall && last_row == r1 && r1 > r0 {
        rows.convert_mcu_row(h, &planes, b, image, r1 - 1);
    }
    Ok(())
}

/// A row's chroma, upsampled to the luma's width as libjpeg's "fancy" upsampling does: each
/// output sample is 3/4 of its nearer chroma sample and 1/4 of the next nearer, each way the
/// chroma is subsampled (9/16, 3/16, 3/16, 1/16 in 4:2:0), the edge samples repeated.
struct RowBuffers {
    cb: Vec<u8>,
    cr: Vec<u8>,
    /// Vertical sums (`3 * nearer + farther`, at most 1020) of the chroma row's columns in use,
    /// padded; 16 bits, so twice as many go in a vector.
    sums: Vec<i16>,
    /// The upsampled pairs of those columns.
    pairs: Vec<u8>,
    /// The chroma's first column in the planes.
    band_cx0: usize,
    /// Chroma columns and rows of the picture (samples beyond are repeats of the last).
    chroma_w: usize,
    chroma_h: usize,
}

impl RowBuffers {
    fn new(h: &Header, b: Bounds, band_cx0: usize) -> Self {
        let (hs, vs) = (h.components[0].h, h.components[0].v);
        let n = b.x1 - b.x0;
        RowBuffers {
            cb: vec![0; n],
            cr: vec![0; n],
            sums: Vec::new(),
            pairs: Vec::new(),
            band_cx0,
            chroma_w: h.width.div_ceil(hs),
            chroma_h: h.height.div_ceil(vs),
        }
    }

    /// Writes the region's picture rows of MCU row `m` from the planes.
    #[inline(always)]
    fn convert_mcu_row(&mut self, h: &Header, planes: &[Plane], b: Bounds, image: &mut RgbImage, m: usize) {
        let mcu_h = 8 * h.components[0].v;
        for y in (m * mcu_h).max(b.y0)..((m + 1) * mcu_h).min(b.y1) {
            self.convert(h, planes, b, image, y);
        }
    }

    /// Writes picture row `y` of the region from the planes.
    #[inline(always)]
    fn convert(&mut self, h: &Header, planes: &[Plane], b: Bounds, image: &mut RgbImage, y: usize) {
        let width = image.width as usize;
        let out = &mut image.data[(y * width + b.x0) * 3..(y * width + b.x1) * 3];
        let band_x0 = self.band_cx0 * h.components[0].h;
        let luma = &planes[0].row(y)[b.x0 - band_x0..b.x1 - band_x0];
        if planes.len() == 1 {
            for (px, &l) in out.chunks_exact_mut(3).zip(luma) {
                px.fill(l);
            }
            return;
        }
        let (hs, vs) = (h.components[0].h, h.components[0].v);
        let (cy, other) = if vs == 2 {
            let cy = y / 2;
            let other = if y.is_multiple_of(2) { cy.saturating_sub(1) } else { (cy + 1).min(self.chroma_h - 1) };
            (cy, other)
        } else {
            (y, y)
        };
        // The chroma columns whose samples the region's pixels are made from.
        let (cxa, cxb) = (b.x0 / hs, (b.x1 - 1) / hs);
        let (cb, cr) = (&mut self.cb, &mut self.cr);
        for (dst, plane) in [(cb, &planes[1]), (cr, &planes[2])] {
            let (near, far) = (plane.row(cy), plane.row(other));
            let local = |cx: usize| cx - self.band_cx0;
            // Vertical sums, 3/4 near and 1/4 far (the sample x4 when not subsampled), padded
            // with each side's neighbour column, or the edge column repeated at the picture's
            // edge. Plain loops over the row, which vectorise.
            let left = if hs == 2 && cxa > 0 { cxa - 1 } else { cxa };
            let right = if hs == 2 && cxb + 1 < self.chroma_w { cxb + 1 } else { cxb };
            let columns = cxb - cxa + 1;
            self.sums.resize(columns + 2, 0);
            let sum = |n: u8, f: u8| 3 * i16::from(n) + i16::from(f);
            self.sums[0] = sum(near[local(left)], far[local(left)]);
            self.sums[columns + 1] = sum(near[local(right)], far[local(right)]);
            let (n, f) = (&near[local(cxa)..=local(cxb)], &far[local(cxa)..=local(cxb)]);
            for ((s, &n), &f) in self.sums[1..=columns].iter_mut().zip(n).zip(f) {
                *s = sum(n, f);
            }
            let sums = &self.sums[..];
            let count = b.x1 - b.x0;
            match (hs, vs) {
                (2, _) => {
                    // 4:2:2 sums are 4x the sample: the same rounding as 4:2:0's, scaled.
                    let (even, odd) = if vs == 2 { (8, 7) } else { (4, 8) };
                    let skip = b.x0 - 2 * cxa;
                    self.pairs.resize(2 * columns, 0);
                    for (pair, w) in self.pairs.chunks_exact_mut(2).zip(sums.windows(3)) {
                        let this = 3 * w[1];
                        pair[0] = ((this + w[0] + even) >> 4) as u8;
                        pair[1] = ((this + w[2] + odd) >> 4) as u8;
                    }
                    dst[..count].copy_from_slice(&self.pairs[skip..skip + count]);
                }
                (_, 2) => {
                    let bias = if y.is_multiple_of(2) { 1 } else { 2 };
                    for (d, &s) in dst[..count].iter_mut().zip(&sums[1..]) {
                        *d = ((s + bias) >> 2) as u8;
                    }
                }
                _ => {
                    for (d, &s) in dst[..count].iter_mut().zip(&sums[1..]) {
                        *d = (s >> 2) as u8;
                    }
                }
            }
        }
        ycbcr_to_rgb(luma, &self.cb, &self.cr, out);
    }
}

/// JFIF's YCbCr to RGB in 16-bit fixed point, rounded; a plain loop over pixels, which the
/// compiler vectorises.
#[inline(always)]
fn ycbcr_to_rgb(y: &[u8], cb: &[u8], cr: &[u8], out: &mut [u8]) {
    const R_CR: i32 = 91_881; // 1.402 << 16
    const G_CB: i32 = -22_554; // -0.344136 << 16
    const G_CR: i32 = -46_802; // -0.714136 << 16
    const B_CB: i32 = 116_130; // 1.772 << 16
    const HALF: i32 = 1 << 15;
    let n = y.len().min(cb.len()).min(cr.len()).min(out.len() / 3);
    let (y, cb, cr, out) = (&y[..n], &cb[..n], &cr[..n], &mut out[..n * 3]);
    for (i, px) in out.chunks_exact_mut(3).enumerate() {
        let (l, b, r) = (i32::from(y[i]), i32::from(cb[i]) - 128, i32::from(cr[i]) - 128);
        px[0] = (l + ((R_CR * r + HALF) >> 16)).clamp(0, 255) as u8;
        px[1] = (l + ((G_CB * b + G_CR * r + HALF) >> 16)).clamp(0, 255) as u8;
        px[2] = (l + ((B_CB * b + HALF) >> 16)).clamp(0, 255) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jpeg::{JpegCodec, PureRustJpeg, decode_zune, psnr};
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};

    /// A camera-like picture: smooth gradients, hard-edged colour patches and fine texture.
    fn scene(w: u32, h: u32) -> RgbImage {
        let mut img = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                let patch = ((x / 37) + (y / 29)) % 3;
                let texture = ((x * 7 + y * 13) % 5) as u8;
                img.data[i] = if patch == 0 { 230 } else { (x * 200 / w) as u8 + texture };
                img.data[i + 1] = if patch == 1 { 190 } else { 40 + texture };
                img.data[i + 2] = (y * 255 / h) as u8 / if patch == 2 { 1 } else { 3 };
            }
        }
        img
    }

    fn encode(img: &RgbImage, sampling: SamplingFactor, restart: u16, colour: ColorType) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = Encoder::new(&mut out, 88);
        enc.set_sampling_factor(sampling);
        enc.set_restart_interval(restart);
        let grey: Vec<u8>;
        let data = if matches!(colour, ColorType::Luma) {
            grey = img.data.chunks_exact(3).map(|p| p[1]).collect();
            &grey[..]
        } else {
            &img.data[..]
        };
        enc.encode(data, img.width as u16, img.height as u16, colour).expect("encodes");
        out
    }

    const SAMPLINGS: [SamplingFactor; 4] =
        [SamplingFactor::R_4_2_0, SamplingFactor::R_4_2_2, SamplingFactor::R_4_4_0, SamplingFactor::R_4_4_4];

    #[test]
    fn a_region_is_the_whole_decodes_pixels_and_black_around() {
        let img = scene(203, 117);
        let mut rng = crate::rng::Rng::new(7, 3);
        for (s, sampling) in SAMPLINGS.into_iter().enumerate() {
            for restart in [0, 3] {
                let bytes = encode(&img, sampling, restart, ColorType::Rgb);
                let whole = decode(&bytes, None, 8192).expect("baseline");
                for _ in 0..25 {
                    let x = rng.range(0.0, 203.0) as u32;
                    let y = rng.range(0.0, 117.0) as u32;
                    let r = CropRect {
                        x,
                        y,
                        width: rng.range(1.0, 230.0 - f64::from(x)) as u32,
                        height: rng.range(1.0, 130.0 - f64::from(y)) as u32,
                    };
                    let part = decode(&bytes, Some(r), 8192).expect("baseline");
                    for py in 0..117 {
                        for px in 0..203 {
                            let inside = px >= r.x && px < r.x + r.width && py >= r.y && py < r.y + r.height;
                            let want = if inside { whole.pixel(px, py) } else { [0; 3] };
                            assert_eq!(part.pixel(px, py), want, "sampling {s}, restart {restart}, {r:?} at {px},{py}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_whole_decode_is_as_faithful_as_zune_jpeg() {
        let img = scene(640, 480);
        for (s, sampling) in SAMPLINGS.into_iter().enumerate() {
            for restart in [0, 7] {
                let bytes = encode(&img, sampling, restart, ColorType::Rgb);
                let ours = decode(&bytes, None, 8192).expect("baseline");
                let zune = decode_zune(&bytes).expect("zune decodes");
                let (to_zune, ours_err, zune_err) = (psnr(&ours, &zune), psnr(&ours, &img), psnr(&zune, &img));
                // The same transform and the same interpolation of subsampled chroma: only
                // roundings differ (73 dB without subsampling, 53-58 dB with).
                assert!(to_zune > 50.0, "sampling {s}, restart {restart}: {to_zune:.1} dB against zune-jpeg");
                assert!(
                    ours_err > zune_err - 0.1,
                    "sampling {s}, restart {restart}: {ours_err:.2} dB to the original, zune-jpeg {zune_err:.2}"
                );
            }
        }
        let grey = encode(&img, SamplingFactor::R_4_4_4, 0, ColorType::Luma);
        let ours = decode(&grey, None, 8192).expect("baseline grey");
        let zune = decode_zune(&grey).expect("zune decodes grey");
        assert!(psnr(&ours, &zune) > 50.0, "grey: {:.1} dB", psnr(&ours, &zune));
    }

    /// libjpeg-turbo decodes with libjpeg's own integer transform (13-bit constants against our
    /// 12) and the same interpolation and colour conversion: 67-70 dB apart, 3 levels at most.
    #[cfg(feature = "turbojpeg")]
    #[test]
    fn the_whole_decode_is_within_roundings_of_libjpeg_turbo() {
        let img = scene(640, 480);
        for (s, sampling) in SAMPLINGS.into_iter().enumerate() {
            let bytes = encode(&img, sampling, 0, ColorType::Rgb);
            let ours = decode(&bytes, None, 8192).expect("baseline");
            let turbo = crate::jpeg::TurboJpeg.decode(&bytes).expect("libjpeg-turbo decodes");
            let worst = ours.data.iter().zip(&turbo.data).map(|(&a, &b)| a.abs_diff(b)).max().unwrap_or(0);
            let p = psnr(&ours, &turbo);
            assert!(p > 60.0 && worst <= 3, "sampling {s}: {p:.1} dB, worst {worst} against libjpeg-turbo");
        }
    }

    #[test]
    fn a_camera_frame_without_huffman_tables_decodes_with_the_standards() {
        // jpeg-encoder writes the standard tables; a USB camera's MJPEG frame leaves them out.
        let bytes = encode(&scene(120, 64), SamplingFactor::R_4_2_0, 0, ColorType::Rgb);
        let mut stripped = bytes[..2].to_vec();
        let mut at = 2;
        while at + 4 <= bytes.len() && bytes[at] == 0xFF && bytes[at + 1] != 0xDA {
            let len = usize::from(u16::from_be_bytes([bytes[at + 2], bytes[at + 3]]));
            if bytes[at + 1] != 0xC4 {
                stripped.extend_from_slice(&bytes[at..at + 2 + len]);
            }
            at += 2 + len;
        }
        stripped.extend_from_slice(&bytes[at..]);
        assert!(stripped.len() < bytes.len() - 400, "the four tables were taken out");
        let with = decode(&bytes, None, 8192).expect("with tables");
        let without = decode(&stripped, None, 8192).expect("without tables");
        assert_eq!(with.data, without.data);
    }

    #[test]
    fn markers_without_a_length_before_the_scan_are_stepped_over() {
        let bytes = encode(&scene(64, 48), SamplingFactor::R_4_2_0, 0, ColorType::Rgb);
        // A TEM marker (FF 01) and fill bytes just after the start of image.
        let mut with = bytes[..2].to_vec();
        with.extend_from_slice(&[0xFF, 0x01, 0xFF, 0xFF]);
        with.extend_from_slice(&bytes[2..]);
        assert_eq!(decode(&with, None, 8192).expect("decodes").data, decode(&bytes, None, 8192).expect("decodes").data);
    }

    #[test]
    fn streams_it_does_not_read_go_to_the_full_decoder() {
        let img = scene(160, 96);
        let mut progressive = Vec::new();
        let mut enc = Encoder::new(&mut progressive, 85);
        enc.set_progressive(true);
        enc.encode(&img.data, 160, 96, ColorType::Rgb).expect("encodes");
        assert!(matches!(decode(&progressive, None, 8192), Err(BaselineError::Unsupported(_))));
        let r = CropRect { x: 10, y: 10, width: 50, height: 40 };
        let via = crate::jpeg::decode_region(&progressive, r).expect("decoded whole instead");
        assert!(psnr(&via, &decode_zune(&progressive).expect("zune")).is_infinite());
        let odd = encode(&img, SamplingFactor::R_4_1_1, 0, ColorType::Rgb);
        assert!(matches!(decode(&odd, None, 8192), Err(BaselineError::Unsupported(_))));
        assert_eq!(PureRustJpeg.decode(&odd).expect("zune decodes 4:1:1").width, 160);
    }

    #[test]
    fn cut_or_damaged_streams_never_panic() {
        let bytes = encode(&scene(96, 64), SamplingFactor::R_4_2_0, 2, ColorType::Rgb);
        let mut rng = crate::rng::Rng::new(11, 5);
        for cut in (0..bytes.len()).step_by(7) {
            let _ = decode(&bytes[..cut], None, 8192);
        }
        for _ in 0..400 {
            let mut b = bytes.clone();
            for _ in 0..rng.range(1.0, 6.0) as usize {
                let at = rng.range(0.0, b.len() as f64) as usize;
                b[at] = rng.range(0.0, 256.0) as u8;
            }
            let r = CropRect { x: 5, y: 3, width: 60, height: 40 };
            let _ = decode(&b, Some(r), 8192);
            let _ = decode(&b, None, 8192);
        }
    }
}

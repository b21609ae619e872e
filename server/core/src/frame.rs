//! Owned RGB images and their crop views: the data every stage passes along.

use std::mem::MaybeUninit;
use std::ops::Range;

/// A camera frame as the camera delivered it, still compressed: kept so a recording stores the
/// camera's own bytes and a replay decodes exactly what the robot decoded.
#[derive(Clone, PartialEq, Eq)]
pub struct EncodedImage {
    /// How the bytes are compressed.
    pub format: ImageFormat,
    /// The compressed picture.
    pub bytes: std::sync::Arc<[u8]>,
}

impl std::fmt::Debug for EncodedImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EncodedImage({}, {} bytes)", self.format.name(), self.bytes.len())
    }
}

impl EncodedImage {
    /// Wraps bytes whose format their magic number tells; `None` for anything else.
    pub fn sniff(bytes: std::sync::Arc<[u8]>) -> Option<Self> {
        Some(Self { format: ImageFormat::sniff(&bytes)?, bytes })
    }
}

/// The compressions a camera frame arrives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// JPEG (a still, or one frame of an MJPEG stream).
    Jpeg,
    /// PNG (lossless).
    Png,
}

impl ImageFormat {
    /// The name Foxglove's `CompressedImage.format` uses.
    pub fn name(self) -> &'static str {
        match self {
            ImageFormat::Jpeg => "jpeg",
            ImageFormat::Png => "png",
        }
    }

    /// The format of `bytes` by its magic number.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(&[0xFF, 0xD8]) {
            Some(ImageFormat::Jpeg)
        } else if bytes.starts_with(b"\x89PNG") {
            Some(ImageFormat::Png)
        } else {
            None
        }
    }
}

/// An 8-bit RGB image, row-major, tightly packed (`width * 3` bytes per row).
#[derive(Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R, G, B per pixel.
    pub data: Vec<u8>,
}

impl std::fmt::Debug for RgbImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RgbImage({}x{})", self.width, self.height)
    }
}

impl RgbImage {
    /// A black image of the given size.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize * 3] }
    }

    /// Wraps existing bytes; `None` if the length does not match the size.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize * 3).then_some(Self { width, height, data })
    }

    /// Each row's bytes, for the stages that read rows as [`RgbRows`].
    pub fn row_refs(&self) -> Vec<&[u8]> {
        self.data.chunks_exact((self.width as usize * 3).max(1)).collect()
    }

    /// The RGB triple at (x, y); panics when out of bounds (callers iterate within size).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Copies the rectangle (clamped to the image) into a new image.
    pub fn crop(&self, rect: CropRect) -> RgbImage {
        let rect = rect.clamped(self.width, self.height);
        let src_stride = self.width as usize * 3;
        let dst_stride = rect.width as usize * 3;
        // Appending rows avoids zero-filling a buffer that is overwritten at once.
        let mut data = Vec::with_capacity(dst_stride * rect.height as usize);
        for row in 0..rect.height as usize {
            let s = (rect.y as usize + row) * src_stride + rect.x as usize * 3;
            data.extend_from_slice(&self.data[s..s + dst_stride]);
        }
        RgbImage { width: rect.width, height: rect.height, data }
    }

    /// Writes rows `rows` of the crop `rect` (already clamped to the image), mirrored as asked,
    /// into `out` (room for exactly those rows), adding each row written to `written`: a band of
    /// the crop made in place while other threads make the rest.
    pub fn crop_rows_into<'a>(
        &self,
        rect: CropRect,
        (horizontal, vertical): (bool, bool),
        rows: Range<usize>,
        out: &'a mut [MaybeUninit<u8>],
        written: &mut Vec<&'a [u8]>,
    ) {
        let (h, stride) = (rect.height as usize, rect.width as usize * 3);
        let src_stride = self.width as usize * 3;
        for (y, dst) in rows.zip(out.chunks_exact_mut(stride.max(1))) {
            let sy = rect.y as usize + if vertical { h - 1 - y } else { y };
            let s = sy * src_stride + rect.x as usize * 3;
            let row = dst.write_copy_of_slice(&self.data[s..s + stride]);
            if horizontal {
                row.as_chunks_mut::<3>().0.reverse();
            }
            written.push(row);
        }
    }

    /// Mirrors the image in place: left-right when `horizontal`, top-bottom when `vertical`.
    pub fn flip(&mut self, horizontal: bool, vertical: bool) {
        let (w, h) = (self.width as usize, self.height as usize);
        let stride = w * 3;
        if horizontal {
            for row in self.data.chunks_exact_mut(stride) {
                for x in 0..w / 2 {
                    let (a, b) = (x * 3, (w - 1 - x) * 3);
                    for c in 0..3 {
                        row.swap(a + c, b + c);
                    }
                }
            }
        }
        if vertical {
            for y in 0..h / 2 {
                let (top, bottom) = self.data.split_at_mut((h - 1 - y) * stride);
                top[y * stride..(y + 1) * stride].swap_with_slice(&mut bottom[..stride]);
            }
        }
    }

    /// Nearest-neighbour downscale by `factor` with OpenCV's `INTER_NEAREST` semantics
    /// (`size = round(w * f)`, source index `floor(x / f)`), so results compare 1:1 with it.
    pub fn downscale_nearest(&self, factor: f64) -> RgbImage {
        let (w, h) = scaled_dims(self.width, self.height, factor);
        let mut out = RgbImage::new(w, h);
        let rows = self.row_refs();
        let src = RgbRows { width: self.width as usize, first: 0, rows: &rows };
        Downscale::new(self.width, self.height, factor).rows_into(src, 0..h as usize, &mut out.data);
        out
    }

    /// Nearest-neighbour resize to the given size (used for stream scaling and downscaled classes).
    pub fn resize_nearest(&self, width: u32, height: u32) -> RgbImage {
        if width == self.width && height == self.height {
            return self.clone();
        }
        let mut out = RgbImage::new(width, height);
        let xs: Vec<usize> =
            (0..width).map(|x| ((x as u64 * self.width as u64) / width.max(1) as u64) as usize).collect();
        for y in 0..height as usize {
            let sy = (y as u64 * self.height as u64 / height.max(1) as u64) as usize;
            let src = &self.data[sy * self.width as usize * 3..];
            let dst = &mut out.data[y * width as usize * 3..(y + 1) * width as usize * 3];
            for (x, &sx) in xs.iter().enumerate() {
                dst[x * 3..x * 3 + 3].copy_from_slice(&src[sx * 3..sx * 3 + 3]);
            }
        }
        out
    }
}

/// Size of an image downscaled by `factor` (OpenCV rounds to nearest, at least 1).
pub fn scaled_dims(width: u32, height: u32, factor: f64) -> (u32, u32) {
    let d = |v: u32| ((f64::from(v) * factor).round() as u32).max(1);
    (d(width), d(height))
}

/// A nearest-neighbour downscale of images of one size by one factor: the source pixel of every
/// output column and row, worked out once.
#[derive(Debug, Clone)]
pub struct Downscale {
    factor: f64,
    size: [u32; 2],
    /// Source column of each output column.
    xs: Vec<usize>,
    /// Source row of each output row.
    ys: Vec<usize>,
}

impl Downscale {
    /// The downscale by `factor` of `width x height` images.
    pub fn new(width: u32, height: u32, factor: f64) -> Self {
        let (w, h) = scaled_dims(width, height, factor);
        let xs = (0..w).map(|x| source_index(x, factor, width)).collect();
        let ys = (0..h).map(|y| source_index(y, factor, height)).collect();
        Self { factor, size: [width, height], xs, ys }
    }

    /// Whether it is the downscale by `factor` of `width x height` images.
    pub fn is_for(&self, width: u32, height: u32, factor: f64) -> bool {
        self.size == [width, height] && self.factor == factor
    }

    /// Writes output rows `rows` into `out` (room for exactly those rows), from `src`, which holds
    /// the source rows they sample ([`Downscale::sampled_by`]).
    pub fn rows_into(&self, src: RgbRows<'_>, rows: Range<usize>, out: &mut [u8]) {
        let w = self.xs.len();
        for (&sy, dst) in self.ys[rows].iter().zip(out.chunks_exact_mut((w * 3).max(1))) {
            let (row, _) = src.row(sy).as_chunks::<3>();
            let (dst, _) = dst.as_chunks_mut::<3>();
            for (d, &sx) in dst.iter_mut().zip(&self.xs) {
                *d = row[sx];
            }
        }
    }

    /// The output rows that sample the source rows `band`, when `band` ends the image or the next
    /// band starts where it ends: the output's rows split as the source's are.
    pub fn sampled_by(&self, band: Range<usize>) -> Range<usize> {
        let end =
            if band.end >= self.size[1] as usize { self.ys.len() } else { self.ys.partition_point(|&y| y < band.end) };
        self.ys.partition_point(|&y| y < band.start).min(end)..end
    }
}

/// Source pixel index of destination index `i` for a nearest-neighbour downscale by `factor`.
pub fn source_index(i: u32, factor: f64, source_len: u32) -> usize {
    ((f64::from(i) / factor).floor() as usize).min(source_len as usize - 1)
}

/// Some rows of an RGB image, borrowed one slice a row: `rows[i]` is row `first + i`, of
/// `width` pixels. What a stage reads when it works on a band of rows another stage is still
/// writing the rest of.
#[derive(Debug, Clone, Copy)]
pub struct RgbRows<'a> {
    /// Pixels a row.
    pub width: usize,
    /// The image row of `rows[0]`.
    pub first: usize,
    /// The rows, each `width * 3` bytes.
    pub rows: &'a [&'a [u8]],
}

impl<'a> RgbRows<'a> {
    /// Row `y` of the image (which must be one of these rows).
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        self.rows[y - self.first]
    }
}

/// A rectangle in source pixels: the part of the camera frame that the vision processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CropRect {
    /// Left edge.
    pub x: u32,
    /// Top edge.
    pub y: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl CropRect {
    /// This rectangle intersected with an image of the given size (never empty: at least 1x1).
    pub fn clamped(self, width: u32, height: u32) -> CropRect {
        let x = self.x.min(width.saturating_sub(1));
        let y = self.y.min(height.saturating_sub(1));
        CropRect { x, y, width: self.width.min(width - x).max(1), height: self.height.min(height - y).max(1) }
    }

    /// Whether every pixel of `other` is in this rectangle.
    pub fn contains(&self, other: &CropRect) -> bool {
        other.x >= self.x
            && other.y >= self.y
            && u64::from(other.x) + u64::from(other.width) <= u64::from(self.x) + u64::from(self.width)
            && u64::from(other.y) + u64::from(other.height) <= u64::from(self.y) + u64::from(self.height)
    }
}

/// A single-channel 8-bit mask (0 or 255 per pixel), the output of classification.
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// One byte per pixel, 0 = not in class, 255 = in class.
    pub data: Vec<u8>,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Mask({}x{}, {} set)", self.width, self.height, self.data.iter().filter(|&&v| v != 0).count())
    }
}

impl Mask {
    /// An empty mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize] }
    }

    /// Nearest-neighbour resize (keeps masks aligned with a scaled JPEG).
    pub fn resize_nearest(&self, width: u32, height: u32) -> Mask {
        if width == self.width && height == self.height {
            return self.clone();
        }
        let mut out = Mask::new(width, height);
        for y in 0..height as usize {
            let sy = y * self.height as usize / height.max(1) as usize;
            for x in 0..width as usize {
                let sx = x * self.width as usize / width.max(1) as usize;
                out.data[y * width as usize + x] = self.data[sy * self.width as usize + sx];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_downscale_splits_its_rows_where_its_source_splits() {
        for (height, factor) in [(711u32, 0.3), (720, 0.5), (100, 0.05), (7, 0.9), (1, 0.3), (64, 1.0 / 3.0)] {
            let d = Downscale::new(5, height, factor);
            let (_, out_h) = scaled_dims(5, height, factor);
            let h = height as usize;
            for cut in 0..=h {
                let (a, b) = (d.sampled_by(0..cut), d.sampled_by(cut..h));
                assert_eq!((a.start, a.end, b.end), (0, b.start, out_h as usize), "{height} {factor} cut {cut}");
                for (rows, band) in [(a, 0..cut), (b, cut..h)] {
                    assert!(rows.clone().all(|y| band.contains(&source_index(y as u32, factor, height))));
                }
            }
        }
    }

    #[test]
    fn crop_rows_written_in_bands_are_the_crop_flipped() {
        let mut img = RgbImage::new(9, 7);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = (i * 7 % 251) as u8;
        }
        let rect = CropRect { x: 2, y: 1, width: 5, height: 4 };
        for flips in [(false, false), (true, false), (false, true), (true, true)] {
            let mut want = img.crop(rect);
            want.flip(flips.0, flips.1);
            let mut data: Vec<u8> = Vec::with_capacity(5 * 4 * 3);
            let (top, bottom) = data.spare_capacity_mut()[..60].split_at_mut(15);
            let mut rows = Vec::new();
            img.crop_rows_into(rect, flips, 0..1, top, &mut rows);
            img.crop_rows_into(rect, flips, 1..4, bottom, &mut rows);
            let got: Vec<u8> = rows.concat();
            assert_eq!(got, want.data, "{flips:?}");
        }
    }

    #[test]
    fn flips_mirror_the_image() {
        let mut img = RgbImage::new(3, 2);
        img.data = (0..18).collect();
        let orig = img.clone();
        img.flip(true, false);
        assert_eq!(&img.data[..9], &[6, 7, 8, 3, 4, 5, 0, 1, 2]);
        img.flip(true, true);
        assert_eq!(&img.data[..9], &orig.data[9..]);
        img.flip(false, true);
        assert!(img == orig);
    }

    #[test]
    fn crop_copies_the_right_pixels_and_clamps() {
        let mut img = RgbImage::new(10, 8);
        for y in 0..8 {
            for x in 0..10 {
                let i = (y * 10 + x) * 3;
                img.data[i] = x as u8;
                img.data[i + 1] = y as u8;
            }
        }
        let c = img.crop(CropRect { x: 3, y: 2, width: 100, height: 4 });
        assert_eq!((c.width, c.height), (7, 4));
        assert_eq!(c.pixel(0, 0), [3, 2, 0]);
        assert_eq!(c.pixel(6, 3), [9, 5, 0]);
    }

    #[test]
    fn resize_nearest_halves() {
        let img = RgbImage::from_raw(2, 2, vec![1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]).unwrap();
        let r = img.resize_nearest(1, 1);
        assert_eq!(r.data, vec![1, 1, 1]);
    }
}

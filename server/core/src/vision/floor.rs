//! The carpet's colour, learnt from the frame itself: the dominant chroma of the floor around
//! the robot. A fixed HSV range fails at a venue (the 2020 robot's real carpet is outside the
//! default one), while the floor is the one thing a camera on a robot standing on a field always
//! sees most of near it.

use super::ColourSpace;
use crate::frame::RgbImage;

/// Luma and chroma (the YUV class space, BT.601) with the chroma scaled to a mid-grey luma (`(c - 128) * 128 / y`), the space the floor is
/// learnt in: a shadow, the vignette or a highlight scales a pixel's chroma with its luma, so
/// the carpet's colour stays put there while its brightness moves.
pub fn luma_chroma(rgb: [u8; 3]) -> [f32; 3] {
    let [y, cb, cr] = ColourSpace::Yuv.from_rgb(rgb).map(|v| v as f32);
    let k = 128.0 / y.max(16.0);
    [y, (cb - 128.0) * k, (cr - 128.0) * k]
}

/// The floor's colour in one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FloorColour {
    /// Chroma centre `[cb, cr]`, scaled to mid-grey luma and about grey (see [`luma_chroma`]).
    pub chroma: [f32; 2],
    /// A pixel this far from `chroma` (chroma units) or nearer is carpet.
    pub chroma_radius: f32,
    /// Luma range of carpet pixels `[low, high]`.
    pub luma: [f32; 2],
    /// Share of the learning ring's samples that are carpet.
    pub share: f32,
}

/// Chroma histogram bins per axis (4 chroma units a bin).
const BINS: usize = 64;
/// Samples are taken every this many pixels in x and y (about 3,000 on a 791x711 crop: the
/// carpet is most of them, and more change its statistics by less than JPEG noise does).
const STRIDE: usize = 8;
/// Least share of the ring that must be carpet for a floor to be learnt at all.
const MIN_SHARE: f32 = 0.2;
/// The carpet's chroma radius reaches at most this share of the way to grey.
const NEAREST_GREY: f32 = 0.75;
/// A carpet's pixels are chroma-gathered this far from the histogram's peak (chroma units)
/// before their spread is measured.
const GATHER: f32 = 14.0;

impl FloorColour {
    /// Learns the carpet from the pixels of `view` between `inner_px` and `outer_px` of
    /// `centre_px`; `None` when no colour covers a fifth of that ring (no floor in view).
    pub fn learn(view: &RgbImage, centre_px: [f64; 2], inner_px: f64, outer_px: f64) -> Option<Self> {
        let samples = ring_samples(view, centre_px, inner_px, outer_px);
        if samples.is_empty() {
            return None;
        }
        let peak = chroma_peak(&samples)?;
        // Squared distances throughout: this runs on every frame, over thousands of samples.
        let within = |s: &[f32; 3], c: [f32; 2], r: f32| (s[1] - c[0]).powi(2) + (s[2] - c[1]).powi(2) <= r * r;
        let (mut n, mut sum, mut sum2) = (0u32, [0.0f32; 2], 0.0f32);
        for s in samples.iter().filter(|s| within(s, peak, GATHER)) {
            n += 1;
            sum = [sum[0] + s[1], sum[1] + s[2]];
            sum2 += s[1] * s[1] + s[2] * s[2];
        }
        if n < 16 {
            return None;
        }
        let n = n as f32;
        let mean = [sum[0] / n, sum[1] / n];
        let var = (sum2 / n - mean[0] * mean[0] - mean[1] * mean[1]).max(0.0);
        // Three sigma of the carpet's own spread, but never so tight that JPEG noise drops
        // carpet or so wide that a white line's faint tint passes.
        // Nor reaching grey: a pale carpet's spread would take in the grey wall and the hall.
        let to_grey = mean[0].hypot(mean[1]);
        let chroma_radius = (3.0 * var.sqrt()).min(NEAREST_GREY * to_grey).clamp(10.0, 20.0);
        let mut lumas: Vec<f32> = samples.iter().filter(|s| within(s, mean, chroma_radius)).map(|s| s[0]).collect();
        if lumas.is_empty() {
            return None;
        }
        let mut at = |q: f32| {
            let k = ((lumas.len() - 1) as f32 * q) as usize;
            *lumas.select_nth_unstable_by(k, f32::total_cmp).1
        };
        let (low, high) = (at(0.02), at(0.98));
        let share = lumas.len() as f32 / samples.len() as f32;
        // Shadows on carpet are darker than its 2nd percentile; a line is far brighter than its
        // 98th: the luma range is widened below more than above.
        let luma = [low * 0.6, (high * 1.3).min(high + 50.0)];
        (share >= MIN_SHARE).then_some(FloorColour { chroma: mean, chroma_radius, luma, share })
    }

    /// Whether a pixel is carpet.
    #[inline]
    pub fn contains(&self, rgb: [u8; 3]) -> bool {
        let [y, cb, cr] = luma_chroma(rgb);
        y >= self.luma[0]
            && y <= self.luma[1]
            && (cb - self.chroma[0]).powi(2) + (cr - self.chroma[1]).powi(2) <= self.chroma_radius.powi(2)
    }
}

/// Luma and chroma of every `STRIDE`-th pixel in the ring, leaving out the near-black (the
/// mirror's surround, dark robots) and the clipped white, whose chroma says nothing.
fn ring_samples(view: &RgbImage, c: [f64; 2], inner: f64, outer: f64) -> Vec<[f32; 3]> {
    let (w, h) = (view.width as usize, view.height as usize);
    let mut out = Vec::with_capacity((w / STRIDE + 1) * (h / STRIDE + 1));
    let (inner2, outer2) = (inner * inner, outer * outer);
    for y in (0..h).step_by(STRIDE) {
        let dy = y as f64 - c[1];
        for x in (0..w).step_by(STRIDE) {
            let dx = x as f64 - c[0];
            let d2 = dx * dx + dy * dy;
            if d2 <= inner2 || d2 >= outer2 {
                continue;
            }
            let i = (y * w + x) * 3;
            let s = luma_chroma([view.data[i], view.data[i + 1], view.data[i + 2]]);
            if s[0] > 24.0 && s[0] < 245.0 {
                out.push(s);
            }
        }
    }
    out
}

/// The chroma of the fullest cell of a 3x3-smoothed chroma histogram.
fn chroma_peak(samples: &[[f32; 3]]) -> Option<[f32; 2]> {
    let mut hist = vec![0u32; BINS * BINS];
    let bin = |v: f32| (((v + 128.0) / 4.0).max(0.0) as usize).min(BINS - 1);
    for s in samples {
        hist[bin(s[2]) * BINS + bin(s[1])] += 1;
    }
    let mut best = (0u32, 0usize, 0usize);
    for j in 1..BINS - 1 {
        for i in 1..BINS - 1 {
            let sum: u32 = (j - 1..=j + 1)
                .flat_map(|jj| (i - 1..=i + 1).map(move |ii| (jj, ii)))
                .map(|(jj, ii)| hist[jj * BINS + ii])
                .sum();
            if sum > best.0 {
                best = (sum, i, j);
            }
        }
    }
    (best.0 > 0).then_some([best.1 as f32 * 4.0 - 126.0, best.2 as f32 * 4.0 - 126.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view of `carpet` around the centre with white line rings, a bright rim and black
    /// outside the mirror.
    fn scene(carpet: [u8; 3]) -> RgbImage {
        let (w, h) = (201u32, 201u32);
        let mut view = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let r = (f64::from(x) - 100.0).hypot(f64::from(y) - 100.0);
                let noise = ((x * 7 + y * 13) % 9) as i32 - 4;
                let px = if r > 95.0 {
                    [0, 0, 0]
                } else if r > 85.0 {
                    [250, 250, 250]
                } else if (50.0..53.0).contains(&r) {
                    [235, 235, 228]
                } else {
                    carpet.map(|c| (i32::from(c) + noise).clamp(0, 255) as u8)
                };
                let i = ((y * w + x) * 3) as usize;
                view.data[i..i + 3].copy_from_slice(&px);
            }
        }
        view
    }

    #[test]
    fn a_carpet_outside_the_default_range_is_learnt_and_lines_rim_and_black_are_not_carpet() {
        // A teal, dim carpet (the 2020 venue's was outside the default HSV box) and the
        // renderer's grass.
        for carpet in [[52u8, 110, 98], [38, 135, 62], [90, 140, 70]] {
            let view = scene(carpet);
            let floor = FloorColour::learn(&view, [100.0, 100.0], 10.0, 90.0).expect("floor learnt");
            assert!(floor.contains(carpet), "{carpet:?}: {floor:?}");
            assert!(floor.contains(carpet.map(|c| c.saturating_sub(3))), "{carpet:?} noise");
            // Darker (a shadow) still carpet.
            assert!(floor.contains(carpet.map(|c| (f32::from(c) * 0.75) as u8)), "{carpet:?} shadow: {floor:?}");
            for other in [[235, 235, 228], [250, 250, 250], [0, 0, 0], [232, 205, 40], [35, 85, 215], [230, 90, 30]] {
                assert!(!floor.contains(other), "{other:?} taken for {carpet:?}: {floor:?}");
            }
            assert!(floor.share > 0.8, "{floor:?}");
        }
    }

    #[test]
    fn no_floor_is_learnt_where_no_colour_dominates() {
        let (w, h) = (101u32, 101u32);
        let mut view = RgbImage::new(w, h);
        // Every pixel a different colour: no carpet.
        for (i, px) in view.data.chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&[(i * 37 % 256) as u8, (i * 91 % 256) as u8, (i * 53 % 256) as u8]);
        }
        assert_eq!(FloorColour::learn(&view, [50.0, 50.0], 5.0, 45.0), None);
        assert_eq!(FloorColour::learn(&view, [50.0, 50.0], 45.0, 5.0), None);
    }
}

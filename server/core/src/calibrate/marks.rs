//! Tape marks along a ray: the brightness profile from the mirror centre through a clicked
//! pixel, and the centres of the strips on it, as pixel radii sorted outward.
//!
//! A strip is found against its local background (a moving median, which ignores strips as long
//! as they cover less than half of its window), so vignetting and the light falling off toward
//! the mirror edge do not matter; the centre is the contrast-weighted centroid of the run, to a
//! fraction of a pixel.

use crate::frame::RgbImage;

/// Whether strips are brighter or darker than what they lie on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// White tape strips on carpet.
    Bright,
    /// Dark marks on white tape (the 2020 team's black marks on a white strip).
    Dark,
}

/// How marks are found.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkConfig {
    /// Profile starts at this radius (outside the robot's body), px.
    pub start_px: f64,
    /// Profile ends at this radius (the mirror edge), px.
    pub end_px: f64,
    /// Sample spacing along the ray, px.
    pub step_px: f64,
    /// Samples are averaged over this many pixels either side of the ray.
    pub half_width_px: f64,
    /// Moving-median window for the background, px: more than twice the widest strip.
    pub window_px: f64,
    /// Least brightness difference from the background for a strip, 8-bit levels.
    pub min_contrast: f64,
    /// Runs wider than this are edges of something else (the end of the tape, a robot), px.
    pub max_width_px: f64,
    /// Two centres closer than this are one strip (the weaker is dropped), px.
    pub min_separation_px: f64,
    /// Bright or dark strips.
    pub polarity: Polarity,
}

impl Default for MarkConfig {
    fn default() -> Self {
        MarkConfig {
            start_px: 0.0,
            end_px: 384.0,
            step_px: 0.5,
            half_width_px: 2.0,
            window_px: 81.0,
            min_contrast: 25.0,
            max_width_px: 40.0,
            min_separation_px: 3.0,
            polarity: Polarity::Bright,
        }
    }
}

/// A brightness profile along a ray.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Radius of each sample, px, increasing.
    pub radius_px: Vec<f64>,
    /// Mean luma (0-255) across the ray's width at each sample.
    pub luma: Vec<f64>,
}

/// One strip found on the profile.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Mark {
    /// Centre, px from the mirror centre.
    pub radius_px: f64,
    /// Peak difference from the background, 8-bit levels.
    pub contrast: f64,
    /// Width of the run above the contrast threshold, px.
    pub width_px: f64,
}

/// Luma at a sub-pixel position (bilinear), `None` outside the image.
fn luma_at(img: &RgbImage, x: f64, y: f64) -> Option<f64> {
    if !(x >= 0.0 && y >= 0.0 && x <= f64::from(img.width) - 1.0 && y <= f64::from(img.height) - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(img.width - 1), (y0 + 1).min(img.height - 1));
    let (tx, ty) = (x - f64::from(x0), y - f64::from(y0));
    let l = |px: u32, py: u32| {
        let p = img.pixel(px, py);
        0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])
    };
    let top = l(x0, y0) * (1.0 - tx) + l(x1, y0) * tx;
    let bottom = l(x0, y1) * (1.0 - tx) + l(x1, y1) * tx;
    Some(top * (1.0 - ty) + bottom * ty)
}

/// Samples the ray from `centre` through `towards` (image pixels) from `start_px` to `end_px`,
/// stopping where the ray leaves the image; `None` if `towards` is the centre itself.
pub fn profile(img: &RgbImage, centre: [f64; 2], towards: [f64; 2], cfg: &MarkConfig) -> Option<Profile> {
    let (dx, dy) = (towards[0] - centre[0], towards[1] - centre[1]);
    let n = dx.hypot(dy);
    if !(n > 1e-9 && cfg.step_px > 0.0) {
        return None;
    }
    let (ux, uy) = (dx / n, dy / n);
    let across = (cfg.half_width_px.max(0.0)).round() as i32;
    let mut out = Profile { radius_px: Vec::new(), luma: Vec::new() };
    let mut r = cfg.start_px.max(0.0);
    while r <= cfg.end_px {
        let mut sum = 0.0;
        for k in -across..=across {
            let o = f64::from(k);
            match luma_at(img, centre[0] + ux * r - uy * o, centre[1] + uy * r + ux * o) {
                Some(v) => sum += v,
                None => return Some(out),
            }
        }
        out.radius_px.push(r);
        out.luma.push(sum / f64::from(2 * across + 1));
        r += cfg.step_px;
    }
    Some(out)
}

/// Median of each sample's window (clipped at the profile's ends).
fn moving_median(v: &[f64], half: usize) -> Vec<f64> {
    let mut buf = Vec::with_capacity(2 * half + 1);
    (0..v.len())
        .map(|i| {
            buf.clear();
            buf.extend_from_slice(&v[i.saturating_sub(half)..(i + half + 1).min(v.len())]);
            buf.sort_by(f64::total_cmp);
            buf[buf.len() / 2]
        })
        .collect()
}

/// Strips on a profile, sorted outward.
pub fn find_on_profile(p: &Profile, cfg: &MarkConfig) -> Vec<Mark> {
    let n = p.luma.len();
    if n < 3 {
        return Vec::new();
    }
    let half = ((cfg.window_px / cfg.step_px) / 2.0).round().max(1.0) as usize;
    let background = moving_median(&p.luma, half);
    let detail: Vec<f64> = p
        .luma
        .iter()
        .zip(&background)
        .map(|(v, b)| match cfg.polarity {
            Polarity::Bright => v - b,
            Polarity::Dark => b - v,
        })
        .collect();
    let mut marks: Vec<Mark> = Vec::new();
    let mut k = 0;
    while k < n {
        if detail[k] < cfg.min_contrast {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && detail[k] >= cfg.min_contrast {
            k += 1;
        }
        // A run touching the profile's ends may be cut off: its centre is unknown.
        if start == 0 || k == n {
            continue;
        }
        // Widen to where the contrast falls to half the threshold, so the centroid sees the
        // whole strip rather than only its top.
        let (mut a, mut b) = (start, k - 1);
        while a > 0 && detail[a - 1] >= 0.5 * cfg.min_contrast {
            a -= 1;
        }
        while b + 1 < n && detail[b + 1] >= 0.5 * cfg.min_contrast {
            b += 1;
        }
        let width = p.radius_px[k - 1] - p.radius_px[start] + cfg.step_px;
        if width > cfg.max_width_px {
            continue;
        }
        let (mut sw, mut swr, mut peak) = (0.0, 0.0, 0.0f64);
        for (d, r) in detail[a..=b].iter().zip(&p.radius_px[a..=b]) {
            sw += d.max(0.0);
            swr += d.max(0.0) * r;
            peak = peak.max(*d);
        }
        if sw > 0.0 {
            marks.push(Mark { radius_px: swr / sw, contrast: peak, width_px: width });
        }
    }
    // Minimum separation: of two centres too close together keep the stronger.
    let mut out: Vec<Mark> = Vec::new();
    for m in marks {
        match out.last_mut() {
            Some(last) if m.radius_px - last.radius_px < cfg.min_separation_px => {
                if m.contrast > last.contrast {
                    *last = m;
                }
            }
            _ => out.push(m),
        }
    }
    out
}

/// Strips along the ray from `centre` through `towards`, sorted outward (empty if the
/// direction is undefined).
pub fn find_marks(img: &RgbImage, centre: [f64; 2], towards: [f64; 2], cfg: &MarkConfig) -> Vec<Mark> {
    profile(img, centre, towards, cfg).map(|p| find_on_profile(&p, cfg)).unwrap_or_default()
}

/// Pairs marks with distances `first_cm`, `first_cm + spacing_cm`, ... outward, as calibration
/// points (the 2020 tool's click order: the n-th mark is n spacings away).
pub fn to_points(marks: &[Mark], first_cm: f64, spacing_cm: f64) -> Vec<super::CalPoint> {
    marks
        .iter()
        .enumerate()
        .map(|(i, m)| super::CalPoint { radius_px: m.radius_px, distance_cm: first_cm + spacing_cm * i as f64 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A horizontal strip pattern: grey 100 with strips of 200 centred at the given x.
    fn striped(centres: &[f64], width: f64) -> RgbImage {
        let (w, h) = (200u32, 21u32);
        let mut img = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                // Area coverage of the pixel [x - 0.5, x + 0.5] by the strips, for sub-pixel edges.
                let cover: f64 = centres
                    .iter()
                    .map(|c| {
                        let (a, b) = (c - width / 2.0, c + width / 2.0);
                        (b.min(f64::from(x) + 0.5) - a.max(f64::from(x) - 0.5)).clamp(0.0, 1.0)
                    })
                    .sum();
                let v = (100.0 + 100.0 * cover.min(1.0)).round() as u8;
                let i = ((y * w + x) * 3) as usize;
                img.data[i..i + 3].copy_from_slice(&[v, v, v]);
            }
        }
        img
    }

    #[test]
    fn finds_strip_centres_to_a_fraction_of_a_pixel() {
        let centres = [30.3, 61.7, 90.0, 112.25, 131.5, 148.8, 163.1];
        let img = striped(&centres, 4.0);
        let cfg = MarkConfig { end_px: 190.0, window_px: 31.0, ..MarkConfig::default() };
        let marks = find_marks(&img, [5.0, 10.0], [50.0, 10.0], &cfg);
        let found: Vec<f64> = marks.iter().map(|m| m.radius_px + 5.0).collect();
        assert_eq!(found.len(), centres.len(), "{found:?}");
        for (f, c) in found.iter().zip(&centres) {
            assert!((f - c).abs() < 0.1, "found {f}, strip at {c}");
        }
        // Dark marks on a bright ground: the same image, inverted.
        let mut inv = img.clone();
        inv.data.iter_mut().for_each(|v| *v = 255 - *v);
        let dark = MarkConfig { polarity: Polarity::Dark, ..cfg.clone() };
        assert_eq!(find_marks(&inv, [5.0, 10.0], [50.0, 10.0], &dark).len(), centres.len());
        // Searched for bright strips, the inverted image has only the gaps between its marks,
        // which are wider than the strips: none of them is centred on a strip.
        let wrong = find_marks(&inv, [5.0, 10.0], [50.0, 10.0], &cfg);
        assert!(wrong.iter().all(|m| centres.iter().all(|c| (m.radius_px + 5.0 - c).abs() > 1.0)), "{wrong:?}");
    }

    #[test]
    fn a_wide_edge_is_not_a_mark_and_close_centres_merge() {
        // A bright band 60 px wide (the end of the tape, a wall) and two strips 1 px apart.
        let img = striped(&[40.0, 41.5], 2.0);
        let mut band = img.clone();
        for y in 0..band.height {
            for x in 110..170u32 {
                let i = ((y * band.width + x) * 3) as usize;
                band.data[i..i + 3].copy_from_slice(&[220, 220, 220]);
            }
        }
        let cfg = MarkConfig { end_px: 190.0, window_px: 81.0, ..MarkConfig::default() };
        let marks = find_marks(&band, [0.0, 10.0], [1.0, 10.0], &cfg);
        assert_eq!(marks.len(), 1, "{marks:?}");
        assert!((marks[0].radius_px - 40.75).abs() < 0.5, "{marks:?}");
        assert!(find_marks(&img, [3.0, 3.0], [3.0, 3.0], &cfg).is_empty(), "no direction");
    }
}

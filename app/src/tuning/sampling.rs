//! Colour sampling from the image: a pixel in every space, growing a box to take a colour in,
//! a small box around a colour to exclude it, and fitting a box to a region's colours.
//!
//! HSV hue is circular: a box whose hue `min` is above its `max` wraps through 0, as the
//! classifier reads it, so every function here keeps hue ranges as short arcs.

use omicam::vision::{ColourBox, ColourSpace};

/// How far a colour's box reaches on each side when a class has no box to grow, or when a
/// colour is excluded, in each channel's units (hue in degrees).
pub fn default_margin(space: ColourSpace) -> [f64; 3] {
    match space {
        ColourSpace::Rgb | ColourSpace::Yuv => [6.0; 3],
        ColourSpace::Hsv => [4.0, 3.0, 3.0],
        ColourSpace::Lab => [3.0; 3],
    }
}

fn is_hue(space: ColourSpace, c: usize) -> bool {
    space == ColourSpace::Hsv && c == 0
}

/// Rounds to the precision a user reads and types (one decimal), so configs stay tidy.
fn tidy(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

/// The smallest change of `b` that contains the colour `v` (in `space`): a channel grows on the
/// side that needs less; hue grows along the shorter arc.
pub fn extend_box(b: &ColourBox, space: ColourSpace, v: [f64; 3]) -> ColourBox {
    let mut out = *b;
    let ranges = space.ranges();
    for c in 0..3 {
        let x = v[c].clamp(ranges[c].0, ranges[c].1);
        if is_hue(space, c) {
            let inside =
                if b.min[0] <= b.max[0] { b.min[0] <= x && x <= b.max[0] } else { x >= b.min[0] || x <= b.max[0] };
            if !inside {
                let below = (b.min[0] - x).rem_euclid(360.0);
                let above = (x - b.max[0]).rem_euclid(360.0);
                if below <= above {
                    out.min[0] = tidy(x.floor());
                } else {
                    out.max[0] = tidy(x.ceil());
                }
            }
        } else {
            out.min[c] = out.min[c].min(tidy(x.floor()));
            out.max[c] = out.max[c].max(tidy(x.ceil()));
        }
    }
    out
}

/// A box of half-width `margin` around `v`, clamped to the space (hue wraps instead).
pub fn box_around(space: ColourSpace, v: [f64; 3], margin: [f64; 3]) -> ColourBox {
    let ranges = space.ranges();
    let mut min = [0.0; 3];
    let mut max = [0.0; 3];
    for c in 0..3 {
        if is_hue(space, c) {
            min[c] = tidy((v[c] - margin[c]).rem_euclid(360.0).floor());
            max[c] = tidy((v[c] + margin[c]).rem_euclid(360.0).ceil());
        } else {
            min[c] = tidy((v[c] - margin[c]).floor().max(ranges[c].0));
            max[c] = tidy((v[c] + margin[c]).ceil().min(ranges[c].1));
        }
    }
    ColourBox { min, max }
}

/// The value at fraction `q` (0-1) of sorted `v`, linearly interpolated.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    if i + 1 < sorted.len() { sorted[i] + f * (sorted[i + 1] - sorted[i]) } else { sorted[i] }
}

/// Where to cut the hue circle for a set of hues: the middle of their widest empty gap, so a
/// red region (hues near 350 and 5) is one short arc, not nearly the whole circle.
fn hue_cut(hues: &[f64]) -> f64 {
    let mut h: Vec<f64> = hues.to_vec();
    h.sort_by(f64::total_cmp);
    let mut best = (h[0] + 360.0 - h[h.len() - 1], h[h.len() - 1]);
    for w in h.windows(2) {
        if w[1] - w[0] > best.0 {
            best = (w[1] - w[0], w[0]);
        }
    }
    (best.1 + best.0 / 2.0).rem_euclid(360.0)
}

/// A box holding the central `percentile` per cent (e.g. 95) of `colours` per channel in
/// `space`; `None` without colours.
pub fn fit_box(colours: &[[u8; 3]], space: ColourSpace, percentile: f64) -> Option<ColourBox> {
    if colours.is_empty() {
        return None;
    }
    let tail = (1.0 - percentile.clamp(1.0, 100.0) / 100.0) / 2.0;
    let values: Vec<[f64; 3]> = colours.iter().map(|&c| space.from_rgb(c)).collect();
    let mut min = [0.0; 3];
    let mut max = [0.0; 3];
    for c in 0..3 {
        let mut ch: Vec<f64> = values.iter().map(|v| v[c]).collect();
        if is_hue(space, c) {
            // Unroll the circle at the widest gap, take quantiles, roll back.
            let cut = hue_cut(&ch);
            for h in &mut ch {
                *h = (*h - cut).rem_euclid(360.0);
            }
            ch.sort_by(f64::total_cmp);
            min[c] = tidy((quantile(&ch, tail) + cut).rem_euclid(360.0).floor());
            max[c] = tidy((quantile(&ch, 1.0 - tail) + cut).rem_euclid(360.0).ceil());
        } else {
            ch.sort_by(f64::total_cmp);
            min[c] = tidy(quantile(&ch, tail).floor());
            max[c] = tidy(quantile(&ch, 1.0 - tail).ceil());
        }
    }
    Some(ColourBox { min, max })
}

/// Counts of `colours` per channel of `space` in `bins` equal bins across each channel's range.
pub fn histograms(colours: &[[u8; 3]], space: ColourSpace, bins: usize) -> [Vec<u32>; 3] {
    let bins = bins.max(1);
    let ranges = space.ranges();
    let mut out = [vec![0; bins], vec![0; bins], vec![0; bins]];
    for &rgb in colours {
        let v = space.from_rgb(rgb);
        for c in 0..3 {
            let (lo, hi) = ranges[c];
            let i = (((v[c] - lo) / (hi - lo)) * bins as f64).floor().clamp(0.0, (bins - 1) as f64) as usize;
            out[c][i] += 1;
        }
    }
    out
}

/// The colour written as the four spaces, one line each, for the hover readout.
pub fn describe(rgb: [u8; 3]) -> String {
    ColourSpace::ALL
        .iter()
        .map(|&s| {
            let v = s.from_rgb(rgb);
            let [a, b, c] = s.channels();
            match s {
                ColourSpace::Rgb => format!("RGB {a} {:.0}  {b} {:.0}  {c} {:.0}", v[0], v[1], v[2]),
                _ => format!("{} {a} {:.1}  {b} {:.1}  {c} {:.1}", name(s), v[0], v[1], v[2]),
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The space's name as the config writes it, upper-cased for the UI.
pub fn name(space: ColourSpace) -> &'static str {
    match space {
        ColourSpace::Rgb => "RGB",
        ColourSpace::Hsv => "HSV",
        ColourSpace::Yuv => "YUV",
        ColourSpace::Lab => "Lab",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hsv(min: [f64; 3], max: [f64; 3]) -> ColourBox {
        ColourBox { min, max }
    }

    #[test]
    fn extending_takes_the_colour_in_and_nothing_far_from_it() {
        let b = ColourBox::rgb([100, 100, 100], [120, 120, 120]);
        let e = extend_box(&b, ColourSpace::Rgb, [130.0, 110.0, 90.0]);
        assert_eq!(e, ColourBox::rgb([100, 100, 90], [130, 120, 120]));
        assert!(e.contains(ColourSpace::Rgb, [130.0, 110.0, 90.0]));
        assert_eq!(extend_box(&e, ColourSpace::Rgb, [110.0, 110.0, 110.0]), e, "an inside colour changes nothing");
    }

    #[test]
    fn hue_grows_along_the_shorter_arc_and_may_wrap() {
        let b = hsv([10.0, 50.0, 50.0], [30.0, 90.0, 90.0]);
        let e = extend_box(&b, ColourSpace::Hsv, [355.0, 60.0, 60.0]);
        assert_eq!(e.min[0], 355.0, "grows below 10 through 0, not above 30 round to 355");
        assert_eq!(e.max[0], 30.0);
        assert!(e.contains(ColourSpace::Hsv, [2.0, 60.0, 60.0]));
        assert!(!e.contains(ColourSpace::Hsv, [180.0, 60.0, 60.0]));
        let e = extend_box(&b, ColourSpace::Hsv, [60.0, 60.0, 60.0]);
        assert_eq!((e.min[0], e.max[0]), (10.0, 60.0));
    }

    #[test]
    fn a_box_around_red_wraps_and_is_clamped_elsewhere() {
        let b = box_around(ColourSpace::Hsv, [1.0, 99.0, 50.0], [4.0, 3.0, 3.0]);
        assert_eq!(b, hsv([357.0, 96.0, 47.0], [5.0, 100.0, 53.0]));
        assert!(b.contains(ColourSpace::Hsv, [359.0, 98.0, 50.0]));
        let b = box_around(ColourSpace::Rgb, [2.0, 250.0, 128.0], [6.0; 3]);
        assert_eq!(b, ColourBox::rgb([0, 244, 122], [8, 255, 134]));
    }

    #[test]
    fn a_fitted_box_holds_the_central_share_of_each_channel() {
        // 100 greys 0..99 in R, fixed G and B: the 90 % box runs from the 5th to the 95th percentile.
        let colours: Vec<[u8; 3]> = (0..100u8).map(|r| [r, 50, 200]).collect();
        let b = fit_box(&colours, ColourSpace::Rgb, 90.0).unwrap();
        assert_eq!(b.min, [4.0, 50.0, 200.0]);
        assert_eq!(b.max, [95.0, 50.0, 200.0]);
        assert_eq!(fit_box(&[], ColourSpace::Rgb, 90.0), None);
    }

    #[test]
    fn a_fitted_hue_range_across_red_is_the_short_arc() {
        let reds: Vec<[u8; 3]> = [[255, 0, 20], [255, 20, 0], [255, 0, 10], [255, 10, 0]].to_vec();
        let b = fit_box(&reds, ColourSpace::Hsv, 100.0).unwrap();
        assert!(b.min[0] > b.max[0], "wraps through 0: {b:?}");
        assert!(b.min[0] >= 350.0 && b.max[0] <= 6.0, "{b:?}");
        for c in reds {
            assert!(b.contains(ColourSpace::Hsv, ColourSpace::Hsv.from_rgb(c)), "{c:?} in {b:?}");
        }
    }

    #[test]
    fn histograms_count_every_colour_once_per_channel() {
        let colours = [[0, 128, 255], [255, 128, 0]];
        let h = histograms(&colours, ColourSpace::Rgb, 4);
        assert_eq!(h[0], [1, 0, 0, 1]);
        assert_eq!(h[1], [0, 0, 2, 0]);
        assert_eq!(h.iter().map(|c| c.iter().sum::<u32>()).collect::<Vec<_>>(), [2, 2, 2]);
    }

    #[test]
    fn the_readout_names_all_four_spaces() {
        let d = describe([255, 140, 0]);
        for s in ["RGB R 255", "HSV H 32.9", "YUV", "Lab L"] {
            assert!(d.contains(s), "{s} in {d}");
        }
    }
}

//! Preprocessing: which pixels of the crop are looked at (inside the mirror, outside the robot).
//!
//! The mask is stored as spans per row rather than a bitmap, so classification skips the black
//! surround and the robot body without a test per pixel. It is rebuilt whenever the geometry
//! changes, never cached across a config edit.

/// Half-open `[x0, x1)` spans of pixels to process, per row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowSpans {
    width: u32,
    rows: Vec<Vec<(u32, u32)>>,
}

impl RowSpans {
    /// Builds spans from a function giving the spans of row `y` (used by tests and odd masks).
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> Vec<(u32, u32)>) -> Self {
        Self { width, rows: (0..height).map(|y| f(width, y)).collect() }
    }

    /// Every pixel of a `width x height` image.
    pub fn full(width: u32, height: u32) -> Self {
        Self::from_fn(width, height, |w, _| vec![(0, w)])
    }

    /// Pixels within `outer_px` of `centre` and beyond `inner_px` of it (pixel (x, y) sits at
    /// (x, y), as in OpenCV, the same frame blob centroids use).
    pub fn annulus(width: u32, height: u32, centre: [f64; 2], outer_px: f64, inner_px: f64) -> Self {
        let interval = |y: u32, r: f64| -> Option<(f64, f64)> {
            let dy = f64::from(y) - centre[1];
            let h = r * r - dy * dy;
            (h > 0.0).then(|| {
                let s = h.sqrt();
                (centre[0] - s, centre[0] + s)
            })
        };
        // Pixel x is inside when x is in the open interval (a, b).
        let to_px = |a: f64, b: f64| -> (u32, u32) {
            let x0 = a.floor() + 1.0;
            let x1 = b.ceil();
            let clamp = |v: f64| v.clamp(0.0, f64::from(width)) as u32;
            (clamp(x0), clamp(x1))
        };
        Self::from_fn(width, height, |_, y| {
            let Some((a, b)) = interval(y, outer_px) else {
                return vec![];
            };
            let (x0, x1) = to_px(a, b);
            let hole = if inner_px > 0.0 { interval(y, inner_px) } else { None };
            let spans = match hole {
                Some((ia, ib)) => {
                    let (i0, i1) = to_px(ia, ib);
                    vec![(x0, i0.max(x0)), (i1.min(x1), x1)]
                }
                None => vec![(x0, x1)],
            };
            spans.into_iter().filter(|(a, b)| b > a).collect()
        })
    }

    /// Spans of row `y`.
    #[inline]
    pub fn row(&self, y: usize) -> &[(u32, u32)] {
        self.rows.get(y).map_or(&[], Vec::as_slice)
    }

    /// Number of pixels covered.
    pub fn pixel_count(&self) -> u64 {
        self.rows.iter().flatten().map(|(a, b)| u64::from(b - a)).sum()
    }

    /// Image width the spans were built for.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height the spans were built for (a row each).
    pub fn height(&self) -> u32 {
        self.rows.len() as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annulus_matches_a_per_pixel_test() {
        let (w, h) = (61, 47);
        let c = [30.3, 22.8];
        let spans = RowSpans::annulus(w, h, c, 20.0, 6.0);
        for y in 0..h {
            for x in 0..w {
                let d = (f64::from(x) - c[0]).hypot(f64::from(y) - c[1]);
                let want = d < 20.0 && d > 6.0;
                let got = spans.row(y as usize).iter().any(|&(a, b)| x >= a && x < b);
                assert_eq!(got, want, "pixel ({x},{y}) at distance {d}");
            }
        }
    }

    #[test]
    fn annulus_clips_to_the_image() {
        let spans = RowSpans::annulus(10, 10, [0.0, 0.0], 100.0, 0.0);
        assert_eq!(spans.pixel_count(), 100);
    }
}

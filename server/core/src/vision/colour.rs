//! Colour spaces a class can be defined in, with 8-bit RGB conversions in natural units.
//!
//! - RGB: 0-255 per channel.
//! - HSV: hue 0-360 degrees, saturation and value 0-100 %.
//! - YUV: BT.601 full range, Y 0-255, U and V 0-255 centred on 128 (JPEG's YCbCr).
//! - Lab: CIE L*a*b* under D65 from sRGB: L 0-100, a and b about -128 to 127.

/// A colour space for class boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColourSpace {
    /// 8-bit sRGB as captured.
    #[default]
    Rgb,
    /// Hue (deg), saturation (%), value (%).
    Hsv,
    /// BT.601 full-range luma and chroma.
    Yuv,
    /// CIE L*a*b*, D65.
    Lab,
}

impl ColourSpace {
    /// All spaces, in UI order.
    pub const ALL: [ColourSpace; 4] = [ColourSpace::Rgb, ColourSpace::Hsv, ColourSpace::Yuv, ColourSpace::Lab];

    /// Channel names.
    pub fn channels(self) -> [&'static str; 3] {
        match self {
            ColourSpace::Rgb => ["R", "G", "B"],
            ColourSpace::Hsv => ["H", "S", "V"],
            ColourSpace::Yuv => ["Y", "U", "V"],
            ColourSpace::Lab => ["L", "a", "b"],
        }
    }

    /// Range of each channel.
    pub fn ranges(self) -> [(f64, f64); 3] {
        match self {
            ColourSpace::Rgb | ColourSpace::Yuv => [(0.0, 255.0); 3],
            ColourSpace::Hsv => [(0.0, 360.0), (0.0, 100.0), (0.0, 100.0)],
            ColourSpace::Lab => [(0.0, 100.0), (-128.0, 127.0), (-128.0, 127.0)],
        }
    }

    /// Converts an 8-bit RGB colour into this space.
    pub fn from_rgb(self, rgb: [u8; 3]) -> [f64; 3] {
        let [r, g, b] = rgb.map(f64::from);
        match self {
            ColourSpace::Rgb => [r, g, b],
            ColourSpace::Hsv => {
                let max = r.max(g).max(b);
                let min = r.min(g).min(b);
                let d = max - min;
                let h = if d == 0.0 {
                    0.0
                } else if max == r {
                    60.0 * ((g - b) / d).rem_euclid(6.0)
                } else if max == g {
                    60.0 * ((b - r) / d + 2.0)
                } else {
                    60.0 * ((r - g) / d + 4.0)
                };
                let s = if max == 0.0 { 0.0 } else { d / max * 100.0 };
                [h, s, max / 255.0 * 100.0]
            }
            ColourSpace::Yuv => [
                0.299 * r + 0.587 * g + 0.114 * b,
                -0.168_736 * r - 0.331_264 * g + 0.5 * b + 128.0,
                0.5 * r - 0.418_688 * g - 0.081_312 * b + 128.0,
            ],
            ColourSpace::Lab => {
                let lin = |c: f64| {
                    let c = c / 255.0;
                    if c <= 0.040_45 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
                };
                let (r, g, b) = (lin(r), lin(g), lin(b));
                let x = (0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b) / 0.950_47;
                let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175_0 * b;
                let z = (0.019_333_9 * r + 0.119_192 * g + 0.950_304_1 * b) / 1.088_83;
                let f = |t: f64| {
                    const D: f64 = 6.0 / 29.0;
                    if t > D * D * D { t.cbrt() } else { t / (3.0 * D * D) + 4.0 / 29.0 }
                };
                let (fx, fy, fz) = (f(x), f(y), f(z));
                [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
            }
        }
    }

    /// Converts back to 8-bit RGB (rounded, clamped); the inverse of [`ColourSpace::from_rgb`].
    pub fn to_rgb(self, v: [f64; 3]) -> [u8; 3] {
        let q = |c: f64| c.round().clamp(0.0, 255.0) as u8;
        match self {
            ColourSpace::Rgb => v.map(q),
            ColourSpace::Hsv => {
                let (h, s, val) = (v[0].rem_euclid(360.0), v[1] / 100.0, v[2] / 100.0 * 255.0);
                let c = val * s;
                let x = c * (1.0 - ((h / 60.0).rem_euclid(2.0) - 1.0).abs());
                let m = val - c;
                let (r, g, b) = match (h / 60.0) as u32 {
                    0 => (c, x, 0.0),
                    1 => (x, c, 0.0),
                    2 => (0.0, c, x),
                    3 => (0.0, x, c),
                    4 => (x, 0.0, c),
                    _ => (c, 0.0, x),
                };
                [q(r + m), q(g + m), q(b + m)]
            }
            ColourSpace::Yuv => {
                let (y, u, w) = (v[0], v[1] - 128.0, v[2] - 128.0);
                [q(y + 1.402 * w), q(y - 0.344_136 * u - 0.714_136 * w), q(y + 1.772 * u)]
            }
            ColourSpace::Lab => {
                let fy = (v[0] + 16.0) / 116.0;
                let fx = fy + v[1] / 500.0;
                let fz = fy - v[2] / 200.0;
                let finv = |t: f64| {
                    const D: f64 = 6.0 / 29.0;
                    if t > D { t * t * t } else { 3.0 * D * D * (t - 4.0 / 29.0) }
                };
                let (x, y, z) = (finv(fx) * 0.950_47, finv(fy), finv(fz) * 1.088_83);
                let r = 3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z;
                let g = -0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z;
                let b = 0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z;
                let gamma = |c: f64| {
                    let c = c.clamp(0.0, 1.0);
                    255.0 * if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
                };
                [q(gamma(r)), q(gamma(g)), q(gamma(b))]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn reference_values() {
        use ColourSpace::*;
        // Lab D65 values from the CIE formulas (as published by Bruce Lindbloom's calculator).
        assert!(close(Lab.from_rgb([255, 255, 255]), [100.0, 0.0, 0.0], 0.01));
        assert!(close(Lab.from_rgb([255, 0, 0]), [53.24, 80.09, 67.20], 0.02));
        assert!(close(Lab.from_rgb([0, 255, 0]), [87.73, -86.18, 83.18], 0.02));
        assert!(close(Lab.from_rgb([0, 0, 255]), [32.30, 79.19, -107.86], 0.02));
        assert!(close(Hsv.from_rgb([255, 0, 0]), [0.0, 100.0, 100.0], 1e-9));
        assert!(close(Hsv.from_rgb([0, 128, 128]), [180.0, 100.0, 50.196], 0.001));
        assert!(close(Hsv.from_rgb([255, 0, 128]), [329.88, 100.0, 100.0], 0.01));
        assert!(close(Yuv.from_rgb([255, 255, 255]), [255.0, 128.0, 128.0], 0.001));
        assert!(close(Yuv.from_rgb([255, 0, 0]), [76.245, 84.972, 255.5], 0.001));
    }

    #[test]
    fn every_space_round_trips_8_bit_rgb() {
        for space in ColourSpace::ALL {
            let mut worst = 0i32;
            for r in (0..=255u8).step_by(3) {
                for g in (0..=255u8).step_by(5) {
                    for b in (0..=255u8).step_by(7) {
                        let back = space.to_rgb(space.from_rgb([r, g, b]));
                        for (x, y) in back.iter().zip([r, g, b]) {
                            worst = worst.max((i32::from(*x) - i32::from(y)).abs());
                        }
                    }
                }
            }
            assert!(worst <= 1, "{space:?}: round trip off by {worst}");
        }
    }
}

//! Mirror models: pixel radius from the mirror centre to ground distance in centimetres.

/// A mirror model as written in config; evaluated without any shared state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DewarpModel {
    /// `sum c_i r^i`, lowest power first.
    Polynomial {
        /// Coefficients, lowest power first.
        coefficients: Vec<f64>,
    },
    /// `a * exp(b r)`.
    Exp {
        /// Scale in cm.
        a: f64,
        /// Growth per pixel.
        b: f64,
    },
    /// `a * exp(b r) + c`.
    ExpOffset {
        /// Scale in cm.
        a: f64,
        /// Growth per pixel.
        b: f64,
        /// Offset in cm.
        c: f64,
    },
    /// `a1 * tan(a2 r)` (Tech United's model).
    Tan {
        /// Scale in cm.
        a1: f64,
        /// Radians per pixel.
        a2: f64,
    },
    /// Monotone cubic spline (Fritsch-Carlson) through `[pixel radius, cm]` points, increasing in
    /// radius; straight lines beyond the first and last point.
    Spline {
        /// `[radius_px, distance_cm]` knots, radius strictly increasing.
        points: Vec<[f64; 2]>,
    },
}

/// Secant slope of interval `k` (between knots k and k+1).
fn secant(p: &[[f64; 2]], k: usize) -> f64 {
    (p[k + 1][1] - p[k][1]) / (p[k + 1][0] - p[k][0])
}

/// Scale that keeps interval `k`'s Hermite cubic monotone (Fritsch-Carlson's circle of radius 3),
/// given the unscaled tangents at its ends.
fn interval_limit(p: &[[f64; 2]], k: usize) -> f64 {
    let d = secant(p, k);
    if d == 0.0 {
        return 0.0;
    }
    let h = (raw_tangent(p, k) / d).hypot(raw_tangent(p, k + 1) / d);
    if h > 3.0 { 3.0 / h } else { 1.0 }
}

/// Mean of the neighbouring secants (zero at a local extremum), one-sided at the ends.
fn raw_tangent(p: &[[f64; 2]], k: usize) -> f64 {
    let n = p.len();
    if k == 0 {
        return secant(p, 0);
    }
    if k == n - 1 {
        return secant(p, n - 2);
    }
    let (a, b) = (secant(p, k - 1), secant(p, k));
    if a * b <= 0.0 { 0.0 } else { 0.5 * (a + b) }
}

/// Tangent at knot `k`, limited by both intervals it belongs to: computed locally, so evaluating
/// the spline costs O(log n) with no allocation (the renderer evaluates it per pixel).
fn spline_tangent(p: &[[f64; 2]], k: usize) -> f64 {
    let n = p.len();
    let mut limit: f64 = 1.0;
    if k > 0 {
        limit = limit.min(interval_limit(p, k - 1));
    }
    if k < n - 1 {
        limit = limit.min(interval_limit(p, k));
    }
    raw_tangent(p, k) * limit
}

fn spline_eval(p: &[[f64; 2]], r: f64) -> f64 {
    let n = p.len();
    if n == 1 {
        return p[0][1];
    }
    if r <= p[0][0] {
        return p[0][1] + spline_tangent(p, 0) * (r - p[0][0]);
    }
    if r >= p[n - 1][0] {
        return p[n - 1][1] + spline_tangent(p, n - 1) * (r - p[n - 1][0]);
    }
    let k = p.partition_point(|q| q[0] <= r).saturating_sub(1).min(n - 2);
    let (x0, x1) = (p[k][0], p[k + 1][0]);
    let h = x1 - x0;
    let t = (r - x0) / h;
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * p[k][1]
        + (t3 - 2.0 * t2 + t) * h * spline_tangent(p, k)
        + (-2.0 * t3 + 3.0 * t2) * p[k + 1][1]
        + (t3 - t2) * h * spline_tangent(p, k + 1)
}

impl Default for DewarpModel {
    /// The 2020 mirror as its calibration CSV fits it: about `1.70 * exp(0.01323 r)` cm.
    fn default() -> Self {
        DewarpModel::Exp { a: 1.70, b: 0.01323 }
    }
}

impl DewarpModel {
    /// Ground distance in cm of a point seen at `radius_px` from the mirror centre.
    pub fn distance_cm(&self, radius_px: f64) -> f64 {
        match self {
            DewarpModel::Polynomial { coefficients } => {
                coefficients.iter().rev().fold(0.0, |acc, &c| acc * radius_px + c)
            }
            DewarpModel::Exp { a, b } => a * (b * radius_px).exp(),
            DewarpModel::ExpOffset { a, b, c } => a * (b * radius_px).exp() + c,
            DewarpModel::Tan { a1, a2 } => a1 * (a2 * radius_px).tan(),
            DewarpModel::Spline { points } => spline_eval(points, radius_px),
        }
    }

    /// Pixel radius at which the model reaches `distance_cm`, by bisection on `[0, max_radius_px]`
    /// (requires the model to be increasing there); `None` if out of range.
    pub fn radius_px(&self, distance_cm: f64, max_radius_px: f64) -> Option<f64> {
        let (mut lo, mut hi) = (0.0, max_radius_px);
        if distance_cm < self.distance_cm(lo) || distance_cm > self.distance_cm(hi) {
            return None;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.distance_cm(mid) < distance_cm {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }

    /// Distance in cm of a sphere's centre at `centre_height_cm`, seen from a viewpoint
    /// `camera_height_cm` above the floor as a blob from pixel radius `r_near` to `r_far`.
    ///
    /// The viewing rays tangent to a sphere make equal angles with the ray through its centre,
    /// so the centre's depression angle is the mean of the edges' angles; a blob's pixel
    /// centroid instead leans outward, where the mirror magnifies more (+2.7 % at 80 cm on the
    /// default mirror).
    pub fn sphere_distance_cm(&self, camera_height_cm: f64, centre_height_cm: f64, r_near: f64, r_far: f64) -> f64 {
        let h = camera_height_cm;
        let angle = |r: f64| (h / self.distance_cm(r).max(1e-9)).atan();
        let centre = 0.5 * (angle(r_near) + angle(r_far));
        (h - centre_height_cm) / centre.tan()
    }

    /// Checks the parameters are finite and the model is usable; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() { Ok(()) } else { Err(format!("{name} must be finite")) }
        };
        match self {
            DewarpModel::Polynomial { coefficients } => {
                if coefficients.is_empty() || coefficients.len() > 8 {
                    return Err(format!("coefficients: expected 1 to 8 values, got {}", coefficients.len()));
                }
                coefficients.iter().try_for_each(|&c| finite("coefficients", c))
            }
            DewarpModel::Exp { a, b } => finite("a", *a).and(finite("b", *b)),
            DewarpModel::ExpOffset { a, b, c } => finite("a", *a).and(finite("b", *b)).and(finite("c", *c)),
            DewarpModel::Tan { a1, a2 } => finite("a1", *a1).and(finite("a2", *a2)),
            DewarpModel::Spline { points } => {
                if points.len() < 2 || points.len() > 256 {
                    return Err(format!("points: expected 2 to 256 [radius_px, cm] pairs, got {}", points.len()));
                }
                if points.iter().flatten().any(|v| !v.is_finite()) {
                    return Err("points: every value must be finite".into());
                }
                if let Some(i) = points.windows(2).position(|w| w[1][0] <= w[0][0]) {
                    return Err(format!("points: radius must increase, but point {} is not after point {i}", i + 1));
                }
                if let Some(i) = points.windows(2).position(|w| w[1][1] < w[0][1]) {
                    return Err(format!("points: distance must not decrease, but point {} is below point {i}", i + 1));
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_uses_lowest_power_first() {
        let m = DewarpModel::Polynomial { coefficients: vec![1.0, 2.0, 3.0] };
        assert_eq!(m.distance_cm(2.0), 1.0 + 4.0 + 12.0);
    }

    #[test]
    fn the_2020_ini_model_gives_its_documented_values() {
        // From omicam.ini: 13.8 cm at 140 px, 79.4 cm at 272 px.
        let m = DewarpModel::Polynomial {
            coefficients: vec![-13.0953, 0.193448, 4.6318e-4, -5.0017e-6, 3.4878e-9, 5.8554e-11],
        };
        assert!((m.distance_cm(140.0) - 13.8).abs() < 0.1);
        assert!((m.distance_cm(272.0) - 79.4).abs() < 0.1);
    }

    #[test]
    fn spline_passes_through_its_knots_stays_monotone_and_extrapolates_linearly() {
        let pts: Vec<[f64; 2]> = (0..12)
            .map(|i| {
                let r = 40.0 + 28.0 * f64::from(i);
                [r, 1.70 * (0.01323 * r).exp()]
            })
            .collect();
        let m = DewarpModel::Spline { points: pts.clone() };
        m.validate().unwrap();
        for p in &pts {
            assert!((m.distance_cm(p[0]) - p[1]).abs() < 1e-9);
        }
        let mut prev = f64::NEG_INFINITY;
        for i in 0..=400 {
            let d = m.distance_cm(f64::from(i));
            assert!(d >= prev, "not monotone at {i}");
            prev = d;
        }
        // Between knots it follows the smooth curve it samples closely.
        let exact = 1.70 * (0.01323f64 * 200.0).exp();
        assert!((m.distance_cm(200.0) - exact).abs() < 0.02 * exact);
        // Beyond the last knot: a straight line.
        let (a, b, c) = (m.distance_cm(400.0), m.distance_cm(410.0), m.distance_cm(420.0));
        assert!(((b - a) - (c - b)).abs() < 1e-9);
        // Steps and flats that an unlimited cubic would overshoot stay monotone too.
        let steep = DewarpModel::Spline {
            points: vec![[0.0, 0.0], [10.0, 0.1], [20.0, 10.0], [30.0, 10.1], [40.0, 30.0], [50.0, 30.0]],
        };
        let mut prev = f64::NEG_INFINITY;
        for i in 0..=5000 {
            let d = steep.distance_cm(f64::from(i) * 0.01);
            assert!(d >= prev - 1e-12, "steep spline not monotone at {}", f64::from(i) * 0.01);
            prev = d;
        }
        let bad = DewarpModel::Spline { points: vec![[10.0, 1.0], [5.0, 2.0]] };
        assert!(bad.validate().unwrap_err().contains("radius must increase"));
    }

    #[test]
    fn radius_inverts_distance() {
        let m = DewarpModel::default();
        for r in [10.0, 100.0, 250.0, 380.0] {
            let d = m.distance_cm(r);
            let back = m.radius_px(d, 384.0).unwrap();
            assert!((back - r).abs() < 1e-6, "{r} -> {d} -> {back}");
        }
        assert!(m.radius_px(1e6, 384.0).is_none());
    }
}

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

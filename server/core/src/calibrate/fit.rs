//! Fitting a mirror model to calibration points: polynomials by QR least squares on a scaled
//! basis, `exp`, `exp_offset` and `tan` by Levenberg-Marquardt, and a monotone spline through
//! the points.

use super::linalg::{least_squares, least_squares_loo, levenberg_marquardt};
use super::points::CalPoint;
use crate::vision::DewarpModel;

/// A model family that can be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelKind {
    /// Polynomial of this degree (1-7).
    Poly(u8),
    /// `a exp(b r)`.
    Exp,
    /// `a exp(b r) + c`.
    ExpOffset,
    /// `a1 tan(a2 r)`.
    Tan,
    /// Monotone cubic spline through the points.
    Spline,
}

/// Every family, in the order tables list them.
pub const ALL_KINDS: [ModelKind; 11] = [
    ModelKind::Poly(1),
    ModelKind::Poly(2),
    ModelKind::Poly(3),
    ModelKind::Poly(4),
    ModelKind::Poly(5),
    ModelKind::Poly(6),
    ModelKind::Poly(7),
    ModelKind::Exp,
    ModelKind::ExpOffset,
    ModelKind::Tan,
    ModelKind::Spline,
];

/// What the user asked for: one family, or the best by cross-validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelChoice {
    /// This family.
    Kind(ModelKind),
    /// The monotonic family with the lowest leave-one-out RMSE.
    Auto,
}

/// The names `--model` accepts.
pub const MODEL_NAMES: &str = "poly1 to poly7, exp, exp_offset, tan, spline or auto";

/// Why a model could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Not a model name.
    #[error("unknown model `{0}`: expected {MODEL_NAMES}")]
    UnknownModel(String),
    /// Fewer points than the model has parameters.
    #[error("{model}: needs at least {needed} points (it has {needed} parameters), got {got}")]
    TooFewPoints {
        /// Model name.
        model: String,
        /// Points needed.
        needed: usize,
        /// Points given.
        got: usize,
    },
    /// The points cannot determine the model (repeated radii, or not increasing for a spline).
    #[error("{model}: {reason}")]
    BadPoints {
        /// Model name.
        model: String,
        /// What is wrong with the points.
        reason: String,
    },
    /// The solver found no usable parameters.
    #[error("{model}: the fit did not converge ({reason})")]
    NoFit {
        /// Model name.
        model: String,
        /// Why.
        reason: String,
    },
}

impl std::str::FromStr for ModelChoice {
    type Err = FitError;

    fn from_str(s: &str) -> Result<Self, FitError> {
        let t = s.trim().to_ascii_lowercase();
        Ok(match t.as_str() {
            "auto" => ModelChoice::Auto,
            "exp" => ModelChoice::Kind(ModelKind::Exp),
            "exp_offset" => ModelChoice::Kind(ModelKind::ExpOffset),
            "tan" => ModelChoice::Kind(ModelKind::Tan),
            "spline" => ModelChoice::Kind(ModelKind::Spline),
            _ => match t.strip_prefix("poly").and_then(|d| d.parse::<u8>().ok()) {
                Some(d @ 1..=7) => ModelChoice::Kind(ModelKind::Poly(d)),
                _ => return Err(FitError::UnknownModel(s.to_string())),
            },
        })
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelKind::Poly(d) => write!(f, "poly{d}"),
            ModelKind::Exp => f.write_str("exp"),
            ModelKind::ExpOffset => f.write_str("exp_offset"),
            ModelKind::Tan => f.write_str("tan"),
            ModelKind::Spline => f.write_str("spline"),
        }
    }
}

impl ModelKind {
    /// Number of free parameters (a spline's knots are the points themselves: at least two).
    pub fn parameters(self) -> usize {
        match self {
            ModelKind::Poly(d) => usize::from(d) + 1,
            ModelKind::Exp | ModelKind::Tan | ModelKind::Spline => 2,
            ModelKind::ExpOffset => 3,
        }
    }

    /// The family of a model as written in config (polynomials by their degree).
    pub fn of(model: &DewarpModel) -> ModelKind {
        match model {
            DewarpModel::Polynomial { coefficients } => ModelKind::Poly(coefficients.len().saturating_sub(1) as u8),
            DewarpModel::Exp { .. } => ModelKind::Exp,
            DewarpModel::ExpOffset { .. } => ModelKind::ExpOffset,
            DewarpModel::Tan { .. } => ModelKind::Tan,
            DewarpModel::Spline { .. } => ModelKind::Spline,
        }
    }
}

/// The model's parameters as a flat list: polynomial coefficients lowest power first, `[a, b]`,
/// `[a, b, c]`, `[a1, a2]`, or a spline's knots `r0, d0, r1, d1, ...`.
pub fn coefficients(model: &DewarpModel) -> Vec<f64> {
    match model {
        DewarpModel::Polynomial { coefficients } => coefficients.clone(),
        DewarpModel::Exp { a, b } => vec![*a, *b],
        DewarpModel::ExpOffset { a, b, c } => vec![*a, *b, *c],
        DewarpModel::Tan { a1, a2 } => vec![*a1, *a2],
        DewarpModel::Spline { points } => points.iter().flatten().copied().collect(),
    }
}

/// Fits one family to the points.
pub fn fit(kind: ModelKind, points: &[CalPoint]) -> Result<DewarpModel, FitError> {
    fit_from(kind, points, None)
}

/// Fits like [`fit`], starting the iterative families from `near`, a fit of the same family to
/// nearly the same points (cross-validation refits without a few of them): their start scans
/// are skipped, and a start that fails falls back to the scans.
pub fn refit(kind: ModelKind, points: &[CalPoint], near: &DewarpModel) -> Result<DewarpModel, FitError> {
    fit_from(kind, points, Some(near))
}

fn fit_from(kind: ModelKind, points: &[CalPoint], near: Option<&DewarpModel>) -> Result<DewarpModel, FitError> {
    let name = kind.to_string();
    if points.len() < kind.parameters() {
        return Err(FitError::TooFewPoints { model: name, needed: kind.parameters(), got: points.len() });
    }
    if let Some(p) = points.iter().find(|p| !(p.radius_px.is_finite() && p.distance_cm.is_finite())) {
        return Err(FitError::BadPoints { model: name, reason: format!("point {p:?} is not finite") });
    }
    let distinct = {
        let mut r: Vec<f64> = points.iter().map(|p| p.radius_px).collect();
        r.sort_by(f64::total_cmp);
        r.dedup();
        r.len()
    };
    if distinct < kind.parameters() {
        return Err(FitError::BadPoints {
            model: name,
            reason: format!("only {distinct} distinct radii, {} needed", kind.parameters()),
        });
    }
    let model = match kind {
        ModelKind::Poly(d) => fit_poly(usize::from(d), points).ok_or_else(|| no_fit(&name, "rank deficient"))?,
        ModelKind::Exp => match near {
            Some(&DewarpModel::Exp { a, b }) => lm_exp(points, [a, b]),
            _ => None,
        }
        .or_else(|| fit_exp(points))
        .ok_or_else(|| no_fit(&name, "no positive scale"))?,
        ModelKind::ExpOffset => match near {
            Some(&DewarpModel::ExpOffset { a, b, c }) => lm_exp_offset(points, [a, b, c]),
            _ => None,
        }
        .or_else(|| fit_exp_offset(points))
        .ok_or_else(|| no_fit(&name, "no usable start"))?,
        ModelKind::Tan => match near {
            Some(&DewarpModel::Tan { a1, a2 }) => lm_tan(points, [a1, a2]),
            _ => None,
        }
        .or_else(|| fit_tan(points))
        .ok_or_else(|| no_fit(&name, "no a2 keeps a2*r below pi/2"))?,
        ModelKind::Spline => {
            fit_spline(points).map_err(|reason| FitError::BadPoints { model: name.clone(), reason })?
        }
    };
    model.validate().map_err(|e| no_fit(&name, &e))?;
    Ok(model)
}

fn no_fit(model: &str, reason: &str) -> FitError {
    FitError::NoFit { model: model.to_string(), reason: reason.to_string() }
}

/// Degree-`d` least squares in `t = (r - m) / s` (the radii mapped to [-1, 1]), converted to raw
/// powers of `r`: raw pixel powers up to 270^7 make the Vandermonde matrix useless, scaled ones
/// are well conditioned.
fn fit_poly(d: usize, points: &[CalPoint]) -> Option<DewarpModel> {
    let (a, m, s) = scaled_basis(d, points);
    let b: Vec<f64> = points.iter().map(|p| p.distance_cm).collect();
    let beta = least_squares(&a, &b, points.len(), d + 1)?;
    Some(DewarpModel::Polynomial { coefficients: scaled_to_raw(&beta, m, s) })
}

/// Each point's leave-one-out residual for the degree-`d` fit, cm (what the fit to every other
/// point predicts, less its distance), from one factorisation: a polynomial is linear in its
/// coefficients. A point the others barely determine is refitted without (see
/// [`least_squares_loo`]). `None` if the fit fails or some point's refit does.
pub fn poly_loo_residuals(d: usize, points: &[CalPoint]) -> Option<Vec<f64>> {
    let (a, _, _) = scaled_basis(d, points);
    let b: Vec<f64> = points.iter().map(|p| p.distance_cm).collect();
    let loo = least_squares_loo(&a, &b, points.len(), d + 1)?;
    let kind = ModelKind::Poly(u8::try_from(d).ok()?);
    loo.into_iter()
        .enumerate()
        .map(|(i, e)| match e {
            // Data less fit, turned to fit less data as a refit gives it.
            Some(e) => Some(-e),
            None => {
                let rest: Vec<CalPoint> = points.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, p)| *p).collect();
                let m = fit(kind, &rest).ok()?;
                Some(m.distance_cm(points[i].radius_px) - points[i].distance_cm)
            }
        })
        .collect()
}

/// The degree-`d` Vandermonde matrix of the points' radii mapped to [-1, 1], and the mapping's
/// centre and half-width.
fn scaled_basis(d: usize, points: &[CalPoint]) -> (Vec<f64>, f64, f64) {
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.radius_px), hi.max(p.radius_px)));
    let m = 0.5 * (lo + hi);
    let s = (0.5 * (hi - lo)).max(1e-9);
    let cols = d + 1;
    let mut a = Vec::with_capacity(points.len() * cols);
    for p in points {
        let t = (p.radius_px - m) / s;
        let mut v = 1.0;
        for _ in 0..cols {
            a.push(v);
            v *= t;
        }
    }
    (a, m, s)
}

/// Raw power coefficients of `sum beta_k ((r - m) / s)^k`, lowest first.
pub fn scaled_to_raw(beta: &[f64], m: f64, s: f64) -> Vec<f64> {
    let mut out = vec![0.0; beta.len()];
    // `basis` holds ((r - m) / s)^k in raw powers.
    let mut basis = vec![1.0];
    for &b in beta {
        for (o, q) in out.iter_mut().zip(&basis) {
            *o += b * q;
        }
        let mut next = vec![0.0; basis.len() + 1];
        for (i, q) in basis.iter().enumerate() {
            next[i] += -m / s * q;
            next[i + 1] += q / s;
        }
        basis = next;
    }
    out
}

/// Weighted log-linear fit of `ln(d - c) = ln a + b r` (weights `(d - c)^2` undo the log's
/// stretching of small values); `None` if any `d - c` is not positive.
fn log_linear(points: &[CalPoint], c: f64) -> Option<(f64, f64)> {
    let mut a = Vec::new();
    let mut y = Vec::new();
    for p in points {
        let v = p.distance_cm - c;
        if v <= 0.0 {
            return None;
        }
        a.extend([v, v * p.radius_px]);
        y.push(v * v.ln());
    }
    let x = least_squares(&a, &y, points.len(), 2)?;
    Some((x[0].exp(), x[1]))
}

fn fit_exp(points: &[CalPoint]) -> Option<DewarpModel> {
    let (a0, b0) = log_linear(points, 0.0).unwrap_or((1.0, 0.0));
    lm_exp(points, [a0, b0])
}

fn lm_exp(points: &[CalPoint], start: [f64; 2]) -> Option<DewarpModel> {
    let res = levenberg_marquardt(&start, points.len(), 200, |p, r, j| {
        for (i, q) in points.iter().enumerate() {
            let e = (p[1] * q.radius_px).exp();
            r[i] = p[0] * e - q.distance_cm;
            j[2 * i] = e;
            j[2 * i + 1] = p[0] * q.radius_px * e;
        }
        true
    })?;
    let [a, b] = [res.params[0], res.params[1]];
    (a > 0.0 && a.is_finite() && b.is_finite()).then_some(DewarpModel::Exp { a, b })
}

fn exp_offset_cost(points: &[CalPoint], a: f64, b: f64, c: f64) -> f64 {
    points.iter().map(|q| (a * (b * q.radius_px).exp() + c - q.distance_cm).powi(2)).sum()
}

fn fit_exp_offset(points: &[CalPoint]) -> Option<DewarpModel> {
    let (dmin, dmax) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.distance_cm), hi.max(p.distance_cm)));
    let span = (dmax - dmin).max(1e-6);
    // Start from the best log-linear fit over a range of offsets below the smallest distance.
    let mut best: Option<([f64; 3], f64)> = None;
    for k in 0..60 {
        let c = dmin - span * (1e-3 + 4.0 * f64::from(k) / 59.0);
        if let Some((a, b)) = log_linear(points, c) {
            let cost = exp_offset_cost(points, a, b, c);
            if best.is_none_or(|(_, bc)| cost < bc) {
                best = Some(([a, b, c], cost));
            }
        }
    }
    let (start, _) = best?;
    lm_exp_offset(points, start)
}

fn lm_exp_offset(points: &[CalPoint], start: [f64; 3]) -> Option<DewarpModel> {
    let res = levenberg_marquardt(&start, points.len(), 500, |p, r, j| {
        for (i, q) in points.iter().enumerate() {
            let e = (p[1] * q.radius_px).exp();
            r[i] = p[0] * e + p[2] - q.distance_cm;
            j[3 * i] = e;
            j[3 * i + 1] = p[0] * q.radius_px * e;
            j[3 * i + 2] = 1.0;
        }
        true
    })?;
    let [a, b, c] = [res.params[0], res.params[1], res.params[2]];
    [a, b, c].iter().all(|v| v.is_finite()).then_some(DewarpModel::ExpOffset { a, b, c })
}

/// Largest `a2 * r_max` allowed: short of the pole at pi/2, where the model would blow up
/// inside the calibrated range.
const TAN_LIMIT: f64 = 0.999 * std::f64::consts::FRAC_PI_2;

fn fit_tan(points: &[CalPoint]) -> Option<DewarpModel> {
    let rmax = points.iter().fold(0.0f64, |m, p| m.max(p.radius_px.abs())).max(1e-9);
    // For a fixed a2 the best a1 is linear; scan a2 for a start.
    let best_a1 = |a2: f64| {
        let (num, den) = points.iter().fold((0.0, 0.0), |(n, d), q| {
            let t = (a2 * q.radius_px).tan();
            (n + t * q.distance_cm, d + t * t)
        });
        num / den.max(1e-300)
    };
    let cost = |a1: f64, a2: f64| -> f64 {
        points.iter().map(|q| (a1 * (a2 * q.radius_px).tan() - q.distance_cm).powi(2)).sum()
    };
    let mut start: Option<([f64; 2], f64)> = None;
    for k in 1..=200 {
        let a2 = TAN_LIMIT / rmax * f64::from(k) / 200.0;
        let a1 = best_a1(a2);
        let c = cost(a1, a2);
        if c.is_finite() && start.is_none_or(|(_, bc)| c < bc) {
            start = Some(([a1, a2], c));
        }
    }
    let (start, _) = start?;
    lm_tan(points, start)
}

/// Levenberg-Marquardt for `tan` in `(s, a2)` with `s = a1 a2`, the slope at the centre: where
/// a line fits the points best, `a1 -> inf, a2 -> 0` is a curved valley in `(a1, a2)` that the
/// solver creeps along for hundreds of steps, and a straight one in `(s, a2)`.
fn lm_tan(points: &[CalPoint], start: [f64; 2]) -> Option<DewarpModel> {
    let rmax = points.iter().fold(0.0f64, |m, p| m.max(p.radius_px.abs())).max(1e-9);
    let res = levenberg_marquardt(&[start[0] * start[1], start[1]], points.len(), 500, |p, r, j| {
        let (s, a2) = (p[0], p[1]);
        if !(a2 > 0.0 && a2 * rmax < TAN_LIMIT) {
            return false;
        }
        for (i, q) in points.iter().enumerate() {
            let t = (a2 * q.radius_px).tan();
            r[i] = s * t / a2 - q.distance_cm;
            j[2 * i] = t / a2;
            j[2 * i + 1] = s * (q.radius_px * (1.0 + t * t) * a2 - t) / (a2 * a2);
        }
        true
    })?;
    let (s, a2) = (res.params[0], res.params[1]);
    let a1 = s / a2;
    (a1.is_finite() && a2.is_finite()).then_some(DewarpModel::Tan { a1, a2 })
}

fn fit_spline(points: &[CalPoint]) -> Result<DewarpModel, String> {
    let mut knots: Vec<[f64; 2]> = points.iter().map(|p| [p.radius_px, p.distance_cm]).collect();
    knots.sort_by(|a, b| a[0].total_cmp(&b[0]));
    if let Some(w) = knots.windows(2).find(|w| w[1][0] == w[0][0]) {
        return Err(format!("two points at {} px: a spline needs one distance per radius", w[0][0]));
    }
    if let Some(w) = knots.windows(2).find(|w| w[1][1] < w[0][1]) {
        return Err(format!(
            "the distance falls from {} cm at {} px to {} cm at {} px: a monotone spline needs distances that grow \
             with radius",
            w[0][1], w[0][0], w[1][1], w[1][0]
        ));
    }
    if knots.len() > 256 {
        return Err(format!("{} points: a spline takes at most 256", knots.len()));
    }
    Ok(DewarpModel::Spline { points: knots })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn samples(f: impl Fn(f64) -> f64, n: usize, lo: f64, hi: f64, sigma: f64, seed: u64) -> Vec<CalPoint> {
        let mut rng = Rng::new(seed, 7);
        (0..n)
            .map(|i| {
                let r = lo + (hi - lo) * i as f64 / (n - 1) as f64;
                CalPoint { radius_px: r, distance_cm: f(r) + sigma * rng.gauss() }
            })
            .collect()
    }

    fn max_error(m: &DewarpModel, f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
        (0..=200)
            .map(|i| lo + (hi - lo) * f64::from(i) / 200.0)
            .map(|r| (m.distance_cm(r) - f(r)).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn names_parse_and_unknown_ones_list_the_choices() {
        assert_eq!("poly5".parse::<ModelChoice>().unwrap(), ModelChoice::Kind(ModelKind::Poly(5)));
        assert_eq!("exp_offset".parse::<ModelChoice>().unwrap(), ModelChoice::Kind(ModelKind::ExpOffset));
        assert_eq!("auto".parse::<ModelChoice>().unwrap(), ModelChoice::Auto);
        for k in ALL_KINDS {
            assert_eq!(k.to_string().parse::<ModelChoice>().unwrap(), ModelChoice::Kind(k));
        }
        let e = "poly8".parse::<ModelChoice>().unwrap_err().to_string();
        assert!(e.contains("poly8") && e.contains("poly1 to poly7"), "{e}");
        assert!("cubic".parse::<ModelChoice>().is_err());
    }

    #[test]
    fn scaled_basis_converts_to_the_same_raw_polynomial() {
        let beta = [1.5, -2.0, 0.25, 3.0];
        let (m, s) = (190.0, 80.0);
        let raw = scaled_to_raw(&beta, m, s);
        let model = DewarpModel::Polynomial { coefficients: raw };
        for r in [100.0, 190.0, 275.0] {
            let t: f64 = (r - m) / s;
            let expected: f64 = beta.iter().enumerate().map(|(k, b)| b * t.powi(k as i32)).sum();
            assert!((model.distance_cm(r) - expected).abs() < 1e-9, "{r}");
        }
    }

    #[test]
    fn polynomials_are_recovered_from_noisy_samples() {
        // A cubic in pixel units, like a real mirror between 100 and 300 px.
        let truth = [-5.0, 0.12, 1.2e-4, 1.5e-6];
        let f = |r: f64| truth.iter().rev().fold(0.0, |acc, c| acc * r + c);
        let pts = samples(f, 40, 100.0, 300.0, 0.05, 1);
        let m = fit(ModelKind::Poly(3), &pts).unwrap();
        let err = max_error(&m, f, 100.0, 300.0);
        // 40 samples of sigma 0.05 cm: the fitted curve is within a few sigma / sqrt(10).
        assert!(err < 0.06, "max error {err} cm");
        let c = coefficients(&m);
        assert!((c[3] - truth[3]).abs() < 0.05 * truth[3], "{c:?}");
        // Exact data, degree 7 from 8 points: passes through them.
        let pts = samples(f, 8, 100.0, 300.0, 0.0, 2);
        let m = fit(ModelKind::Poly(7), &pts).unwrap();
        assert!(pts.iter().all(|p| (m.distance_cm(p.radius_px) - p.distance_cm).abs() < 1e-6));
        let e = fit(ModelKind::Poly(7), &pts[..7]).unwrap_err().to_string();
        assert_eq!(e, "poly7: needs at least 8 points (it has 8 parameters), got 7");
    }

    #[test]
    fn exponentials_are_recovered_from_noisy_samples() {
        let f = |r: f64| 1.7 * (0.01323 * r).exp();
        let pts = samples(f, 30, 100.0, 280.0, 0.1, 3);
        let m = fit(ModelKind::Exp, &pts).unwrap();
        let DewarpModel::Exp { a, b } = m else { panic!("{m:?}") };
        assert!((a - 1.7).abs() < 0.03 && (b - 0.01323).abs() < 1e-4, "a {a} b {b}");
        let g = |r: f64| 4.0 * (0.011 * r).exp() - 12.0;
        let pts = samples(g, 30, 100.0, 280.0, 0.1, 4);
        let m = fit(ModelKind::ExpOffset, &pts).unwrap();
        assert!(max_error(&m, g, 100.0, 280.0) < 0.15, "{m:?}");
        let DewarpModel::ExpOffset { a, b, c } = m else { panic!("{m:?}") };
        assert!((b - 0.011).abs() < 3e-4 && (a - 4.0).abs() < 0.4 && (c + 12.0).abs() < 1.5, "{a} {b} {c}");
    }

    #[test]
    fn tan_is_recovered_and_stays_short_of_its_pole() {
        let f = |r: f64| 12.0 * (0.0045 * r).tan();
        let pts = samples(f, 30, 60.0, 320.0, 0.1, 5);
        let m = fit(ModelKind::Tan, &pts).unwrap();
        let DewarpModel::Tan { a1, a2 } = m else { panic!("{m:?}") };
        assert!((a2 - 0.0045).abs() < 2e-5 && (a1 - 12.0).abs() < 0.2, "a1 {a1} a2 {a2}");
        assert!(a2 * 320.0 < std::f64::consts::FRAC_PI_2);
        // Points on a line: the best tan is the line's limit, a2 -> 0 with a1 a2 the slope.
        let line = |r: f64| 0.4 * r + 0.0;
        let pts = samples(line, 20, 60.0, 320.0, 0.0, 6);
        let m = fit(ModelKind::Tan, &pts).unwrap();
        assert!(max_error(&m, line, 60.0, 320.0) < 0.05, "{m:?}");
    }

    #[test]
    fn a_refit_from_the_full_fit_finds_what_a_fit_from_scratch_does() {
        // Cross-validation refits each family without one point, starting from the fit to all
        // of them; the warm start must land on the same optimum as the start scans.
        type Curve = fn(f64) -> f64;
        let cases: [(ModelKind, Curve); 3] = [
            (ModelKind::Exp, |r| 1.7 * (0.01323 * r).exp()),
            (ModelKind::ExpOffset, |r| 4.0 * (0.011 * r).exp() - 12.0),
            (ModelKind::Tan, |r| 12.0 * (0.0045 * r).tan()),
        ];
        for (seed, (kind, f)) in cases.into_iter().enumerate() {
            let pts = samples(f, 20, 60.0, 300.0, 0.2, 10 + seed as u64);
            let full = fit(kind, &pts).unwrap();
            for left_out in [0, 7, 19] {
                let rest: Vec<CalPoint> =
                    pts.iter().enumerate().filter(|(k, _)| *k != left_out).map(|(_, p)| *p).collect();
                let cold = fit(kind, &rest).unwrap();
                let warm = refit(kind, &rest, &full).unwrap();
                let gap = max_error(&warm, |r| cold.distance_cm(r), 60.0, 300.0);
                assert!(gap < 1e-6, "{kind} without point {left_out}: warm {warm:?} vs cold {cold:?}");
            }
        }
        // A start of another family, or one the solver cannot use, falls back to the scans.
        let pts = samples(|r| 12.0 * (0.0045 * r).tan(), 20, 60.0, 300.0, 0.0, 20);
        let cold = fit(ModelKind::Tan, &pts).unwrap();
        let beyond_pole = DewarpModel::Tan { a1: 1.0, a2: 1.0 };
        for near in [DewarpModel::Exp { a: 1.0, b: 0.01 }, beyond_pole] {
            assert_eq!(refit(ModelKind::Tan, &pts, &near).unwrap(), cold);
        }
    }

    #[test]
    fn spline_passes_through_the_points_and_refuses_falling_ones() {
        let pts = samples(|r| 1.7 * (0.01323 * r).exp(), 12, 100.0, 280.0, 0.0, 6);
        let mut shuffled = pts.clone();
        shuffled.reverse();
        let m = fit(ModelKind::Spline, &shuffled).unwrap();
        for p in &pts {
            assert!((m.distance_cm(p.radius_px) - p.distance_cm).abs() < 1e-9);
        }
        let mut bad = pts.clone();
        bad[3].distance_cm = 0.0;
        assert!(fit(ModelKind::Spline, &bad).unwrap_err().to_string().contains("falls"));
        let one = [CalPoint { radius_px: 1.0, distance_cm: 1.0 }];
        assert!(matches!(fit(ModelKind::Exp, &one), Err(FitError::TooFewPoints { needed: 2, got: 1, .. })));
        let same = [CalPoint { radius_px: 1.0, distance_cm: 1.0 }, CalPoint { radius_px: 1.0, distance_cm: 2.0 }];
        assert!(fit(ModelKind::Poly(1), &same).unwrap_err().to_string().contains("distinct radii"));
    }
}

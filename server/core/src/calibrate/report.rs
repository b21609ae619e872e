//! How well a fitted model explains the points: R², RMSE, worst residual, leave-one-out RMSE,
//! monotonicity over the mirror and the pixel range the points cover; and the `auto` choice.

use super::fit::{self, ALL_KINDS, FitError, ModelKind};
use super::points::CalPoint;
use crate::vision::DewarpModel;

/// Samples per pixel of the monotonicity check (every quarter pixel).
const MONOTONE_SAMPLES_PER_PX: f64 = 4.0;

/// A fitted model and its figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FitReport {
    /// Family name (`poly5`, `exp`, ...).
    pub model: String,
    /// The fitted model, as config takes it.
    pub dewarp: DewarpModel,
    /// Coefficient of determination `1 - SSres / SStot` over the points.
    pub r2: f64,
    /// Root mean square residual, cm.
    pub rmse: f64,
    /// Largest absolute residual, cm.
    pub max_residual: f64,
    /// RMSE of each point predicted by the model refitted without it, cm; `None` when too few
    /// points are left to refit.
    pub loo_rmse: Option<f64>,
    /// Strictly increasing over `[0, mirror_radius_px]`.
    pub monotonic: bool,
    /// First radius (px) at which the model stops increasing, when it is not monotonic.
    pub not_increasing_at_px: Option<f64>,
    /// Smallest and largest point radius, px: outside it the model extrapolates.
    pub range_px: [f64; 2],
    /// Mirror radius the monotonicity check and `edge_cm` used, px.
    pub mirror_radius_px: f64,
    /// The model's distance at the mirror edge, cm.
    pub edge_cm: f64,
    /// Number of points fitted.
    pub points: usize,
}

impl FitReport {
    /// Whether `radius_px` lies outside the points' radii (the model is extrapolated there).
    pub fn extrapolates(&self, radius_px: f64) -> bool {
        radius_px < self.range_px[0] || radius_px > self.range_px[1]
    }

    /// The model's parameters as a flat list (see [`fit::coefficients`]).
    pub fn coefficients(&self) -> Vec<f64> {
        fit::coefficients(&self.dewarp)
    }
}

/// Fits `kind` and measures it; `mirror_radius_px` bounds the monotonicity check.
pub fn report(kind: ModelKind, points: &[CalPoint], mirror_radius_px: f64) -> Result<FitReport, FitError> {
    let dewarp = fit::fit(kind, points)?;
    let residuals: Vec<f64> = points.iter().map(|p| dewarp.distance_cm(p.radius_px) - p.distance_cm).collect();
    let n = points.len() as f64;
    let mean = points.iter().map(|p| p.distance_cm).sum::<f64>() / n;
    let ss_tot: f64 = points.iter().map(|p| (p.distance_cm - mean).powi(2)).sum();
    let ss_res: f64 = residuals.iter().map(|r| r * r).sum();
    let loo = loo_rmse(kind, points, &dewarp);
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.radius_px), hi.max(p.radius_px)));
    let not_increasing_at_px = first_not_increasing(&dewarp, mirror_radius_px);
    Ok(FitReport {
        model: kind.to_string(),
        r2: if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { f64::NAN },
        rmse: (ss_res / n).sqrt(),
        max_residual: residuals.iter().fold(0.0, |m, r| m.max(r.abs())),
        loo_rmse: loo,
        monotonic: not_increasing_at_px.is_none(),
        not_increasing_at_px,
        range_px: [lo, hi],
        mirror_radius_px,
        edge_cm: dewarp.distance_cm(mirror_radius_px),
        points: points.len(),
        dewarp,
    })
}

/// Up to this many points the cross-validation leaves one point out at a time; beyond it,
/// one of [`CV_FOLDS`] interleaved folds: the figure stays a held-out error while the cost
/// stays `CV_FOLDS` fits instead of one per point (a CSV of 400 marks would take 400).
pub const LOO_MAX_POINTS: usize = 64;
/// Folds of the cross-validation beyond [`LOO_MAX_POINTS`].
pub const CV_FOLDS: usize = 32;

/// Cross-validated RMSE: each point predicted by the model fitted without it (leave-one-out
/// up to [`LOO_MAX_POINTS`], else without its fold), each refit starting from `full`, the fit to
/// all of them.
fn loo_rmse(kind: ModelKind, points: &[CalPoint], full: &DewarpModel) -> Option<f64> {
    if points.len() <= kind.parameters() {
        return None;
    }
    if let ModelKind::Poly(d) = kind
        && points.len() <= LOO_MAX_POINTS
    {
        // Leaving each point out of a linear fit needs no refit.
        let residuals = fit::poly_loo_residuals(usize::from(d), points)?;
        let v = (residuals.iter().map(|e| e * e).sum::<f64>() / points.len() as f64).sqrt();
        return v.is_finite().then_some(v);
    }
    let folds = if points.len() <= LOO_MAX_POINTS { points.len() } else { CV_FOLDS };
    let mut ss = 0.0;
    for fold in 0..folds {
        let rest: Vec<CalPoint> =
            points.iter().enumerate().filter(|(k, _)| k % folds != fold).map(|(_, p)| *p).collect();
        let m = fit::refit(kind, &rest, full).ok()?;
        for p in points.iter().skip(fold).step_by(folds) {
            ss += (m.distance_cm(p.radius_px) - p.distance_cm).powi(2);
        }
    }
    let v = (ss / points.len() as f64).sqrt();
    v.is_finite().then_some(v)
}

/// The first sampled radius in `[0, radius]` where the model does not increase (or is not
/// finite), if any.
fn first_not_increasing(m: &DewarpModel, radius: f64) -> Option<f64> {
    let steps = (radius.max(1.0) * MONOTONE_SAMPLES_PER_PX).ceil() as usize;
    let mut prev = m.distance_cm(0.0);
    if !prev.is_finite() {
        return Some(0.0);
    }
    for i in 1..=steps {
        let r = radius * i as f64 / steps as f64;
        let d = m.distance_cm(r);
        if !(d.is_finite() && d > prev) {
            return Some(r);
        }
        prev = d;
    }
    None
}

/// Every family's report (or why it could not be fitted), in [`ALL_KINDS`] order.
pub fn report_all(points: &[CalPoint], mirror_radius_px: f64) -> Vec<(ModelKind, Result<FitReport, FitError>)> {
    ALL_KINDS.iter().map(|&k| (k, report(k, points, mirror_radius_px))).collect()
}

/// The `auto` choice: the report of the winner and a sentence saying why it won.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoChoice {
    /// The chosen model's report.
    pub chosen: FitReport,
    /// Why it was chosen, for the user.
    pub reason: String,
}

/// Picks, among monotonic fits with a leave-one-out figure, the one with the lowest LOO RMSE.
pub fn choose_auto(reports: &[(ModelKind, Result<FitReport, FitError>)]) -> Option<AutoChoice> {
    let ok: Vec<&FitReport> = reports.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let candidates: Vec<&FitReport> = ok.iter().copied().filter(|r| r.monotonic && r.loo_rmse.is_some()).collect();
    let best = candidates
        .iter()
        .min_by(|a, b| a.loo_rmse.unwrap_or(f64::INFINITY).total_cmp(&b.loo_rmse.unwrap_or(f64::INFINITY)))?;
    let rejected: Vec<&str> = ok.iter().filter(|r| !r.monotonic).map(|r| r.model.as_str()).collect();
    let mut reason = format!(
        "auto: {} has the lowest leave-one-out RMSE ({:.3} cm) of the {} models that increase over 0-{:.0} px",
        best.model,
        best.loo_rmse.unwrap_or(f64::NAN),
        candidates.len(),
        best.mirror_radius_px
    );
    if !rejected.is_empty() {
        reason.push_str(&format!(" (not monotonic, so not considered: {})", rejected.join(", ")));
    }
    Some(AutoChoice { chosen: (*best).clone(), reason })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp_points() -> Vec<CalPoint> {
        (0..12)
            .map(|i| {
                let r = 110.0 + 15.0 * f64::from(i);
                CalPoint { radius_px: r, distance_cm: 1.7 * (0.01323 * r).exp() }
            })
            .collect()
    }

    #[test]
    fn exact_data_scores_perfectly_and_extrapolation_is_flagged() {
        let r = report(ModelKind::Exp, &exp_points(), 384.0).unwrap();
        assert!(r.r2 > 1.0 - 1e-12 && r.rmse < 1e-9 && r.max_residual < 1e-9, "{r:?}");
        assert!(r.loo_rmse.unwrap() < 1e-9);
        assert!(r.monotonic);
        assert_eq!(r.range_px, [110.0, 275.0]);
        assert!(r.extrapolates(300.0) && r.extrapolates(100.0) && !r.extrapolates(200.0));
        assert!((r.edge_cm - 1.7 * (0.01323f64 * 384.0).exp()).abs() < 1e-6);
    }

    #[test]
    fn many_points_are_cross_validated_in_folds_that_agree_with_leaving_one_out() {
        // 400 marks with ±0.5 cm of deterministic noise: folds estimate the held-out error as
        // leaving each point out does, at 32 fits instead of 400.
        let pts: Vec<CalPoint> = (0..400)
            .map(|i| {
                let r = 60.0 + 0.7 * f64::from(i);
                let noise = 0.5 * ((f64::from(i) * 12.9898).sin() * 43758.5453).fract();
                CalPoint { radius_px: r, distance_cm: 1.7 * (0.01323 * r).exp() + noise }
            })
            .collect();
        let full = fit::fit(ModelKind::Exp, &pts).unwrap();
        let folded = loo_rmse(ModelKind::Exp, &pts, &full).unwrap();
        let mut ss = 0.0;
        for i in 0..pts.len() {
            let rest: Vec<CalPoint> = pts.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, p)| *p).collect();
            let m = fit::fit(ModelKind::Exp, &rest).unwrap();
            ss += (m.distance_cm(pts[i].radius_px) - pts[i].distance_cm).powi(2);
        }
        let exact = (ss / pts.len() as f64).sqrt();
        assert!((folded - exact).abs() < 0.02 * exact, "folds {folded} vs leave-one-out {exact}");
        // A line cannot follow an exponential: its held-out error says so.
        let line = fit::fit(ModelKind::Poly(1), &pts).unwrap();
        assert!(loo_rmse(ModelKind::Poly(1), &pts, &line).unwrap() > 5.0 * folded);
    }

    /// Leave-one-out by refitting without each point, the definition.
    fn loo_by_refits(kind: ModelKind, points: &[CalPoint]) -> Option<f64> {
        let mut ss = 0.0;
        for i in 0..points.len() {
            let rest: Vec<CalPoint> = points.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, p)| *p).collect();
            let m = fit::fit(kind, &rest).ok()?;
            ss += (m.distance_cm(points[i].radius_px) - points[i].distance_cm).powi(2);
        }
        Some((ss / points.len() as f64).sqrt())
    }

    proptest::proptest! {
        /// A polynomial's leave-one-out figure from one factorisation is what refitting without
        /// each point gives.
        #[test]
        fn polynomial_leave_one_out_without_refits_matches_refitting(
            degree in 1u8..=7,
            extra in 1usize..30,
            seed in 0u64..1000,
            noise in 0.0f64..3.0,
        ) {
            let mut rng = crate::rng::Rng::new(seed, 3);
            let n = usize::from(degree) + 1 + extra;
            let points: Vec<CalPoint> = (0..n)
                .map(|_| {
                    let r = 80.0 + 220.0 * rng.uniform();
                    CalPoint { radius_px: r, distance_cm: 1.7 * (0.01323 * r).exp() + noise * rng.gauss() }
                })
                .collect();
            let kind = ModelKind::Poly(degree);
            let full = fit::fit(kind, &points).unwrap();
            let fast = loo_rmse(kind, &points, &full).unwrap();
            let slow = loo_by_refits(kind, &points).unwrap();
            proptest::prop_assert!((fast - slow).abs() <= 1e-6 * slow.max(1.0), "{fast} vs {slow}");
        }
    }

    #[test]
    fn points_the_others_barely_determine_are_refitted_without() {
        // Found by the property above: seven points for a quintic, two of them close together,
        // leave 1 - h_ii near rounding for some; those are refitted, as the definition says.
        let mut rng = crate::rng::Rng::new(874, 3);
        let points: Vec<CalPoint> = (0..7)
            .map(|_| {
                let r = 80.0 + 220.0 * rng.uniform();
                CalPoint { radius_px: r, distance_cm: 1.7 * (0.01323 * r).exp() }
            })
            .collect();
        let kind = ModelKind::Poly(5);
        let full = fit::fit(kind, &points).unwrap();
        let fast = loo_rmse(kind, &points, &full).unwrap();
        let slow = loo_by_refits(kind, &points).unwrap();
        assert!((fast - slow).abs() <= 1e-6 * slow.max(1.0), "{fast} vs {slow}");
    }

    #[test]
    fn a_point_that_alone_fixes_a_direction_has_no_leave_one_out_figure() {
        // Three points at two radii: a parabola without the lone one is undetermined.
        let pts = [(100.0, 10.0), (100.0, 10.5), (150.0, 20.0), (200.0, 40.0)]
            .map(|(r, d)| CalPoint { radius_px: r, distance_cm: d });
        let full = fit::fit(ModelKind::Poly(2), &pts).unwrap();
        assert_eq!(loo_rmse(ModelKind::Poly(2), &pts, &full), None);
        assert_eq!(loo_by_refits(ModelKind::Poly(2), &pts), None);
        assert!(loo_rmse(ModelKind::Poly(1), &pts, &fit::fit(ModelKind::Poly(1), &pts).unwrap()).is_some());
    }

    #[test]
    fn a_falling_model_is_not_monotonic_and_auto_skips_it() {
        // A parabola peaking inside the mirror: fits its points exactly but turns back.
        let pts: Vec<CalPoint> = (0..8)
            .map(|i| {
                let r = 50.0 + 20.0 * f64::from(i);
                CalPoint { radius_px: r, distance_cm: r - r * r / 500.0 }
            })
            .collect();
        let r = report(ModelKind::Poly(2), &pts, 384.0).unwrap();
        assert!(!r.monotonic);
        let at = r.not_increasing_at_px.unwrap();
        assert!((at - 250.0).abs() < 0.5, "turns at {at}");
        let all = report_all(&pts, 384.0);
        let auto = choose_auto(&all).unwrap();
        assert!(auto.chosen.monotonic, "{auto:?}");
        assert!(auto.reason.contains("poly2"), "the reason names what was not monotonic: {}", auto.reason);
    }

    #[test]
    fn loo_needs_a_spare_point() {
        let pts = &exp_points()[..3];
        assert_eq!(report(ModelKind::Poly(2), pts, 384.0).unwrap().loo_rmse, None);
        assert!(report(ModelKind::Poly(1), pts, 384.0).unwrap().loo_rmse.is_some());
    }
}

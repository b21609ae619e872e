//! The mirror, corrected from the lines it sees: a mirror or camera that moved since the tape
//! calibration (or a mirror knocked in a match) bends every line the model dewarps, and a
//! localiser that trusts the model is lost. The correction is a scale of the model's distances,
//! a shift of the mirror centre and an aspect (the image's y offsets stretched against its x
//! offsets: a tilted mirror or a camera off its axis makes the mirror read as an ellipse),
//! solved with the pose so that the line points fall on the field's lines, within bounds.

use super::observe::{LinePoint, ObserveConfig};
use super::solver::{Solution, SolverConfig, refine};
use crate::coords::{self, Pose};
use crate::field::DistanceMap;

/// A correction of the mirror model and centre.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MirrorCorrection {
    /// The model's distances are multiplied by this.
    pub scale: f64,
    /// The mirror centre is moved by this, crop pixels `[x, y]`.
    pub centre_shift_px: [f64; 2],
    /// Image y offsets from the centre are multiplied by this before the model reads them (the
    /// inverse of the renderer's `ellipse_ratio` at angle 0).
    pub aspect: f64,
}

impl Default for MirrorCorrection {
    fn default() -> Self {
        MirrorCorrection { scale: 1.0, centre_shift_px: [0.0, 0.0], aspect: 1.0 }
    }
}

/// How far a correction may go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectionBounds {
    /// Largest change of scale either way (0.15: 0.85 to 1.15).
    pub scale: f64,
    /// Largest centre shift on each axis, pixels.
    pub centre_px: f64,
    /// Largest change of aspect either way.
    pub aspect: f64,
}

impl Default for CorrectionBounds {
    fn default() -> Self {
        CorrectionBounds { scale: 0.15, centre_px: 12.0, aspect: 0.1 }
    }
}

impl MirrorCorrection {
    /// Whether the correction changes nothing.
    pub fn is_identity(&self) -> bool {
        *self == MirrorCorrection::default()
    }

    /// `points` as the corrected mirror puts them: each crossing keeps its pixel, seen from the
    /// moved centre and dewarped by the scaled model.
    pub fn apply(&self, points: &[LinePoint], cfg: &ObserveConfig) -> Vec<LinePoint> {
        points
            .iter()
            .filter_map(|p| {
                let bearing = std::f64::consts::TAU * p.ray as f64 / cfg.rays as f64;
                let (dx, dy) = coords::image_from_robot_direction(bearing.cos(), bearing.sin(), p.radius_px);
                let (fwd, left, r) = coords::robot_direction_from_image(
                    dx - self.centre_shift_px[0],
                    (dy - self.centre_shift_px[1]) * self.aspect,
                );
                let d = self.scale * cfg.dewarp.distance_cm(r);
                (d.is_finite() && d > 0.0 && d <= cfg.max_distance_cm).then_some(LinePoint {
                    ray: p.ray,
                    xy_cm: [fwd * d, left * d],
                    radius_px: r,
                })
            })
            .collect()
    }
}

/// The correction (within `bounds`) and pose that put `points` best on the field's lines,
/// starting from `start` (a pose found with the uncorrected model): a pattern search over
/// scale and centre, each candidate scored by the robust cost of a pose refined for it.
pub fn fit_mirror(
    map: &DistanceMap,
    points: &[LinePoint],
    cfg: &ObserveConfig,
    start: Pose,
    solver: &SolverConfig,
    bounds: &CorrectionBounds,
) -> (MirrorCorrection, Solution) {
    let local = SolverConfig { bound_cm: 40.0, ..solver.clone() };
    let score = |c: &MirrorCorrection, from: Pose| {
        let moved = c.apply(points, cfg);
        let s = refine(map, &moved, from, &local);
        // Scored by a loss that saturates (Geman-McClure at the inlier distance): the solver's
        // Cauchy loss keeps growing with a point's distance, so a few junk points far off
        // would decide the correction. Over all the points seen, so a correction cannot win by
        // pushing points beyond the usable range (those count as outliers).
        let sigma2 = solver.inlier_cm * solver.inlier_cm;
        let fitted: f64 = moved
            .iter()
            .map(|p| {
                let d2 = map.distance(s.pose.field_from_robot(p.xy_cm)).powi(2);
                d2 / (d2 + sigma2)
            })
            .sum();
        let missing = points.len().saturating_sub(moved.len()) as f64;
        ((fitted + missing) / points.len().max(1) as f64, s)
    };
    let mut best = MirrorCorrection::default();
    let (mut best_cost, mut best_fit) = score(&best, start);
    // A coarse grid of scale and aspect first: the two trade off against each other, and a
    // search along one axis at a time stalls between them.
    for k in -2..=2 {
        for m in -1..=1 {
            let c = MirrorCorrection {
                scale: 1.0 + f64::from(k) * bounds.scale / 2.0,
                aspect: 1.0 + f64::from(m) * bounds.aspect / 2.0,
                ..MirrorCorrection::default()
            };
            let (cost, fit) = score(&c, start);
            if cost < best_cost {
                (best, best_cost, best_fit) = (c, cost, fit);
            }
        }
    }
    // Then every parameter in turn, steps halving from a sixth of the bounds to a fiftieth.
    let mut step = 1.0 / 6.0;
    while step > 1.0 / 50.0 {
        let mut improved = false;
        for (axis, sign) in (0..4).flat_map(|a| [(a, 1.0), (a, -1.0)]) {
            let mut c = best;
            let nudge = |v: &mut f64, bound: f64, around: f64| {
                *v = (*v + sign * step * bound).clamp(around - bound, around + bound);
            };
            match axis {
                0 => nudge(&mut c.scale, bounds.scale, 1.0),
                1 => nudge(&mut c.aspect, bounds.aspect, 1.0),
                k => nudge(&mut c.centre_shift_px[k - 2], bounds.centre_px, 0.0),
            }
            if c == best {
                continue;
            }
            let (cost, fit) = score(&c, best_fit.pose);
            if cost < best_cost {
                (best, best_cost, best_fit) = (c, cost, fit);
                improved = true;
            }
        }
        if !improved {
            step /= 2.0;
        }
    }
    (best, best_fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::FieldModel;
    use crate::vision::DewarpModel;

    /// Crossings of the field's lines seen from `pose` by a mirror whose true distances are
    /// `scale` times the model's, as the model reads them.
    fn seen(field: &FieldModel, pose: Pose, cfg: &ObserveConfig, scale: f64) -> Vec<LinePoint> {
        let mut out = Vec::new();
        for ray in 0..cfg.rays {
            let b = std::f64::consts::TAU * ray as f64 / cfg.rays as f64;
            // The middle of each run of paint along the ray, as `observe` takes it.
            let mut run: Option<f64> = None;
            for k in 40..600 {
                let d = 0.25 * f64::from(k);
                let line = field.is_line(pose.field_from_robot([b.cos() * d, b.sin() * d]));
                match (line, run) {
                    (true, None) => run = Some(d),
                    (false, Some(d0)) => {
                        let read = 0.5 * (d0 + d - 0.25) / scale;
                        let radius_px = cfg.dewarp.radius_px(read, 1000.0).expect("in range");
                        out.push(LinePoint { ray, xy_cm: [b.cos() * read, b.sin() * read], radius_px });
                        run = None;
                    }
                    _ => {}
                }
            }
        }
        out
    }

    #[test]
    fn a_scaled_model_is_found_and_the_pose_with_it() {
        let field = FieldModel::preset("international").expect("preset");
        let map = DistanceMap::build(&field, 1.0, 100.0);
        let cfg = ObserveConfig {
            rays: 360,
            centre_px: [0.0, 0.0],
            start_px: 5.0,
            end_px: 380.0,
            max_distance_cm: 200.0,
            dewarp: DewarpModel::Exp { a: 1.70, b: 0.01323 },
            max_run_cm: 8.0,
        };
        let pose = Pose { x_cm: 31.0, y_cm: -4.0, heading_deg: 93.0 };
        let truth = MirrorCorrection { scale: 1.08, ..MirrorCorrection::default() };
        let points = seen(&field, pose, &cfg, truth.scale);
        assert!(points.len() > 100, "{}", points.len());
        let solver = SolverConfig::default();
        let uncorrected = refine(&map, &points, pose, &solver);
        let (c, fit) = fit_mirror(&map, &points, &cfg, uncorrected.pose, &solver, &CorrectionBounds::default());
        assert!((c.scale - truth.scale).abs() < 0.01, "{c:?}");
        assert!((fit.pose.x_cm - pose.x_cm).hypot(fit.pose.y_cm - pose.y_cm) < 1.5, "{:?}", fit.pose);
        assert!(
            fit.inliers as f64 > 0.9 * fit.points as f64 && fit.inliers > uncorrected.inliers,
            "{fit:?} {uncorrected:?}"
        );
        // The identity moves nothing.
        let same = MirrorCorrection::default().apply(&points, &cfg);
        assert!(
            same.iter()
                .zip(&points)
                .all(|(a, b)| (a.xy_cm[0] - b.xy_cm[0]).abs() < 1e-9 && (a.xy_cm[1] - b.xy_cm[1]).abs() < 1e-9)
        );
    }
}

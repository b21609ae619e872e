//! The localiser's cost over a window of positions at one heading: the heatmap a team reads to
//! see how sharp (or how ambiguous) the fit behind a pose is.

use std::sync::Arc;

use super::observe::LinePoint;
use super::solver::Loss;
use crate::field::{DistanceMap, FieldModel};

/// Most cells in one cost map: 201 x 201 (a 1 m window at 0.5 cm, or 2 m at 1 cm).
pub const MAX_CELLS: usize = 201 * 201;

/// What the localiser matches points against: the field, its distance map and the loss. Cheap
/// to clone, so every published frame can carry it for requests about that frame.
#[derive(Debug, Clone)]
pub struct CostModel {
    /// The field the localiser runs on.
    pub field: Arc<FieldModel>,
    /// Its distance map.
    pub map: Arc<DistanceMap>,
    /// The solver's robust loss.
    pub loss: Loss,
}

/// A window of cost values around a centre.
#[derive(Debug, Clone, PartialEq)]
pub struct CostGrid {
    /// The window's centre, field cm.
    pub centre: [f64; 2],
    /// Half the window's side, cm.
    pub half_window_cm: f64,
    /// Distance between cells, cm.
    pub step_cm: f64,
    /// The heading every cell is evaluated at, degrees.
    pub heading_deg: f64,
    /// Cells per side (odd: the centre is a cell).
    pub side: usize,
    /// Mean robust cost per point, row-major from the lowest y, each row from the lowest x.
    pub costs: Vec<f32>,
    /// The lowest cell's field position.
    pub min_xy_cm: [f64; 2],
    /// Its cost.
    pub min_cost: f64,
}

/// Why a cost map cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CostMapError {
    /// A window or step that is not a positive finite number, or too many cells.
    #[error("{field}: {reason}")]
    Invalid {
        /// The offending argument.
        field: &'static str,
        /// What was expected.
        reason: String,
    },
    /// No line points to place.
    #[error("the frame has no line points to evaluate")]
    NoPoints,
}

impl CostModel {
    /// The cost of `points` at every cell of a square window of half-side `half_window_cm` and
    /// spacing `step_cm` around `centre`, all at `heading_deg`.
    pub fn grid(
        &self,
        points: &[LinePoint],
        centre: [f64; 2],
        heading_deg: f64,
        half_window_cm: f64,
        step_cm: f64,
    ) -> Result<CostGrid, CostMapError> {
        let invalid = |field, reason: String| Err(CostMapError::Invalid { field, reason });
        if !(half_window_cm.is_finite() && half_window_cm > 0.0 && half_window_cm <= 500.0) {
            return invalid("window_cm", format!("expected a half-width in (0, 500] cm, got {half_window_cm}"));
        }
        if !(step_cm.is_finite() && step_cm >= 0.1) {
            return invalid("step_cm", format!("expected at least 0.1 cm, got {step_cm}"));
        }
        if !(centre[0].is_finite() && centre[1].is_finite() && heading_deg.is_finite()) {
            return invalid("centre", "expected a finite centre and heading".into());
        }
        let half_cells = (half_window_cm / step_cm).round() as usize;
        let side = 2 * half_cells + 1;
        if side * side > MAX_CELLS {
            return invalid(
                "step_cm",
                format!("{side} x {side} cells is more than {MAX_CELLS}: use a larger step or a smaller window"),
            );
        }
        if points.is_empty() {
            return Err(CostMapError::NoPoints);
        }
        let n = points.len() as f64;
        // One heading for the whole window: rotate the points once, then only translate.
        let (sin, cos) = heading_deg.to_radians().sin_cos();
        let rotated: Vec<[f64; 2]> =
            points.iter().map(|p| [cos * p.xy_cm[0] - sin * p.xy_cm[1], sin * p.xy_cm[0] + cos * p.xy_cm[1]]).collect();
        let total = |x: f64, y: f64| match self.loss {
            // The sum of the points' `c^2/2 ln(1 + d^2/c^2)` as the log of running products: one
            // `ln` per hundred points or so, not one per point (it was half of a map's time). A
            // product is logged before it passes 1e100, so none overflows whatever the distances.
            Loss::Cauchy { c } => {
                let (mut logs, mut product) = (0.0, 1.0);
                for r in &rotated {
                    let d = self.map.distance([x + r[0], y + r[1]]);
                    product *= 1.0 + d * d / (c * c);
                    if product > 1e100 {
                        logs += product.ln();
                        product = 1.0;
                    }
                }
                0.5 * c * c * (logs + product.ln())
            }
            loss => rotated.iter().map(|r| loss.value(self.map.distance([x + r[0], y + r[1]]))).sum::<f64>(),
        };
        let mut costs = Vec::with_capacity(side * side);
        let mut best = (f64::INFINITY, centre);
        for j in 0..side {
            let y = centre[1] + (j as f64 - half_cells as f64) * step_cm;
            for i in 0..side {
                let x = centre[0] + (i as f64 - half_cells as f64) * step_cm;
                let c = total(x, y) / n;
                if c < best.0 {
                    best = (c, [x, y]);
                }
                costs.push(c as f32);
            }
        }
        Ok(CostGrid {
            centre,
            half_window_cm: half_cells as f64 * step_cm,
            step_cm,
            heading_deg,
            side,
            costs,
            min_xy_cm: best.1,
            min_cost: best.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coords::Pose;
    use crate::localise::cost;

    /// Points on the field's lines as a robot at `pose` would see them.
    fn seen_from(field: &FieldModel, pose: Pose) -> Vec<LinePoint> {
        let mut out = Vec::new();
        for k in 0..720 {
            let a = (k as f64 * 0.5).to_radians();
            for r in (10..150).step_by(2) {
                let rel = [r as f64 * a.cos(), r as f64 * a.sin()];
                if field.nearest_line(pose.field_from_robot(rel)).0 < 0.5 {
                    out.push(LinePoint { xy_cm: rel, ray: k, radius_px: r as f64 });
                    break;
                }
            }
        }
        out
    }

    #[test]
    fn the_minimum_is_the_pose_the_points_were_seen_from() {
        let field = FieldModel::preset("international").expect("preset");
        let truth = Pose { x_cm: 31.0, y_cm: -17.0, heading_deg: 12.0 };
        let points = seen_from(&field, truth);
        assert!(points.len() > 100, "{} points", points.len());
        let model = CostModel {
            map: Arc::new(DistanceMap::build(&field, 1.0, 100.0)),
            field: Arc::new(field),
            loss: Loss::Cauchy { c: 4.0 },
        };
        let g = model.grid(&points, [25.0, -10.0], 12.0, 20.0, 1.0).expect("grid");
        assert_eq!(g.side, 41);
        assert_eq!(g.costs.len(), 41 * 41);
        let off = (g.min_xy_cm[0] - truth.x_cm).hypot(g.min_xy_cm[1] - truth.y_cm);
        assert!(off <= 1.0, "minimum at {:?}, truth {truth:?}", g.min_xy_cm);
        // Each cell is the solver's own cost per point there.
        let at = Pose { x_cm: 25.0 - 20.0, y_cm: -10.0 - 20.0, heading_deg: 12.0 };
        let solver = cost(&model.map, model.loss, &points, &at) / points.len() as f64;
        assert!((f64::from(g.costs[0]) - solver).abs() < 1e-4 * solver.max(1.0), "{} vs {solver}", g.costs[0]);
        // The corner cell, 20 cm off on both axes, costs far more than the minimum.
        assert!(f64::from(g.costs[0]) > 4.0 * g.min_cost + 0.5, "{} vs {}", g.costs[0], g.min_cost);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Every cell against the scalar sum of the loss per point, for either loss, with points
        /// far off the board and scales small enough that the running products must be logged
        /// part way.
        #[test]
        fn every_cell_is_the_mean_loss_of_its_points(
            xy in proptest::collection::vec((-4000.0f64..4000.0, -4000.0f64..4000.0), 1..300),
            c in 0.1f64..50.0,
            cauchy: bool,
            centre in (-300.0f64..300.0, -200.0f64..200.0),
            heading in -180.0f64..180.0,
        ) {
            let field = FieldModel::preset("international").expect("preset");
            let loss = if cauchy { Loss::Cauchy { c } } else { Loss::Lauer { c } };
            let model =
                CostModel { map: Arc::new(DistanceMap::build(&field, 2.0, 100.0)), field: Arc::new(field), loss };
            let points: Vec<LinePoint> =
                xy.iter().map(|&(x, y)| LinePoint { xy_cm: [x, y], ray: 0, radius_px: 10.0 }).collect();
            let g = model.grid(&points, [centre.0, centre.1], heading, 6.0, 3.0).expect("grid");
            let (sin, cos) = heading.to_radians().sin_cos();
            for (k, &got) in g.costs.iter().enumerate() {
                let x = centre.0 + ((k % g.side) as f64 - 2.0) * 3.0;
                let y = centre.1 + ((k / g.side) as f64 - 2.0) * 3.0;
                let want = points
                    .iter()
                    .map(|p| {
                        let (px, py) = (p.xy_cm[0], p.xy_cm[1]);
                        loss.value(model.map.distance([x + cos * px - sin * py, y + sin * px + cos * py]))
                    })
                    .sum::<f64>()
                    / points.len() as f64;
                proptest::prop_assert!(
                    (f64::from(got) - want).abs() <= 1e-6 * want.abs().max(1e-3),
                    "cell {k}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn refuses_windows_that_would_take_too_long_and_bad_numbers() {
        let field = FieldModel::preset("international").expect("preset");
        let model = CostModel {
            map: Arc::new(DistanceMap::build(&field, 1.0, 100.0)),
            field: Arc::new(field),
            loss: Loss::Cauchy { c: 4.0 },
        };
        let p = [LinePoint { xy_cm: [10.0, 0.0], ray: 0, radius_px: 10.0 }];
        let err = |r: Result<CostGrid, CostMapError>| match r {
            Err(CostMapError::Invalid { field, .. }) => field,
            other => panic!("expected a refusal, got {other:?}"),
        };
        assert_eq!(err(model.grid(&p, [0.0; 2], 0.0, 200.0, 0.1)), "step_cm");
        assert_eq!(err(model.grid(&p, [0.0; 2], 0.0, f64::NAN, 1.0)), "window_cm");
        assert_eq!(err(model.grid(&p, [0.0; 2], 0.0, 50.0, 0.0)), "step_cm");
        assert_eq!(err(model.grid(&p, [f64::INFINITY, 0.0], 0.0, 50.0, 1.0)), "centre");
        assert_eq!(model.grid(&[], [0.0; 2], 0.0, 50.0, 1.0), Err(CostMapError::NoPoints));
    }
}

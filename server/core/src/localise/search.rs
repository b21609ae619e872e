//! Global search: where on the field can the robot be, with no estimate? A coarse grid of
//! poses scored on the distance map, the best few refined by the solver. Goal colours break the
//! field's 180-degree symmetry, which lines alone cannot.

use super::goal_fix::goal_estimate;
use super::observe::LinePoint;
use super::solver::{Basin, Loss, Solution, SolverConfig, cost, refine, solve};
use crate::coords::{self, Pose};
use crate::field::{DistanceMap, FieldModel, GoalColour, Primitive};

/// A goal the vision saw: which one, its bearing and its distance from the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalSighting {
    /// Which goal.
    pub colour: GoalColour,
    /// Bearing, degrees counter-clockwise from ahead.
    pub bearing_deg: f64,
    /// Distance to where the goal meets the floor, cm.
    pub distance_cm: f64,
}

/// Global search settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchConfig {
    /// Grid spacing over the field, cm.
    pub grid_cm: f64,
    /// Heading spacing when the heading is unknown, degrees.
    pub heading_step_deg: f64,
    /// A known heading (the IMU's): only headings near it are tried.
    pub heading_deg: Option<f64>,
    /// The IMU's heading when it is not trusted to fix the pose's: only headings within
    /// `hint_window_deg` of it are tried, which rejects the field's half-turn twin when no goal
    /// is in view to.
    pub heading_hint_deg: Option<f64>,
    /// How far the true heading may be from the hint, degrees.
    pub hint_window_deg: f64,
    /// Candidates refined by the solver.
    pub refine: usize,
    /// The goals' pose is taken without the grid when at least this share of the points it
    /// refines to lie on lines.
    pub goal_fix_share: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            grid_cm: 15.0,
            heading_step_deg: 10.0,
            heading_deg: None,
            heading_hint_deg: None,
            hint_window_deg: 60.0,
            refine: 6,
            goal_fix_share: 0.75,
        }
    }
}

/// The robust loss at every node of the distance map: scoring a pose on it is one lookup per
/// point, with no interpolation or logarithm, which is what makes scoring thousands of poses
/// cheap. Built once per localiser.
#[derive(Debug, Clone)]
pub struct SearchMap {
    origin: [f64; 2],
    resolution_cm: f64,
    nodes: [usize; 2],
    loss: Vec<f32>,
    built_for: Loss,
}

impl SearchMap {
    /// The loss of `map`'s distances under the solver's loss.
    pub fn new(map: &DistanceMap, loss: Loss) -> Self {
        let nodes = map.nodes();
        let mut values = Vec::with_capacity(nodes[0] * nodes[1]);
        for j in 0..nodes[1] {
            for i in 0..nodes[0] {
                values.push(loss.value(map.node_distance(i, j).unwrap_or(map.cap_cm())) as f32);
            }
        }
        SearchMap { origin: map.origin(), resolution_cm: map.resolution_cm(), nodes, loss: values, built_for: loss }
    }

    /// The loss it was built for.
    pub fn loss(&self) -> Loss {
        self.built_for
    }

    /// The summed loss of points whose node offsets (already rotated) are `offsets`, placed at
    /// node `(ci, cj)`; points off the map read the nearest edge node.
    fn score(&self, offsets: &[[i32; 2]], ci: i32, cj: i32) -> f32 {
        let (nx, ny) = (self.nodes[0] as i32, self.nodes[1] as i32);
        offsets
            .iter()
            .map(|o| {
                let i = (ci + o[0]).clamp(0, nx - 1) as usize;
                let j = (cj + o[1]).clamp(0, ny - 1) as usize;
                self.loss[j * self.nodes[0] + i]
            })
            .sum()
    }
}

fn goal_penalty(field: &FieldModel, goals: &[GoalSighting], pose: &Pose, scale: f64) -> f64 {
    goals
        .iter()
        .filter_map(|g| {
            let expected = field.goal(g.colour)?.bearing_from_deg(pose);
            Some(scale * (1.0 - (expected - g.bearing_deg).to_radians().cos()))
        })
        .sum()
}

/// Finds the pose from line points (and goals, if seen) with no estimate: first from the pose
/// the goals imply, then, when that does not fit, over a grid of poses scored on `lookup`.
/// Every pose it finished solving, best first (the best is the answer; the others are what a
/// user is shown when even the best is not trusted).
#[allow(clippy::too_many_arguments)]
pub fn search(
    map: &DistanceMap,
    lookup: &SearchMap,
    field: &FieldModel,
    points: &[LinePoint],
    goals: &[GoalSighting],
    cfg: &SearchConfig,
    solver: &SolverConfig,
) -> Vec<Solution> {
    if points.len() < 3 {
        return Vec::new();
    }
    let c = match solver.loss {
        super::Loss::Cauchy { c } | super::Loss::Lauer { c } => c,
    };
    // A 180-degree goal mismatch costs as much as every point lying 3 scales off a line.
    let per_point_wrong_goal = 0.5 * c * c * 10f64.ln() / 2.0;
    let full_scale = per_point_wrong_goal * points.len() as f64;
    let total = |s: &Solution| s.cost * s.points as f64 + goal_penalty(field, goals, &s.pose, full_scale);
    // The goals' pose, refined as an estimate tens of centimetres off: when it fits, the grid
    // is not needed.
    // Coarse to fine without the extra starts: the grid is the fallback.
    let no_starts = Basin { seed_cm: 0.0, ..solver.basin };
    let from_goals = goal_estimate(field, goals, cfg.heading_deg).map(|e| {
        let wide = SolverConfig { bound_cm: 60.0, solve_heading: true, basin: no_starts, ..solver.clone() };
        refine(map, points, e, &wide)
    });
    if let Some(s) = &from_goals
        && s.inliers as f64 >= cfg.goal_fix_share * s.points as f64
        && goal_penalty(field, goals, &s.pose, 1.0) < 1.0 - 20f64.to_radians().cos()
    {
        return from_goals.into_iter().collect();
    }
    // Score on at most ~48 points: enough to rank, cheap enough for thousands of poses.
    let stride = points.len().div_ceil(48).max(1);
    let coarse: Vec<LinePoint> = points.iter().step_by(stride).copied().collect();
    let wrong_goal = coarse.len() as f64 * per_point_wrong_goal;
    // The robot stands inside the outer lines' bounding box (plus a margin).
    let lines = field.primitives();
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for p in lines.iter().filter(|p| !matches!(p, Primitive::Point { .. })) {
        let q = p.bounds();
        b = [b[0].min(q[0]), b[1].min(q[1]), b[2].max(q[2]), b[3].max(q[3])];
    }
    let margin = 10.0;
    let headings: Vec<f64> = match cfg.heading_deg {
        Some(h) => (-2..=2).map(|k| h + 5.0 * f64::from(k)).collect(),
        None => {
            let n = (360.0 / cfg.heading_step_deg).round().max(1.0) as usize;
            let near_hint = |h: &f64| {
                cfg.heading_hint_deg.is_none_or(|hint| coords::heading_diff_deg(*h, hint).abs() <= cfg.hint_window_deg)
            };
            (0..n).map(|k| k as f64 * 360.0 / n as f64).filter(near_hint).collect()
        }
    };
    // Cells sit on map nodes, so a rotated point is a fixed node offset from every cell.
    let res = lookup.resolution_cm;
    let node = |v: f64, o: f64| ((v - o) / res).round() as i32;
    let step = ((cfg.grid_cm / res).round() as i32).max(1);
    let (i0, i1) = (node(b[0] - margin, lookup.origin[0]), node(b[2] + margin, lookup.origin[0]));
    let (j0, j1) = (node(b[1] - margin, lookup.origin[1]), node(b[3] + margin, lookup.origin[1]));
    let cells: Vec<(i32, i32, [f64; 2])> = (j0..=j1)
        .step_by(step as usize)
        .flat_map(|j| (i0..=i1).step_by(step as usize).map(move |i| (i, j)))
        .map(|(i, j)| (i, j, [lookup.origin[0] + f64::from(i) * res, lookup.origin[1] + f64::from(j) * res]))
        .collect();
    // Per cell, the field-frame direction of each seen goal; per heading it only shifts.
    let goal_dirs: Vec<Vec<(f64, f64)>> = cells
        .iter()
        .map(|(_, _, xy)| {
            goals
                .iter()
                .filter_map(|g| {
                    let m = field.goal(g.colour)?.mouth_centre();
                    Some(((m[1] - xy[1]).atan2(m[0] - xy[0]).to_degrees(), g.bearing_deg))
                })
                .collect()
        })
        .collect();
    let mut scored = Vec::with_capacity(cells.len() * headings.len());
    let mut offsets = Vec::with_capacity(coarse.len());
    for &h in &headings {
        let (sin, cos) = h.to_radians().sin_cos();
        offsets.clear();
        offsets.extend(coarse.iter().map(|p| {
            let [x, y] = p.xy_cm;
            [((cos * x - sin * y) / res).round() as i32, ((sin * x + cos * y) / res).round() as i32]
        }));
        for ((ci, cj, xy), dirs) in cells.iter().zip(&goal_dirs) {
            let penalty: f64 =
                dirs.iter().map(|(field_deg, seen)| 1.0 - (field_deg - h - seen).to_radians().cos()).sum();
            let cost = f64::from(lookup.score(&offsets, *ci, *cj)) + wrong_goal * penalty;
            scored.push((cost, Pose { x_cm: xy[0], y_cm: xy[1], heading_deg: h }));
        }
    }
    scored.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    // The best few that are not near each other.
    let mut seeds: Vec<Pose> = Vec::new();
    for (_, p) in &scored {
        let distinct = seeds.iter().all(|s| {
            let dh = crate::coords::heading_diff_deg(s.heading_deg, p.heading_deg).abs();
            (s.x_cm - p.x_cm).hypot(s.y_cm - p.y_cm) > 2.0 * cfg.grid_cm || dh > 2.0 * cfg.heading_step_deg
        });
        if distinct {
            seeds.push(*p);
            if seeds.len() >= cfg.refine {
                break;
            }
        }
    }
    // Each seed is up to half a cell and half a heading step off. The wide stage alone on every
    // seed, ranked by the fine cost where it ends; the fine stage only on the best two.
    let bound = SolverConfig { bound_cm: 2.0 * cfg.grid_cm, solve_heading: true, ..solver.clone() };
    let c_wide = solver.basin.wide_cm.unwrap_or(c);
    let wide = SolverConfig { loss: Loss::Cauchy { c: c_wide }, tolerance_cm: 0.1, ..bound.clone() };
    let mut coarse_fits: Vec<(f64, Pose, Pose)> = seeds
        .iter()
        .map(|seed| {
            let p = solve(map, points, *seed, &wide).pose;
            (cost(map, solver.loss, points, &p) + goal_penalty(field, goals, &p, full_scale), p, *seed)
        })
        .collect();
    coarse_fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut ranked = coarse_fits
        .iter()
        .take(2)
        .map(|(_, p, seed)| {
            let moved = (p.x_cm - seed.x_cm).hypot(p.y_cm - seed.y_cm);
            let fine = SolverConfig { bound_cm: (bound.bound_cm - moved).max(1.0), ..bound.clone() };
            solve(map, points, *p, &fine)
        })
        .chain(from_goals)
        .map(|s| (total(&s), s))
        .collect::<Vec<_>>();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
    ranked.into_iter().map(|(_, s)| s).collect()
}

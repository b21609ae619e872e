//! Global search: where on the field can the robot be, with no estimate? A coarse grid of
//! poses scored on the distance map, the best few refined by the solver. Goal colours break the
//! field's 180-degree symmetry, which lines alone cannot.

use super::observe::LinePoint;
use super::solver::{Solution, SolverConfig, solve};
use crate::coords::{self, Pose};
use crate::field::{DistanceMap, FieldModel, GoalColour, Primitive};

/// A goal the vision saw: which one and its bearing from the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalSighting {
    /// Which goal.
    pub colour: GoalColour,
    /// Bearing, degrees counter-clockwise from ahead.
    pub bearing_deg: f64,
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
    /// Candidates refined by the solver.
    pub refine: usize,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig { grid_cm: 15.0, heading_step_deg: 10.0, heading_deg: None, refine: 6 }
    }
}

fn goal_penalty(field: &FieldModel, goals: &[GoalSighting], pose: &Pose, scale: f64) -> f64 {
    goals
        .iter()
        .filter_map(|g| {
            let goal = field.goal(g.colour)?;
            let rel = pose.robot_from_field(goal.mouth_centre());
            let expected = coords::bearing_deg(rel[0], rel[1]);
            Some(scale * (1.0 - (expected - g.bearing_deg).to_radians().cos()))
        })
        .sum()
}

/// Finds the pose from line points (and goals, if seen) with no estimate.
pub fn search(
    map: &DistanceMap,
    field: &FieldModel,
    points: &[LinePoint],
    goals: &[GoalSighting],
    cfg: &SearchConfig,
    solver: &SolverConfig,
) -> Option<Solution> {
    if points.len() < 3 {
        return None;
    }
    // Score on at most ~48 points: enough to rank, cheap enough for thousands of poses.
    let stride = points.len().div_ceil(48).max(1);
    let coarse: Vec<LinePoint> = points.iter().step_by(stride).copied().collect();
    let c = match solver.loss {
        super::Loss::Cauchy { c } | super::Loss::Lauer { c } => c,
    };
    // A 180-degree goal mismatch costs as much as every point lying 3 scales off a line.
    let wrong_goal = coarse.len() as f64 * 0.5 * c * c * 10f64.ln() / 2.0;
    let coarse_cost = |pose: &Pose| -> f64 {
        let loss = |d: f64| 0.5 * c * c * (1.0 + d * d / (c * c)).ln();
        coarse.iter().map(|p| loss(map.sample(pose.field_from_robot(p.xy_cm)).distance_cm)).sum::<f64>()
            + goal_penalty(field, goals, pose, wrong_goal)
    };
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
            (0..n).map(|k| k as f64 * 360.0 / n as f64).collect()
        }
    };
    let mut scored = Vec::new();
    let mut y = b[1] - margin;
    while y <= b[3] + margin {
        let mut x = b[0] - margin;
        while x <= b[2] + margin {
            for &h in &headings {
                let pose = Pose { x_cm: x, y_cm: y, heading_deg: h };
                scored.push((coarse_cost(&pose), pose));
            }
            x += cfg.grid_cm;
        }
        y += cfg.grid_cm;
    }
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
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
    let wide = SolverConfig { bound_cm: 2.0 * cfg.grid_cm, solve_heading: true, ..solver.clone() };
    let full_scale = wrong_goal * points.len() as f64 / coarse.len() as f64;
    seeds
        .iter()
        .map(|s| {
            // Refine twice: the first pass from a coarse seed, the second with a fresh bound.
            let first = solve(map, points, *s, &wide);
            let sol = solve(map, points, first.pose, solver);
            let total = sol.cost * sol.points as f64 + goal_penalty(field, goals, &sol.pose, full_scale);
            (total, sol)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, s)| s)
}

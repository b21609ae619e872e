//! Robust least squares of line points on the distance map: Gauss-Newton with
//! Levenberg-Marquardt damping, the analytic Jacobian and iteratively reweighted residuals.

use super::observe::LinePoint;
use crate::coords::Pose;
use crate::field::DistanceMap;

/// The robust loss on a point's distance to the nearest line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Cauchy: `c^2/2 log(1 + d^2/c^2)`.
    Cauchy {
        /// Scale, cm.
        c: f64,
    },
    /// Lauer et al.: `1 - c^2/(c^2 + d^2)`.
    Lauer {
        /// Scale, cm.
        c: f64,
    },
}

impl Loss {
    /// The loss of one point at distance `d` from a line.
    pub fn value(self, d: f64) -> f64 {
        match self {
            Loss::Cauchy { c } => 0.5 * c * c * (1.0 + d * d / (c * c)).ln(),
            Loss::Lauer { c } => 1.0 - c * c / (c * c + d * d),
        }
    }

    /// IRLS weight: loss'(d) / d, scaled so a perfect point weighs 1.
    fn weight(self, d: f64) -> f64 {
        match self {
            Loss::Cauchy { c } => 1.0 / (1.0 + d * d / (c * c)),
            Loss::Lauer { c } => {
                let q = c * c + d * d;
                c * c * c * c / (q * q)
            }
        }
    }
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    /// Robust loss.
    pub loss: Loss,
    /// Most iterations.
    pub max_iterations: usize,
    /// Stop when a step moves less than this (cm, and cm at 1 m for heading).
    pub tolerance_cm: f64,
    /// The pose may move at most this far from the estimate, cm.
    pub bound_cm: f64,
    /// Solve heading too (false: keep the estimate's heading, e.g. from the IMU).
    pub solve_heading: bool,
    /// A point within this distance of a line is an inlier, cm.
    pub inlier_cm: f64,
    /// How a rough estimate is brought into the fine fit's basin.
    pub basin: Basin,
}

/// How [`refine`] reaches the fine fit from an estimate that may be tens of centimetres off.
///
/// Coarse to fine: a solve with a wide Cauchy loss sees lines far from each point, so it is not
/// caught by the nearest wrong one; the fine solve then starts where it ended. When that answer
/// puts too few points on lines, more starts around the estimate are tried and the lowest fine
/// cost wins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Basin {
    /// Scale of the wide first stage's loss, cm (`None`: the fine solve alone).
    pub wide_cm: Option<f64>,
    /// Four more starts this far from the estimate along the field's axes, cm (0: none).
    pub seed_cm: f64,
    /// The extra starts run only when the first answer has less than this share of its points
    /// within `inlier_cm` of a line (1: always).
    pub seed_below_share: f64,
}

impl Basin {
    /// One fine solve from the estimate: the narrow basin of the first LM localiser.
    pub const SINGLE: Basin = Basin { wide_cm: None, seed_cm: 0.0, seed_below_share: 0.0 };
}

impl Default for Basin {
    fn default() -> Self {
        Basin { wide_cm: Some(20.0), seed_cm: 15.0, seed_below_share: 0.85 }
    }
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            loss: Loss::Cauchy { c: 4.0 },
            max_iterations: 30,
            tolerance_cm: 0.01,
            bound_cm: 50.0,
            solve_heading: true,
            inlier_cm: 4.0,
            basin: Basin::default(),
        }
    }
}

/// A solved pose and how well it fits.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Solution {
    /// The pose.
    pub pose: Pose,
    /// Standard deviations of x, y (cm) and heading (deg) from the normal matrix.
    pub sigma: [f64; 3],
    /// Iterations used.
    pub iterations: usize,
    /// Final robust cost per point.
    pub cost: f64,
    /// Points within `inlier_cm` of a line.
    pub inliers: usize,
    /// Points used.
    pub points: usize,
    /// The estimate and every accepted iterate, in order (at most `2 max_iterations + 2`: the
    /// wide stage's, then the fine stage's): the optimiser's path, drawn on the field view.
    #[serde(skip)]
    pub path: Vec<Pose>,
}

/// The robust cost of `points` placed at `pose` (summed over the points; the solution reports
/// it per point).
pub fn cost(map: &DistanceMap, loss: Loss, points: &[LinePoint], pose: &Pose) -> f64 {
    points.iter().map(|p| loss.value(map.distance(pose.field_from_robot(p.xy_cm)))).sum()
}

/// Refines `estimate`, which may be well off, so the points fall on the field's lines: the
/// configured [`Basin`] stage, then the fine solve. The pose stays within `bound_cm` of the
/// estimate.
pub fn refine(map: &DistanceMap, points: &[LinePoint], estimate: Pose, cfg: &SolverConfig) -> Solution {
    let basin = cfg.basin;
    // The bound holds around the estimate, not around a stage's start; the path (what the
    // field view draws) runs from the estimate to the answer.
    let finish = |mut s: Solution, start: Pose| {
        let before = s.pose;
        clamp_to(&mut s.pose, &estimate, cfg.bound_cm);
        if s.pose != before {
            s.path.push(s.pose);
        }
        if start != estimate {
            s.path.insert(0, estimate);
        }
        s
    };
    let from = |start: Pose| {
        let Some(c) = basin.wide_cm else {
            return finish(solve(map, points, start, cfg), start);
        };
        let wide = SolverConfig { loss: Loss::Cauchy { c }, tolerance_cm: 0.1, ..cfg.clone() };
        let first = solve(map, points, start, &wide);
        let moved = (first.pose.x_cm - estimate.x_cm).hypot(first.pose.y_cm - estimate.y_cm);
        let fine = SolverConfig { bound_cm: (cfg.bound_cm - moved).max(cfg.tolerance_cm), ..cfg.clone() };
        let mut s = solve(map, points, first.pose, &fine);
        let mut path = first.path;
        path.extend(s.path.drain(1..));
        s.path = path;
        s.iterations += first.iterations;
        finish(s, start)
    };
    let best = from(estimate);
    let r = basin.seed_cm.min(cfg.bound_cm);
    if r <= 0.0 || best.points == 0 || best.inliers as f64 >= basin.seed_below_share * best.points as f64 {
        return best;
    }
    // The wide loss can settle between two parallel lines and hand the fine solve a wrong
    // basin; plain fine solves from spread starts do not share that bias.
    [[0.0, 0.0], [r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]]
        .into_iter()
        .map(|[dx, dy]| {
            let start = Pose { x_cm: estimate.x_cm + dx, y_cm: estimate.y_cm + dy, ..estimate };
            finish(solve(map, points, start, cfg), start)
        })
        .fold(best, |a, b| if b.cost < a.cost { b } else { a })
}

/// Refines `estimate` so the points fall on the field's lines (one Levenberg-Marquardt solve
/// with the configured loss; [`refine`] adds the basin stage).
pub fn solve(map: &DistanceMap, points: &[LinePoint], estimate: Pose, cfg: &SolverConfig) -> Solution {
    let n = points.len();
    let dims = if cfg.solve_heading { 3 } else { 2 };
    let mut pose = estimate;
    let mut current = cost(map, cfg.loss, points, &pose);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut normal = [[0.0f64; 3]; 3];
    let mut path = vec![estimate];
    if n >= dims {
        while iterations < cfg.max_iterations {
            iterations += 1;
            let (s, c) = pose.heading_deg.to_radians().sin_cos();
            let mut a = [[0.0f64; 3]; 3];
            let mut g = [0.0f64; 3];
            for p in points {
                let [px, py] = p.xy_cm;
                let sample = map.sample(pose.field_from_robot(p.xy_cm));
                let d = sample.distance_cm;
                let w = cfg.loss.weight(d);
                let [gx, gy] = sample.gradient;
                // d/d(heading in rad) of the rotated point, dotted with the map's gradient.
                let jt = gx * (-s * px - c * py) + gy * (c * px - s * py);
                let j = [gx, gy, jt];
                for r in 0..dims {
                    g[r] += w * j[r] * d;
                    for col in 0..dims {
                        a[r][col] += w * j[r] * j[col];
                    }
                }
            }
            normal = a;
            // Levenberg-Marquardt: try steps with growing damping until one lowers the cost.
            let mut accepted = false;
            for _ in 0..10 {
                let mut m = a;
                for (k, row) in m.iter_mut().enumerate().take(dims) {
                    row[k] += lambda * (a[k][k] + 1e-9);
                }
                let Some(delta) = solve_linear(&m, &g, dims) else { break };
                let mut trial = pose;
                trial.x_cm -= delta[0];
                trial.y_cm -= delta[1];
                if dims == 3 {
                    trial.heading_deg -= delta[2].to_degrees();
                }
                clamp_to(&mut trial, &estimate, cfg.bound_cm);
                let c_new = cost(map, cfg.loss, points, &trial);
                if c_new <= current {
                    let moved = (trial.x_cm - pose.x_cm).hypot(trial.y_cm - pose.y_cm)
                        + (trial.heading_deg - pose.heading_deg).to_radians().abs() * 100.0;
                    pose = trial;
                    path.push(pose);
                    current = c_new;
                    lambda = (lambda * 0.3).max(1e-9);
                    accepted = true;
                    if moved < cfg.tolerance_cm {
                        iterations = cfg.max_iterations.max(iterations);
                    }
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted || iterations >= cfg.max_iterations {
                break;
            }
        }
    }
    let inliers = points.iter().filter(|p| map.distance(pose.field_from_robot(p.xy_cm)) <= cfg.inlier_cm).count();
    let dof = n.saturating_sub(dims).max(1) as f64;
    let sigma2: f64 = points
        .iter()
        .map(|p| {
            let d = map.sample(pose.field_from_robot(p.xy_cm)).distance_cm;
            cfg.loss.weight(d) * d * d
        })
        .sum::<f64>()
        / dof;
    let inv = invert(&normal, dims);
    let sd = |k: usize| inv.map_or(f64::INFINITY, |m| (m[k][k] * sigma2).max(0.0).sqrt());
    pose.heading_deg = (pose.heading_deg + 180.0).rem_euclid(360.0) - 180.0;
    Solution {
        pose,
        sigma: [sd(0), sd(1), if dims == 3 { sd(2).to_degrees() } else { 0.0 }],
        iterations: iterations.min(cfg.max_iterations),
        cost: if n > 0 { current / n as f64 } else { f64::INFINITY },
        inliers,
        points: n,
        path,
    }
}

fn clamp_to(p: &mut Pose, centre: &Pose, bound: f64) {
    let (dx, dy) = (p.x_cm - centre.x_cm, p.y_cm - centre.y_cm);
    let d = dx.hypot(dy);
    if d > bound {
        p.x_cm = centre.x_cm + dx / d * bound;
        p.y_cm = centre.y_cm + dy / d * bound;
    }
}

/// Solves `m x = b` for the leading `dims` unknowns (Gaussian elimination with pivoting).
fn solve_linear(m: &[[f64; 3]; 3], b: &[f64; 3], dims: usize) -> Option<[f64; 3]> {
    let mut a = [[0.0; 4]; 3];
    for r in 0..dims {
        a[r][..dims].copy_from_slice(&m[r][..dims]);
        a[r][3] = b[r];
    }
    for col in 0..dims {
        let pivot = (col..dims).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        for r in 0..dims {
            if r != col {
                let f = a[r][col] / a[col][col];
                let pivot_row = a[col];
                for (v, p) in a[r].iter_mut().zip(pivot_row).skip(col) {
                    *v -= f * p;
                }
            }
        }
    }
    let mut x = [0.0; 3];
    for r in 0..dims {
        x[r] = a[r][3] / a[r][r];
    }
    Some(x)
}

fn invert(m: &[[f64; 3]; 3], dims: usize) -> Option<[[f64; 3]; 3]> {
    let mut out = [[0.0; 3]; 3];
    for col in 0..dims {
        let mut e = [0.0; 3];
        e[col] = 1.0;
        let x = solve_linear(m, &e, dims)?;
        for r in 0..dims {
            out[r][col] = x[r];
        }
    }
    Some(out)
}

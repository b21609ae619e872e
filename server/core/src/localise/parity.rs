//! The 2020 localiser, kept to measure against: 64 ray lengths (first line pixel along each ray,
//! dewarped) compared by L1 with the lengths cast on the field grid from a cell, minimised by
//! Nelder-Mead with the 2020 settings (initial step 10 cm, bounds ±45 cm, stop value 1,
//! ftol 0.1), heading from the IMU.
//!
//! Faithful by default, flaws included: the objective is exactly 0 on cells where no expected
//! ray is valid (line cells), below the stop value, so the optimiser stops there, and sums are
//! not normalised by the number of valid rays. `fix_zero_cells` fixes both. Unlike 2020, bounds
//! are clamped inside the grid, so nothing is read past it.

use crate::coords::{self, Pose};
use crate::field::FieldGrid;
use crate::frame::Mask;
use crate::vision::DewarpModel;

/// Rays of the 2020 method.
pub const RAYS_2020: usize = 64;

/// Settings of the parity method.
#[derive(Debug, Clone, PartialEq)]
pub struct ParityConfig {
    /// Initial simplex step, cm.
    pub step_cm: f64,
    /// Search bounds around the start, cm.
    pub bound_cm: f64,
    /// Stop when the objective is at most this.
    pub stop_value: f64,
    /// Stop when the simplex's values differ by less than this.
    pub ftol_abs: f64,
    /// Most objective evaluations.
    pub max_evaluations: usize,
    /// Score cells with no valid ray as unusable and normalise by the valid rays.
    pub fix_zero_cells: bool,
}

impl Default for ParityConfig {
    fn default() -> Self {
        ParityConfig {
            step_cm: 10.0,
            bound_cm: 45.0,
            stop_value: 1.0,
            ftol_abs: 0.1,
            max_evaluations: 500,
            fix_zero_cells: false,
        }
    }
}

/// Observed ray lengths in cm, ray k at field angle k * 360/64 given the IMU heading; -1 where
/// a ray leaves the image or the mirror without meeting a line, 0 where it starts on one.
pub fn observed_rays(
    mask: &Mask,
    centre_px: [f64; 2],
    mirror_radius_px: f64,
    dewarp: &DewarpModel,
    heading_deg: f64,
) -> [f64; RAYS_2020] {
    let mut out = [-1.0; RAYS_2020];
    let (w, h) = (i64::from(mask.width), i64::from(mask.height));
    for (k, len) in out.iter_mut().enumerate() {
        let field_angle = 360.0 * k as f64 / RAYS_2020 as f64;
        let b = (field_angle - heading_deg).to_radians();
        let (dx, dy) = coords::image_from_robot_direction(b.cos(), b.sin(), 1.0);
        let mut r = 0.0;
        while r <= mirror_radius_px {
            let (x, y) = ((centre_px[0] + dx * r) as i64, (centre_px[1] + dy * r) as i64);
            if x <= 0 || y <= 0 || x >= w || y >= h {
                break;
            }
            if mask.data[(y * w + x) as usize] != 0 {
                *len = if r == 0.0 { 0.0 } else { dewarp.distance_cm(r) };
                break;
            }
            r += 1.0;
        }
    }
    out
}

/// Expected ray lengths cast on the grid from cell `(i, j)`, in cm (-1: left the grid).
fn expected_rays(grid: &FieldGrid, i: i64, j: i64) -> [f64; RAYS_2020] {
    let mut out = [-1.0; RAYS_2020];
    let (l, w) = (i64::from(grid.length), i64::from(grid.width));
    for (k, len) in out.iter_mut().enumerate() {
        let a = std::f64::consts::TAU * k as f64 / RAYS_2020 as f64;
        // Grid j grows toward field -y.
        let (dx, dy) = (a.cos(), -a.sin());
        let mut s = 0.0f64;
        loop {
            let (x, y) = ((i as f64 + dx * s).round() as i64, (j as f64 + dy * s).round() as i64);
            if x < 0 || y < 0 || x >= l || y >= w {
                break;
            }
            if grid.cells[(x + l * y) as usize] {
                *len = s * f64::from(grid.unit_cm);
                break;
            }
            s += 1.0;
        }
    }
    out
}

/// The 2020 objective at a field point (constant within a grid cell).
pub fn objective(grid: &FieldGrid, observed: &[f64; RAYS_2020], x_cm: f64, y_cm: f64, fix_zero_cells: bool) -> f64 {
    let u = f64::from(grid.unit_cm);
    let i = ((x_cm / u + f64::from(grid.length) / 2.0).floor() as i64).clamp(0, i64::from(grid.length) - 1);
    let j = ((f64::from(grid.width) / 2.0 - y_cm / u).floor() as i64).clamp(0, i64::from(grid.width) - 1);
    let expected = expected_rays(grid, i, j);
    let (mut sum, mut valid) = (0.0, 0usize);
    for (e, o) in expected.iter().zip(observed) {
        if *e > 0.0 && *o > 0.0 {
            sum += (e - o).abs();
            valid += 1;
        }
    }
    if fix_zero_cells { if valid < 8 { 1e6 } else { sum / valid as f64 } } else { sum }
}

/// A parity solve: the position and the evaluations used.
#[derive(Debug, Clone, PartialEq)]
pub struct ParitySolution {
    /// Pose (heading is the IMU's).
    pub pose: Pose,
    /// Objective at the pose.
    pub value: f64,
    /// Objective evaluations.
    pub evaluations: usize,
}

/// Nelder-Mead from `start` within the bounds, as the 2020 localiser ran it.
pub fn solve_parity(grid: &FieldGrid, observed: &[f64; RAYS_2020], start: Pose, cfg: &ParityConfig) -> ParitySolution {
    let [hx, hy] = [f64::from(grid.length) / 2.0, f64::from(grid.width) / 2.0];
    let lo = [(start.x_cm - cfg.bound_cm).max(-hx), (start.y_cm - cfg.bound_cm).max(-hy + 1.0)];
    let hi = [(start.x_cm + cfg.bound_cm).min(hx - 1.0), (start.y_cm + cfg.bound_cm).min(hy)];
    let clamp = |p: [f64; 2]| [p[0].clamp(lo[0], hi[0]), p[1].clamp(lo[1], hi[1])];
    let evaluations = std::cell::Cell::new(0usize);
    let f = |p: [f64; 2]| {
        evaluations.set(evaluations.get() + 1);
        objective(grid, observed, p[0], p[1], cfg.fix_zero_cells)
    };
    let p0 = clamp([start.x_cm, start.y_cm]);
    let mut simplex = [p0, clamp([p0[0] + cfg.step_cm, p0[1]]), clamp([p0[0], p0[1] + cfg.step_cm])];
    let mut values = simplex.map(f);
    loop {
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let (best, mid, worst) = (order[0], order[1], order[2]);
        if values[best] <= cfg.stop_value
            || (values[worst] - values[best]).abs() < cfg.ftol_abs
            || evaluations.get() >= cfg.max_evaluations
        {
            let p = simplex[best];
            return ParitySolution {
                pose: Pose { x_cm: p[0], y_cm: p[1], heading_deg: start.heading_deg },
                value: values[best],
                evaluations: evaluations.get(),
            };
        }
        let c = [(simplex[best][0] + simplex[mid][0]) / 2.0, (simplex[best][1] + simplex[mid][1]) / 2.0];
        let at = |t: f64| clamp([c[0] + t * (simplex[worst][0] - c[0]), c[1] + t * (simplex[worst][1] - c[1])]);
        let reflected = at(-1.0);
        let fr = f(reflected);
        if fr < values[best] {
            let expanded = at(-2.0);
            let fe = f(expanded);
            if fe < fr {
                simplex[worst] = expanded;
                values[worst] = fe;
            } else {
                simplex[worst] = reflected;
                values[worst] = fr;
            }
        } else if fr < values[mid] {
            simplex[worst] = reflected;
            values[worst] = fr;
        } else {
            let contracted = if fr < values[worst] { at(-0.5) } else { at(0.5) };
            let fc = f(contracted);
            if fc < values[worst].min(fr) {
                simplex[worst] = contracted;
                values[worst] = fc;
            } else {
                // Shrink toward the best point.
                for k in [mid, worst] {
                    simplex[k] = clamp([
                        simplex[best][0] + 0.5 * (simplex[k][0] - simplex[best][0]),
                        simplex[best][1] + 0.5 * (simplex[k][1] - simplex[best][1]),
                    ]);
                    values[k] = f(simplex[k]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::FieldModel;

    fn grid() -> FieldGrid {
        FieldGrid::rasterise(&FieldModel::preset("international").unwrap(), 1)
    }

    #[test]
    fn the_objective_matches_a_direct_computation() {
        let g = grid();
        // From the field centre (cell 121, 91), the ray along +x meets the penalty line at x = 71.5
        // (cells 192-194): 71 cells; along +y the outer line (rows 24-26): 65 cells.
        let e = expected_rays(&g, 121, 91);
        assert_eq!(e[0], 71.0);
        assert_eq!(e[16], 65.0);
        let mut observed = e;
        observed[3] += 4.0;
        observed[9] = -1.0;
        let direct: f64 =
            e.iter().zip(&observed).filter(|(a, b)| **a > 0.0 && **b > 0.0).map(|(a, b)| (a - b).abs()).sum();
        assert_eq!(objective(&g, &observed, 0.4, -0.3, false), direct);
        assert_eq!(direct, 4.0);
    }

    #[test]
    fn the_2020_flaw_is_kept_and_fixable() {
        let g = grid();
        let observed = expected_rays(&g, 121, 91);
        // On a line cell every expected ray has length 0: the faithful objective is 0 there.
        let (x, y) = (96.5 - 0.0, 10.0);
        assert_eq!(objective(&g, &observed, x, y, false), 0.0);
        assert!(objective(&g, &observed, x, y, true) >= 1e6);
        // From a start near a line, the faithful solver may stop on it; the fixed one finds the
        // centre.
        let fixed = solve_parity(
            &g,
            &observed,
            Pose { x_cm: 12.0, y_cm: -9.0, heading_deg: 0.0 },
            &ParityConfig { fix_zero_cells: true, ..ParityConfig::default() },
        );
        assert!(fixed.pose.x_cm.hypot(fixed.pose.y_cm) < 2.0, "{fixed:?}");
    }
}

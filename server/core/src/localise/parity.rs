//! The 2020 localiser, kept to measure against, as its code ran it: 64 ray lengths (first line
//! pixel along each ray, dewarped) compared by L1 with the lengths cast on the field grid from a
//! cell (cached per cell), minimised by NLopt's Subplex with the 2020 settings (initial step
//! 10 cm, bounds ±45 cm clamped to the grid, stop value 1, `ftol_abs` 0.1, 100 ms), heading from
//! the IMU. Without an estimate it started at the field centre with NLopt's default step over
//! the whole grid.
//!
//! Faithful by default, flaws included: the position is rounded to a cell; the objective is
//! exactly 0 on cells where no expected ray is valid (line cells, and the grid's edge cells,
//! whose ray cast rejects every ray at its first sample), below the stop value, so the optimiser
//! stops there; sums are not normalised by the number of valid rays. `fix_zero_cells` fixes the
//! last two. Unlike 2020, the bound's far edge (x = 243, y = 182 on the international grid),
//! which read and wrote past both of its caches, is held in a cache one cell larger, so nothing
//! is read past it.

use std::time::{Duration, Instant};

use crate::coords::{self, Pose};
use crate::field::FieldGrid;
use crate::frame::Mask;
use crate::vision::DewarpModel;

/// Rays of the 2020 method.
pub const RAYS_2020: usize = 64;

/// Subplex's step-size reduction factor (Rowan's psi), as in NLopt.
const PSI: f64 = 0.25;

/// Settings of the parity method.
#[derive(Debug, Clone, PartialEq)]
pub struct ParityConfig {
    /// Initial simplex step, cm.
    pub step_cm: f64,
    /// Search bounds around the start, cm.
    pub bound_cm: f64,
    /// Stop as soon as the objective is below this.
    pub stop_value: f64,
    /// Stop when a Nelder-Mead pass ends with its simplex's values less than this apart.
    pub ftol_abs: f64,
    /// Stop after this long (the 2020 code's cap).
    pub max_time: Duration,
    /// Stop after this many evaluations (a guard the 2020 code did not have).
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
            max_time: Duration::from_millis(100),
            max_evaluations: 100_000,
            fix_zero_cells: false,
        }
    }
}

/// Observed ray lengths in cm, ray k at field angle k * 360/64 given the IMU heading; -1 where
/// a ray leaves the image or the mirror without meeting a line, 0 where it starts on one. Each
/// sample is the pixel nearest the ray's point, as the 2020 code rounded it.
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
            let (x, y) = ((centre_px[0] + dx * r).round() as i64, (centre_px[1] + dy * r).round() as i64);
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

/// Expected ray lengths cast on the grid from cell `(i, j)`, in cm (-1: left the grid). The
/// bounds are exclusive at 0, as in 2020: from an edge cell every ray is rejected at once.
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
            if x <= 0 || y <= 0 || x >= l || y >= w {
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

/// The 2020 localiser on one field: its grid and its per-cell cache of expected rays, which
/// (as in 2020) fills as cells are visited and stays warm from frame to frame.
#[derive(Debug, Clone)]
pub struct Parity2020 {
    grid: FieldGrid,
    /// Per cell of the grid plus its far edge, `(length + 1) * (width + 1)`.
    cache: Vec<Option<Box<[f64; RAYS_2020]>>>,
    /// The settings.
    pub cfg: ParityConfig,
}

impl Parity2020 {
    /// The method on `grid` with `cfg`.
    pub fn new(grid: FieldGrid, cfg: ParityConfig) -> Self {
        let cells = (grid.length as usize + 1) * (grid.width as usize + 1);
        Parity2020 { grid, cache: vec![None; cells], cfg }
    }

    /// Cells whose rays have been cast so far.
    pub fn cached_cells(&self) -> usize {
        self.cache.iter().filter(|c| c.is_some()).count()
    }

    /// The 2020 objective at grid point `g` (cells, top-left origin): the position rounded to a
    /// cell, its cached rays against the observed ones.
    fn objective_at(&mut self, observed: &[f64; RAYS_2020], g: [f64; 2]) -> f64 {
        let (l, w) = (i64::from(self.grid.length), i64::from(self.grid.width));
        // The bounds reach x = l and y = w, one past the grid (2020 read past its cache there).
        let i = (g[0].round() as i64).clamp(0, l);
        let j = (g[1].round() as i64).clamp(0, w);
        let k = (i + (l + 1) * j) as usize;
        let grid = &self.grid;
        let expected = self.cache[k].get_or_insert_with(|| Box::new(expected_rays(grid, i, j)));
        let (mut sum, mut valid) = (0.0, 0usize);
        for (e, o) in expected.iter().zip(observed) {
            if *e > 0.0 && *o > 0.0 {
                sum += (e - o).abs();
                valid += 1;
            }
        }
        if self.cfg.fix_zero_cells { if valid < 8 { 1e6 } else { sum / valid as f64 } } else { sum }
    }

    /// The 2020 objective at a field point (constant within a grid cell).
    pub fn objective(&mut self, observed: &[f64; RAYS_2020], x_cm: f64, y_cm: f64) -> f64 {
        let g = self.to_grid([x_cm, y_cm]);
        self.objective_at(observed, g)
    }

    fn to_grid(&self, p: [f64; 2]) -> [f64; 2] {
        let u = f64::from(self.grid.unit_cm);
        [p[0] / u + f64::from(self.grid.length) / 2.0, f64::from(self.grid.width) / 2.0 - p[1] / u]
    }

    fn to_field(&self, g: [f64; 2]) -> [f64; 2] {
        let u = f64::from(self.grid.unit_cm);
        [(g[0] - f64::from(self.grid.length) / 2.0) * u, (f64::from(self.grid.width) / 2.0 - g[1]) * u]
    }

    /// Subplex from `start` (or, with none, from the field centre over the whole grid with
    /// NLopt's default step), heading `heading_deg` kept, as the 2020 localiser ran it.
    pub fn solve(&mut self, observed: &[f64; RAYS_2020], start: Option<Pose>, heading_deg: f64) -> ParitySolution {
        let started = Instant::now();
        let (l, w) = (f64::from(self.grid.length), f64::from(self.grid.width));
        let u = f64::from(self.grid.unit_cm);
        let (x0, lb, ub, step) = match start {
            Some(s) => {
                let g = self.to_grid([s.x_cm, s.y_cm]);
                let b = self.cfg.bound_cm / u;
                let lb = [(g[0] - b).max(0.0), (g[1] - b).max(0.0)];
                let ub = [(g[0] + b).min(l), (g[1] + b).min(w)];
                let x0 = [g[0].clamp(lb[0], ub[0]), g[1].clamp(lb[1], ub[1])];
                (x0, lb, ub, [self.cfg.step_cm / u; 2])
            }
            None => {
                let x0 = [l / 2.0, w / 2.0];
                let step = |lo: f64, hi: f64, x: f64| {
                    // NLopt's default initial step for a bounded start.
                    let mut s = 0.25 * (hi - lo);
                    if hi - x < s {
                        s = 0.75 * (hi - x);
                    }
                    if x - lo < s {
                        s = 0.75 * (x - lo);
                    }
                    s
                };
                (x0, [0.0, 0.0], [l, w], [step(0.0, l, x0[0]), step(0.0, w, x0[1])])
            }
        };
        let mut run = Run { parity: self, observed, started, evaluations: 0, best: (f64::INFINITY, x0) };
        run.subplex(x0, lb, ub, step);
        let (value, g) = run.best;
        let evaluations = run.evaluations;
        let p = self.to_field(g);
        ParitySolution { pose: Pose { x_cm: p[0], y_cm: p[1], heading_deg }, value, evaluations }
    }
}

/// The solve ends: below the stop value, out of time or evaluations, or a step too small.
struct Done;

/// One solve's state: the evaluations and the best point so far.
struct Run<'a> {
    parity: &'a mut Parity2020,
    observed: &'a [f64; RAYS_2020],
    started: Instant,
    evaluations: usize,
    best: (f64, [f64; 2]),
}

impl Run<'_> {
    /// Evaluates at `x`; `Err` when the solve must stop (NLopt's stop value, time, evaluations).
    fn eval(&mut self, x: [f64; 2]) -> Result<f64, Done> {
        let v = self.parity.objective_at(self.observed, x);
        self.evaluations += 1;
        if v <= self.best.0 {
            self.best = (v, x);
            if v < self.parity.cfg.stop_value {
                return Err(Done);
            }
        }
        if self.evaluations >= self.parity.cfg.max_evaluations || self.started.elapsed() >= self.parity.cfg.max_time {
            return Err(Done);
        }
        Ok(v)
    }

    /// Rowan's Subplex on two dimensions: one subspace, so Nelder-Mead passes that each end when
    /// the simplex has shrunk by `PSI`, with the step rescaled by `PSI` along the progress made,
    /// until a pass ends with its simplex's values within `ftol_abs`.
    fn subplex(&mut self, x0: [f64; 2], lb: [f64; 2], ub: [f64; 2], mut step: [f64; 2]) {
        if self.eval(x0).is_err() {
            return;
        }
        loop {
            // As in NLopt, the pass starts from the last point that was at least as good as
            // every earlier one (on a piecewise-constant objective, ties move it).
            let (f, x) = self.best;
            let Ok(fdiff) = self.nelder_mead(x, f, step, lb, ub) else { return };
            let (prev, x) = (x, self.best.1);
            if fdiff.abs() < self.parity.cfg.ftol_abs {
                return;
            }
            for k in 0..2 {
                let dx = x[k] - prev[k];
                step[k] = if dx == 0.0 { -(step[k] * PSI) } else { (step[k] * PSI).abs().copysign(dx) };
            }
        }
    }

    /// One Nelder-Mead pass from `x` (value `f`) with bounds pinned, as NLopt's Subplex runs
    /// it: returns the last simplex's value spread. The best point is kept in `self.best`.
    fn nelder_mead(&mut self, x: [f64; 2], f: f64, step: [f64; 2], lb: [f64; 2], ub: [f64; 2]) -> Result<f64, Done> {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-13 * (a.abs() + b.abs());
        let mut pts = [(f, x), (0.0, x), (0.0, x)];
        for k in 0..2 {
            let mut p = x;
            p[k] += step[k];
            if p[k] > ub[k] {
                p[k] = if ub[k] - x[k] > step[k].abs() * 0.1 { ub[k] } else { x[k] - step[k].abs() };
            }
            if p[k] < lb[k] {
                p[k] = if x[k] - lb[k] > step[k].abs() * 0.1 {
                    lb[k]
                } else {
                    let q = x[k] + step[k].abs();
                    if q > ub[k] { 0.5 * (if ub[k] - x[k] > x[k] - lb[k] { ub[k] } else { lb[k] } + x[k]) } else { q }
                };
            }
            if close(p[k], x[k]) {
                // NLopt gives up on a step too small for the bounds.
                return Err(Done);
            }
            pts[k + 1] = (self.eval(p)?, p);
        }
        // Reflect `from` through `c` by `scale`, pinned to the bounds; `None` when it lands on
        // `c` or on `from` (the simplex has collapsed).
        let reflect = |c: [f64; 2], scale: f64, from: [f64; 2]| {
            let mut out = [0.0; 2];
            for k in 0..2 {
                out[k] = (c[k] + scale * (c[k] - from[k])).clamp(lb[k], ub[k]);
            }
            let same = |a: [f64; 2]| close(out[0], a[0]) && close(out[1], a[1]);
            (!(same(c) || same(from))).then_some(out)
        };
        let mut init_diam = 0.0;
        loop {
            // Sorted by value, ties by position in the simplex as NLopt's tree keeps them.
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (fl, xl) = pts[0];
            let (fh, xh) = pts[2];
            let fdiff = fh - fl;
            let diam = (xl[0] - xh[0]).abs() + (xl[1] - xh[1]).abs();
            if init_diam == 0.0 {
                init_diam = diam;
            }
            if diam < PSI * init_diam {
                return Ok(fdiff);
            }
            let c = [(pts[0].1[0] + pts[1].1[0]) / 2.0, (pts[0].1[1] + pts[1].1[1]) / 2.0];
            let Some(xr) = reflect(c, 1.0, xh) else { return Ok(fdiff) };
            let fr = self.eval(xr)?;
            if fr < fl {
                let Some(xe) = reflect(c, 2.0, xh) else { return Ok(fdiff) };
                let fe = self.eval(xe)?;
                pts[2] = if fe >= fr { (fr, xr) } else { (fe, xe) };
            } else if fr < pts[1].0 {
                pts[2] = (fr, xr);
            } else {
                let Some(xc) = reflect(c, if fh <= fr { -0.5 } else { 0.5 }, xh) else {
                    return Ok(fdiff);
                };
                let fc = self.eval(xc)?;
                if fc < fr && fc < fh {
                    pts[2] = (fc, xc);
                } else {
                    // Shrink toward the best point.
                    for pt in &mut pts[1..] {
                        let Some(p) = reflect(xl, -0.5, pt.1) else { return Ok(fdiff) };
                        *pt = (self.eval(p)?, p);
                    }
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
        assert_eq!(direct, 4.0);
        let mut p = Parity2020::new(g, ParityConfig::default());
        // Cell 121 is sampled at field x = -0.5: the position rounds to the nearest cell.
        assert_eq!(p.objective(&observed, -0.9, 0.4), direct);
        assert_eq!(p.objective(&observed, -0.1, -0.4), direct);
        assert_ne!(p.objective(&observed, 0.1, 0.0), direct, "x = 0.1 is cell 122");
        assert_eq!(p.cached_cells(), 2, "each cell's rays are cast once");
    }

    #[test]
    fn the_2020_flaws_are_kept_and_fixable() {
        let g = grid();
        let observed = expected_rays(&g, 121, 91);
        let mut faithful = Parity2020::new(g.clone(), ParityConfig::default());
        let mut fixed = Parity2020::new(g, ParityConfig { fix_zero_cells: true, ..ParityConfig::default() });
        // On a line cell every expected ray has length 0, and from an edge cell every ray is
        // rejected at its first sample: the faithful objective is 0 on both.
        for (x, y) in [(96.5, 10.0), (-121.5, 20.0), (30.0, 91.0)] {
            assert_eq!(faithful.objective(&observed, x, y), 0.0, "({x}, {y})");
            assert!(fixed.objective(&observed, x, y) >= 1e6, "({x}, {y})");
        }
        // From a start near the true cell, the fixed one finds it.
        let s = fixed.solve(&observed, Some(Pose { x_cm: 12.0, y_cm: -9.0, heading_deg: 0.0 }), 0.0);
        assert!((s.pose.x_cm + 0.5).hypot(s.pose.y_cm) < 2.0, "{s:?}");
        assert!(s.evaluations > 5, "{s:?}");
        // With no estimate the faithful one starts at the centre with a step of a quarter of the
        // grid and stops on the first zero it meets: a line or the edge.
        let s = faithful.solve(&observed, None, 0.0);
        assert!(s.value < 1.0, "{s:?}");
    }
}

//! Calibration from field lines: with the robot at a known pose, find the mirror model and the
//! mirror centre's offset that put the line pixels it sees onto the field's lines.
//!
//! Line crossings are taken along many rays from the nominal centre as run end points in
//! pixels, so moving the centre moves every point correctly. The model is a polynomial in
//! `t = (r - m) / s` over the radii where lines are seen (the raw-power form is hopeless for an
//! optimiser); a coarse grid over a scale of the starting model and the centre offset finds the
//! basin, Levenberg-Marquardt on a Huber loss of the distance-map residual refines it.

use super::fit::scaled_to_raw;
use super::linalg::{least_squares, levenberg_marquardt};
use crate::coords::{self, Pose};
use crate::field::{DistanceMap, FieldModel};
use crate::frame::Mask;
use crate::vision::{ClassRole, VisionParams};
use crate::vision::{DewarpModel, VisionOutput};

/// How lines are observed and the fit is run.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoConfig {
    /// Polynomial degree of the fitted model (in the scaled radius).
    pub degree: usize,
    /// Rays cast from the nominal centre.
    pub rays: usize,
    /// Rays start here (outside the robot's body), px.
    pub start_px: f64,
    /// Rays end here (inside the mirror's edge), px.
    pub end_px: f64,
    /// Runs of line pixels longer than this along a ray are not lines (robots, walls), px.
    pub max_run_px: f64,
    /// Points the starting model puts farther than this are not used, cm.
    pub max_distance_cm: f64,
    /// Residuals beyond this count linearly (Huber), so a stray point does not steer the fit, cm.
    pub huber_cm: f64,
    /// Scales of the starting model tried by the global stage, `[lowest, highest, steps]`.
    pub scales: [f64; 3],
    /// The global stage tries centre offsets up to this far in x and y, px.
    pub max_offset_px: f64,
    /// Spacing of the centre offsets tried, px.
    pub offset_step_px: f64,
}

impl Default for AutoConfig {
    fn default() -> Self {
        AutoConfig {
            degree: 3,
            rays: 360,
            start_px: 60.0,
            end_px: 370.0,
            max_run_px: 30.0,
            max_distance_cm: 200.0,
            huber_cm: 3.0,
            scales: [0.7, 1.4, 36.0],
            max_offset_px: 8.0,
            offset_step_px: 2.0,
        }
    }
}

/// One line crossing: the first and last line pixel along a ray, in mask pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineRun {
    /// Inner end.
    pub inner: [f64; 2],
    /// Outer end.
    pub outer: [f64; 2],
}

/// What the line calibration found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AutoResult {
    /// The fitted model (raw polynomial, as config takes it).
    pub model: DewarpModel,
    /// Mirror centre minus the nominal centre, px.
    pub centre_offset_px: [f64; 2],
    /// The fitted mirror centre, px.
    pub centre_px: [f64; 2],
    /// RMS distance of the inlier points from the nearest line centre, cm.
    pub rms_cm: f64,
    /// Median distance of all points from the nearest line centre, cm.
    pub median_cm: f64,
    /// Line crossings used.
    pub points: usize,
    /// Points within the Huber threshold after the fit.
    pub inliers: usize,
    /// Radii (from the fitted centre) over which lines were seen: the model holds there only, px.
    pub radius_range_px: [f64; 2],
    /// Cost evaluations of the global stage.
    pub grid_evaluations: usize,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
}

/// Why a line calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AutoError {
    /// Too few line crossings to fit.
    #[error(
        "only {found} line crossings seen, at least {needed} needed: is the line class tuned, the robot on the field?"
    )]
    TooFewPoints {
        /// Found.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// The optimiser failed.
    #[error("the fit did not converge: {0}")]
    NoFit(String),
    /// No class has the `line` role.
    #[error("no class in vision.classes has role = \"line\" (the field lines to fit to)")]
    NoLineClass,
    /// The line class is classified on a smaller copy, but runs are sampled in crop pixels.
    #[error(
        "vision.classes[line].downscale is {0}: calibrating from lines needs the full-resolution line mask (set it to 1)"
    )]
    Downscaled(f64),
}

/// Calibrates from one frame processed with `vision`: the `line` class's mask, searched between
/// the robot mask and the mirror's edge, starting from the config's centre and model, against
/// `field` seen from `pose`.
pub fn calibrate_frame(
    vision: &VisionParams,
    out: &VisionOutput,
    field: &FieldModel,
    pose: Pose,
) -> Result<AutoResult, AutoError> {
    let line = vision.class_with_role(ClassRole::Line).ok_or(AutoError::NoLineClass)?;
    if vision.classes[line].downscale != 1.0 {
        return Err(AutoError::Downscaled(vision.classes[line].downscale));
    }
    let cfg = AutoConfig {
        start_px: vision.robot_mask_radius_px + 2.0,
        end_px: vision.mirror_radius_px - 10.0,
        ..AutoConfig::default()
    };
    let runs = observe_runs(&out.masks[line], vision.mirror_centre_px, &cfg);
    let map = DistanceMap::build(field, 1.0, 100.0);
    calibrate_lines(&runs, vision.mirror_centre_px, &vision.dewarp, pose, &map, &cfg)
}

/// Line runs along `cfg.rays` rays from `centre` in `mask`.
pub fn observe_runs(mask: &Mask, centre: [f64; 2], cfg: &AutoConfig) -> Vec<LineRun> {
    let (w, h) = (i64::from(mask.width), i64::from(mask.height));
    let on = |p: [f64; 2]| {
        let (x, y) = (p[0].round() as i64, p[1].round() as i64);
        x >= 0 && y >= 0 && x < w && y < h && mask.data[(y * w + x) as usize] != 0
    };
    let step = 0.5;
    let mut out = Vec::new();
    for ray in 0..cfg.rays {
        let bearing = std::f64::consts::TAU * ray as f64 / cfg.rays as f64;
        let (dx, dy) = coords::image_from_robot_direction(bearing.cos(), bearing.sin(), 1.0);
        let at = |r: f64| [centre[0] + dx * r, centre[1] + dy * r];
        let mut run: Option<f64> = None;
        let mut r = cfg.start_px;
        while r <= cfg.end_px + step {
            let inside = r <= cfg.end_px && on(at(r));
            match (inside, run) {
                (true, None) => run = Some(r),
                (false, Some(r0)) => {
                    run = None;
                    let r1 = r - step;
                    // A run starting at the first sample may continue inside the body: unknown.
                    if r0 > cfg.start_px && r1 - r0 <= cfg.max_run_px {
                        out.push(LineRun { inner: at(r0), outer: at(r1) });
                    }
                }
                _ => {}
            }
            r += step;
        }
    }
    out
}

/// The scaled-basis polynomial `sum beta_k t^k`, `t = (r - m) / s`.
fn eval_scaled(beta: &[f64], m: f64, s: f64, r: f64) -> f64 {
    let t = (r - m) / s;
    beta.iter().rev().fold(0.0, |acc, b| acc * t + b)
}

/// Field point of a pixel seen from `centre` through the model, at `pose`.
fn field_point(px: [f64; 2], centre: [f64; 2], d: impl Fn(f64) -> f64, pose: &Pose) -> [f64; 2] {
    let (f, l, r) = coords::robot_direction_from_image(px[0] - centre[0], px[1] - centre[1]);
    let dist = d(r);
    pose.field_from_robot([f * dist, l * dist])
}

/// Distance from the nearest line of a run's centre on the field (the mean of its two ends'
/// field points: a line's centre line halves any chord across it).
fn run_distance(run: &LineRun, centre: [f64; 2], d: &impl Fn(f64) -> f64, pose: &Pose, map: &DistanceMap) -> f64 {
    let a = field_point(run.inner, centre, d, pose);
    let b = field_point(run.outer, centre, d, pose);
    map.distance([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
}

/// Huber loss as a residual whose square is the loss.
fn huber_residual(d: f64, delta: f64) -> f64 {
    let a = d.abs();
    if a <= delta { a } else { (2.0 * delta * a - delta * delta).sqrt() }
}

/// Fits the model and centre offset to `runs` seen from the nominal `centre` at the known
/// `pose`, starting from the model `start`.
pub fn calibrate_lines(
    runs: &[LineRun],
    centre: [f64; 2],
    start: &DewarpModel,
    pose: Pose,
    map: &DistanceMap,
    cfg: &AutoConfig,
) -> Result<AutoResult, AutoError> {
    let radius = |p: [f64; 2]| (p[0] - centre[0]).hypot(p[1] - centre[1]);
    let runs: Vec<LineRun> =
        runs.iter().copied().filter(|r| start.distance_cm(radius(r.outer)) <= cfg.max_distance_cm).collect();
    let unknowns = cfg.degree + 3;
    let needed = 4 * unknowns;
    if runs.len() < needed {
        return Err(AutoError::TooFewPoints { found: runs.len(), needed });
    }
    let (lo, hi) = runs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(radius(r.inner)), hi.max(radius(r.outer))));
    let (m, s) = (0.5 * (lo + hi), (0.5 * (hi - lo)).max(1.0));
    let delta = cfg.huber_cm;
    let cost_of = |d: &dyn Fn(f64) -> f64, c: [f64; 2]| -> f64 {
        runs.iter().map(|r| huber_residual(run_distance(r, c, &d, &pose, map), delta).powi(2)).sum()
    };

    // Global stage: the starting model scaled, the centre moved on a grid.
    let [k_lo, k_hi, k_steps] = cfg.scales;
    let k_steps = k_steps.max(1.0) as usize;
    let n_off = (cfg.max_offset_px / cfg.offset_step_px.max(1e-9)).floor() as i64;
    let mut best = (f64::INFINITY, 1.0, [0.0, 0.0]);
    let mut grid_evaluations = 0;
    for ki in 0..=k_steps {
        let k = k_lo + (k_hi - k_lo) * ki as f64 / k_steps as f64;
        for ix in -n_off..=n_off {
            for iy in -n_off..=n_off {
                let off = [ix as f64 * cfg.offset_step_px, iy as f64 * cfg.offset_step_px];
                let c = [centre[0] + off[0], centre[1] + off[1]];
                let cost = cost_of(&|r| k * start.distance_cm(r), c);
                grid_evaluations += 1;
                if cost < best.0 {
                    best = (cost, k, off);
                }
            }
        }
    }
    let (_, k0, off0) = best;

    // The scaled start as a polynomial in t: least squares on samples over the seen radii.
    let cols = cfg.degree + 1;
    let samples = 64;
    let mut a = Vec::with_capacity(samples * cols);
    let mut b = Vec::with_capacity(samples);
    for i in 0..samples {
        let r = lo + (hi - lo) * i as f64 / (samples - 1) as f64;
        let t = (r - m) / s;
        let mut v = 1.0;
        for _ in 0..cols {
            a.push(v);
            v *= t;
        }
        b.push(k0 * start.distance_cm(r));
    }
    let beta0 = least_squares(&a, &b, samples, cols).ok_or_else(|| AutoError::NoFit("start model".into()))?;
    let mut p0 = beta0;
    p0.extend(off0);

    // Refinement: residual per run, Jacobian by central differences (distance-map residuals are
    // only piecewise smooth; an analytic Jacobian would differentiate the bilinear map anyway).
    let residuals = |p: &[f64], out: &mut [f64]| {
        let beta = &p[..cols];
        let c = [centre[0] + p[cols], centre[1] + p[cols + 1]];
        let d = |r: f64| eval_scaled(beta, m, s, r);
        for (o, run) in out.iter_mut().zip(&runs) {
            *o = huber_residual(run_distance(run, c, &d, &pose, map), delta);
        }
    };
    let n = runs.len();
    let mut plus = vec![0.0; n];
    let mut minus = vec![0.0; n];
    let res = levenberg_marquardt(&p0, n, 100, |p, r, j| {
        residuals(p, r);
        let mut q = p.to_vec();
        for k in 0..p.len() {
            // 0.05 cm in a model coefficient (t is in [-1, 1]) or 0.05 px of centre: small
            // against the fit's scale, large against f32 rounding in the distance map.
            let h = 0.05;
            q[k] = p[k] + h;
            residuals(&q, &mut plus);
            q[k] = p[k] - h;
            residuals(&q, &mut minus);
            q[k] = p[k];
            for i in 0..n {
                j[i * p.len() + k] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        true
    })
    .ok_or_else(|| AutoError::NoFit("no finite start".into()))?;
    let beta = &res.params[..cols];
    let off = [res.params[cols], res.params[cols + 1]];
    let c = [centre[0] + off[0], centre[1] + off[1]];
    let d = |r: f64| eval_scaled(beta, m, s, r);
    let mut dist: Vec<f64> = runs.iter().map(|r| run_distance(r, c, &d, &pose, map)).collect();
    let inl: Vec<f64> = dist.iter().copied().filter(|v| *v <= delta).collect();
    dist.sort_by(f64::total_cmp);
    let new_radius = |p: [f64; 2]| (p[0] - c[0]).hypot(p[1] - c[1]);
    let (rlo, rhi) = runs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
        (lo.min(new_radius(r.inner)), hi.max(new_radius(r.outer)))
    });
    Ok(AutoResult {
        model: DewarpModel::Polynomial { coefficients: scaled_to_raw(beta, m, s) },
        centre_offset_px: off,
        centre_px: c,
        rms_cm: (inl.iter().map(|v| v * v).sum::<f64>() / inl.len().max(1) as f64).sqrt(),
        median_cm: dist[dist.len() / 2],
        points: n,
        inliers: inl.len(),
        radius_range_px: [rlo, rhi],
        grid_evaluations,
        iterations: res.iterations,
    })
}

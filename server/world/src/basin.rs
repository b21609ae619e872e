//! The localiser's basin of convergence on a scene: every frame solved once from its true pose
//! plus a seeded offset (the same offsets for every method), scored against the truth. Used by
//! `omicam bench-localise --estimate-offset-cm` to compare how far off an estimate each method
//! still recovers from.

use crate::{Renderer, Scene, Scratch};
use omicam_core::config::Config;
use omicam_core::coords::{Pose, heading_diff_deg};
use omicam_core::localise::{self, Basin, Localiser, Parity2020, ParityConfig};
use omicam_core::pipeline::{FrameInput, Pipeline, PipelineError};
use omicam_core::rng::Rng;

/// A method the basin bench compares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BasinMethod {
    /// The LM localiser with the given first stage.
    Lm(Basin),
    /// The 2020 method from the same estimate (`true`: its zero-cell flaw fixed).
    NelderMead(bool),
}

impl BasinMethod {
    /// Every method, with the name it is reported under.
    pub fn all() -> Vec<(&'static str, BasinMethod)> {
        vec![
            ("lm", BasinMethod::Lm(Basin::default())),
            ("lm-wide", BasinMethod::Lm(Basin { seed_cm: 0.0, ..Basin::default() })),
            ("lm-single", BasinMethod::Lm(Basin::SINGLE)),
            ("nelder-mead", BasinMethod::NelderMead(false)),
            ("nelder-mead-fixed", BasinMethod::NelderMead(true)),
        ]
    }
}

/// How the offsets are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offsets {
    /// Largest position offset, cm (uniform over the disc).
    pub max_cm: f64,
    /// Largest heading offset, degrees; 0 starts every method from the IMU's heading instead
    /// (which the 2020 method keeps and the LM solves from, unless the config fixes it).
    pub max_heading_deg: f64,
    /// Seed of the offsets.
    pub seed: u64,
}

/// One method's figures over the scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BasinReport {
    /// Frames solved (those with enough line points for a fix).
    pub frames: usize,
    /// Median position error, cm.
    pub median_cm: f64,
    /// 95th percentile, cm.
    pub p95_cm: f64,
    /// Largest, cm.
    pub max_cm: f64,
    /// Share of frames within 1 cm.
    pub within_1cm_share: f64,
    /// Frames over 5 cm.
    pub over_5cm: usize,
    /// Frames over 10 cm.
    pub over_10cm: usize,
    /// Frames with at least 20 line points.
    pub frames_20_points: usize,
    /// Of those, frames over 5 cm.
    pub over_5cm_20_points: usize,
    /// Median heading error, degrees.
    pub heading_median_deg: f64,
    /// Median time of the solve, ms (observing the line points excluded).
    pub solve_ms_median: f64,
    /// 95th percentile of that time, ms.
    pub solve_ms_p95: f64,
}

/// Per method, per frame: position error, heading error, solve time, line points.
type Samples = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<usize>);

fn percentile(v: &[f64], q: f64) -> f64 {
    crate::track::percentile(&mut v.to_vec(), q)
}

/// The offset of frame `n`: a point uniform over the disc of `max_cm` and a heading uniform in
/// `±max_heading_deg`, the same for every method.
pub fn offset(o: &Offsets, n: u64) -> [f64; 3] {
    let mut rng = Rng::new(o.seed, n);
    let r = o.max_cm * rng.uniform().sqrt();
    let a = rng.range(0.0, std::f64::consts::TAU);
    let h = rng.range(-o.max_heading_deg, o.max_heading_deg);
    [r * a.cos(), r * a.sin(), h]
}

/// Solves `frames` frames of `scene` from offset estimates with each of `methods`.
pub fn basin_scene(
    scene: &Scene,
    frames: u64,
    offsets: &Offsets,
    methods: &[(&'static str, BasinMethod)],
) -> Result<Vec<(&'static str, BasinReport)>, PipelineError> {
    let renderer = Renderer::new(scene, crate::default_render_threads());
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let mut vision = Pipeline::vision_only(&cfg)?;
    let mut localiser = Localiser::with_config(scene.field.clone(), &(&cfg.vision).into(), &(&cfg.localisation).into());
    let base_solver = localiser.solver.clone();
    let grid = omicam_core::field::FieldGrid::rasterise(&scene.field, 1);
    // Faithful and fixed, each with its ray cache kept warm across frames.
    let mut parity = [false, true].map(|fix_zero_cells| {
        Parity2020::new(grid.clone(), ParityConfig { fix_zero_cells, ..ParityConfig::default() })
    });
    let line_class = cfg.class_with_role(omicam_core::config::ClassRole::Line);
    let mut scratch = Scratch::default();
    let mut results: Vec<Samples> = vec![Samples::default(); methods.len()];
    for n in 0..frames {
        let state = scene.state(n).clone();
        let (img, _) = renderer.render(&state, &mut scratch);
        let out = vision.step(&FrameInput::new(img, n + 1, 0)).vision;
        let [dx, dy, dh] = offset(offsets, n);
        let imu = (offsets.max_heading_deg <= 0.0).then_some(state.imu_heading_deg);
        let truth = state.pose;
        let estimate =
            Pose { x_cm: truth.x_cm + dx, y_cm: truth.y_cm + dy, heading_deg: imu.unwrap_or(truth.heading_deg + dh) };
        for ((_, method), r) in methods.iter().zip(results.iter_mut()) {
            let (pose, ms, points) = match *method {
                BasinMethod::Lm(basin) => {
                    localiser.solver = localise::SolverConfig { basin, ..base_solver.clone() };
                    // As the robot runs it: the IMU's heading fixes the pose's only when the
                    // config says so; otherwise it is the estimate's, and solved.
                    let fixed = imu.filter(|_| cfg.localisation.use_imu_heading);
                    let fix = localiser.locate(&out, Some(estimate), fixed);
                    let Some(s) = fix.solution else { continue };
                    (s.pose, fix.solve_us as f64 / 1e3, s.points)
                }
                BasinMethod::NelderMead(fix_zero_cells) => {
                    let Some(mask) = line_class.and_then(|i| out.masks.get(i)) else { continue };
                    let v = &cfg.vision;
                    let heading = imu.unwrap_or(estimate.heading_deg);
                    let observed =
                        localise::observed_rays(mask, v.mirror_centre_px, v.mirror_radius_px, &v.dewarp, heading);
                    let t = std::time::Instant::now();
                    let sol = parity[usize::from(fix_zero_cells)].solve(&observed, Some(estimate), heading);
                    let points = observed.iter().filter(|r| **r > 0.0).count();
                    (sol.pose, t.elapsed().as_secs_f64() * 1e3, points)
                }
            };
            r.0.push((pose.x_cm - truth.x_cm).hypot(pose.y_cm - truth.y_cm));
            r.1.push(heading_diff_deg(pose.heading_deg, truth.heading_deg).abs());
            r.2.push(ms);
            r.3.push(points);
        }
    }
    Ok(methods
        .iter()
        .zip(results)
        .map(|((name, _), (errors, headings, times, points))| {
            let with_20: Vec<f64> = errors.iter().zip(&points).filter(|(_, p)| **p >= 20).map(|(e, _)| *e).collect();
            let report = BasinReport {
                frames: errors.len(),
                median_cm: percentile(&errors, 0.5),
                p95_cm: percentile(&errors, 0.95),
                max_cm: errors.iter().copied().fold(f64::NAN, f64::max),
                within_1cm_share: errors.iter().filter(|e| **e <= 1.0).count() as f64 / errors.len().max(1) as f64,
                over_5cm: errors.iter().filter(|e| **e > 5.0).count(),
                over_10cm: errors.iter().filter(|e| **e > 10.0).count(),
                frames_20_points: with_20.len(),
                over_5cm_20_points: with_20.iter().filter(|e| **e > 5.0).count(),
                heading_median_deg: percentile(&headings, 0.5),
                solve_ms_median: percentile(&times, 0.5),
                solve_ms_p95: percentile(&times, 0.95),
            };
            (*name, report)
        })
        .collect())
}

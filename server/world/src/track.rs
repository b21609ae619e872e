//! Tracking a scene frame by frame: dead reckoning from the last fix with odometry, refined by
//! the solver, and a global search when the fit says the robot is lost. Used by
//! `omicam bench-localise` to score the localiser against a scene's ground truth.

use crate::{Renderer, Scene, Scratch};
use omicam_core::config::Config;
use omicam_core::coords::{Pose, heading_diff_deg};
use omicam_core::localise::{FilterKind, TrackStatus};
use omicam_core::pipeline::{FrameInput, Pipeline, PipelineError};

/// Accuracy and speed of the localiser over a scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrackReport {
    /// Median position error, cm, over frames after the first converged one.
    pub median_cm: f64,
    /// 95th percentile position error, cm.
    pub p95_cm: f64,
    /// Largest position error, cm.
    pub max_cm: f64,
    /// Median heading error, degrees.
    pub heading_median_deg: f64,
    /// Median time to observe and solve, ms.
    pub solve_ms_median: f64,
    /// 95th percentile of that time, ms.
    pub solve_ms_p95: f64,
    /// Share of frames whose fix was tracking.
    pub tracking_share: f64,
    /// Per kidnap, frames until the error was back under 5 cm (`null`: never within the scene).
    pub recovery_frames: Vec<Option<u64>>,
    /// Frames where the global search ran.
    pub searches: u64,
    /// Median time of a frame's solve when the global search ran (its failed LM included), ms.
    pub search_ms_median: f64,
    /// Longest such frame, ms.
    pub search_ms_max: f64,
}

/// The `q` quantile (0 to 1) of `v`, nearest rank; sorts `v`. NaN when empty.
pub(crate) fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q).round() as usize] }
}

/// Which localiser to track with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Levenberg-Marquardt on the distance map, global search when lost, fused by a filter
    /// (`FilterKind::None`: each fix as is).
    Lm {
        /// Fusion of fixes with odometry.
        filter: FilterKind,
    },
    /// The 2020 method: Nelder-Mead on ray lengths with the IMU heading, optionally with its
    /// zero-cell flaw fixed.
    NelderMead {
        /// Fix the zero-cell flaw.
        fix_zero_cells: bool,
    },
}

/// Renders `frames` frames of `scene` and localises each as a robot would.
pub fn track_scene(scene: &Scene, frames: u64, method: Method) -> Result<TrackReport, PipelineError> {
    let renderer = Renderer::new(scene, crate::default_render_threads());
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    cfg.localisation = omicam_core::config::LocalisationConfig {
        // The 2020 method localises here, outside the pipeline, on the pipeline's masks.
        enabled: matches!(method, Method::Lm { .. }),
        filter: match method {
            Method::Lm { filter } => filter,
            Method::NelderMead { .. } => FilterKind::None,
        },
        obstacles: false,
        ..cfg.localisation.clone()
    };
    let mut pipeline = Pipeline::with_field(std::sync::Arc::new(cfg.clone()), 1, scene.field.clone())?;
    let grid = omicam_core::field::FieldGrid::rasterise(&scene.field, 1);
    // One per run, so its per-cell ray cache stays warm from frame to frame as on the robot.
    let mut parity = omicam_core::localise::Parity2020::new(
        grid,
        omicam_core::localise::ParityConfig {
            fix_zero_cells: matches!(method, Method::NelderMead { fix_zero_cells: true }),
            ..Default::default()
        },
    );
    let line_class = cfg.class_with_role(omicam_core::config::ClassRole::Line);
    let mut scratch = Scratch::default();
    let mut last: Option<Pose> = None;
    let (mut errors, mut heading_errors, mut times) = (Vec::new(), Vec::new(), Vec::new());
    let (mut tracking, mut searches) = (0u64, 0u64);
    let mut search_times = Vec::new();
    let mut converged = false;
    let kidnaps: Vec<u64> = scene.spec.kidnap.iter().map(|k| k.frame).collect();
    let mut recovery: Vec<Option<u64>> = vec![None; kidnaps.len()];
    for n in 0..frames {
        let state = scene.state(n).clone();
        let (img, _) = renderer.render(&state, &mut scratch);
        let o = state.odometry;
        let input = FrameInput {
            odometry: Some(o),
            imu_heading_deg: Some(state.imu_heading_deg),
            ..FrameInput::new(img, n + 1, (state.time_s * 1e6) as u64)
        };
        let processed = pipeline.step(&input);
        let out = &processed.vision;
        let estimate = last.map(|p| o.apply(p));
        let pose = match method {
            Method::Lm { .. } => {
                let Some(step) = processed.localisation.as_ref() else { continue };
                if step.fix.method == omicam_core::localise::FixMethod::Search {
                    searches += 1;
                    search_times.push(step.fix.solve_us as f64 / 1e3);
                }
                times.push(step.fix.time_us as f64 / 1e3);
                step.pose.filter(|_| step.status != TrackStatus::Lost)
            }
            Method::NelderMead { .. } => {
                let start_time = std::time::Instant::now();
                let Some(mask) = line_class.and_then(|i| out.masks.get(i)) else { continue };
                let v = &cfg.vision;
                let observed = omicam_core::localise::observed_rays(
                    mask,
                    v.mirror_centre_px,
                    v.mirror_radius_px,
                    &v.dewarp,
                    state.imu_heading_deg,
                );
                // With no estimate, the 2020 code started at the centre and searched the grid.
                let start = estimate.map(|e| Pose { heading_deg: state.imu_heading_deg, ..e });
                let sol = parity.solve(&observed, start, state.imu_heading_deg);
                times.push(start_time.elapsed().as_secs_f64() * 1e3);
                Some(sol.pose)
            }
        };
        let Some(pose) = pose else {
            last = None;
            continue;
        };
        tracking += 1;
        last = Some(pose);
        let err = (pose.x_cm - state.pose.x_cm).hypot(pose.y_cm - state.pose.y_cm);
        converged |= err < 5.0;
        if converged {
            errors.push(err);
            heading_errors.push(heading_diff_deg(pose.heading_deg, state.pose.heading_deg).abs());
        }
        for (k, &frame) in kidnaps.iter().enumerate() {
            if n >= frame && recovery[k].is_none() && err < 5.0 {
                recovery[k] = Some(n - frame);
            }
        }
    }
    let mut e = errors.clone();
    Ok(TrackReport {
        median_cm: percentile(&mut e, 0.5),
        p95_cm: percentile(&mut e, 0.95),
        max_cm: errors.iter().copied().fold(f64::NAN, f64::max),
        heading_median_deg: percentile(&mut heading_errors, 0.5),
        solve_ms_median: percentile(&mut times.clone(), 0.5),
        solve_ms_p95: percentile(&mut times, 0.95),
        tracking_share: tracking as f64 / frames.max(1) as f64,
        recovery_frames: recovery,
        searches,
        search_ms_median: percentile(&mut search_times.clone(), 0.5),
        search_ms_max: search_times.iter().copied().fold(f64::NAN, f64::max),
    })
}

//! The automatic exposure on a scene whose lights change: the synthetic camera's exposure
//! scales the light it renders (saturating where a real sensor clips), the controller sets it
//! from the floor's mean luma, and the vision runs on what comes out. Used by
//! `omicam bench-exposure`, with the controller off and on.

use crate::{Renderer, Scene, Scratch};
use omicam_core::config::Config;
use omicam_core::exposure::{AutoExposure, ExposureConfig, floor_ring, mean_floor_y};
use omicam_core::pipeline::{FrameInput, Pipeline, PipelineError};

/// A moment the light stops changing, and how long the floor's luma took to come back.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LightChange {
    /// The frame the light settles at its new level.
    pub frame: u64,
    /// The level it settles at.
    pub level: f64,
    /// Frames until the floor's luma stays within 8 % of the target (`null`: never, in the
    /// scene).
    pub frames_to_converge: Option<u64>,
}

/// One run's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExposureRun {
    /// Per light change.
    pub changes: Vec<LightChange>,
    /// The slowest change (`null` when one never converged).
    pub frames_to_converge_max: Option<u64>,
    /// Median over frames of |floor luma - target|.
    pub mean_y_error: f64,
    /// Share of frames in which the ball and every goal in view were detected.
    pub detected_share: f64,
    /// The exposure asked on each frame (1: nominal).
    #[serde(skip)]
    pub exposures: Vec<f64>,
}

/// Both runs.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExposureBench {
    /// The scene.
    pub scene: String,
    /// Frames run.
    pub frames: u64,
    /// The floor's luma to hold: its value on the first frame at nominal exposure, in the light
    /// the colour thresholds were made for.
    pub target_y: f64,
    /// Changes with the controller on.
    pub changes: Vec<LightChange>,
    /// The slowest change with the controller on.
    pub frames_to_converge_max: Option<u64>,
    /// With the controller on.
    pub mean_y_error: f64,
    /// Detected share, controller off.
    pub detected_share_off: f64,
    /// Detected share, controller on.
    pub detected_share_on: f64,
    /// The run with the controller off, for comparison.
    pub off: ExposureRun,
}

/// Frames at which the scene's light stops changing (the end of each ramp or flicker), with
/// the level it settles at.
fn settles(scene: &Scene, frames: u64) -> Vec<(u64, f64)> {
    let mut out = Vec::new();
    let level = |n: u64| scene.state(n).light;
    for n in 2..frames {
        let changing_before = (level(n - 1) - level(n - 2)).abs() > 1e-9;
        let steady_after = (level(n) - level(n - 1)).abs() <= 1e-9;
        if changing_before && steady_after {
            out.push((n - 1, level(n - 1)));
        }
    }
    out
}

/// Runs `scene` for `frames` frames with the controller off, then on.
pub fn bench_exposure(scene: &Scene, frames: u64, cfg: ExposureConfig) -> Result<ExposureBench, PipelineError> {
    let renderer = Renderer::new(scene, crate::default_render_threads());
    let mut config = Config::default();
    scene.spec.camera.apply_to(&mut config.vision);
    let ring = floor_ring(&config.vision);
    let mut vision = Pipeline::vision_only(&config)?;
    let classes: Vec<(String, u32)> = config
        .vision
        .classes
        .iter()
        .enumerate()
        .filter(|(_, c)| c.blobs)
        .map(|(i, c)| (c.name.clone(), i as u32))
        .collect();
    let mut scratch = Scratch::default();
    let mut run = |controlled: bool, target_y: f64| -> (ExposureRun, f64) {
        let mut ae = AutoExposure::new(ExposureConfig { target_y, ..cfg }, 1.0);
        let (mut ys, mut detected, mut exposures) = (Vec::new(), 0u64, Vec::new());
        for n in 0..frames {
            let exposure = ae.exposure();
            let mut state = scene.state(n).clone();
            state.light *= exposure;
            let (img, truth) = renderer.render(&state, &mut scratch);
            let out = vision.step(&FrameInput::new(img, n + 1, 0)).vision;
            let y = mean_floor_y(&out.view, ring.0, ring.1, ring.2, 3);
            if controlled {
                ae.step(y);
            }
            ys.push(y);
            exposures.push(exposure);
            // Every object of a blob class that shows at least 200 pixels must be found within
            // 10 degrees of where it is.
            let all_found = truth.objects.iter().filter(|o| o.pixels >= 200).all(|o| {
                let Some((_, id)) = classes.iter().find(|(name, _)| *name == o.class) else { return true };
                out.detections.iter().any(|d| {
                    d.class_id == *id
                        && d.rank == 0
                        && omicam_core::coords::heading_diff_deg(d.bearing_deg, o.bearing_deg).abs() < 10.0
                })
            });
            detected += u64::from(all_found);
        }
        let target = if target_y > 0.0 { target_y } else { ys.first().copied().unwrap_or(f64::NAN) };
        let close = |y: f64| (y / target - 1.0).abs() <= 0.08;
        let changes: Vec<LightChange> = settles(scene, frames)
            .into_iter()
            .map(|(frame, level)| {
                // From the settle on, the first frame after which every frame is close, before
                // the light moves again (a light that comes back by itself is not a controller
                // converging).
                let f = frame as usize;
                let level_at = |k: u64| scene.state(k).light;
                let end = (frame + 1..frames).find(|&k| (level_at(k) - level).abs() > 1e-9).unwrap_or(frames) as usize;
                let converged = (f..end).find(|&k| ys[k..end.min(k + 30)].iter().all(|&y| close(y)));
                LightChange { frame, level, frames_to_converge: converged.map(|k| (k - f) as u64) }
            })
            .collect();
        let worst = changes.iter().map(|c| c.frames_to_converge).try_fold(0u64, |m, c| c.map(|c| m.max(c)));
        let mut errors: Vec<f64> = ys.iter().map(|y| (y - target).abs()).filter(|e| e.is_finite()).collect();
        let median = crate::track::percentile(&mut errors, 0.5);
        let r = ExposureRun {
            changes,
            frames_to_converge_max: worst,
            mean_y_error: median,
            detected_share: detected as f64 / frames.max(1) as f64,
            exposures,
        };
        (r, target)
    };
    let (off, target_y) = run(false, 0.0);
    let (on, _) = run(true, target_y);
    Ok(ExposureBench {
        scene: scene.spec.name.clone(),
        frames,
        target_y,
        changes: on.changes.clone(),
        frames_to_converge_max: on.frames_to_converge_max,
        mean_y_error: on.mean_y_error,
        detected_share_off: off.detected_share,
        detected_share_on: on.detected_share,
        off,
    })
}

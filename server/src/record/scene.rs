//! Recording a synthetic scene as fast as the machine allows: the recordings a newcomer reviews
//! without a robot (`omicontrol --replay-demo`, `omicam record-scene`) and the ones tests open.
//! Capture times advance by the scene's frame period, so the file plays at the scene's pace.

use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use omicam_protocol::pb;

use super::{RecordError, RecordOptions, Recorder};
use crate::config::Config;
use crate::core::{FrameInput, Pipeline, PublishedFrame, now_us};
use crate::source::{FrameSource, SyntheticCamera};

/// Records frames `frames` of `scene` (a built-in name or a scene TOML) through the pipeline with
/// `config` into a new file at `path`; `progress(done, total)` is called per frame.
pub fn record_scene(
    scene: &str,
    frames: Range<u64>,
    config: Config,
    path: &Path,
    options: RecordOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<pb::RecordingState, RecordError> {
    let format = |reason: String| RecordError::Format { path: path.to_path_buf(), reason };
    let mut camera = SyntheticCamera::open(scene, None).map_err(|e| format(format!("scene {scene}: {e}")))?;
    let period_us = (1e6 / camera.fps()).round() as u64;
    let config = Arc::new(config);
    let mut pipeline = Pipeline::new(config.clone(), 1).map_err(|e| format(e.to_string()))?;
    let mut recorder = Recorder::start(path, options)?;
    let total = frames.end.saturating_sub(frames.start);
    let t0 = now_us();
    for (k, n) in frames.enumerate() {
        let (image, truth) = camera.render(n);
        let k = k as u64;
        let input = FrameInput {
            // The first frame has no motion before it; every later one the scene's odometry.
            odometry: (k > 0).then_some(truth.odometry),
            imu_heading_deg: Some(truth.imu_heading_deg),
            ..FrameInput::new(image, k + 1, t0 + k * period_us)
        };
        let frame = pipeline.step(&input);
        let published = PublishedFrame { fps: camera.fps() as f32, ..PublishedFrame::offline(frame) };
        recorder.wait_for_room();
        recorder.record(&input, &published, &config);
        progress(k + 1, total);
    }
    let state = recorder.stop();
    if state.error.is_empty() { Ok(state) } else { Err(format(state.error)) }
}

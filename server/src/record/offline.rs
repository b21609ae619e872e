//! Re-running a recording through the pipeline as fast as the machine allows, with its own
//! configs or a new one, and counting what came out differently.
//!
//! With the recorded configs, a recording of a JPEG or MJPEG source (or of the synthetic camera,
//! whose pictures are kept losslessly) reproduces every detection and pose bit for bit, because
//! each step is a pure function of its input and config and both are in the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use omicam_protocol::pb;

use super::{EventDetector, McapSink, RecordError, Recording, config_record};
use crate::config::Config;
use crate::coords::OdometryDelta;
use crate::core::{FrameInput, Pipeline, PublishedFrame};
use crate::frame::RgbImage;

/// A recorded config as a [`Config`]; a field file it named is written where the config can
/// find it (the temp directory, by content), since the robot's path is not on this machine.
pub fn config_from_record(rec: &pb::ConfigRecord) -> Result<Config, String> {
    let origin = format!("the recorded config (generation {})", rec.generation);
    let mut cfg = Config::from_toml_str(&rec.toml, &origin).map_err(|e| e.to_string())?;
    if !rec.field_toml.is_empty() {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        rec.field_toml.hash(&mut h);
        let path = std::env::temp_dir().join(format!("omicam-field-{:016x}.toml", h.finish()));
        crate::atomic_file::write(&path, rec.field_toml.as_bytes())
            .map_err(|e| format!("cannot write the recorded field to {}: {e}", path.display()))?;
        cfg.localisation.field = path.display().to_string();
    }
    Ok(cfg)
}

/// How the re-run compares with the recording.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Comparison {
    /// Frames re-run.
    pub frames: u64,
    /// Frames re-run per second.
    pub fps: f64,
    /// Frames whose detections or pose differ from the recording's.
    pub frames_differing: u64,
    /// Per class name, frames whose detections of that class differ.
    pub differing_by_class: BTreeMap<String, u64>,
    /// Frames whose pose (or localiser status) differs.
    pub pose_differing: u64,
    /// How far the poses moved, where both runs had one, cm.
    pub pose_difference_cm: Spread,
    /// Recorded frames without a picture, which could not be re-run (their motion was folded
    /// into the next frame that could).
    pub skipped_without_image: u64,
    /// The file written, if any.
    pub out: Option<PathBuf>,
}

/// The median and largest of some differences.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// Largest.
    pub max: f64,
}

/// Re-runs `recording` with `config` (or, when `None`, the recorded configs at the frames where
/// they took effect), writing a new recording to `out` when given; `progress(done, total)` is
/// called as frames go.
pub fn rerun(
    recording: &Recording,
    config: Option<Config>,
    out: Option<&Path>,
    mut progress: impl FnMut(u64, u64),
) -> Result<Comparison, RecordError> {
    let path = recording.path().to_path_buf();
    let format = |reason: String| RecordError::Format { path: path.clone(), reason };
    let fixed = config.is_some();
    let first = match config {
        Some(c) => c,
        None => {
            let rec = recording.configs.first().ok_or_else(|| format("it holds no /omicam/config message".into()))?;
            config_from_record(rec).map_err(format)?
        }
    };
    let mut generation = 1;
    let mut pipeline = Pipeline::new(Arc::new(first), generation).map_err(|e| format(e.to_string()))?;
    let mut sink = out.map(McapSink::create).transpose()?;
    let mut events = EventDetector::default();
    let mut written_generation = 0;
    let total = recording.frames.len() as u64;
    let mut cmp = Comparison { out: out.map(Path::to_path_buf), ..Default::default() };
    let mut pose_diffs = Vec::new();
    let mut last_image: Option<Arc<RgbImage>> = None;
    let mut pending_motion: Option<OdometryDelta> = None;
    let mut next_config = 1usize;
    let started = Instant::now();
    for (done, rf) in recording.frames.iter().enumerate() {
        progress(done as u64, total);
        let bare = pb::FrameInputRecord {
            frame_number: rf.frame_number,
            capture_timestamp_us: rf.capture_us,
            ..Default::default()
        };
        let rec = rf.input.as_ref().unwrap_or(&bare);
        // A config recorded as taking effect at this frame is put in force before it.
        while !fixed && next_config < recording.configs.len() {
            let c = &recording.configs[next_config];
            if c.effective_frame > rf.frame_number {
                break;
            }
            let cfg = config_from_record(c).map_err(format)?;
            generation += 1;
            pipeline.set_config(Arc::new(cfg), generation).map_err(|e| format(e.to_string()))?;
            next_config += 1;
        }
        let m = rec.odometry.as_ref().map(super::motion_of);
        let merged = match (pending_motion.take(), m) {
            (Some(a), Some(b)) => Some(a.then(&b)),
            (a, b) => a.or(b),
        };
        let encoded = match rf.image {
            Some(at) => Some(recording.image(at)?),
            None => None,
        };
        // A repeat shares the picture before it: no copy.
        let image = match &encoded {
            Some(e) => Arc::new(
                crate::source::decode_recorded(e).map_err(|e| format(format!("frame {}: {e}", rf.frame_number)))?,
            ),
            None if rec.repeat => match &last_image {
                Some(i) => i.clone(),
                None => continue,
            },
            None => {
                pending_motion = merged;
                cmp.skipped_without_image += 1;
                continue;
            }
        };
        let input = FrameInput {
            encoded: encoded.clone(),
            odometry: merged,
            imu_heading_deg: rec.imu_heading_deg,
            placed: rec.placed.as_ref().map(super::pose_of),
            repeat: rec.repeat,
            relocalise: rec.relocalise,
            ..FrameInput::shared(image, rf.frame_number, rf.capture_us)
        };
        let t0 = Instant::now();
        let mut frame = pipeline.step(&input);
        frame.total_us = t0.elapsed().as_micros() as u32;
        let published = PublishedFrame::offline(frame);
        let msg = crate::frame_message::frame_message(&published);
        cmp.frames += 1;
        // A compact frame's figures are rounded: only whole recorded frames are compared.
        if let Some(old) = rf.frame.as_ref().filter(|_| !rf.compact) {
            let classes = pipeline.config().vision.classes.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
            let (by_class, pose) = differences(old, &msg, &classes);
            if !by_class.is_empty() || pose.is_some() {
                cmp.frames_differing += 1;
            }
            for c in by_class {
                *cmp.differing_by_class.entry(c).or_default() += 1;
            }
            if let Some(d) = pose {
                cmp.pose_differing += 1;
                if let Some(cm) = d {
                    pose_diffs.push(cm);
                }
            }
        }
        if let Some(s) = sink.as_mut() {
            if pipeline.generation() != written_generation {
                written_generation = pipeline.generation();
                s.config(&config_record(pipeline.config(), written_generation, rf.frame_number), rf.capture_us)?;
            }
            if let Some(e) = &encoded {
                s.image(rf.frame_number, rf.capture_us, e)?;
            }
            let mut rec = *rec;
            rec.has_image = encoded.is_some();
            rec.odometry = merged.as_ref().map(super::motion_record);
            if super::carries_more(&rec) {
                s.input(&rec)?;
            }
            s.frame(&msg)?;
            for e in events.frame(&msg) {
                s.event(&e)?;
            }
            s.track(msg, &rec)?;
        }
        last_image = Some(input.image);
    }
    progress(total, total);
    if let Some(s) = sink {
        s.finish()?;
    }
    let secs = started.elapsed().as_secs_f64();
    cmp.fps = if secs > 0.0 { cmp.frames as f64 / secs } else { 0.0 };
    pose_diffs.sort_by(f64::total_cmp);
    cmp.pose_difference_cm = Spread {
        median: pose_diffs.get(pose_diffs.len() / 2).copied().unwrap_or(0.0),
        max: pose_diffs.last().copied().unwrap_or(0.0),
    };
    Ok(cmp)
}

/// Which classes' detections differ between two runs of a frame, and whether the pose does
/// (`Some(Some(cm))` how far, `Some(None)` when only one run had a pose or the status differs).
pub fn differences(a: &pb::Frame, b: &pb::Frame, classes: &[String]) -> (Vec<String>, Option<Option<f64>>) {
    let ids: std::collections::BTreeSet<u32> = a.detections.iter().chain(&b.detections).map(|d| d.class_id).collect();
    let of = |f: &pb::Frame, id: u32| f.detections.iter().filter(|d| d.class_id == id).cloned().collect::<Vec<_>>();
    let by_class = ids
        .into_iter()
        .filter(|&id| of(a, id) != of(b, id))
        .map(|id| classes.get(id as usize).cloned().unwrap_or_else(|| format!("class {id}")))
        .collect();
    let (la, lb) = (a.localisation.as_ref(), b.localisation.as_ref());
    let pose = |l: Option<&pb::Localisation>| l.and_then(|l| l.pose);
    let status = |l: Option<&pb::Localisation>| l.map(|l| l.status);
    let pose_diff = match (pose(la), pose(lb)) {
        (Some(p), Some(q)) if p == q && status(la) == status(lb) => None,
        (Some(p), Some(q)) => Some(Some(f64::from(((p.x_cm - q.x_cm).powi(2) + (p.y_cm - q.y_cm).powi(2)).sqrt()))),
        (None, None) if status(la) == status(lb) => None,
        _ => Some(None),
    };
    (by_class, pose_diff)
}

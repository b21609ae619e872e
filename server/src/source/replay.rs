//! A recording played back as a camera: the recorded pictures and inputs fed through the live
//! pipeline at the recorded pace times a speed, with seek and step.
//!
//! Frames whose picture was not kept (a recording at 10 Hz) cannot be shown; their odometry is
//! folded into the next frame that can, so the localiser's prediction covers the same motion.
//! Paused re-processing steps (`repeat`) are skipped: they showed the same picture again.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use omicam_protocol::pb::{self, replay_control::Op};

use super::{FrameSource, SourceError};
use crate::coords::Pose;
use crate::core::FrameInput;
use crate::frame::{EncodedImage, ImageFormat, RgbImage};
use crate::record::{RecordedFrame, Recording, motion_of, pose_of};

/// Playback speeds a client may ask for.
pub const SPEEDS: std::ops::RangeInclusive<f64> = 0.25..=8.0;

/// A recording as a frame source.
pub struct ReplaySource {
    recording: Arc<Recording>,
    /// Indices into the recording's frames that have a picture, in order.
    playable: Vec<usize>,
    /// Index into `playable` of the next frame to deliver.
    next: usize,
    /// Index into `playable` of the frame last delivered.
    current: Option<usize>,
    /// Place the localiser where the recording had it, after a seek.
    place_after_seek: bool,
    speed: f64,
    looping: bool,
    last_image: Option<EncodedImage>,
    ended_logged: bool,
}

/// Decodes a recorded picture.
pub fn decode(image: &EncodedImage) -> Result<RgbImage, String> {
    match image.format {
        ImageFormat::Jpeg => crate::jpeg::default_codec().decode(&image.bytes).map_err(|e| e.to_string()),
        ImageFormat::Png => {
            let img = image::load_from_memory(&image.bytes).map_err(|e| e.to_string())?.into_rgb8();
            let (w, h) = img.dimensions();
            RgbImage::from_raw(w, h, img.into_raw()).ok_or_else(|| "bad PNG buffer".to_string())
        }
    }
}

impl ReplaySource {
    /// Opens and indexes a recording; one without a single picture cannot be played.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let recording = Recording::open(path).map_err(|e| SourceError::Scene(e.to_string()))?;
        if let Some(t) = &recording.tail {
            tracing::warn!(
                "{}: {} ({} bytes dropped); playing what is there",
                path.display(),
                t.reason,
                t.bytes_dropped
            );
        }
        Self::from_recording(Arc::new(recording))
    }

    /// Plays an opened recording.
    pub fn from_recording(recording: Arc<Recording>) -> Result<Self, SourceError> {
        let playable: Vec<usize> = recording
            .frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.image.is_some() && !f.input.as_ref().is_some_and(|i| i.repeat))
            .map(|(i, _)| i)
            .collect();
        if playable.is_empty() {
            let path = recording.path().to_path_buf();
            return Err(if recording.frames.is_empty() {
                SourceError::Empty(path)
            } else {
                SourceError::NoPictures(path)
            });
        }
        Ok(Self {
            recording,
            playable,
            next: 0,
            current: None,
            place_after_seek: true,
            speed: 1.0,
            looping: false,
            last_image: None,
            ended_logged: false,
        })
    }

    /// The recording played.
    pub fn recording(&self) -> &Arc<Recording> {
        &self.recording
    }

    fn frame(&self, playable: usize) -> &RecordedFrame {
        &self.recording.frames[self.playable[playable]]
    }

    /// The input of the frame at `playable`, with the motion of the unplayable frames since the
    /// one before it folded in.
    fn input(&self, playable: usize, frame_number: u64, image: RgbImage) -> FrameInput {
        let f = self.frame(playable);
        let from = if playable == 0 { 0 } else { self.playable[playable - 1] + 1 };
        let mut input = FrameInput::new(image, frame_number, f.capture_us);
        for skipped in &self.recording.frames[from..=self.playable[playable]] {
            let Some(rec) = &skipped.input else { continue };
            if let Some(m) = &rec.odometry {
                let m = motion_of(m);
                input.odometry = Some(input.odometry.map_or(m, |o| o.then(&m)));
            }
            if rec.imu_heading_deg.is_some() {
                input.imu_heading_deg = rec.imu_heading_deg;
            }
            if let Some(p) = &rec.placed {
                input.placed = Some(pose_of(p));
            }
        }
        input
    }

    /// Moves so the next frame delivered is `playable`; the localiser is placed where the
    /// recording had it just before, so it carries on as the robot did.
    fn jump(&mut self, playable: usize) {
        self.next = playable.min(self.playable.len() - 1);
        self.ended_logged = false;
    }

    fn recorded_pose_before(&self, playable: usize) -> Option<Pose> {
        let i = self.playable[playable];
        let before = self.recording.frames[..i].iter().rev().find_map(|f| f.frame.as_ref())?;
        let p = before.localisation.as_ref()?.pose?;
        Some(Pose { x_cm: f64::from(p.x_cm), y_cm: f64::from(p.y_cm), heading_deg: f64::from(p.heading_deg) })
    }
}

impl FrameSource for ReplaySource {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        Ok(std::sync::Arc::unwrap_or_clone(self.next_input(0)?.image))
    }

    fn next_input(&mut self, frame_number: u64) -> Result<FrameInput, SourceError> {
        if self.next >= self.playable.len() {
            if !self.looping {
                if !self.ended_logged {
                    tracing::info!("replay reached its end: seek, step back or set looping to go on");
                    self.ended_logged = true;
                }
                return Err(SourceError::Ended);
            }
            self.next = 0;
        }
        let at = self.next;
        let seeked = self.current.is_some_and(|c| c + 1 != at) || (self.current.is_none() && at != 0);
        let path = self.recording.path().to_path_buf();
        let bad = |reason: String| SourceError::Decode { path: path.clone(), reason };
        let Some(image_ref) = self.frame(at).image else { return Err(bad("no picture".into())) };
        let encoded = self.recording.image(image_ref).map_err(|e| bad(e.to_string()))?;
        let image = decode(&encoded).map_err(|e| bad(format!("frame {}: {e}", self.frame(at).frame_number)))?;
        let mut input = self.input(at, frame_number, image);
        if seeked {
            // Motion from where the robot was to where it jumped is not motion.
            input.odometry = None;
            if self.place_after_seek {
                input.placed = self.recorded_pose_before(at).or(input.placed);
            }
        }
        input.encoded = Some(encoded.clone());
        self.last_image = Some(encoded);
        self.current = Some(at);
        self.next = at + 1;
        Ok(input)
    }

    fn fps(&self) -> f64 {
        let frames = self.playable.len().max(2) as f64 - 1.0;
        let secs = self.recording.duration_us() as f64 / 1e6;
        if secs > 0.0 { frames / secs * self.speed } else { 30.0 }
    }

    fn period(&self) -> Option<Duration> {
        let cur = self.current?;
        let next = if cur + 1 < self.playable.len() { cur + 1 } else { return Some(Duration::from_millis(50)) };
        let gap = self.frame(next).capture_us.saturating_sub(self.frame(cur).capture_us);
        Some(Duration::from_secs_f64(gap as f64 / 1e6 / self.speed))
    }

    fn encoded(&self) -> Option<EncodedImage> {
        self.last_image.clone()
    }

    fn describe(&self) -> String {
        let r = &self.recording;
        format!(
            "replay of {} ({} frames with pictures, {:.1} s) at {}x{}",
            r.path().display(),
            self.playable.len(),
            r.duration_us() as f64 / 1e6,
            self.speed,
            if self.looping { ", looping" } else { "" }
        )
    }

    fn replay_state(&self) -> Option<pb::ReplayState> {
        let first = self.frame(0);
        let last = self.frame(self.playable.len() - 1);
        let cur = self.current.map(|c| self.frame(c));
        Some(pb::ReplayState {
            recorded_frame: cur.map_or(0, |f| f.frame_number),
            recorded_time_us: cur.map_or(0, |f| f.capture_us),
            first_frame: first.frame_number,
            last_frame: last.frame_number,
            start_time_us: first.capture_us,
            end_time_us: last.capture_us,
            speed: self.speed as f32,
            looping: self.looping,
            frames: self.playable.len() as u64,
        })
    }

    fn control(&mut self, op: &Op) -> Result<(), String> {
        let r = self.recording.clone();
        let to_playable = |i: usize| self.playable.partition_point(|&p| p < i);
        match *op {
            Op::SeekFrame(n) => {
                let (first, last) = (self.frame(0).frame_number, self.frame(self.playable.len() - 1).frame_number);
                if n < first || n > last {
                    return Err(format!("frame {n} is not in the recording (it holds frames {first} to {last})"));
                }
                self.jump(to_playable(r.position_of_frame(n)));
            }
            Op::SeekTimeUs(t) => {
                let (start, end) = (self.frame(0).capture_us, self.frame(self.playable.len() - 1).capture_us);
                if t < start || t > end {
                    return Err(format!("time {t} µs is outside the recording ({start} to {end} µs)"));
                }
                self.jump(to_playable(r.position_of_time(t)));
            }
            Op::Step(k) => {
                let from = self.current.unwrap_or(0) as i64;
                let to = (from + i64::from(k)).clamp(0, self.playable.len() as i64 - 1);
                self.jump(to as usize);
            }
            Op::Speed(s) => {
                if !s.is_finite() || !SPEEDS.contains(&f64::from(s)) {
                    return Err(format!("speed {s}: expected 0.25 to 8"));
                }
                self.speed = f64::from(s);
            }
            Op::Looping(l) => self.looping = l,
        }
        Ok(())
    }
}

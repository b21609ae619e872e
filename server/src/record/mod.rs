//! Recording what the robot saw and believed to MCAP, and reading it back.
//!
//! A recording keeps the inputs and outputs of every pipeline step: the camera's own bytes on
//! `/camera/image`, the rest of the step's input on `/omicam/input`, its result on
//! `/omicam/frame`, every config put in force on `/omicam/config` and the moments worth jumping
//! to on `/omicam/event`. The frame loop hands each frame to a [`Recorder`], which never blocks
//! it: a writer thread owns the file, so a slow disk costs images (counted), never frames.

mod cut;
mod events;
mod offline;
mod parse;
mod reader;
mod rerun_cli;
#[cfg(feature = "rerun")]
mod rerun_sdk;
mod restep;
mod scene;
mod sink;
mod track;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use omicam_protocol::pb;

pub use cut::{CutSummary, cut, with_part};
pub use events::{EventDetector, JUMP_CM, kind};
pub use offline::{Comparison, Spread, config_from_record, differences, rerun};
pub use reader::{ImageRef, RecordedFrame, Recording, TailCut, TopicStats};
pub use rerun_cli::{INSTALL_HINT as RERUN_INSTALL_HINT, export_rrd, find_rerun, verify_rrd};
#[cfg(feature = "rerun")]
pub use rerun_sdk::{RerunLog, RerunTarget, export_drawn};
pub use restep::Restep;
pub use scene::record_scene;
pub use sink::{Effort, McapSink};
pub use track::{TrackRow, TrackWriter, read_batch};

use crate::config::Config;
use crate::core::{FrameInput, PublishedFrame};
use crate::frame::{EncodedImage, ImageFormat, RgbImage};

/// Topic names (tools and tests rely on them).
pub mod topic {
    /// The camera's picture, `foxglove.CompressedImage`.
    pub const IMAGE: &str = "/camera/image";
    /// The step's result, `omicam.v1.Frame` (no JPEG or masks).
    pub const FRAME: &str = "/omicam/frame";
    /// The rest of the step's input, `omicam.v1.FrameInputRecord`.
    pub const INPUT: &str = "/omicam/input";
    /// Each config put in force, `omicam.v1.ConfigRecord`.
    pub const CONFIG: &str = "/omicam/config";
    /// Moments to jump to, `omicam.v1.EventRecord`.
    pub const EVENT: &str = "/omicam/event";
    /// Every frame's pose and detections, compactly, `omicam.v1.TrackBatch`.
    pub const TRACK: &str = "/omicam/track";
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created, written or read.
    #[error("recording {path}: {error}")]
    Io {
        /// The recording.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The MCAP writer or reader failed.
    #[error("recording {path}: {}", mcap_reason(error))]
    Mcap {
        /// The recording.
        path: PathBuf,
        /// What the MCAP library said.
        error: mcap::McapError,
    },
    /// The file is not a recording this build can read.
    #[error("recording {path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was expected.
        reason: String,
    },
}

/// What the MCAP library's error says, with the OS's reason where it wraps one: its own text
/// for an I/O error ("I/O error from writing...") leaves out which (a full disk, say).
fn mcap_reason(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::Io(e) => e.to_string(),
        other => other.to_string(),
    }
}

/// Reads a typed game clock: `mm:ss.s`, `h:mm:ss`, `m:ss` or plain seconds.
pub fn parse_clock(text: &str) -> Option<f64> {
    let mut secs = 0.0;
    for part in text.trim().split(':') {
        let v: f64 = part.trim().parse().ok()?;
        if !v.is_finite() || v < 0.0 {
            return None;
        }
        secs = secs * 60.0 + v;
    }
    Some(secs)
}

/// How often something is kept: every frame, at most N per second, or never.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// Every frame.
    Every,
    /// At most this many frames per second.
    Hz(f64),
    /// Never.
    Off,
}

impl std::str::FromStr for Rate {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "every" | "all" => Ok(Rate::Every),
            "off" | "none" => Ok(Rate::Off),
            _ => match s.trim_end_matches("hz").trim_end_matches("Hz").parse::<f64>() {
                Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(Rate::Hz(hz)),
                _ => Err(format!("expected `every`, `off` or a rate in Hz such as `10`, got `{s}`")),
            },
        }
    }
}

impl Rate {
    /// The protocol's encoding: 0 every frame, > 0 Hz, < 0 never.
    pub fn from_protocol(v: f32) -> Result<Self, String> {
        if !v.is_finite() {
            return Err(format!("expected a finite number, got {v}"));
        }
        Ok(if v == 0.0 {
            Rate::Every
        } else if v > 0.0 {
            Rate::Hz(f64::from(v))
        } else {
            Rate::Off
        })
    }
}

/// Decides frame by frame whether a [`Rate`] keeps this one.
#[derive(Debug)]
struct Gate {
    rate: Rate,
    last_us: Option<u64>,
}

impl Gate {
    fn new(rate: Rate) -> Self {
        Self { rate, last_us: None }
    }

    fn due(&mut self, time_us: u64) -> bool {
        let due = match self.rate {
            Rate::Every => true,
            Rate::Off => false,
            // Half a period early is allowed so jitter does not halve the rate.
            Rate::Hz(hz) => self.last_us.is_none_or(|t| time_us.saturating_sub(t) as f64 >= 0.95e6 / hz),
        };
        if due {
            self.last_us = Some(time_us);
        }
        due
    }
}

/// What to keep besides poses and detections, which are always kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordOptions {
    /// Camera pictures.
    pub images: Rate,
    /// The localiser's evidence (line points and rays) in `/omicam/frame`.
    pub evidence: Rate,
    /// Whole `/omicam/frame` messages (`/omicam/track` has every frame's pose and detections
    /// either way, in a twentieth of the bytes).
    pub frames: Rate,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { images: Rate::Every, evidence: Rate::Every, frames: Rate::Every }
    }
}

/// A picture to keep: the camera's own bytes, or (from the synthetic camera) raw pixels that
/// the writer thread compresses losslessly.
enum Picture {
    Encoded(EncodedImage),
    /// Shared with the frame, not copied on the frame's thread.
    Raw(std::sync::Arc<RgbImage>),
}

/// Work for the writer thread.
enum Item {
    Frame { input: pb::FrameInputRecord, frame: Box<pb::Frame>, picture: Option<Picture>, whole: bool },
    Config { record: pb::ConfigRecord, config: Arc<Config>, time_us: u64 },
    Event(pb::EventRecord),
}

/// What the writer thread and the recorder's owner share.
#[derive(Debug, Default)]
struct Shared {
    active: AtomicBool,
    bytes: AtomicU64,
    frames: AtomicU64,
    dropped_images: AtomicU64,
    queued_bytes: AtomicUsize,
    error: Mutex<Option<String>>,
}

/// Images queued beyond this many bytes are dropped: the disk is slower than the camera.
const QUEUE_LIMIT_BYTES: usize = 64 << 20;

/// A recording in progress: fed frame by frame from the frame loop, written by its own thread.
pub struct Recorder {
    path: PathBuf,
    tx: Option<mpsc::Sender<Item>>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    images: Gate,
    evidence: Gate,
    frames: Gate,
    events: EventDetector,
    generation: u64,
    first_us: Option<u64>,
    last_us: u64,
    last_frame: u64,
}

impl Recorder {
    /// Creates the file at `path` (never overwriting one) and starts its writer thread.
    pub fn start(path: &Path, options: RecordOptions) -> Result<Self, RecordError> {
        let effort = if options.images == Rate::Off { sink::Effort::Small } else { sink::Effort::Fast };
        let sink = McapSink::create_with(path, effort)?;
        let shared = Arc::new(Shared { active: AtomicBool::new(true), ..Default::default() });
        let (tx, rx) = mpsc::channel();
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("omicam-record".into())
            .spawn(move || write_loop(sink, &rx, &thread_shared))
            .map_err(|error| RecordError::Io { path: path.to_path_buf(), error })?;
        tracing::info!("recording to {}", path.display());
        Ok(Self {
            path: path.to_path_buf(),
            tx: Some(tx),
            shared,
            thread: Some(thread),
            images: Gate::new(options.images),
            evidence: Gate::new(options.evidence),
            frames: Gate::new(options.frames),
            events: EventDetector::default(),
            generation: 0,
            first_us: None,
            last_us: 0,
            last_frame: 0,
        })
    }

    fn send(&self, item: Item) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(item);
        }
    }

    /// Records one pipeline step: its input, its result, the config it ran with when that is new,
    /// and the events it starts. Never blocks.
    pub fn record(&mut self, input: &FrameInput, frame: &PublishedFrame, config: &Arc<Config>) {
        if !self.is_active() {
            return;
        }
        let time_us = frame.capture_us;
        let first = self.first_us.is_none();
        self.first_us.get_or_insert(time_us);
        self.last_us = time_us;
        self.last_frame = frame.frame_number;
        if first {
            self.event(kind::RECORDING_STARTED, frame.frame_number, time_us, self.path.display().to_string());
        }
        if frame.config_generation != self.generation {
            if self.generation != 0 {
                let message = format!("generation {}", frame.config_generation);
                self.event(kind::CONFIG_CHANGED, frame.frame_number, time_us, message);
            }
            self.generation = frame.config_generation;
            let record = pb::ConfigRecord {
                generation: frame.config_generation,
                effective_frame: frame.frame_number,
                ..Default::default()
            };
            self.send(Item::Config { record, config: config.clone(), time_us });
        }
        let mut msg = crate::frame_message::frame_message(frame);
        if !self.evidence.due(time_us)
            && let Some(l) = msg.localisation.as_mut()
        {
            l.line_points_cm.clear();
            l.rays.clear();
            l.path.clear();
        }
        for e in self.events.frame(&msg) {
            self.send(Item::Event(e));
        }
        let picture = if input.repeat || !self.images.due(time_us) {
            None
        } else {
            let size = input.encoded.as_ref().map_or(input.image.data.len(), |e| e.bytes.len());
            if self.shared.queued_bytes.load(Ordering::Acquire) + size > QUEUE_LIMIT_BYTES {
                self.shared.dropped_images.fetch_add(1, Ordering::Relaxed);
                None
            } else {
                self.shared.queued_bytes.fetch_add(size, Ordering::AcqRel);
                Some(match &input.encoded {
                    Some(e) => Picture::Encoded(e.clone()),
                    None => Picture::Raw(input.image.clone()),
                })
            }
        };
        let input = input_record(input, picture.is_some());
        let whole = self.frames.due(time_us);
        self.send(Item::Frame { input, frame: Box::new(msg), picture, whole });
    }

    /// Records an event at a frame.
    pub fn event(&mut self, kind: &str, frame_number: u64, time_us: u64, message: String) {
        self.send(Item::Event(pb::EventRecord { kind: kind.into(), frame_number, time_us, message }));
    }

    /// Waits until the writer has caught up to half the image queue (an offline recorder, which
    /// can produce frames faster than the disk takes them, keeps every picture this way).
    pub fn wait_for_room(&self) {
        while self.is_active() && self.shared.queued_bytes.load(Ordering::Acquire) > QUEUE_LIMIT_BYTES / 2 {
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
    }

    /// Whether it is still writing (false once stopped or failed).
    pub fn is_active(&self) -> bool {
        self.shared.active.load(Ordering::Acquire)
    }

    /// Its state for the frame stats.
    pub fn state(&self) -> pb::RecordingState {
        let error = self.shared.error.lock().unwrap_or_else(|p| p.into_inner()).clone();
        pb::RecordingState {
            path: self.path.display().to_string(),
            bytes: self.shared.bytes.load(Ordering::Relaxed),
            duration_us: self.first_us.map_or(0, |f| self.last_us.saturating_sub(f)),
            frames: self.shared.frames.load(Ordering::Relaxed),
            dropped_images: self.shared.dropped_images.load(Ordering::Relaxed),
            error: error.unwrap_or_default(),
            active: self.is_active(),
        }
    }

    /// Ends the recording: the writer thread writes what is queued, the summary and the footer.
    pub fn stop(mut self) -> pb::RecordingState {
        self.finish();
        self.state()
    }

    fn finish(&mut self) {
        if self.tx.is_some() && self.is_active() {
            let (frame, time) = (self.last_frame, self.last_us);
            self.event(kind::RECORDING_STOPPED, frame, time, String::new());
        }
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The input record of a step.
fn input_record(input: &FrameInput, has_image: bool) -> pb::FrameInputRecord {
    pb::FrameInputRecord {
        frame_number: input.frame_number,
        capture_timestamp_us: input.capture_us,
        odometry: input.odometry.map(|o| motion_record(&o)),
        imu_heading_deg: input.imu_heading_deg,
        placed: input.placed.map(|p| pb::PoseRecord { x_cm: p.x_cm, y_cm: p.y_cm, heading_deg: p.heading_deg }),
        repeat: input.repeat,
        has_image,
        relocalise: input.relocalise,
    }
}

/// Odometry as a recording keeps it.
pub fn motion_record(o: &crate::coords::OdometryDelta) -> pb::MotionRecord {
    pb::MotionRecord { forward_cm: o.forward_cm, left_cm: o.left_cm, turn_deg: o.heading_deg }
}

/// Recorded odometry as the pipeline takes it.
pub fn motion_of(m: &pb::MotionRecord) -> crate::coords::OdometryDelta {
    crate::coords::OdometryDelta { forward_cm: m.forward_cm, left_cm: m.left_cm, heading_deg: m.turn_deg }
}

/// A recorded placement as the pipeline takes it.
pub fn pose_of(p: &pb::PoseRecord) -> crate::coords::Pose {
    crate::coords::Pose { x_cm: p.x_cm, y_cm: p.y_cm, heading_deg: p.heading_deg }
}

/// Whether an input record says more than its frame number and time.
pub fn carries_more(input: &pb::FrameInputRecord) -> bool {
    input.odometry.is_some() || input.imu_heading_deg.is_some() || input.placed.is_some() || input.repeat
}

/// The config as a recording keeps it: every key as TOML, with the field file's text when it
/// names one (a replay elsewhere has no such file).
pub fn config_record(config: &Config, generation: u64, effective_frame: u64) -> pb::ConfigRecord {
    let toml = toml::to_string(config).unwrap_or_else(|e| {
        tracing::error!("config generation {generation} cannot be written as TOML: {e}");
        String::new()
    });
    let field = &config.localisation.field;
    let field_toml = if crate::field::preset_toml(field).is_some() {
        String::new()
    } else {
        std::fs::read_to_string(config.field_source()).unwrap_or_default()
    };
    pb::ConfigRecord { generation, effective_frame, toml, field_toml }
}

/// A picture as the bytes a recording keeps.
fn encode_picture(picture: Picture) -> Result<EncodedImage, String> {
    match picture {
        Picture::Encoded(e) => Ok(e),
        Picture::Raw(img) => {
            use image::ImageEncoder;
            let mut png = Vec::with_capacity(img.data.len() / 2);
            image::codecs::png::PngEncoder::new_with_quality(
                &mut png,
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Sub,
            )
            .write_image(&img.data, img.width, img.height, image::ExtendedColorType::Rgb8)
            .map_err(|e| e.to_string())?;
            Ok(EncodedImage { format: ImageFormat::Png, bytes: png.into() })
        }
    }
}

fn write_item(sink: &mut McapSink, item: Item, shared: &Shared) -> Result<(), RecordError> {
    match item {
        Item::Frame { input, frame, picture, whole } => {
            let with_picture = picture.is_some();
            if let Some(p) = picture {
                let size = match &p {
                    Picture::Encoded(e) => e.bytes.len(),
                    Picture::Raw(r) => r.data.len(),
                };
                let encoded = encode_picture(p);
                shared.queued_bytes.fetch_sub(size, Ordering::AcqRel);
                match encoded {
                    Ok(e) => sink.image(input.frame_number, input.capture_timestamp_us, &e)?,
                    Err(e) => tracing::warn!("frame {}: image not recorded: {e}", input.frame_number),
                }
            }
            // A step that took nothing but its picture needs no input record (a camera-only robot);
            // without its picture or its whole frame, the track keeps what it took.
            if carries_more(&input) && (whole || with_picture) {
                sink.input(&input)?;
            }
            if whole {
                sink.frame(&frame)?;
            }
            sink.track(*frame, &input)?;
            shared.frames.fetch_add(1, Ordering::Relaxed);
        }
        Item::Config { record, config, time_us } => {
            sink.config(&config_record(&config, record.generation, record.effective_frame), time_us)?;
        }
        Item::Event(e) => sink.event(&e)?,
    }
    Ok(())
}

/// The writer thread: writes items as they come and syncs every second; on any error it stops
/// the recording, says why, and drops what is still queued.
fn write_loop(mut sink: McapSink, rx: &mpsc::Receiver<Item>, shared: &Shared) {
    let mut last_sync = Instant::now();
    let fail = |e: RecordError| {
        tracing::error!("recording stopped: {e}");
        *shared.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
        shared.active.store(false, Ordering::Release);
    };
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(item) => {
                if let Err(e) = write_item(&mut sink, item, shared) {
                    return fail(e);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_sync.elapsed() >= Duration::from_secs(1) {
            if let Err(e) = sink.sync() {
                return fail(e);
            }
            shared.bytes.store(sink.bytes(), Ordering::Relaxed);
            last_sync = Instant::now();
        }
    }
    let path = sink.path().display().to_string();
    match sink.finish() {
        Ok(bytes) => {
            shared.bytes.store(bytes, Ordering::Relaxed);
            tracing::info!("recording {path} closed: {bytes} bytes");
        }
        Err(e) => return fail(e),
    }
    shared.active.store(false, Ordering::Release);
}

/// A file name for a recording started now: `ROBOT-YYYYMMDD-HHMMSS[-LABEL].mcap` (UTC), with
/// only letters, digits, `-` and `_` from the robot name and label.
pub fn file_name(robot: &str, label: &str, now_us: u64) -> String {
    let clean = |s: &str| -> String {
        s.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_').take(40).collect()
    };
    let secs = now_us / 1_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    let stamp = format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem / 60 % 60, rem % 60);
    let robot = clean(robot);
    let robot = if robot.is_empty() { "omicam".to_string() } else { robot };
    let label = clean(label);
    if label.is_empty() { format!("{robot}-{stamp}.mcap") } else { format!("{robot}-{stamp}-{label}.mcap") }
}

/// Days since 1970-01-01 to a civil date (Howard Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_parse_and_gate_frames() {
        assert_eq!("every".parse::<Rate>().unwrap(), Rate::Every);
        assert_eq!("off".parse::<Rate>().unwrap(), Rate::Off);
        assert_eq!("10".parse::<Rate>().unwrap(), Rate::Hz(10.0));
        let err = "fast".parse::<Rate>().unwrap_err();
        assert!(err.contains("`fast`") && err.contains("every"), "{err}");
        assert!("0".parse::<Rate>().is_err() && "-3".parse::<Rate>().is_err());
        // 60 fps frames through a 10 Hz gate: every sixth.
        let mut g = Gate::new(Rate::Hz(10.0));
        let kept = (0..60u64).filter(|i| g.due(i * 16_667)).count();
        assert_eq!(kept, 10);
        assert_eq!(Rate::from_protocol(-1.0).unwrap(), Rate::Off);
        assert!(Rate::from_protocol(f32::NAN).is_err());
    }

    #[test]
    fn file_names_are_dated_and_cannot_leave_the_directory() {
        // 2026-12-15 09:30:05 UTC.
        let t = 1_797_327_005_000_000;
        assert_eq!(file_name("omicron", "", t), "omicron-20261215-093005.mcap");
        assert_eq!(file_name("../x", "a/../b c", t), "x-20261215-093005-abc.mcap");
        assert_eq!(file_name("", "", 0), "omicam-19700101-000000.mcap");
    }
}

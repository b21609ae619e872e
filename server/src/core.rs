//! The frame loop: capture -> vision -> publish, on its own thread, never waiting for the network.
//!
//! The newest processed frame is published in a `tokio::sync::watch` slot: a reader always gets
//! the latest frame and a slow reader simply misses frames, so no client can slow capture. The
//! config lives in a [`ConfigStore`]; the loop recompiles the vision when its generation changes,
//! so an edit applies from the next frame and [`ProcessedFrame::config_generation`] says which.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::watch;

use crate::config::Config;
use crate::config_edit::{ConfigEditor, EditError};
use crate::coords::{OdometryDelta, Pose};
use crate::frame::RgbImage;
use crate::localise::{Motion, Step, Tracker};
use crate::source::FrameSource;
use crate::vision::{StageTime, Vision, VisionOutput};

/// Wall clock in microseconds since the Unix epoch.
pub fn now_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// The running config, shared between the frame loop and the network handlers.
#[derive(Debug)]
pub struct ConfigStore {
    current: RwLock<Arc<Config>>,
    generation: AtomicU64,
    editor: Mutex<ConfigEditor>,
}

impl ConfigStore {
    /// A store holding a validated config at generation 1, with no file behind it.
    pub fn new(config: Config) -> Self {
        let editor = ConfigEditor::detached(&config);
        Self::with_editor(config, editor)
    }

    /// A store whose edits go through `editor` (the config file's document).
    pub fn with_editor(config: Config, editor: ConfigEditor) -> Self {
        Self { current: RwLock::new(Arc::new(config)), generation: AtomicU64::new(1), editor: Mutex::new(editor) }
    }

    /// Runs an editor operation; a config it returns is put in force. Returns the new
    /// generation when the config changed.
    pub fn edit(
        &self,
        op: impl FnOnce(&mut ConfigEditor) -> Result<Option<Config>, EditError>,
    ) -> Result<Option<u64>, EditError> {
        let mut editor = self.editor.lock().unwrap_or_else(|p| p.into_inner());
        Ok(op(&mut editor)?.map(|cfg| self.set(cfg)))
    }

    /// A read of the editor (text, dirty flag, path, one key).
    pub fn read<T>(&self, f: impl FnOnce(&ConfigEditor) -> T) -> T {
        f(&self.editor.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// The config in force.
    pub fn get(&self) -> Arc<Config> {
        self.current.read().map_or_else(|p| p.into_inner().clone(), |g| g.clone())
    }

    /// Generation number, bumped by every [`ConfigStore::set`].
    pub fn generation(&self) -> u64 {
        self.generation.load(Ordering::Acquire)
    }

    /// Replaces the config (the caller has validated it); returns the new generation.
    pub fn set(&self, config: Config) -> u64 {
        let mut g = self.current.write().unwrap_or_else(|p| p.into_inner());
        *g = Arc::new(config);
        self.generation.fetch_add(1, Ordering::AcqRel) + 1
    }
}

/// One frame after the vision ran, shared read-only with every client.
#[derive(Debug)]
pub struct ProcessedFrame {
    /// Sequential number from 1.
    pub frame_number: u64,
    /// Capture wall clock, µs since the epoch.
    pub capture_us: u64,
    /// Camera frame size.
    pub source_size: [u32; 2],
    /// What the vision produced.
    pub vision: VisionOutput,
    /// Mirror centre (crop pixels) and radius in force for this frame.
    pub mirror: [f64; 3],
    /// Frames processed per second, over the last second.
    pub fps: f32,
    /// Time for the whole loop body (capture + vision), µs.
    pub total_us: u32,
    /// Generation of the config that produced this frame.
    pub config_generation: u64,
    /// Self-localisation, when enabled.
    pub localisation: Option<Step>,
    /// CPU temperature in °C, where the host exposes one.
    pub cpu_temp_c: Option<f32>,
}

/// A request for the frame loop, applied just before the next frame is processed.
#[derive(Debug)]
pub enum CoreCommand {
    /// Place the robot; the reply is the number of the first frame localised from it.
    SetPose {
        /// Where the robot stands.
        pose: Pose,
        /// Receives the effective frame number.
        reply: tokio::sync::oneshot::Sender<u64>,
    },
    /// Answered once the loop is paused, with the number of the frame it holds (0 if none yet,
    /// dropped if it was resumed first): the frame every client ends up showing.
    Paused {
        /// Receives the held frame number.
        reply: tokio::sync::oneshot::Sender<u64>,
    },
    /// Motion reported by the robot since its previous report.
    Odometry {
        /// Robot-relative motion.
        delta: OdometryDelta,
        /// Absolute IMU heading, degrees, if the robot has one.
        imu_heading_deg: Option<f64>,
    },
}

/// A cheap, cloneable view of a running core for network handlers.
#[derive(Clone)]
pub struct CoreHandle {
    /// Newest frame.
    pub frames: watch::Receiver<Option<Arc<ProcessedFrame>>>,
    /// Running config.
    pub config: Arc<ConfigStore>,
    /// Requests for the frame loop.
    pub commands: std::sync::mpsc::Sender<CoreCommand>,
    /// Processing is paused (no frames are captured or published).
    pub paused: Arc<AtomicBool>,
    /// The last few frames, so a client can sample the one it shows.
    pub recent: RecentFrames,
}

/// Frames kept for sampling: at 30 fps, 267 ms, more than a client's display latency.
pub const RECENT_FRAMES: usize = 8;

/// The last [`RECENT_FRAMES`] processed frames, newest last.
#[derive(Clone, Default)]
pub struct RecentFrames(Arc<std::sync::Mutex<std::collections::VecDeque<Arc<ProcessedFrame>>>>);

impl RecentFrames {
    fn push(&self, frame: Arc<ProcessedFrame>) {
        let mut q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        q.push_back(frame);
        while q.len() > RECENT_FRAMES {
            q.pop_front();
        }
    }

    /// Frame `n` if it is still held.
    pub fn get(&self, n: u64) -> Option<Arc<ProcessedFrame>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).iter().find(|f| f.frame_number == n).cloned()
    }

    /// The oldest and newest frame numbers held.
    pub fn span(&self) -> Option<(u64, u64)> {
        let q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        Some((q.front()?.frame_number, q.back()?.frame_number))
    }
}

/// The frame loop thread; stops when dropped.
pub struct Core {
    handle: CoreHandle,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Core {
    /// Starts the loop on its own thread.
    pub fn start(config: Arc<ConfigStore>, mut source: Box<dyn FrameSource>) -> std::io::Result<Self> {
        let (tx, rx) = watch::channel(None);
        let (commands, inbox) = std::sync::mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let paused = Arc::new(AtomicBool::new(false));
        let store = config.clone();
        let (stop_flag, pause_flag) = (stop.clone(), paused.clone());
        let recent = RecentFrames::default();
        let kept = recent.clone();
        tracing::info!("camera: {}", source.describe());
        let thread = std::thread::Builder::new().name("omicam-frames".into()).spawn(move || {
            frame_loop(&store, source.as_mut(), &tx, &kept, &inbox, &stop_flag, &pause_flag);
        })?;
        Ok(Self { handle: CoreHandle { frames: rx, config, commands, paused, recent }, stop, thread: Some(thread) })
    }

    /// A handle for handlers.
    pub fn handle(&self) -> CoreHandle {
        self.handle.clone()
    }
}

impl Drop for Core {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The parts of a config the tracker is built from: a change elsewhere (a threshold) keeps it.
#[derive(PartialEq)]
struct TrackerInputs {
    localisation: crate::config::LocalisationConfig,
    crop: crate::frame::CropRect,
    mirror: [f64; 4],
    dewarp: crate::vision::DewarpModel,
    class_names: Vec<String>,
}

fn tracker_key(cfg: &Config) -> TrackerInputs {
    let v = &cfg.vision;
    TrackerInputs {
        localisation: cfg.localisation.clone(),
        crop: v.crop,
        mirror: [v.mirror_centre_px[0], v.mirror_centre_px[1], v.mirror_radius_px, v.robot_mask_radius_px],
        dewarp: v.dewarp.clone(),
        class_names: v.classes.iter().map(|c| c.name.clone()).collect(),
    }
}

/// Builds the tracker for a config, keeping the pose of the previous one.
fn build_tracker(cfg: &Config, old: Option<&Tracker>) -> Option<Tracker> {
    if !cfg.localisation.enabled {
        return None;
    }
    match crate::field::FieldModel::preset_or_file(&cfg.localisation.field) {
        Ok(field) => {
            let mut t = Tracker::new(field, &cfg.vision, &cfg.localisation);
            if let Some(old) = old {
                t.carry_over(old);
            }
            Some(t)
        }
        Err(e) => {
            tracing::error!("localisation.field: {e}; localisation is off");
            None
        }
    }
}

/// Odometry and placements received since the last frame.
#[derive(Default)]
struct Pending {
    odometry: Option<OdometryDelta>,
    imu_heading_deg: Option<f64>,
    place: Option<Pose>,
    replies: Vec<tokio::sync::oneshot::Sender<u64>>,
    pause_replies: Vec<tokio::sync::oneshot::Sender<u64>>,
}

impl Pending {
    fn take(&mut self, inbox: &std::sync::mpsc::Receiver<CoreCommand>) {
        while let Ok(cmd) = inbox.try_recv() {
            match cmd {
                CoreCommand::SetPose { pose, reply } => {
                    // Motion reported before the placement happened before it: drop it.
                    self.place = Some(pose);
                    self.odometry = None;
                    self.imu_heading_deg = None;
                    self.replies.push(reply);
                }
                CoreCommand::Paused { reply } => self.pause_replies.push(reply),
                CoreCommand::Odometry { delta, imu_heading_deg } => {
                    self.odometry = Some(self.odometry.map_or(delta, |d| d.then(&delta)));
                    if imu_heading_deg.is_some() {
                        self.imu_heading_deg = imu_heading_deg;
                    }
                }
            }
        }
    }
}

fn frame_loop(
    store: &ConfigStore,
    source: &mut dyn FrameSource,
    tx: &watch::Sender<Option<Arc<ProcessedFrame>>>,
    recent: &RecentFrames,
    inbox: &std::sync::mpsc::Receiver<CoreCommand>,
    stop: &AtomicBool,
    paused: &AtomicBool,
) {
    let fps = source.fps();
    let fps = if fps.is_finite() && fps > 0.0 {
        fps.clamp(0.1, 1000.0)
    } else {
        tracing::warn!("camera reports {fps} fps; pacing at 30");
        30.0
    };
    let period = Duration::from_secs_f64(1.0 / fps);
    let mut generation = 0;
    let mut vision: Option<Vision> = None;
    let mut frame_number = 0u64;
    let mut next_deadline = Instant::now();
    let mut window: std::collections::VecDeque<Instant> = std::collections::VecDeque::new();
    let mut cpu_temp = crate::host::CpuTemperature::default();
    let mut consecutive_errors = 0u32;
    let mut tracker: Option<Tracker> = None;
    let mut tracker_built_for = None;
    let mut pending = Pending::default();
    // The last camera frame, kept so a paused robot re-processes it when the config changes:
    // a team tunes thresholds on a frozen frame and sees the masks follow.
    let mut held: Option<(RgbImage, u64)> = None;
    let mut last_step: Option<Step> = None;
    while !stop.load(Ordering::Acquire) {
        let is_paused = paused.load(Ordering::Acquire);
        if is_paused {
            // A placement while paused is answered by re-processing the held frame too.
            pending.take(inbox);
            // Every frame processed before the pause is published by now: the last is held.
            for reply in pending.pause_replies.drain(..) {
                let _ = reply.send(if held.is_some() { frame_number } else { 0 });
            }
            let placing = !pending.replies.is_empty();
            if held.is_none() || (store.generation() == generation && !placing) {
                std::thread::sleep(period.min(Duration::from_millis(20)));
                next_deadline = Instant::now();
                continue;
            }
        }
        // Resumed before the pause took effect: there is no held frame to name.
        pending.pause_replies.clear();
        let started = Instant::now();
        let g = store.generation();
        if g != generation || vision.is_none() {
            let cfg = store.get();
            match Vision::new(&cfg) {
                Ok(v) => {
                    vision = Some(v);
                    let key = tracker_key(&cfg);
                    if tracker_built_for.as_ref() != Some(&key) {
                        tracker = build_tracker(&cfg, tracker.as_ref());
                        tracker_built_for = Some(key);
                        last_step = None;
                    }
                }
                // Only validated configs reach the store, so this keeps the previous vision.
                Err(e) => tracing::error!("config generation {g} not applied: {e}"),
            }
            generation = g;
        }
        if !is_paused {
            let capture_us = now_us();
            match source.next_frame() {
                Ok(img) => {
                    consecutive_errors = 0;
                    held = Some((img, capture_us));
                }
                Err(e) => {
                    consecutive_errors += 1;
                    if consecutive_errors == 1 || consecutive_errors.is_multiple_of(100) {
                        tracing::warn!("camera frame failed ({consecutive_errors} in a row): {e}");
                    }
                    std::thread::sleep(period);
                    continue;
                }
            }
        }
        let (Some(v), Some((image, capture_us))) = (vision.as_mut(), held.as_ref()) else {
            std::thread::sleep(period);
            continue;
        };
        // A re-processed frame keeps the time it was captured.
        let capture_us = *capture_us;
        let mut out = v.process(image);
        frame_number += 1;
        pending.take(inbox);
        // The same picture again teaches the filter nothing new: a paused robot keeps its last
        // localisation unless it was placed or its localiser was rebuilt.
        let reuse = is_paused && pending.place.is_none() && last_step.is_some();
        let localisation = if reuse {
            last_step.clone()
        } else {
            tracker.as_mut().map(|t| {
                if let Some(pose) = pending.place.take() {
                    t.set_pose(pose);
                }
                // A re-processed held frame is the same instant: the robot has not moved.
                let from_source = if is_paused { Default::default() } else { source.motion().unwrap_or_default() };
                let odometry = match (from_source.odometry, pending.odometry.take()) {
                    (Some(a), Some(b)) => Some(a.then(&b)),
                    (a, b) => a.or(b),
                };
                let imu_heading_deg = pending.imu_heading_deg.take().or(from_source.imu_heading_deg);
                let step = t.step(&out, &Motion { odometry, imu_heading_deg });
                out.timings.push(StageTime { stage: "localise", elapsed_us: step.time_us as u32 });
                step
            })
        };
        last_step.clone_from(&localisation);
        // Without a tracker the replies are dropped, which tells the requester the localiser is off.
        pending.place = None;
        for reply in pending.replies.drain(..) {
            if tracker.is_some() {
                let _ = reply.send(frame_number);
            }
        }
        let now = Instant::now();
        window.push_back(now);
        while window.front().is_some_and(|&t| now.duration_since(t) > Duration::from_secs(1)) {
            window.pop_front();
        }
        let fps = if window.len() >= 2 {
            let span = now.duration_since(window[0]).as_secs_f32();
            if span > 0.0 { (window.len() - 1) as f32 / span } else { 0.0 }
        } else {
            0.0
        };
        let vc = v.config();
        let frame = ProcessedFrame {
            frame_number,
            capture_us,
            source_size: [image.width, image.height],
            mirror: [vc.mirror_centre_px[0], vc.mirror_centre_px[1], vc.mirror_radius_px],
            vision: out,
            fps,
            total_us: now.duration_since(started).as_micros() as u32,
            config_generation: generation,
            localisation,
            cpu_temp_c: cpu_temp.get(),
        };
        let frame = Arc::new(frame);
        recent.push(frame.clone());
        tx.send_replace(Some(frame));
        next_deadline += period;
        let now = Instant::now();
        if next_deadline > now {
            std::thread::sleep(next_deadline - now);
        } else if now - next_deadline > period * 4 {
            // Fell far behind (slow machine or paused debugger): resynchronise instead of bursting.
            next_deadline = now;
        }
    }
}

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
use crate::source::FrameSource;
pub use omicam_core::pipeline::{FrameInput, Pipeline, ProcessedFrame};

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
        self.set_noting(config, || 0).0
    }

    /// As [`ConfigStore::edit`], also returning `newest()` (the newest published frame) read as
    /// the change takes effect: any frame that started before it is at most that frame's
    /// successor, so the change is in force from two frames after it at the latest.
    pub fn edit_noting(
        &self,
        op: impl FnOnce(&mut ConfigEditor) -> Result<Option<Config>, EditError>,
        newest: impl FnOnce() -> u64,
    ) -> Result<(Option<u64>, u64), EditError> {
        let mut editor = self.editor.lock().unwrap_or_else(|p| p.into_inner());
        Ok(match op(&mut editor)? {
            Some(cfg) => {
                let (generation, frame) = self.set_noting(cfg, newest);
                (Some(generation), frame)
            }
            None => (None, newest()),
        })
    }

    /// Replaces the config and reads `newest()` with the new generation in force, before any
    /// frame can read the config again.
    fn set_noting(&self, config: Config, newest: impl FnOnce() -> u64) -> (u64, u64) {
        let mut g = self.current.write().unwrap_or_else(|p| p.into_inner());
        *g = Arc::new(config);
        let generation = self.generation.fetch_add(1, Ordering::AcqRel) + 1;
        (generation, newest())
    }
}

/// One processed frame as published to every client: the pipeline's output and how the host
/// was doing. Derefs to the [`ProcessedFrame`].
#[derive(Debug)]
pub struct PublishedFrame {
    /// What the pipeline produced.
    pub frame: ProcessedFrame,
    /// Frames processed per second, over the last second.
    pub fps: f32,
    /// CPU temperature in °C, where the host exposes one.
    pub cpu_temp_c: Option<f32>,
}

impl std::ops::Deref for PublishedFrame {
    type Target = ProcessedFrame;
    fn deref(&self) -> &ProcessedFrame {
        &self.frame
    }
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
    pub frames: watch::Receiver<Option<Arc<PublishedFrame>>>,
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
pub struct RecentFrames(Arc<std::sync::Mutex<std::collections::VecDeque<Arc<PublishedFrame>>>>);

impl RecentFrames {
    fn push(&self, frame: Arc<PublishedFrame>) {
        let mut q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        q.push_back(frame);
        while q.len() > RECENT_FRAMES {
            q.pop_front();
        }
    }

    /// Frame `n` if it is still held.
    pub fn get(&self, n: u64) -> Option<Arc<PublishedFrame>> {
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

    /// Adds what clients reported to a frame's input: a placement, and their odometry after
    /// the source's. The held picture again keeps its localisation, so their motion waits for
    /// the next frame that uses it.
    fn fold_into(&mut self, input: &mut FrameInput) {
        if let Some(pose) = self.place.take() {
            input.placed = Some(pose);
        }
        if input.repeat && input.placed.is_none() {
            return;
        }
        input.odometry = match (input.odometry, self.odometry.take()) {
            (Some(a), Some(b)) => Some(a.then(&b)),
            (a, b) => a.or(b),
        };
        if let Some(h) = self.imu_heading_deg.take() {
            input.imu_heading_deg = Some(h);
        }
    }
}

/// When frames are due at the source's rate, and how many were published in the last second.
struct Pacing {
    period: Duration,
    next_deadline: Instant,
    window: std::collections::VecDeque<Instant>,
}

impl Pacing {
    fn new(source_fps: f64) -> Self {
        let fps = if source_fps.is_finite() && source_fps > 0.0 {
            source_fps.clamp(0.1, 1000.0)
        } else {
            tracing::warn!("camera reports {source_fps} fps; pacing at 30");
            30.0
        };
        Self { period: Duration::from_secs_f64(1.0 / fps), next_deadline: Instant::now(), window: Default::default() }
    }

    /// A short rest while paused or waiting for a config that compiles.
    fn rest(&mut self) {
        std::thread::sleep(self.period.min(Duration::from_millis(20)));
        self.next_deadline = Instant::now();
    }

    /// Counts a published frame; returns frames per second over the last second.
    fn published(&mut self) -> f32 {
        let now = Instant::now();
        self.window.push_back(now);
        while self.window.front().is_some_and(|&t| now.duration_since(t) > Duration::from_secs(1)) {
            self.window.pop_front();
        }
        if self.window.len() < 2 {
            return 0.0;
        }
        let span = now.duration_since(self.window[0]).as_secs_f32();
        if span > 0.0 { (self.window.len() - 1) as f32 / span } else { 0.0 }
    }

    /// Sleeps until the next frame is due.
    fn wait(&mut self) {
        self.next_deadline += self.period;
        let now = Instant::now();
        if self.next_deadline > now {
            std::thread::sleep(self.next_deadline - now);
        } else if now - self.next_deadline > self.period * 4 {
            // Fell far behind (slow machine or paused debugger): resynchronise instead of bursting.
            self.next_deadline = now;
        }
    }
}

/// Puts the store's config in force when its generation changed (building the pipeline the
/// first time); only validated configs reach the store, so a failure keeps the previous one.
fn follow_config(store: &ConfigStore, pipeline: &mut Option<Pipeline>, generation: &mut u64) {
    let g = store.generation();
    if g == *generation && pipeline.is_some() {
        return;
    }
    let cfg = store.get();
    let result = match pipeline.as_mut() {
        Some(p) => p.set_config(cfg, g),
        None => Pipeline::new(cfg, g).map(|p| *pipeline = Some(p)),
    };
    if let Err(e) = result {
        tracing::error!("config generation {g} not applied: {e}");
    }
    *generation = g;
}

/// Captures the next camera frame; `None` (after a rest) when the camera failed.
fn capture(source: &mut dyn FrameSource, frame_number: u64, errors: &mut u32, pacing: &Pacing) -> Option<FrameInput> {
    match source.next_input(frame_number) {
        Ok(input) => {
            *errors = 0;
            Some(input)
        }
        Err(e) => {
            *errors += 1;
            if *errors == 1 || errors.is_multiple_of(100) {
                tracing::warn!("camera frame failed ({errors} in a row): {e}");
            }
            std::thread::sleep(pacing.period);
            None
        }
    }
}

fn frame_loop(
    store: &ConfigStore,
    source: &mut dyn FrameSource,
    tx: &watch::Sender<Option<Arc<PublishedFrame>>>,
    recent: &RecentFrames,
    inbox: &std::sync::mpsc::Receiver<CoreCommand>,
    stop: &AtomicBool,
    paused: &AtomicBool,
) {
    let mut pacing = Pacing::new(source.fps());
    let mut pipeline: Option<Pipeline> = None;
    let mut generation = 0;
    let mut frame_number = 0u64;
    let mut cpu_temp = crate::host::CpuTemperature::default();
    let mut camera_errors = 0u32;
    let mut pending = Pending::default();
    // The last camera frame, kept so a paused robot re-processes it when the config changes:
    // a team tunes thresholds on a frozen frame and sees the masks follow.
    let mut held: Option<FrameInput> = None;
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
                pacing.rest();
                continue;
            }
        }
        // Resumed before the pause took effect: there is no held frame to name.
        pending.pause_replies.clear();
        let started = Instant::now();
        follow_config(store, &mut pipeline, &mut generation);
        let Some(p) = pipeline.as_mut() else {
            pacing.rest();
            continue;
        };
        let mut input = match held.take() {
            // The held picture again (moved, not copied): the same instant, so the robot has not
            // moved. It is held again once stepped.
            Some(h) if is_paused => {
                FrameInput { frame_number: frame_number + 1, repeat: true, odometry: None, imu_heading_deg: None, ..h }
            }
            kept => {
                held = kept;
                match capture(source, frame_number + 1, &mut camera_errors, &pacing) {
                    Some(input) => input,
                    None => continue,
                }
            }
        };
        pending.take(inbox);
        pending.fold_into(&mut input);
        frame_number = input.frame_number;
        let mut frame = p.step(&input);
        frame.total_us = started.elapsed().as_micros() as u32;
        held = Some(input);
        // Without a localiser the replies are dropped, which tells the requester it is off.
        for reply in pending.replies.drain(..) {
            if p.localising() {
                let _ = reply.send(frame_number);
            }
        }
        let frame = Arc::new(PublishedFrame { frame, fps: pacing.published(), cpu_temp_c: cpu_temp.get() });
        recent.push(frame.clone());
        tx.send_replace(Some(frame));
        pacing.wait();
    }
}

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

use omicam_protocol::pb;
use tokio::sync::watch;

use crate::config::Config;
use crate::config_edit::{ConfigEditor, EditError};
use crate::coords::{OdometryDelta, Pose};
use crate::record::{Recorder, kind};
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
    /// The editor's document at each recent generation, so a config that broke the frame loop
    /// can be undone in the editor too (a Save must not write it back).
    history: Mutex<std::collections::VecDeque<(u64, String)>>,
}

/// Generations whose editor document is kept.
const HISTORY: usize = 16;

impl ConfigStore {
    /// A store holding a validated config at generation 1, with no file behind it.
    pub fn new(config: Config) -> Self {
        let editor = ConfigEditor::detached(&config);
        Self::with_editor(config, editor)
    }

    /// A store whose edits go through `editor` (the config file's document).
    pub fn with_editor(config: Config, editor: ConfigEditor) -> Self {
        let history = Mutex::new(std::collections::VecDeque::from([(1, editor.text())]));
        Self {
            current: RwLock::new(Arc::new(config)),
            generation: AtomicU64::new(1),
            editor: Mutex::new(editor),
            history,
        }
    }

    fn remember(&self, generation: u64, editor: &ConfigEditor) {
        let mut h = self.history.lock().unwrap_or_else(|p| p.into_inner());
        h.push_back((generation, editor.text()));
        while h.len() > HISTORY {
            h.pop_front();
        }
    }

    /// Puts the config of `generation` back in force, in the editor too (its unsaved document
    /// as it was then); returns the new generation, or `None` when that generation is no longer
    /// remembered or no longer validates.
    pub fn revert_to(&self, generation: u64) -> Option<u64> {
        let text = {
            let h = self.history.lock().unwrap_or_else(|p| p.into_inner());
            h.iter().find(|(g, _)| *g == generation).map(|(_, t)| t.clone())?
        };
        let mut editor = self.editor.lock().unwrap_or_else(|p| p.into_inner());
        let cfg = editor.restore(&text).ok()?;
        let (g, _) = self.set_noting(cfg, || 0);
        self.remember(g, &editor);
        Some(g)
    }

    /// Runs an editor operation; a config it returns is put in force. Returns the new
    /// generation when the config changed.
    pub fn edit(
        &self,
        op: impl FnOnce(&mut ConfigEditor) -> Result<Option<Config>, EditError>,
    ) -> Result<Option<u64>, EditError> {
        let mut editor = self.editor.lock().unwrap_or_else(|p| p.into_inner());
        Ok(op(&mut editor)?.map(|cfg| {
            let g = self.set_noting(cfg, || 0).0;
            self.remember(g, &editor);
            g
        }))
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
                self.remember(generation, &editor);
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
    /// The recording in progress (or the last one, if an error stopped it).
    pub recording: Option<pb::RecordingState>,
    /// Where a replay source is.
    pub replay: Option<pb::ReplayState>,
    /// What this frame was localised against (for cost maps and the field), when localising.
    pub model: Option<crate::localise::CostModel>,
    /// The link to the robot's controller, when there is one.
    pub link: Option<pb::LinkState>,
    /// The camera's controls and the automatic exposure.
    pub camera: Option<pb::CameraState>,
}

impl PublishedFrame {
    /// A frame processed away from the live loop (a re-run, a bench, a rendered recording):
    /// no rate, host, recording, link or camera figures.
    pub fn offline(frame: ProcessedFrame) -> Self {
        PublishedFrame {
            frame,
            fps: 0.0,
            cpu_temp_c: None,
            recording: None,
            replay: None,
            model: None,
            link: None,
            camera: None,
        }
    }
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
    /// Drop the pose and search for it on the next frame; the reply is that frame's number.
    Relocalise {
        /// Receives the effective frame number.
        reply: tokio::sync::oneshot::Sender<u64>,
    },
    /// Answered once the loop is paused, with the number of the frame it holds (0 if none yet,
    /// dropped if it was resumed first): the frame every client ends up showing.
    Paused {
        /// Receives the held frame number.
        reply: tokio::sync::oneshot::Sender<u64>,
    },
    /// Moves a replay source; answered once the frame it lands on is processed (even while
    /// paused), with that frame's stream number and the replay's state.
    Replay {
        /// What to do.
        op: pb::replay_control::Op,
        /// Receives the outcome.
        reply: tokio::sync::oneshot::Sender<Result<(u64, pb::ReplayState), String>>,
    },
    /// Save the newest camera frame into `dir` (a frame set); the reply names the file, the
    /// frame and how many frames the set holds.
    Capture {
        /// The set's directory (made if missing).
        dir: std::path::PathBuf,
        /// Receives the result.
        reply: tokio::sync::oneshot::Sender<Result<(std::path::PathBuf, u64, u32), String>>,
    },
    /// Hold `image` as the paused frame (a frame of a frame set), processed as a new camera
    /// frame; the reply is its frame number.
    Show {
        /// The picture.
        image: crate::frame::RgbImage,
        /// Receives the frame number it was processed as.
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
    /// The last 10 s of localisation evidence.
    pub evidence: RecentEvidence,
    /// The recording in progress, fed by the frame loop.
    pub recording: RecordingSlot,
    /// The server's events, for the recording and every connected client.
    pub events: Events,
    /// One cost map at a time for all clients: each takes up to tens of milliseconds of a core
    /// the frame loop needs.
    pub costmaps: Arc<tokio::sync::Semaphore>,
    /// The compute that clients without the token may take with cost maps, all of them together.
    pub watcher_compute: Arc<crate::net::ComputeBudget>,
    /// The robot link's state, written by the link and read into every published frame.
    pub link: crate::link::LinkSlot,
}

/// Where the frame loop finds the recording in progress; started and stopped from outside it.
#[derive(Clone, Default)]
pub struct RecordingSlot {
    inner: Arc<Mutex<SlotInner>>,
}

#[derive(Default)]
struct SlotInner {
    recorder: Option<Recorder>,
    /// The state of the last recording, shown after it stopped (with its error, if any).
    last: Option<pb::RecordingState>,
    /// Where recordings started over the protocol go.
    dir: Option<std::path::PathBuf>,
}

impl RecordingSlot {
    fn lock(&self) -> std::sync::MutexGuard<'_, SlotInner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Sets the directory recordings started over the protocol are written to.
    pub fn set_dir(&self, dir: std::path::PathBuf) {
        self.lock().dir = Some(dir);
    }

    /// The directory recordings started over the protocol are written to.
    pub fn dir(&self) -> Option<std::path::PathBuf> {
        self.lock().dir.clone()
    }

    /// Whether a recording is running.
    pub fn is_recording(&self) -> bool {
        self.lock().recorder.as_ref().is_some_and(Recorder::is_active)
    }

    /// Puts a started recorder in force from the next frame; refused while one is running.
    pub fn start(&self, recorder: Recorder) -> Result<(), Box<Recorder>> {
        let mut g = self.lock();
        if g.recorder.as_ref().is_some_and(Recorder::is_active) {
            return Err(Box::new(recorder));
        }
        g.last = Some(recorder.state());
        g.recorder = Some(recorder);
        Ok(())
    }

    /// Ends the recording in progress (writing its summary); its final state, if there was one.
    pub fn stop(&self) -> Option<pb::RecordingState> {
        let recorder = self.lock().recorder.take();
        let state = recorder.map(Recorder::stop);
        let mut g = self.lock();
        if state.is_some() {
            g.last.clone_from(&state);
        }
        state.or_else(|| g.last.clone())
    }

    /// The recording's state now.
    pub fn state(&self) -> Option<pb::RecordingState> {
        let g = self.lock();
        g.recorder.as_ref().map(Recorder::state).or_else(|| g.last.clone())
    }

    /// Records an event in the recording in progress.
    fn event(&self, event: &pb::EventRecord) {
        if let Some(r) = self.lock().recorder.as_mut() {
            r.event(&event.kind, event.frame_number, event.time_us, event.message.clone());
        }
    }

    /// Records a step; returns the recording's state for the frame's stats, and whether an
    /// error stopped the recording at this step.
    fn record(
        &self,
        input: &FrameInput,
        frame: &PublishedFrame,
        config: &Arc<Config>,
    ) -> (Option<pb::RecordingState>, bool) {
        let mut g = self.lock();
        let inner = &mut *g;
        let Some(r) = inner.recorder.as_mut() else { return (inner.last.clone(), false) };
        r.record(input, frame, config);
        let state = r.state();
        let failed = !state.active;
        if failed {
            // Stopped by an error: keep its state on show and let it go.
            inner.last = Some(state.clone());
            inner.recorder = None;
        }
        (Some(state), failed)
    }
}

/// Live events a client keeps unread before it misses the oldest: a camera that fails and comes
/// back every frame must not queue without bound for a stalled client.
const LIVE_EVENTS: usize = 64;

/// The server's events (the camera lost and back, a step that failed, a save, a recording
/// stopped by an error): written into the recording in progress and sent to every client.
#[derive(Clone)]
pub struct Events {
    recording: RecordingSlot,
    live: tokio::sync::broadcast::Sender<pb::EventRecord>,
}

impl Events {
    fn new(recording: RecordingSlot) -> Self {
        Self { recording, live: tokio::sync::broadcast::channel(LIVE_EVENTS).0 }
    }

    /// Reports an event at a frame, now, to the recording and the clients.
    pub fn emit(&self, kind: &str, frame_number: u64, message: String) {
        let event = pb::EventRecord { kind: kind.into(), frame_number, time_us: now_us(), message };
        self.recording.event(&event);
        // No client connected is not an error.
        let _ = self.live.send(event);
    }

    /// Reports an event to the clients only (one the recording writes itself).
    pub fn tell(&self, kind: &str, frame_number: u64, message: String) {
        let _ = self.live.send(pb::EventRecord { kind: kind.into(), frame_number, time_us: now_us(), message });
    }

    /// Events from now on, for one client.
    pub fn subscribe(&self) -> tokio::sync::broadcast::Receiver<pb::EventRecord> {
        self.live.subscribe()
    }
}

/// Seconds of localisation evidence kept for questions about past frames (a cost map of the
/// frame a user clicked on a plot).
pub const EVIDENCE_SECONDS: u64 = 10;
/// At most this many frames of evidence (10 s at 120 fps).
const EVIDENCE_FRAMES: usize = 1200;

/// One frame's localisation, held after its pictures are gone.
#[derive(Clone)]
pub struct HeldEvidence {
    /// The frame's number.
    pub frame_number: u64,
    /// Its capture time, µs since the epoch.
    pub capture_us: u64,
    /// What the tracker did.
    pub step: Arc<crate::localise::Step>,
    /// What it matched against.
    pub model: Option<crate::localise::CostModel>,
}

/// The last [`EVIDENCE_SECONDS`] of localisation (line points, rays, poses: kilobytes a frame,
/// where a held picture is megabytes).
#[derive(Clone, Default)]
pub struct RecentEvidence(Arc<std::sync::Mutex<std::collections::VecDeque<HeldEvidence>>>);

impl RecentEvidence {
    fn push(&self, frame: &PublishedFrame) {
        let Some(step) = &frame.localisation else { return };
        let mut q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        // A replay sought backwards restarts time: what is held belongs to another stretch.
        if q.back().is_some_and(|e| e.capture_us > frame.capture_us) {
            q.clear();
        }
        q.push_back(HeldEvidence {
            frame_number: frame.frame_number,
            capture_us: frame.capture_us,
            step: Arc::new(step.clone()),
            model: frame.model.clone(),
        });
        let newest = frame.capture_us;
        while q.len() > EVIDENCE_FRAMES
            || q.front().is_some_and(|e| newest.saturating_sub(e.capture_us) > EVIDENCE_SECONDS * 1_000_000)
        {
            q.pop_front();
        }
    }

    /// Frame `n`'s evidence if it is still held.
    pub fn get(&self, n: u64) -> Option<HeldEvidence> {
        let q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        q.iter().rev().find(|e| e.frame_number == n).cloned()
    }

    /// The oldest and newest frame numbers held.
    pub fn span(&self) -> Option<(u64, u64)> {
        let q = self.0.lock().unwrap_or_else(|p| p.into_inner());
        Some((q.front()?.frame_number, q.back()?.frame_number))
    }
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
    pub fn start(config: Arc<ConfigStore>, source: Box<dyn FrameSource>) -> std::io::Result<Self> {
        Self::start_recording(config, source, None)
    }

    /// Starts the loop recording from its first frame with `recorder`, if given.
    pub fn start_recording(
        config: Arc<ConfigStore>,
        source: Box<dyn FrameSource>,
        recorder: Option<Recorder>,
    ) -> std::io::Result<Self> {
        Self::start_with(config, source, recorder, Arc::new(crate::parallel::Serial))
    }

    /// As [`Core::start_recording`], the vision split over `parallel` (the pool made at start).
    pub fn start_with(
        config: Arc<ConfigStore>,
        mut source: Box<dyn FrameSource>,
        recorder: Option<Recorder>,
        parallel: Arc<dyn crate::parallel::Parallel>,
    ) -> std::io::Result<Self> {
        let (tx, rx) = watch::channel(None);
        let (commands, inbox) = std::sync::mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let paused = Arc::new(AtomicBool::new(false));
        let store = config.clone();
        let (stop_flag, pause_flag) = (stop.clone(), paused.clone());
        let recent = RecentFrames::default();
        let evidence = RecentEvidence::default();
        let recording = RecordingSlot::default();
        if let Some(r) = recorder {
            let _ = recording.start(r);
        }
        let link = crate::link::LinkSlot::default();
        let events = Events::new(recording.clone());
        let out = Outputs {
            tx,
            recent: recent.clone(),
            evidence: evidence.clone(),
            recording: recording.clone(),
            events: events.clone(),
            link: link.clone(),
        };
        tracing::info!("camera: {}", source.describe());
        let thread = std::thread::Builder::new().name("omicam-frames".into()).spawn(move || {
            let pool = parallel.clone();
            let mut body = Some(move || {
                frame_loop(&store, &mut source, &out, &inbox, &stop_flag, &pause_flag, &parallel);
                // The file's summary is written as the loop ends, not when the last handle goes.
                out.recording.stop();
            });
            // The whole loop runs on the pool (this thread waits), so the vision's splits are
            // work handed to a thread that is already running, not a wake-up per frame.
            pool.install(&mut || {
                if let Some(mut run) = body.take() {
                    run()
                }
            });
        })?;
        Ok(Self {
            handle: CoreHandle {
                frames: rx,
                config,
                commands,
                paused,
                recent,
                evidence,
                recording,
                events,
                costmaps: Arc::new(tokio::sync::Semaphore::new(1)),
                watcher_compute: Arc::new(crate::net::ComputeBudget::for_watcher_cost_maps()),
                link,
            },
            stop,
            thread: Some(thread),
        })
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
    relocalise: bool,
    replies: Vec<tokio::sync::oneshot::Sender<u64>>,
    pause_replies: Vec<tokio::sync::oneshot::Sender<u64>>,
    replay: Vec<(pb::replay_control::Op, ReplayReply)>,
    captures: Vec<(std::path::PathBuf, CaptureReply)>,
    /// A set frame to hold, newest asked for, and who asked (answered once it is published).
    show: Option<crate::frame::RgbImage>,
    show_replies: Vec<tokio::sync::oneshot::Sender<u64>>,
}

type CaptureReply = tokio::sync::oneshot::Sender<Result<(std::path::PathBuf, u64, u32), String>>;

type ReplayReply = tokio::sync::oneshot::Sender<Result<(u64, pb::ReplayState), String>>;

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
                CoreCommand::Relocalise { reply } => {
                    // A placement asked for earlier is what is being thrown away.
                    self.place = None;
                    self.relocalise = true;
                    self.replies.push(reply);
                }
                CoreCommand::Paused { reply } => self.pause_replies.push(reply),
                CoreCommand::Replay { op, reply } => self.replay.push((op, reply)),
                CoreCommand::Capture { dir, reply } => self.captures.push((dir, reply)),
                CoreCommand::Show { image, reply } => {
                    self.show = Some(image);
                    self.show_replies.push(reply);
                }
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
        input.relocalise |= std::mem::take(&mut self.relocalise);
        if input.repeat && input.placed.is_none() && !input.relocalise {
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

    /// Sleeps until the next frame is due, `period` after the last (the source's own pace when
    /// it has one: a replay plays at the recorded pace).
    fn wait(&mut self, period: Option<Duration>) {
        if let Some(p) = period {
            self.period = p.clamp(Duration::from_micros(100), Duration::from_secs(1));
        }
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
fn follow_config(
    store: &ConfigStore,
    pipeline: &mut Option<Pipeline>,
    generation: &mut u64,
    parallel: &Arc<dyn crate::parallel::Parallel>,
) {
    let g = store.generation();
    if g == *generation && pipeline.is_some() {
        return;
    }
    let cfg = store.get();
    let result = match pipeline.as_mut() {
        Some(p) => p.set_config(cfg, g),
        None => Pipeline::new(cfg, g).map(|mut p| {
            p.set_parallel(parallel.clone());
            *pipeline = Some(p)
        }),
    };
    if let Err(e) = result {
        tracing::error!("config generation {g} not applied: {e}");
    }
    *generation = g;
}

/// Captures the next camera frame; after a rest, `Err(None)` when a replay has ended and
/// `Err(Some(why))` when the camera failed.
fn capture(
    source: &mut dyn FrameSource,
    ahead: &mut crate::source::DecodeAhead,
    frame_number: u64,
    errors: &mut u32,
    pacing: &Pacing,
) -> Result<FrameInput, Option<String>> {
    match ahead.next_input(source, frame_number) {
        Ok(input) => {
            *errors = 0;
            Ok(input)
        }
        Err(crate::source::SourceError::Ended) => {
            std::thread::sleep(pacing.period.min(Duration::from_millis(20)));
            Err(None)
        }
        Err(e) => {
            *errors += 1;
            if *errors == 1 || errors.is_multiple_of(100) {
                tracing::warn!("camera frame failed ({errors} in a row): {e}");
            }
            std::thread::sleep(pacing.period);
            Err(Some(e.to_string()))
        }
    }
}

/// Writes `input`'s picture into the frame set at `dir` as the next numbered JPEG: the camera's
/// own bytes when it delivered JPEG, else the raw frame at q95 (a set is for tuning, so it keeps
/// the camera's pixels, not the stream's).
fn capture_to(dir: &std::path::Path, input: &FrameInput) -> Result<(std::path::PathBuf, u64, u32), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot make {}: {e}", dir.display()))?;
    let count = |d: &std::path::Path| {
        std::fs::read_dir(d).map_or(0, |r| {
            r.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "jpg")).count()
        })
    };
    let bytes = match input.encoded.as_ref().filter(|e| e.format == crate::frame::ImageFormat::Jpeg) {
        Some(e) => e.bytes.to_vec(),
        None => crate::jpeg::default_codec()
            .encode(&input.image, 95)
            .map_err(|e| format!("cannot encode the frame: {e}"))?,
    };
    let path = dir.join(format!("{:04}-frame{}.jpg", count(dir) + 1, input.frame_number));
    crate::atomic_file::write(&path, &bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok((path, input.frame_number, count(dir) as u32))
}

/// Where the loop's frames go.
struct Outputs {
    tx: watch::Sender<Option<Arc<PublishedFrame>>>,
    recent: RecentFrames,
    evidence: RecentEvidence,
    recording: RecordingSlot,
    events: Events,
    link: crate::link::LinkSlot,
}

fn frame_loop(
    store: &ConfigStore,
    source: &mut Box<dyn FrameSource>,
    out: &Outputs,
    inbox: &std::sync::mpsc::Receiver<CoreCommand>,
    stop: &AtomicBool,
    paused: &AtomicBool,
    parallel: &Arc<dyn crate::parallel::Parallel>,
) {
    let mut pacing = Pacing::new(source.fps());
    let mut pipeline: Option<Pipeline> = None;
    let mut generation = 0;
    let mut frame_number = 0u64;
    let mut cpu_temp = crate::host::CpuTemperature::default();
    let mut camera_errors = 0u32;
    let mut pending = Pending::default();
    let mut replay_replies: Vec<ReplayReply> = Vec::new();
    // The last camera frame, kept so a paused robot re-processes it when the config changes:
    // a team tunes thresholds on a frozen frame and sees the masks follow.
    let mut held: Option<FrameInput> = None;
    // The config of the last frame that went through, to go back to if a step panics.
    let mut last_good: Option<(u64, Arc<Config>)> = None;
    let mut clamp_warned: Option<u64> = None;
    let mut camera = crate::camera_control::CameraDriver::default();
    // With two threads or more, a file's next frames are decoded while this one is stepped.
    let mut ahead = crate::source::DecodeAhead::new(parallel.clone());
    while !stop.load(Ordering::Acquire) {
        let is_paused = paused.load(Ordering::Acquire);
        pending.take(inbox);
        for (dir, reply) in pending.captures.drain(..) {
            let _ = reply.send(match &held {
                Some(input) => capture_to(&dir, input),
                None => Err("no camera frame has arrived yet".into()),
            });
        }
        // A replay moved (seek, step) shows the frame it lands on, paused or not.
        for (op, reply) in pending.replay.drain(..) {
            // Frames decoded ahead are from where the source was.
            ahead.clear();
            match source.control(&op) {
                // Speed and looping change what comes next, not the frame on show.
                Ok(()) if matches!(op, pb::replay_control::Op::Speed(_) | pb::replay_control::Op::Looping(_)) => {
                    let _ = reply.send(Ok((frame_number, source.replay_state().unwrap_or_default())));
                }
                Ok(()) => replay_replies.push(reply),
                Err(e) => {
                    let _ = reply.send(Err(e));
                }
            }
        }
        // A set frame to show is held as a new picture: processed below, not as a repeat.
        let showing = match pending.show.take() {
            Some(image) => {
                held = Some(FrameInput::new(image, frame_number, now_us()));
                true
            }
            None => false,
        };
        let moved = !replay_replies.is_empty();
        if is_paused && !moved {
            // Every frame processed before the pause is published by now: the last is held.
            for reply in pending.pause_replies.drain(..) {
                let _ = reply.send(if held.is_some() { frame_number } else { 0 });
            }
            // A placement while paused is answered by re-processing the held frame too.
            let placing = !pending.replies.is_empty();
            if held.is_none() || (store.generation() == generation && !placing && !showing) {
                pacing.rest();
                continue;
            }
        }
        if !is_paused {
            // Resumed before the pause took effect: there is no held frame to name.
            pending.pause_replies.clear();
        }
        let started = Instant::now();
        follow_config(store, &mut pipeline, &mut generation, parallel);
        camera.follow(&store.get(), generation, source.as_mut());
        let Some(p) = pipeline.as_mut() else {
            pacing.rest();
            continue;
        };
        // The pipeline reads the crop alone: a JPEG's MCUs outside it are not transformed.
        ahead.set_region(Some(p.config().vision.crop));
        source.set_decode_region(Some(p.config().vision.crop));
        let mut input = match held.take() {
            // The held picture again (moved, not copied): the same instant, so the robot has not
            // moved. It is held again once stepped.
            Some(h) if is_paused && !moved => FrameInput {
                frame_number: frame_number + 1,
                repeat: !showing,
                odometry: None,
                imu_heading_deg: None,
                ..h
            },
            kept => {
                held = kept;
                let was_failing = camera_errors > 0;
                // A source that panics (a driver bug) is a camera error, not the end of the loop.
                let captured = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    capture(source.as_mut(), &mut ahead, frame_number + 1, &mut camera_errors, &pacing)
                }))
                .unwrap_or_else(|panic| {
                    camera_errors += 1;
                    let why = format!("the camera source panicked: {}", omicam_core::panic_text(&*panic));
                    tracing::error!("{why}");
                    std::thread::sleep(pacing.period);
                    Err(Some(why))
                });
                match captured {
                    Ok(input) => {
                        if was_failing {
                            out.events.emit(kind::CAMERA_BACK, frame_number + 1, source.describe());
                        }
                        input
                    }
                    Err(why) => {
                        if let Some(why) = why.filter(|_| camera_errors == 1) {
                            out.events.emit(kind::CAMERA_LOST, frame_number, why);
                        }
                        // A source that was not there at start, opened now: it plays from here.
                        if let Some(opened) = source.replacement() {
                            *source = opened;
                            ahead.clear();
                            pacing = Pacing::new(source.fps());
                            camera.reapply(source.as_mut(), &store.get());
                        }
                        for reply in replay_replies.drain(..) {
                            let _ = reply.send(Err("the recording could not be read there".into()));
                        }
                        continue;
                    }
                }
            }
        };
        pending.take(inbox);
        pending.fold_into(&mut input);
        frame_number = input.frame_number;
        let stepped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| p.step(&input)));
        let mut frame = match stepped {
            Ok(frame) => frame,
            Err(panic) => {
                // Supervised: the step's state may be broken, so the pipeline is rebuilt, and
                // the config goes back to the last one that ran a frame.
                let why = omicam_core::panic_text(&*panic);
                pipeline = None;
                let note = match last_good.as_ref().filter(|(g, _)| *g != generation) {
                    // The editor goes back too, so a Save cannot write the config that broke it.
                    Some((good, c)) => match store.revert_to(*good) {
                        Some(g) => format!("reverted to the last config that ran, in the editor too (generation {g})"),
                        None => {
                            format!("reverted to the last config that ran (generation {})", store.set((**c).clone()))
                        }
                    },
                    None => "rebuilding the pipeline".to_string(),
                };
                tracing::error!("frame {frame_number}: the pipeline step panicked ({why}); {note}");
                out.events.emit(kind::STEP_FAILED, frame_number, format!("{why}; {note}"));
                held = None;
                continue;
            }
        };
        last_good = Some((generation, p.config().clone()));
        let camera_state = camera.after_frame(&frame.vision.view, p.config(), input.repeat, source.as_mut());
        // A crop off the camera's frame (a file written for another camera) is clamped to what
        // fits: say so once per config, naming the key, rather than silently.
        if clamp_warned != Some(generation)
            && let Some(problem) = p.config().crop_problem(frame.source_size)
        {
            tracing::warn!("{}: {}; using {:?}", problem.field, problem.reason, frame.vision.crop);
            clamp_warned = Some(generation);
        }
        frame.total_us = started.elapsed().as_micros() as u32;
        // Without a localiser the replies are dropped, which tells the requester it is off.
        for reply in pending.replies.drain(..) {
            if p.localising() {
                let _ = reply.send(frame_number);
            }
        }
        let mut published = PublishedFrame {
            frame,
            fps: pacing.published(),
            cpu_temp_c: cpu_temp.get(),
            recording: None,
            replay: source.replay_state(),
            model: p.cost_model(),
            link: out.link.get(),
            camera: Some(camera_state),
        };
        let (recording, failed) = out.recording.record(&input, &published, p.config());
        if let Some(error) = recording.as_ref().filter(|_| failed).map(|r| r.error.clone()) {
            out.events.emit(kind::RECORDING_STOPPED, frame_number, error);
        }
        published.recording = recording;
        held = Some(input);
        let frame = Arc::new(published);
        out.recent.push(frame.clone());
        out.evidence.push(&frame);
        out.tx.send_replace(Some(frame.clone()));
        for reply in replay_replies.drain(..) {
            let _ = reply.send(Ok((frame_number, frame.replay.unwrap_or_default())));
        }
        if showing {
            for reply in pending.show_replies.drain(..) {
                let _ = reply.send(frame_number);
            }
        }
        pacing.wait(source.period());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reverting_to_a_generation_restores_the_editor_document_too() {
        let store = ConfigStore::new(Config::default());
        let original = store.read(|e| e.text());
        let radius = store.get().vision.mirror_radius_px;
        let edit = vec![("vision.mirror_radius_px".to_string(), format!("{}", radius - 10.0))];
        let g2 = store.edit(|e| e.set(&edit).map(Some)).expect("valid edit").expect("a new generation");
        assert_eq!(g2, 2);
        assert!(store.read(|e| e.dirty()) && store.read(|e| e.text()) != original);
        // Generation 2 broke the frame loop: back to generation 1, config and editor.
        let g3 = store.revert_to(1).expect("generation 1 is remembered");
        assert_eq!(g3, 3);
        assert_eq!(store.get().vision.mirror_radius_px, radius);
        assert_eq!(store.read(|e| e.text()), original);
        assert!(!store.read(|e| e.dirty()), "nothing left to save");
        assert_eq!(store.revert_to(99), None, "an unknown generation changes nothing");
        assert_eq!(store.generation(), 3);
    }
}

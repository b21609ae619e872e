//! The frame loop: capture -> vision -> publish, on its own thread, never waiting for the network.
//!
//! The newest processed frame is published in a `tokio::sync::watch` slot: a reader always gets
//! the latest frame and a slow reader simply misses frames, so no client can slow capture. The
//! config lives in a [`ConfigStore`]; the loop recompiles the vision when its generation changes,
//! so an edit applies from the next frame and [`ProcessedFrame::config_generation`] says which.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::watch;

use crate::config::Config;
use crate::source::FrameSource;
use crate::vision::{Vision, VisionOutput};

/// Wall clock in microseconds since the Unix epoch.
pub fn now_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// The running config, shared between the frame loop and the network handlers.
#[derive(Debug)]
pub struct ConfigStore {
    current: RwLock<Arc<Config>>,
    generation: AtomicU64,
}

impl ConfigStore {
    /// A store holding a validated config at generation 1.
    pub fn new(config: Config) -> Self {
        Self { current: RwLock::new(Arc::new(config)), generation: AtomicU64::new(1) }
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
}

/// A cheap, cloneable view of a running core for network handlers.
#[derive(Clone)]
pub struct CoreHandle {
    /// Newest frame.
    pub frames: watch::Receiver<Option<Arc<ProcessedFrame>>>,
    /// Running config.
    pub config: Arc<ConfigStore>,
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
        let stop = Arc::new(AtomicBool::new(false));
        let store = config.clone();
        let stop_flag = stop.clone();
        tracing::info!("camera: {}", source.describe());
        let thread = std::thread::Builder::new().name("omicam-frames".into()).spawn(move || {
            frame_loop(&store, source.as_mut(), &tx, &stop_flag);
        })?;
        Ok(Self { handle: CoreHandle { frames: rx, config }, stop, thread: Some(thread) })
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

fn frame_loop(
    store: &ConfigStore,
    source: &mut dyn FrameSource,
    tx: &watch::Sender<Option<Arc<ProcessedFrame>>>,
    stop: &AtomicBool,
) {
    let period = Duration::from_secs_f64(1.0 / source.fps().clamp(0.1, 1000.0));
    let mut generation = 0;
    let mut vision: Option<Vision> = None;
    let mut frame_number = 0u64;
    let mut next_deadline = Instant::now();
    let mut window: std::collections::VecDeque<Instant> = std::collections::VecDeque::new();
    let mut consecutive_errors = 0u32;
    while !stop.load(Ordering::Acquire) {
        let started = Instant::now();
        let g = store.generation();
        if g != generation || vision.is_none() {
            let cfg = store.get();
            match Vision::new(&cfg) {
                Ok(v) => vision = Some(v),
                // Only validated configs reach the store, so this keeps the previous vision.
                Err(e) => tracing::error!("config generation {g} not applied: {e}"),
            }
            generation = g;
        }
        let capture_us = now_us();
        let image = match source.next_frame() {
            Ok(img) => {
                consecutive_errors = 0;
                img
            }
            Err(e) => {
                consecutive_errors += 1;
                if consecutive_errors == 1 || consecutive_errors.is_multiple_of(100) {
                    tracing::warn!("camera frame failed ({consecutive_errors} in a row): {e}");
                }
                std::thread::sleep(period);
                continue;
            }
        };
        let Some(v) = vision.as_mut() else {
            std::thread::sleep(period);
            continue;
        };
        let out = v.process(&image);
        frame_number += 1;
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
        };
        tx.send_replace(Some(Arc::new(frame)));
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

//! The app's connection to a server: a background task owns the socket, decodes frames off the
//! UI thread, and hands the view plain data through a newest-wins slot.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egui::{Color32, ColorImage};
use omicam::client::{Client, describe_error};
use omicam::core::now_us;
use omicam::frame::RgbImage;

use crate::clock::ClockSync;
use omicam::jpeg::default_codec;
use omicam_protocol::pb::{self, envelope::Body};
use tokio::sync::mpsc;

/// How long a connect and handshake may take before the user is told.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

/// A frame ready to show: images already decoded into egui's format.
pub struct DecodedFrame {
    /// Server frame number.
    pub frame_number: u64,
    /// The camera view.
    pub image: ColorImage,
    /// Mask overlays by class id, coloured, transparent where unset.
    pub masks: Vec<(u32, ColorImage)>,
    /// Detections as sent.
    pub detections: Vec<pb::Detection>,
    /// Server stats as sent.
    pub stats: pb::Stats,
    /// Mirror centre x, y and radius in crop pixels.
    pub mirror: [f32; 3],
    /// Capture-to-decoded latency in ms, on the robot's clock (estimated by Ping/Pong).
    pub latency_ms: f64,
    /// Scale of the image relative to the crop (for drawing crop-pixel detections).
    pub scale: f32,
    /// The decoded frame's RGB pixels, kept for sampling colours from the image.
    pub rgb: Arc<RgbImage>,
    /// Localisation as sent.
    pub localisation: Option<pb::Localisation>,
    /// The crop rectangle in source pixels and the source's size.
    pub crop: (pb::Rect, [u32; 2]),
    /// Capture time on the robot's clock, µs since the Unix epoch.
    pub capture_us: u64,
    /// Generation of the config the robot processed this frame with.
    pub config_generation: u64,
}

/// A server reply to a request the UI made, matched by the tag [`Connection::request`] gave.
#[derive(Debug, Clone)]
pub struct Reply {
    /// The tag the request was sent with ([`Command::Request`]); 0 for an unsolicited error.
    pub tag: u64,
    /// The reply.
    pub body: Body,
}

/// Connection status as the UI sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Connect and handshake in progress.
    Connecting,
    /// Handshaken.
    Connected,
    /// Ended, with the reason for the user.
    Closed(String),
}

/// Client-side measurements over the last second.
#[derive(Debug, Clone, Default)]
pub struct LinkStats {
    /// Frames received per second.
    pub fps: f64,
    /// Bytes received per second.
    pub bytes_per_s: f64,
    /// Frames received in total.
    pub frames: u64,
    /// Shortest recent Ping/Pong round trip, ms.
    pub rtt_ms: Option<f64>,
}

struct Shared {
    status: Status,
    welcome: Option<pb::Welcome>,
    latest: Option<DecodedFrame>,
    link: LinkStats,
    replies: Vec<Reply>,
    clock: ClockSync,
    events: std::collections::VecDeque<pb::EventRecord>,
}

/// The server's events a connection keeps, newest last.
const KEPT_EVENTS: usize = 16;

/// What the user must see of `events` (newest last): a camera loss the camera has not come back
/// from, a recording stopped by an error before any recording started since, or a failed step
/// when it is the newest event.
pub fn alert(events: &std::collections::VecDeque<pb::EventRecord>) -> Option<&pb::EventRecord> {
    use omicam::record::kind;
    let (mut camera_back, mut recording_again) = (false, false);
    for (age, e) in events.iter().rev().enumerate() {
        match e.kind.as_str() {
            kind::CAMERA_BACK => camera_back = true,
            kind::RECORDING_STARTED => recording_again = true,
            kind::CAMERA_LOST if !camera_back => return Some(e),
            kind::RECORDING_STOPPED if !recording_again && !e.message.is_empty() => return Some(e),
            kind::STEP_FAILED if age == 0 => return Some(e),
            _ => {}
        }
    }
    None
}

/// Requests the UI can make.
#[derive(Debug)]
pub enum Command {
    /// Change this client's stream settings.
    SetStream(pb::StreamSettings),
    /// Send a request whose reply comes back as a [`Reply`] with this tag.
    Request(u64, Box<Body>),
}

/// A live connection; dropping it disconnects.
pub struct Connection {
    addr: String,
    shared: Arc<Mutex<Shared>>,
    commands: mpsc::Sender<Command>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Connection {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Connection {
    /// Starts connecting to `addr` on `runtime` with the robot's `token` (empty: watch only);
    /// `repaint` is called whenever there is news.
    pub fn start(
        runtime: &tokio::runtime::Handle,
        addr: String,
        client_name: String,
        token: String,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        let shared = Arc::new(Mutex::new(Shared {
            status: Status::Connecting,
            welcome: None,
            latest: None,
            link: LinkStats::default(),
            replies: Vec::new(),
            clock: ClockSync::default(),
            events: Default::default(),
        }));
        let (tx, rx) = mpsc::channel(16);
        let task_shared = shared.clone();
        let task_addr = addr.clone();
        let task = runtime.spawn(async move {
            let repaint = Arc::new(repaint);
            let reason = match run(&task_addr, &client_name, &token, &task_shared, rx, repaint.clone()).await {
                Ok(()) => "disconnected".to_string(),
                Err(e) => e,
            };
            tracing::info!("{task_addr}: {reason}");
            lock(&task_shared).status = Status::Closed(reason);
            repaint();
        });
        Self { addr, shared, commands: tx, task }
    }

    /// The address this connection was made to.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// Current status.
    pub fn status(&self) -> Status {
        lock(&self.shared).status.clone()
    }

    /// The server's Welcome, once connected.
    pub fn welcome(&self) -> Option<pb::Welcome> {
        lock(&self.shared).welcome.clone()
    }

    /// Takes the newest decoded frame, if one arrived since the last call.
    pub fn take_frame(&self) -> Option<DecodedFrame> {
        lock(&self.shared).latest.take()
    }

    /// Client-side link measurements.
    pub fn link_stats(&self) -> LinkStats {
        lock(&self.shared).link.clone()
    }

    /// Queues a request; false if the connection is gone or its queue is full.
    pub fn send(&self, cmd: Command) -> bool {
        self.commands.try_send(cmd).is_ok()
    }

    /// The server's last few events (newest last) and the one to alert the user to, if any.
    pub fn events(&self) -> (Vec<pb::EventRecord>, Option<pb::EventRecord>) {
        let s = lock(&self.shared);
        (s.events.iter().cloned().collect(), alert(&s.events).cloned())
    }

    /// Replies that arrived since the last call, in arrival order.
    pub fn take_replies(&self) -> Vec<Reply> {
        std::mem::take(&mut lock(&self.shared).replies)
    }
}

fn lock(m: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

async fn run(
    addr: &str,
    name: &str,
    token: &str,
    shared: &Arc<Mutex<Shared>>,
    mut commands: mpsc::Receiver<Command>,
    repaint: Arc<impl Fn() + Send + Sync + 'static>,
) -> Result<(), String> {
    let client =
        Client::connect_with_token(addr, name, token, None, CONNECT_TIMEOUT).await.map_err(|e| e.to_string())?;
    let welcome = client.welcome().clone();
    let colours = class_colours(&welcome);
    {
        let mut s = lock(shared);
        s.status = Status::Connected;
        s.welcome = Some(welcome);
    }
    repaint();
    let (mut sender, mut receiver) = client.into_parts();
    let (raw_tx, raw_rx) = tokio::sync::watch::channel(None);
    let _decoder = AbortOnDrop(tokio::spawn(decode_loop(raw_rx, colours, shared.clone(), repaint.clone())));
    let mut window: std::collections::VecDeque<(Instant, usize)> = Default::default();
    let mut frames = 0u64;
    let mut tags: std::collections::HashMap<u64, u64> = Default::default();
    // Ping every 2 s: the round trip, and the robot's clock against ours for latency.
    let mut ping = tokio::time::interval(Duration::from_secs(2));
    loop {
        tokio::select! {
            _ = ping.tick() => {
                sender.send(Body::Ping(pb::Ping { client_time_us: now_us() })).await.map_err(|e| e.to_string())?;
            }
            cmd = commands.recv() => match cmd {
                None => return Ok(()),
                Some(Command::SetStream(s)) => {
                    sender
                        .send(Body::SetStreamSettings(pb::SetStreamSettings { settings: Some(s) }))
                        .await
                        .map_err(|e| e.to_string())?;
                }
                Some(Command::Request(tag, body)) => {
                    let id = sender.send(*body).await.map_err(|e| e.to_string())?;
                    tags.insert(id, tag);
                }
            },
            msg = receiver.next_message() => {
                let env = msg.map_err(|e| e.to_string())?;
                match env.body {
                    Some(Body::Frame(f)) => {
                        let now = Instant::now();
                        window.push_back((now, prost::Message::encoded_len(&f)));
                        while window.front().is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(1)) {
                            window.pop_front();
                        }
                        frames += 1;
                        let mut s = lock(shared);
                        let rtt_ms = s.clock.rtt_us().map(|r| r as f64 / 1000.0);
                        s.link = LinkStats {
                            fps: window.len() as f64,
                            bytes_per_s: window.iter().map(|(_, b)| *b as f64).sum(),
                            frames,
                            rtt_ms,
                        };
                        drop(s);
                        // Newest wins: if decoding lags, the older undecoded frame is dropped
                        // here instead of piling up in the socket as latency.
                        raw_tx.send_replace(Some(f));
                    }
                    Some(Body::Event(e)) => {
                        tracing::info!("server event {} at frame {}: {}", e.kind, e.frame_number, e.message);
                        let mut s = lock(shared);
                        s.events.push_back(e);
                        while s.events.len() > KEPT_EVENTS {
                            s.events.pop_front();
                        }
                        drop(s);
                        repaint();
                    }
                    Some(Body::Pong(p)) if !tags.contains_key(&env.request_id) => {
                        lock(shared).clock.add(p.client_time_us, p.server_time_us, now_us());
                    }
                    Some(body) => {
                        let tag = tags.remove(&env.request_id);
                        if tag.is_none() && let Body::Error(e) = &body {
                            tracing::warn!("server: {}", describe_error(e));
                        }
                        if tag.is_some() || matches!(body, Body::Error(_)) {
                            lock(shared).replies.push(Reply { tag: tag.unwrap_or(0), body });
                            repaint();
                        }
                    }
                    None => {}
                }
            }
        }
    }
}

/// Aborts a task when dropped, so the decoder never outlives its connection.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Decodes the newest received frame whenever one arrives, off the UI thread.
async fn decode_loop(
    mut raw: tokio::sync::watch::Receiver<Option<pb::Frame>>,
    colours: Vec<(u32, Color32)>,
    shared: Arc<Mutex<Shared>>,
    repaint: Arc<impl Fn() + Send + Sync + 'static>,
) {
    while raw.changed().await.is_ok() {
        let Some(frame) = raw.borrow_and_update().clone() else { continue };
        let colours = colours.clone();
        let clock = lock(&shared).clock.clone();
        // Decoding a 791x711 JPEG and its masks takes milliseconds: never on the UI thread.
        match tokio::task::spawn_blocking(move || decode_frame(frame, &colours, &clock)).await {
            Ok(Ok(d)) => lock(&shared).latest = Some(d),
            Ok(Err(e)) => tracing::warn!("skipping frame: {e}"),
            Err(_) => return,
        }
        repaint();
    }
}

/// Each class's display colour, by class id, as the robot names it.
pub fn class_colours(welcome: &pb::Welcome) -> Vec<(u32, Color32)> {
    welcome
        .classes
        .iter()
        .map(|c| (c.id, Color32::from_rgb((c.rgb >> 16) as u8, (c.rgb >> 8) as u8, c.rgb as u8)))
        .collect()
}

/// Decodes a frame's JPEG and masks into egui images; `clock` relates the robot's capture
/// timestamp to our clock for the latency.
pub fn decode_frame(f: pb::Frame, colours: &[(u32, Color32)], clock: &ClockSync) -> Result<DecodedFrame, String> {
    let (w, h) = (f.width as usize, f.height as usize);
    let (image, rgb) = if f.jpeg.is_empty() {
        (ColorImage::filled([w.max(1), h.max(1)], Color32::BLACK), RgbImage::new(0, 0))
    } else {
        let rgb = default_codec().decode(&f.jpeg).map_err(|e| format!("frame {}: {e}", f.frame_number))?;
        (ColorImage::from_rgb([rgb.width as usize, rgb.height as usize], &rgb.data), rgb)
    };
    let mut masks = Vec::new();
    for m in &f.masks {
        let bytes = omicam_protocol::mask::decode_mask(&m.zlib, m.width, m.height)
            .map_err(|e| format!("frame {} mask {}: {e}", f.frame_number, m.class_id))?;
        let colour = colours.iter().find(|(id, _)| *id == m.class_id).map_or(Color32::WHITE, |(_, c)| *c);
        let pixels = bytes.iter().map(|&v| if v != 0 { colour } else { Color32::TRANSPARENT }).collect();
        masks.push((m.class_id, ColorImage::new([m.width as usize, m.height as usize], pixels)));
    }
    let crop_w = f.crop.as_ref().map_or(f.width, |c| c.width).max(1);
    Ok(DecodedFrame {
        frame_number: f.frame_number,
        image,
        masks,
        detections: f.detections,
        stats: f.stats.unwrap_or_default(),
        mirror: [f.mirror_centre_x, f.mirror_centre_y, f.mirror_radius_px],
        latency_ms: clock.since_server_time(f.capture_timestamp_us, now_us()) as f64 / 1000.0,
        scale: f.width as f32 / crop_w as f32,
        rgb: Arc::new(rgb),
        localisation: f.localisation,
        crop: (f.crop.unwrap_or_default(), [f.source_width, f.source_height]),
        capture_us: f.capture_timestamp_us,
        config_generation: f.config_generation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: &str, message: &str) -> pb::EventRecord {
        pb::EventRecord { kind: kind.into(), message: message.into(), ..Default::default() }
    }

    #[test]
    fn a_camera_loss_alerts_until_the_camera_is_back_and_a_clean_stop_never_does() {
        let mut events: std::collections::VecDeque<_> = [event("config_saved", "omicam.toml")].into();
        assert!(alert(&events).is_none());
        events.push_back(event("camera_lost", "reading frames/0001.jpg: No such file"));
        events.push_back(event("config_saved", "omicam.toml"));
        assert_eq!(alert(&events).map(|e| e.message.as_str()), Some("reading frames/0001.jpg: No such file"));
        events.push_back(event("camera_back", "3 images"));
        assert!(alert(&events).is_none(), "the camera came back");
        events.push_back(event("recording_stopped", ""));
        assert!(alert(&events).is_none(), "stopped by the user");
        events.push_back(event("recording_stopped", "recording r.mcap: No space left on device"));
        assert_eq!(alert(&events).map(|e| e.kind.as_str()), Some("recording_stopped"));
        events.push_back(event("step_failed", "index out of bounds; reverted"));
        assert_eq!(alert(&events).map(|e| e.kind.as_str()), Some("step_failed"));
        events.push_back(event("recording_started", "s.mcap"));
        assert!(alert(&events).is_none(), "a new recording runs, and the failed step was not the last event");
        events.push_back(event("camera_lost", "the camera source panicked: driver"));
        events.push_back(event("camera_back", "v4l2"));
        events.push_back(event("camera_lost", "timeout"));
        assert_eq!(alert(&events).map(|e| e.message.as_str()), Some("timeout"), "the newest loss counts");
    }
}

//! One client: handshake, then frames out and requests in, until it leaves or misbehaves.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use omicam_protocol::pb::{self, Envelope, envelope::Body};
use omicam_protocol::{EnvelopeCodec, PROTOCOL_VERSION, body_name};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio_util::codec::Framed;
use tokio_util::sync::CancellationToken;

use super::encode::{EncodeCache, StreamParams, encode_frame};
use crate::config::{FieldProblem, parse_hex_colour};
use crate::config_edit::EditError;
use crate::coords::{OdometryDelta, Pose};
use crate::core::{CoreCommand, CoreHandle, ProcessedFrame, now_us};

/// Kernel send buffer per client: about four default frames.
const SEND_BUFFER_BYTES: usize = 128 * 1024;
/// How long a client may take to say Hello.
const HELLO_TIMEOUT: Duration = Duration::from_secs(5);
/// A client whose socket accepts nothing for this long is dropped (it holds no one else up).
const STALL_TIMEOUT: Duration = Duration::from_secs(20);

/// Why a connection ended.
#[derive(Debug, thiserror::Error)]
pub enum ConnectionError {
    /// The client sent bytes that are not our protocol.
    #[error("protocol error: {0}")]
    Codec(#[from] omicam_protocol::CodecError),
    /// The client broke the handshake rules.
    #[error("handshake: {0}")]
    Handshake(String),
    /// The client stopped reading for too long.
    #[error("client stalled for {0:?}")]
    Stalled(Duration),
}

/// Shared by all connections of one server.
#[derive(Default)]
pub struct Shared {
    /// Encoded payloads shared across clients.
    pub cache: EncodeCache,
    /// Number of connected clients.
    pub clients: std::sync::atomic::AtomicU32,
    /// Token that state-changing requests need.
    pub token: String,
}

fn error_env(request_id: u64, code: pb::ErrorCode, message: String) -> Envelope {
    Envelope { request_id, body: Some(error_body(code, message)) }
}

/// Sends an error and closes; used when a client is refused before its handshake.
pub async fn refuse(stream: TcpStream, message: String) {
    let mut framed = Framed::new(stream, EnvelopeCodec::default());
    let _ = tokio::time::timeout(Duration::from_secs(1), framed.send(error_env(0, pb::ErrorCode::BadRequest, message)))
        .await;
}

/// Serves one client until it disconnects, errs, or the server shuts down.
pub async fn serve_client(
    stream: TcpStream,
    peer: SocketAddr,
    core: CoreHandle,
    shared: Arc<Shared>,
    shutdown: CancellationToken,
) -> Result<(), ConnectionError> {
    let _ = stream.set_nodelay(true);
    // A small send buffer makes a slow client drop frames within a few frames instead of
    // queueing seconds of them in the kernel as latency (Linux doubles the value).
    let _ = socket2::SockRef::from(&stream).set_send_buffer_size(SEND_BUFFER_BYTES);
    let mut framed = Framed::new(stream, EnvelopeCodec::default());
    let hello_env = match tokio::time::timeout(HELLO_TIMEOUT, framed.next()).await {
        Err(_) => {
            return Err(ConnectionError::Handshake(format!("no Hello within {HELLO_TIMEOUT:?}")));
        }
        Ok(None) => return Ok(()),
        Ok(Some(r)) => r?,
    };
    let request_id = hello_env.request_id;
    let hello = match hello_env.body {
        Some(Body::Hello(h)) => h,
        other => {
            let msg = format!("expected Hello as the first message, got {}", body_name(other.as_ref()));
            let _ = framed.send(error_env(request_id, pb::ErrorCode::BadRequest, msg.clone())).await;
            return Err(ConnectionError::Handshake(msg));
        }
    };
    if hello.protocol_version != PROTOCOL_VERSION {
        let msg = format!(
            "client `{}` speaks protocol version {}, this server (omicam {}) speaks version {}",
            hello.client_name,
            hello.protocol_version,
            env!("CARGO_PKG_VERSION"),
            PROTOCOL_VERSION
        );
        let _ = framed.send(error_env(request_id, pb::ErrorCode::VersionMismatch, msg.clone())).await;
        return Err(ConnectionError::Handshake(msg));
    }
    let authorised = crate::token::matches(&hello.token, &shared.token);
    let cfg = core.config.get();
    let class_count = cfg.vision.classes.len();
    let mut params = StreamParams::from_config(&cfg);
    if let Some(req) = &hello.stream {
        match params.merged(req, class_count) {
            Ok(p) => params = p,
            Err(problems) => {
                let env = Envelope { request_id, body: Some(invalid("invalid stream settings in Hello", problems)) };
                let _ = framed.send(env).await;
                return Err(ConnectionError::Handshake("invalid stream settings".into()));
            }
        }
    }
    let welcome = pb::Welcome {
        server_version: env!("CARGO_PKG_VERSION").to_string(),
        protocol_version: PROTOCOL_VERSION,
        capabilities: [
            "frames",
            "masks",
            "detections",
            "stream_settings",
            "localisation",
            "config",
            if authorised { "control" } else { "watch_only" },
        ]
        .map(String::from)
        .to_vec(),
        // The running document, with the file's comments.
        config_toml: core.config.read(|e| e.text()),
        robot_name: cfg.server.robot_name.clone(),
        classes: cfg
            .vision
            .classes
            .iter()
            .enumerate()
            .map(|(i, c)| pb::ClassInfo {
                id: i as u32,
                name: c.name.clone(),
                rgb: parse_hex_colour(&c.colour).unwrap_or(0xFF_FF_FF),
            })
            .collect(),
        stream: Some(params.to_pb()),
    };
    framed.send(Envelope { request_id, body: Some(Body::Welcome(welcome)) }).await?;
    tracing::info!(
        "{peer}: `{}` connected ({})",
        hello.client_name,
        if authorised { "with the token: may change the robot" } else { "without the token: may only watch" }
    );
    let client_name = hello.client_name.clone();

    let (mut sink, mut source) = framed.split();
    let (reply_tx, mut reply_rx) = mpsc::channel::<Envelope>(32);
    let (params_tx, mut params_rx) = watch::channel(params.clone());
    let handle = core.clone();
    let reader_shutdown = shutdown.child_token();
    // Reader: turns requests into replies and settings changes; ends the connection on garbage.
    let reader = {
        let reader_shutdown = reader_shutdown.clone();
        tokio::spawn(async move {
            loop {
                let env = tokio::select! {
                    _ = reader_shutdown.cancelled() => return Ok(()),
                    next = source.next() => match next {
                        None => return Ok(()),
                        Some(Err(e)) => return Err(ConnectionError::from(e)),
                        Some(Ok(env)) => env,
                    },
                };
                let changes_robot = matches!(
                    env.body,
                    Some(
                        Body::SetConfig(_)
                            | Body::SaveConfig(_)
                            | Body::ReloadConfig(_)
                            | Body::RevertConfig(_)
                            | Body::SetPaused(_)
                            | Body::SaveProfile(_)
                            | Body::LoadProfile(_)
                            | Body::SetPose(_)
                            | Body::Odometry(_)
                    )
                );
                if changes_robot && !authorised {
                    let what = body_name(env.body.as_ref());
                    tracing::warn!("{peer}: `{client_name}` refused {what}: no valid token");
                    let reply = error_body(
                        pb::ErrorCode::Unauthorised,
                        format!(
                            "{what} changes the robot and needs its token: connect with the token that \
                             `omicam serve` printed at start (stored in omicam.token next to its config)"
                        ),
                    );
                    if reply_tx.send(Envelope { request_id: env.request_id, body: Some(reply) }).await.is_err() {
                        return Ok(());
                    }
                    continue;
                }
                let reply = match env.body {
                    Some(Body::GetConfig(g)) => get_config(&handle, &g.key),
                    Some(Body::GetPixels(g)) => get_pixels(&handle, &g),
                    Some(Body::SetConfig(s)) => {
                        let edits: Vec<(String, String)> = s.edits.into_iter().map(|e| (e.key, e.value_toml)).collect();
                        edit_config(&handle, move |e| e.set(&edits).map(Some)).await
                    }
                    Some(Body::SaveConfig(_)) => edit_config(&handle, |e| e.save().map(|_| None)).await,
                    Some(Body::ReloadConfig(_)) => edit_config(&handle, |e| e.reload().map(Some)).await,
                    Some(Body::RevertConfig(_)) => edit_config(&handle, |e| e.revert().map(Some)).await,
                    Some(Body::ListProfiles(_)) => match handle.config.read(crate::profiles::list) {
                        Ok(names) => Body::ProfileList(pb::ProfileList { names }),
                        Err(e) => edit_error(e),
                    },
                    Some(Body::DiffProfiles(d)) => match handle.config.read(|e| crate::profiles::diff(e, &d.a, &d.b)) {
                        Ok(lines) => Body::ProfileDiff(pb::ProfileDiff { lines }),
                        Err(e) => edit_error(e),
                    },
                    Some(Body::SaveProfile(p)) => {
                        edit_config(&handle, |e| crate::profiles::save_as(e, &p.name).map(|_| None)).await
                    }
                    Some(Body::LoadProfile(p)) => {
                        edit_config(&handle, |e| crate::profiles::load(e, &p.name).map(Some)).await
                    }
                    Some(Body::SetPaused(p)) => {
                        tracing::info!("{peer}: processing {}", if p.paused { "paused" } else { "resumed" });
                        set_paused(&handle, p.paused).await
                    }
                    Some(Body::SetStreamSettings(s)) => {
                        let current = params_tx.borrow().clone();
                        match current.merged(&s.settings.unwrap_or_default(), class_count) {
                            Ok(next) => {
                                params_tx.send_replace(next);
                                ack(0, 0)
                            }
                            Err(problems) => invalid("stream settings refused; nothing changed", problems),
                        }
                    }
                    Some(Body::Ping(p)) => {
                        Body::Pong(pb::Pong { client_time_us: p.client_time_us, server_time_us: now_us() })
                    }
                    Some(Body::Odometry(o)) => odometry(&handle.commands, &o),
                    Some(Body::SetPose(p)) => set_pose(&handle.commands, p).await,
                    other => error_body(
                        pb::ErrorCode::BadRequest,
                        format!("{} is not a request this server accepts", body_name(other.as_ref())),
                    ),
                };
                if reply_tx.send(Envelope { request_id: env.request_id, body: Some(reply) }).await.is_err() {
                    return Ok(());
                }
            }
        })
    };

    let mut frames = core.frames.clone();
    frames.mark_changed();
    let mut out = FrameOut::default();
    let result = loop {
        let deferred = out.pacer.deferred();
        tokio::select! {
            _ = shutdown.cancelled() => break Ok(()),
            reply = reply_rx.recv() => match reply {
                None => break Ok(()), // reader ended: client closed or sent garbage
                Some(env) => {
                    if let Err(e) = send_with_timeout(&mut sink, env).await {
                        break Err(e);
                    }
                }
            },
            changed = frames.changed() => {
                if changed.is_err() {
                    break Ok(()); // core stopped
                }
                let Some(frame) = frames.borrow_and_update().clone() else { continue };
                let params = params_rx.borrow_and_update().clone();
                if out.pacer.admit(Instant::now(), params.max_fps)
                    && let Err(e) = out.send(&mut sink, &frame, &params, &shared).await
                {
                    break Err(e);
                }
            },
            // A frame held back by the rate limit goes out when its turn comes, unless a newer
            // one already went: the newest frame always reaches the client, even when it is the
            // last (a paused robot's held frame).
            _ = tokio::time::sleep_until(deferred.unwrap_or_else(Instant::now).into()), if deferred.is_some() => {
                out.pacer.resume();
                let Some(frame) = frames.borrow_and_update().clone() else { continue };
                let params = params_rx.borrow_and_update().clone();
                if out.last_sent != Some(frame.frame_number)
                    && out.pacer.admit(Instant::now(), params.max_fps)
                    && let Err(e) = out.send(&mut sink, &frame, &params, &shared).await
                {
                    break Err(e);
                }
            }
        }
    };
    reader_shutdown.cancel();
    let reader_result = reader.await.unwrap_or(Ok(()));
    result.and(reader_result)
}

/// A client's outgoing frames: what went, what was skipped, the bytes of the last second.
#[derive(Default)]
struct FrameOut {
    pacer: Pacer,
    last_sent: Option<u64>,
    dropped: u64,
    sent_window: VecDeque<(Instant, usize)>,
}

impl FrameOut {
    /// Encodes `frame` for this client (off the runtime) and sends it with its link stats.
    async fn send<S>(
        &mut self,
        sink: &mut S,
        frame: &Arc<ProcessedFrame>,
        params: &StreamParams,
        shared: &Arc<Shared>,
    ) -> Result<(), ConnectionError>
    where
        S: futures_util::Sink<Envelope, Error = omicam_protocol::CodecError> + Unpin,
    {
        if let Some(n) = self.last_sent {
            self.dropped += frame.frame_number.saturating_sub(n + 1);
        }
        let (shared_enc, encode_params, encode_frame_ref) = (shared.clone(), params.clone(), frame.clone());
        let Ok(mut msg) =
            tokio::task::spawn_blocking(move || encode_frame(&encode_frame_ref, &encode_params, &shared_enc.cache))
                .await
        else {
            return Ok(()); // the runtime is shutting down
        };
        let now = Instant::now();
        while self.sent_window.front().is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(1)) {
            self.sent_window.pop_front();
        }
        let bytes: usize = self.sent_window.iter().map(|(_, b)| b).sum();
        if let Some(stats) = msg.stats.as_mut() {
            stats.bytes_per_s = bytes as u64;
            stats.sent_fps = self.sent_window.len() as f32;
            stats.dropped_frames = self.dropped;
            stats.clients = shared.clients.load(std::sync::atomic::Ordering::Relaxed);
        }
        msg.sent_timestamp_us = now_us();
        let env = Envelope { request_id: 0, body: Some(Body::Frame(msg)) };
        let len = prost::Message::encoded_len(&env);
        send_with_timeout(sink, env).await?;
        self.sent_window.push_back((now, len));
        self.last_sent = Some(frame.frame_number);
        Ok(())
    }
}

/// A client's frame rate limit as a virtual schedule (GCRA): a frame may go when the schedule
/// is at most one period ahead, so frames that arrive with jitter at the allowed rate all go,
/// the long-run rate stays under the limit, and a frame that may not go yet is deferred, not
/// dropped.
#[derive(Debug, Default)]
struct Pacer {
    /// When the next frame is due on the schedule.
    due: Option<Instant>,
    /// Set while a frame waits for its turn: when it may go.
    waiting: Option<Instant>,
}

impl Pacer {
    /// Whether a frame arriving at `now` may go now (and books its slot); if not, it waits.
    fn admit(&mut self, now: Instant, max_fps: f32) -> bool {
        if !(max_fps > 0.0 && max_fps.is_finite()) {
            return true;
        }
        if self.waiting.is_some() {
            return false;
        }
        let period = Duration::from_secs_f64(1.0 / f64::from(max_fps));
        let due = self.due.unwrap_or(now);
        let allowed = due.checked_sub(period).unwrap_or(now);
        if now < allowed {
            self.waiting = Some(allowed);
            return false;
        }
        self.due = Some(due.max(now) + period);
        true
    }

    /// When a waiting frame may go, if one waits.
    fn deferred(&self) -> Option<Instant> {
        self.waiting
    }

    /// The waiting frame's turn has come.
    fn resume(&mut self) {
        self.waiting = None;
    }
}

fn get_config(core: &CoreHandle, key: &str) -> Body {
    let generation = core.config.generation();
    core.config.read(|e| {
        let text = if key.is_empty() { Ok(e.text()) } else { e.get(key) };
        match text {
            Ok(toml) => Body::ConfigReply(pb::ConfigReply {
                toml,
                dirty: e.dirty(),
                path: e.path().map(|p| p.display().to_string()).unwrap_or_default(),
                generation,
                key: key.to_string(),
            }),
            Err(p) => invalid("GetConfig refused", vec![p]),
        }
    })
}

fn get_pixels(core: &CoreHandle, g: &pb::GetPixels) -> Body {
    let frame = if g.frame_number == 0 { core.frames.borrow().clone() } else { core.recent.get(g.frame_number) };
    if frame.is_none() && core.recent.span().is_none() {
        return error_body(pb::ErrorCode::BadRequest, "no frame has been processed yet".into());
    }
    let Some(frame) = frame else {
        let held = core.recent.span().map_or("none".to_string(), |(a, b)| format!("{a} to {b}"));
        let problem = FieldProblem {
            field: "frame_number".into(),
            reason: format!("frame {} is not held (held: {held}); pause to sample a moving scene", g.frame_number),
        };
        return invalid("GetPixels refused", vec![problem]);
    };
    match super::pixels::pixels_of(&frame.vision.view, frame.frame_number, g.rect.as_ref(), g.max_pixels) {
        Ok(p) => Body::Pixels(p),
        Err(problems) => invalid("GetPixels refused", problems),
    }
}

/// Runs an editor operation; a changed config is acknowledged with the first frame that used it.
async fn edit_config(
    core: &CoreHandle,
    op: impl FnOnce(&mut crate::config_edit::ConfigEditor) -> Result<Option<crate::config::Config>, EditError>,
) -> Body {
    let arrived_after_frame = core.frames.borrow().as_ref().map_or(0, |f| f.frame_number);
    match core.config.edit(op) {
        Ok(None) => ack(0, arrived_after_frame),
        Ok(Some(generation)) => {
            tracing::info!("config generation {generation} in force");
            let mut frames = core.frames.clone();
            let wait = frames.wait_for(|f| f.as_ref().is_some_and(|f| f.config_generation >= generation));
            // Paused or a stalled camera: the change is in force, but no frame has used it yet.
            let frame = match tokio::time::timeout(Duration::from_secs(5), wait).await {
                Ok(Ok(f)) => f.as_ref().map_or(0, |f| f.frame_number),
                _ => 0,
            };
            ack(frame, arrived_after_frame)
        }
        Err(e) => edit_error(e),
    }
}

fn edit_error(e: EditError) -> Body {
    match e {
        EditError::Refused(problems) => invalid("config change refused; nothing changed", problems),
        EditError::Load(_) => error_body(pb::ErrorCode::InvalidValue, e.to_string()),
        _ => error_body(pb::ErrorCode::Internal, e.to_string()),
    }
}

fn invalid(message: &str, problems: Vec<FieldProblem>) -> Body {
    Body::Error(pb::Error {
        code: pb::ErrorCode::InvalidValue as i32,
        message: message.into(),
        fields: problems.into_iter().map(|p| pb::FieldError { field: p.field, reason: p.reason }).collect(),
    })
}

fn problem(field: &str, reason: String) -> FieldProblem {
    FieldProblem { field: field.to_string(), reason }
}

fn non_finite(names_values: &[(&str, f32)]) -> Vec<FieldProblem> {
    names_values
        .iter()
        .filter(|(_, v)| !v.is_finite())
        .map(|(n, v)| problem(n, format!("expected a finite number, got {v}")))
        .collect()
}

fn odometry(commands: &std::sync::mpsc::Sender<CoreCommand>, o: &pb::Odometry) -> Body {
    let mut bad = non_finite(&[("forward_cm", o.forward_cm), ("left_cm", o.left_cm), ("turn_deg", o.turn_deg)]);
    if o.has_imu {
        bad.extend(non_finite(&[("imu_heading_deg", o.imu_heading_deg)]));
    }
    if !bad.is_empty() {
        return invalid("Odometry refused; nothing changed", bad);
    }
    let delta = OdometryDelta {
        forward_cm: f64::from(o.forward_cm),
        left_cm: f64::from(o.left_cm),
        heading_deg: f64::from(o.turn_deg),
    };
    let imu_heading_deg = o.has_imu.then_some(f64::from(o.imu_heading_deg));
    if commands.send(CoreCommand::Odometry { delta, imu_heading_deg }).is_err() {
        return internal("the frame loop has stopped");
    }
    ack(0, 0)
}

async fn set_pose(commands: &std::sync::mpsc::Sender<CoreCommand>, req: pb::SetPose) -> Body {
    let Some(p) = req.pose else {
        return invalid("SetPose refused", vec![problem("pose", "expected a pose".into())]);
    };
    let bad = non_finite(&[("pose.x_cm", p.x_cm), ("pose.y_cm", p.y_cm), ("pose.heading_deg", p.heading_deg)]);
    if !bad.is_empty() {
        return invalid("SetPose refused; nothing changed", bad);
    }
    let pose = Pose { x_cm: f64::from(p.x_cm), y_cm: f64::from(p.y_cm), heading_deg: f64::from(p.heading_deg) };
    let (reply, applied) = tokio::sync::oneshot::channel();
    if commands.send(CoreCommand::SetPose { pose, reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), applied).await {
        Ok(Ok(frame)) => ack(frame, 0),
        Ok(Err(_)) => internal("the localiser is off (localisation.enabled = false): no pose to set"),
        Err(_) => internal("no frame was processed within 5 s (is the camera delivering?)"),
    }
}

/// Pauses or resumes; a pause is answered once the frame loop holds its frame, naming it, so a
/// client can wait until that frame is the one on its screen.
async fn set_paused(core: &CoreHandle, paused: bool) -> Body {
    core.paused.store(paused, std::sync::atomic::Ordering::Release);
    if !paused {
        return ack(0, 0);
    }
    let (reply, held) = tokio::sync::oneshot::channel();
    if core.commands.send(CoreCommand::Paused { reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), held).await {
        Ok(Ok(held_frame)) => Body::Ack(pb::Ack { held_frame, ..Default::default() }),
        Ok(Err(_)) => ack(0, 0), // resumed by another client before the pause took effect
        Err(_) => internal("the frame loop did not pause within 5 s (is it stuck on the camera?)"),
    }
}

fn internal(message: &str) -> Body {
    error_body(pb::ErrorCode::Internal, message.into())
}

fn error_body(code: pb::ErrorCode, message: String) -> Body {
    Body::Error(pb::Error { code: code as i32, message, fields: vec![] })
}

fn ack(effective_frame: u64, arrived_after_frame: u64) -> Body {
    Body::Ack(pb::Ack { effective_frame, arrived_after_frame, held_frame: 0 })
}

async fn send_with_timeout<S>(sink: &mut S, env: Envelope) -> Result<(), ConnectionError>
where
    S: futures_util::Sink<Envelope, Error = omicam_protocol::CodecError> + Unpin,
{
    match tokio::time::timeout(STALL_TIMEOUT, sink.send(env)).await {
        Err(_) => Err(ConnectionError::Stalled(STALL_TIMEOUT)),
        Ok(r) => Ok(r?),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds frames arriving at `arrivals_ms` through a pacer at `max_fps`, sending a deferred
    /// frame at its turn as the connection does; returns the times frames went out.
    fn run(arrivals_ms: &[u64], max_fps: f32) -> Vec<(u64, usize)> {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut pacer = Pacer::default();
        let mut sent = Vec::new();
        let mut newest = None;
        let mut last_sent = None;
        let mut events: Vec<u64> = arrivals_ms.to_vec();
        let horizon = arrivals_ms.last().copied().unwrap_or(0) + 1000;
        let mut now = 0;
        while now <= horizon {
            if let Some(w) = pacer.deferred()
                && w <= at(now)
            {
                pacer.resume();
                if let Some(i) = newest
                    && last_sent != Some(i)
                    && pacer.admit(at(now), max_fps)
                {
                    sent.push((now, i));
                    last_sent = Some(i);
                }
            }
            if let Some(pos) = events.iter().position(|&e| e == now) {
                events[pos] = u64::MAX;
                let i = arrivals_ms.iter().position(|&a| a == now).unwrap_or(0);
                newest = Some(i);
                if pacer.admit(at(now), max_fps) {
                    sent.push((now, i));
                    last_sent = Some(i);
                }
            }
            now += 1;
        }
        sent
    }

    #[test]
    fn frames_with_jitter_at_the_allowed_rate_all_go() {
        // 30 fps with a frame 20 ms late and the next one catching up.
        let arrivals = [0, 33, 67, 120, 134, 167, 200, 233, 267, 300];
        let sent = run(&arrivals, 30.0);
        assert_eq!(sent.iter().map(|s| s.1).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>(), "{sent:?}");
    }

    #[test]
    fn a_faster_camera_is_held_to_the_limit_and_the_last_frame_always_goes() {
        // 100 fps for a second into a 10 fps client, then the camera stops (a pause).
        let arrivals: Vec<u64> = (0..100).map(|i| i * 10 + 3).collect();
        let sent = run(&arrivals, 10.0);
        assert!(sent.len() <= 12, "about 10 a second plus one burst: {}", sent.len());
        assert!(sent.len() >= 10, "{}", sent.len());
        for w in sent.windows(3) {
            assert!(w[2].0 - w[0].0 >= 100, "never three within one period: {sent:?}");
        }
        assert_eq!(sent.last().map(|s| s.1), Some(99), "the newest frame reaches the client: {sent:?}");
    }

    #[test]
    fn no_limit_sends_everything() {
        let arrivals: Vec<u64> = (0..50).collect();
        assert_eq!(run(&arrivals, 0.0).len(), 50);
    }
}

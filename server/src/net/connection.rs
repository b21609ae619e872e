//! One client: handshake, then frames out and requests in, until it leaves or misbehaves.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use omicam_protocol::pb::{self, Envelope, envelope::Body};
use omicam_protocol::{EnvelopeCodec, PROTOCOL_VERSION, body_name};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio_util::codec::Framed;
use tokio_util::sync::CancellationToken;

use super::encode::{EncodeCache, StreamParams, encode_frame};
use super::handlers::{self, Authorised, Context, Outcome, error_body, invalid};
use super::pacer::Pacer;
use crate::config::parse_hex_colour;
use crate::core::{CoreHandle, PublishedFrame, now_us};

/// Kernel send buffer per client: about four default frames.
const SEND_BUFFER_BYTES: usize = 128 * 1024;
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
pub struct Shared {
    /// Encoded payloads shared across clients.
    pub cache: EncodeCache,
    /// Who holds a connection, and how much they may send.
    pub admission: Arc<super::admission::Admission>,
    /// Token that state-changing requests need.
    pub token: String,
    /// The encode time the streams of clients without the token may take, all together.
    pub watcher_encodes: super::ComputeBudget,
}

impl Default for Shared {
    fn default() -> Self {
        Self {
            cache: EncodeCache::default(),
            admission: Arc::default(),
            token: String::new(),
            watcher_encodes: super::ComputeBudget::for_watcher_streams(),
        }
    }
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
    pending: super::admission::PendingSlot,
) -> Result<(), ConnectionError> {
    use super::admission::{CONTROL_BYTES, PRE_HELLO_BYTES, WATCHER_BYTES, loggable};
    let _ = stream.set_nodelay(true);
    // A small send buffer makes a slow client drop frames within a few frames instead of
    // queueing seconds of them in the kernel as latency (Linux doubles the value).
    let _ = socket2::SockRef::from(&stream).set_send_buffer_size(SEND_BUFFER_BYTES);
    let mut framed = Framed::new(stream, EnvelopeCodec::default());
    framed.codec_mut().set_max_decode_bytes(PRE_HELLO_BYTES);
    let Some((client, _slot)) = handshake(&mut framed, &core, &shared, peer).await? else { return Ok(()) };
    drop(pending);
    framed.codec_mut().set_max_decode_bytes(if client.authorised.is_some() { CONTROL_BYTES } else { WATCHER_BYTES });
    tracing::info!(
        "{peer}: `{}` connected ({})",
        loggable(&client.name),
        if client.authorised.is_some() {
            "with the token: may change the robot"
        } else {
            "without the token: may only watch"
        }
    );
    let (sink, source) = framed.split();
    let (reply_tx, reply_rx) = mpsc::channel::<Envelope>(32);
    let (params_tx, params_rx) = watch::channel(client.params.clone());
    let reader_shutdown = shutdown.child_token();
    let with_token = client.authorised.is_some();
    let reader =
        tokio::spawn(answer_requests(source, reply_tx, params_tx, core.clone(), client, peer, reader_shutdown.clone()));
    let result = stream_frames(sink, reply_rx, params_rx, &core, &shared, with_token, &shutdown).await;
    reader_shutdown.cancel();
    let reader_result = reader.await.unwrap_or(Ok(()));
    result.and(reader_result)
}

/// A client that completed its handshake.
struct Client {
    name: String,
    authorised: Option<Authorised>,
    params: StreamParams,
    class_count: usize,
}

/// Reads the Hello, checks its version, token and stream settings, and sends the Welcome.
/// `None` when the client left before saying Hello.
async fn handshake(
    framed: &mut Framed<TcpStream, EnvelopeCodec>,
    core: &CoreHandle,
    shared: &Shared,
    peer: SocketAddr,
) -> Result<Option<(Client, super::admission::ClientSlot)>, ConnectionError> {
    use super::admission::{HANDSHAKE_BUDGET, loggable};
    let hello_env = match tokio::time::timeout(HANDSHAKE_BUDGET, framed.next()).await {
        Err(_) => return Err(ConnectionError::Handshake(format!("no Hello within {HANDSHAKE_BUDGET:?}"))),
        Ok(None) => return Ok(None),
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
            loggable(&hello.client_name),
            hello.protocol_version,
            env!("CARGO_PKG_VERSION"),
            PROTOCOL_VERSION
        );
        let _ = framed.send(error_env(request_id, pb::ErrorCode::VersionMismatch, msg.clone())).await;
        return Err(ConnectionError::Handshake(msg));
    }
    // Guessing tokens gets slower and slower from one address.
    let delay = shared.admission.token_delay(peer.ip());
    if !delay.is_zero() {
        tokio::time::sleep(delay).await;
    }
    let authorised = Authorised::check(&hello.token, &shared.token);
    if authorised.is_none() && !hello.token.is_empty() && shared.admission.wrong_token(peer.ip()) {
        tracing::warn!("{peer}: a wrong token (further ones from {} in the next 30 s are not logged)", peer.ip());
    }
    let cfg = core.config.get();
    let slot = match shared.admission.admit(authorised.is_some(), &cfg.server) {
        Ok(slot) => slot,
        Err(why) => {
            tracing::debug!("{peer}: refused: {why}");
            let _ = framed.send(error_env(request_id, pb::ErrorCode::BadRequest, why.clone())).await;
            return Err(ConnectionError::Handshake(why));
        }
    };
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
    let welcome = welcome(core, &cfg, &params, authorised.is_some());
    framed.send(Envelope { request_id, body: Some(Body::Welcome(welcome)) }).await?;
    Ok(Some((Client { name: hello.client_name, authorised, params, class_count }, slot)))
}

/// What the server tells a client it accepted: versions, what it may do, config and classes.
fn welcome(core: &CoreHandle, cfg: &crate::config::Config, params: &StreamParams, authorised: bool) -> pb::Welcome {
    pb::Welcome {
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
    }
}

/// The reader task: answers each request in order, a change only with the token; ends the
/// connection on bytes that are not our protocol.
async fn answer_requests(
    mut source: SplitStream<Framed<TcpStream, EnvelopeCodec>>,
    replies: mpsc::Sender<Envelope>,
    params: watch::Sender<StreamParams>,
    core: CoreHandle,
    client: Client,
    peer: SocketAddr,
    shutdown: CancellationToken,
) -> Result<(), ConnectionError> {
    let cx = Context { core: &core, params: &params, class_count: client.class_count };
    let mut refusals = super::admission::Quiet::default();
    let mut rate = super::admission::RequestRate::default();
    loop {
        let env = tokio::select! {
            _ = shutdown.cancelled() => return Ok(()),
            next = source.next() => match next {
                None => return Ok(()),
                Some(Err(e)) => return Err(ConnectionError::from(e)),
                Some(Ok(env)) => env,
            },
        };
        let wait = rate.take();
        if !wait.is_zero() {
            tokio::select! {
                _ = shutdown.cancelled() => return Ok(()),
                _ = tokio::time::sleep(wait) => {}
            }
        }
        let (reply, outcome) = handlers::respond(env.body, client.authorised.as_ref(), &cx).await;
        match outcome {
            Outcome::Answered => {}
            Outcome::Paused(paused) => {
                tracing::info!("{peer}: processing {}", if paused { "paused" } else { "resumed" });
            }
            // A watcher may send these as fast as it likes: log the first of each burst only.
            Outcome::Unauthorised(name) if refusals.note() => tracing::warn!(
                "{peer}: `{}` refused {name}: no valid token (further refusals in the next 10 s not logged)",
                super::admission::loggable(&client.name),
            ),
            Outcome::Unauthorised(_) => {}
        }
        if replies.send(Envelope { request_id: env.request_id, body: Some(reply) }).await.is_err() {
            return Ok(());
        }
    }
}

/// The writer: replies and the server's events as they come, and the newest frame at the
/// client's rate, until the client goes, the reader ends or the server stops.
async fn stream_frames(
    mut sink: SplitSink<Framed<TcpStream, EnvelopeCodec>, Envelope>,
    mut replies: mpsc::Receiver<Envelope>,
    mut params: watch::Receiver<StreamParams>,
    core: &CoreHandle,
    shared: &Arc<Shared>,
    with_token: bool,
    shutdown: &CancellationToken,
) -> Result<(), ConnectionError> {
    let mut frames = core.frames.clone();
    frames.mark_changed();
    let mut events = core.events.subscribe();
    let mut out = FrameOut::default();
    loop {
        let deferred = out.pacer.deferred();
        tokio::select! {
            _ = shutdown.cancelled() => return Ok(()),
            reply = replies.recv() => match reply {
                None => return Ok(()), // reader ended: client closed or sent garbage
                Some(env) => send_with_timeout(&mut sink, env).await?,
            },
            event = events.recv() => match event {
                Ok(e) => send_with_timeout(&mut sink, Envelope { request_id: 0, body: Some(Body::Event(e)) }).await?,
                // A client too slow for its events misses the oldest, as it misses frames.
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return Ok(()), // core stopped
            },
            changed = frames.changed() => {
                if changed.is_err() {
                    return Ok(()); // core stopped
                }
                let Some(frame) = frames.borrow_and_update().clone() else { continue };
                let params = params.borrow_and_update().clone();
                if out.pacer.admit(Instant::now(), params.max_fps) {
                    out.send(&mut sink, &frame, &params, shared, with_token).await?;
                }
            },
            // A frame held back by the rate limit goes out when its turn comes, unless a newer
            // one already went: the newest frame always reaches the client, even when it is the
            // last (a paused robot's held frame).
            _ = tokio::time::sleep_until(deferred.unwrap_or_else(Instant::now).into()), if deferred.is_some() => {
                out.pacer.resume();
                let Some(frame) = frames.borrow_and_update().clone() else { continue };
                let params = params.borrow_and_update().clone();
                if out.last_sent != Some(frame.frame_number) && out.pacer.admit(Instant::now(), params.max_fps) {
                    out.send(&mut sink, &frame, &params, shared, with_token).await?;
                }
            }
        }
    }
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
    /// Whether a frame may be encoded for this client now: always with the token; without it,
    /// while the watchers' encode budget lasts, else frames wait until it refills.
    fn within_budget(&mut self, budget: &super::ComputeBudget, with_token: bool, now: Instant) -> bool {
        if with_token {
            return true;
        }
        match budget.admit() {
            Ok(()) => true,
            Err(wait) => {
                self.pacer.wait_until(now + wait);
                false
            }
        }
    }

    /// Encodes `frame` for this client (off the runtime) and sends it with its link stats.
    async fn send<S>(
        &mut self,
        sink: &mut S,
        frame: &Arc<PublishedFrame>,
        params: &StreamParams,
        shared: &Arc<Shared>,
        with_token: bool,
    ) -> Result<(), ConnectionError>
    where
        S: futures_util::Sink<Envelope, Error = omicam_protocol::CodecError> + Unpin,
    {
        if !self.within_budget(&shared.watcher_encodes, with_token, Instant::now()) {
            return Ok(());
        }
        if let Some(n) = self.last_sent {
            self.dropped += frame.frame_number.saturating_sub(n + 1);
        }
        let (shared_enc, encode_params, encode_frame_ref) = (shared.clone(), params.clone(), frame.clone());
        let encode = move || {
            let started = Instant::now();
            (encode_frame(&encode_frame_ref, &encode_params, &shared_enc.cache), started.elapsed())
        };
        let Ok((mut msg, took)) = tokio::task::spawn_blocking(encode).await else {
            return Ok(()); // the runtime is shutting down
        };
        if !with_token {
            // A payload another client's settings already encoded costs microseconds here.
            shared.watcher_encodes.spend(took);
        }
        let now = Instant::now();
        while self.sent_window.front().is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(1)) {
            self.sent_window.pop_front();
        }
        let bytes: usize = self.sent_window.iter().map(|(_, b)| b).sum();
        if let Some(stats) = msg.stats.as_mut() {
            stats.bytes_per_s = bytes as u64;
            stats.sent_fps = self.sent_window.len() as f32;
            stats.dropped_frames = self.dropped;
            stats.clients = shared.admission.clients.load(std::sync::atomic::Ordering::Relaxed);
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

    #[test]
    fn a_watcher_past_the_encode_budget_waits_for_it_and_the_owner_never_does() {
        let budget = super::super::ComputeBudget::new(0.25, 0.5);
        let now = Instant::now();
        let mut watcher = FrameOut::default();
        assert!(watcher.within_budget(&budget, false, now));
        // Eight watchers' encodes of 100 ms each: 0.3 s past the burst, 1.2 s to refill.
        budget.spend(Duration::from_millis(800));
        assert!(!watcher.within_budget(&budget, false, now));
        let until = watcher.pacer.deferred().expect("the watcher's frames wait");
        let wait = until.duration_since(now).as_secs_f64();
        assert!((1.1..=1.2).contains(&wait), "waits {wait} s");
        let mut owner = FrameOut::default();
        assert!(owner.within_budget(&budget, true, now));
        assert!(owner.pacer.deferred().is_none());
    }
}

//! A protocol client: connect, handshake, then read frames and make requests by id.
//!
//! Used by `omicam watch`, the end-to-end tests and the app's connection module, so every
//! consumer speaks the protocol through the same code.

use std::collections::VecDeque;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use omicam_protocol::pb::{self, Envelope, envelope::Body};
use omicam_protocol::{CodecError, DEFAULT_PORT, EnvelopeCodec, PROTOCOL_VERSION, body_name};
use tokio::net::TcpStream;
use tokio_util::codec::Framed;

/// Why talking to a server failed; each message says what to check.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The address is not `host`, `host:port` or `ip:port`.
    #[error("`{0}` is not an address: expected HOST or HOST:PORT (default port {DEFAULT_PORT})")]
    BadAddress(String),
    /// DNS or the TCP connect failed (refused, unreachable).
    #[error("cannot connect to {addr}: {error}")]
    Connect {
        /// Address tried.
        addr: String,
        /// OS error.
        error: std::io::Error,
    },
    /// No answer in time.
    #[error("{addr} did not answer within {secs:.1} s (is omicam running, and is the port right?)")]
    Timeout {
        /// Address tried.
        addr: String,
        /// Seconds waited.
        secs: f64,
    },
    /// The server refused us (version mismatch, full, bad settings).
    #[error("server refused: {0}")]
    Refused(String),
    /// The server sent bytes that are not our protocol.
    #[error("protocol error: {0}")]
    Codec(#[from] CodecError),
    /// The server closed the connection.
    #[error("server closed the connection")]
    Closed,
    /// A message arrived that makes no sense at this point.
    #[error("unexpected {0} from server")]
    Unexpected(&'static str),
}

/// Splits `host[:port]`, defaulting the port.
pub fn normalise_address(addr: &str) -> Result<String, ClientError> {
    let a = addr.trim();
    if a.is_empty() || a.contains(char::is_whitespace) {
        return Err(ClientError::BadAddress(addr.to_string()));
    }
    // A bare IPv6 literal has several colons; only `[v6]:port` carries a port then.
    if a.parse::<std::net::Ipv6Addr>().is_ok() {
        return Ok(format!("[{a}]:{DEFAULT_PORT}"));
    }
    match a.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(a.to_string()),
        Some(_) => Err(ClientError::BadAddress(addr.to_string())),
        None => Ok(format!("{a}:{DEFAULT_PORT}")),
    }
}

/// Formats a server-sent error with its field list.
pub fn describe_error(e: &pb::Error) -> String {
    let mut s = e.message.clone();
    for f in &e.fields {
        s.push_str(&format!("; {}: {}", f.field, f.reason));
    }
    s
}

/// A connected, handshaken client.
pub struct Client {
    framed: Framed<TcpStream, EnvelopeCodec>,
    next_id: u64,
    welcome: pb::Welcome,
    pending: VecDeque<Envelope>,
    addr: String,
}

impl Client {
    /// Connects and handshakes within `timeout`, without a token (watch only).
    pub async fn connect(
        addr: &str,
        client_name: &str,
        stream: Option<pb::StreamSettings>,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        Self::connect_with_token(addr, client_name, "", stream, timeout).await
    }

    /// Connects with the robot's token, which state-changing requests need.
    pub async fn connect_with_token(
        addr: &str,
        client_name: &str,
        token: &str,
        stream: Option<pb::StreamSettings>,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let addr = normalise_address(addr)?;
        let secs = timeout.as_secs_f64();
        let work = async {
            let tcp =
                TcpStream::connect(&addr).await.map_err(|error| ClientError::Connect { addr: addr.clone(), error })?;
            let _ = tcp.set_nodelay(true);
            let mut framed = Framed::new(tcp, EnvelopeCodec::default());
            let hello = pb::Hello {
                protocol_version: PROTOCOL_VERSION,
                client_name: client_name.to_string(),
                token: token.to_string(),
                stream,
            };
            framed.send(Envelope { request_id: 1, body: Some(Body::Hello(hello)) }).await?;
            match framed.next().await {
                None => Err(ClientError::Closed),
                Some(Err(e)) => Err(e.into()),
                Some(Ok(Envelope { body: Some(Body::Welcome(w)), .. })) => Ok((framed, w)),
                Some(Ok(Envelope { body: Some(Body::Error(e)), .. })) => Err(ClientError::Refused(describe_error(&e))),
                Some(Ok(env)) => Err(ClientError::Unexpected(body_name(env.body.as_ref()))),
            }
        };
        let (framed, welcome) = tokio::time::timeout(timeout, work)
            .await
            .map_err(|_| ClientError::Timeout { addr: addr.clone(), secs })??;
        Ok(Self { framed, next_id: 2, welcome, pending: VecDeque::new(), addr })
    }

    /// The server's Welcome.
    pub fn welcome(&self) -> &pb::Welcome {
        &self.welcome
    }

    /// The normalised address connected to.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// The next message of any kind.
    pub async fn next_message(&mut self) -> Result<Envelope, ClientError> {
        if let Some(env) = self.pending.pop_front() {
            return Ok(env);
        }
        match self.framed.next().await {
            None => Err(ClientError::Closed),
            Some(r) => Ok(r?),
        }
    }

    /// The next frame, skipping other messages.
    pub async fn next_frame(&mut self) -> Result<pb::Frame, ClientError> {
        self.next_frame_with_events(|_| {}).await
    }

    /// The next frame; the server's events that come before it go to `on_event`.
    pub async fn next_frame_with_events(
        &mut self,
        mut on_event: impl FnMut(pb::EventRecord),
    ) -> Result<pb::Frame, ClientError> {
        loop {
            match self.next_message().await?.body {
                Some(Body::Frame(f)) => return Ok(f),
                Some(Body::Event(e)) => on_event(e),
                _ => {}
            }
        }
    }

    /// Sends a request without waiting; returns its id.
    pub async fn send(&mut self, body: Body) -> Result<u64, ClientError> {
        let id = self.next_id;
        self.next_id += 1;
        self.framed.send(Envelope { request_id: id, body: Some(body) }).await?;
        Ok(id)
    }

    /// Sends a request and waits for the reply with its id; frames that arrive meanwhile are
    /// kept for [`Client::next_frame`].
    pub async fn request(&mut self, body: Body) -> Result<Body, ClientError> {
        let id = self.send(body).await?;
        loop {
            let env = match self.framed.next().await {
                None => return Err(ClientError::Closed),
                Some(r) => r?,
            };
            if env.request_id == id {
                return env.body.ok_or(ClientError::Unexpected("empty reply"));
            }
            self.pending.push_back(env);
            // Keep only the newest few unread frames; a request must not buffer a stream.
            while self.pending.len() > 4 {
                self.pending.pop_front();
            }
        }
    }

    /// Splits into an independent sender and receiver (for a UI that sends while it reads).
    pub fn into_parts(self) -> (ClientSender, ClientReceiver) {
        let (sink, stream) = self.framed.split();
        (ClientSender { sink, next_id: self.next_id }, ClientReceiver { stream, pending: self.pending })
    }
}

type Sink = futures_util::stream::SplitSink<Framed<TcpStream, EnvelopeCodec>, Envelope>;
type Stream = futures_util::stream::SplitStream<Framed<TcpStream, EnvelopeCodec>>;

/// The sending half of a split client.
pub struct ClientSender {
    sink: Sink,
    next_id: u64,
}

impl ClientSender {
    /// Sends a request; returns its id.
    pub async fn send(&mut self, body: Body) -> Result<u64, ClientError> {
        let id = self.next_id;
        self.next_id += 1;
        self.sink.send(Envelope { request_id: id, body: Some(body) }).await?;
        Ok(id)
    }
}

/// The receiving half of a split client.
pub struct ClientReceiver {
    stream: Stream,
    pending: VecDeque<Envelope>,
}

impl ClientReceiver {
    /// The next message of any kind.
    pub async fn next_message(&mut self) -> Result<Envelope, ClientError> {
        if let Some(env) = self.pending.pop_front() {
            return Ok(env);
        }
        match self.stream.next().await {
            None => Err(ClientError::Closed),
            Some(r) => Ok(r?),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_get_the_default_port() {
        assert_eq!(normalise_address("robot.local").unwrap(), "robot.local:42708");
        assert_eq!(normalise_address("10.0.0.2:5000").unwrap(), "10.0.0.2:5000");
        assert_eq!(normalise_address("::1").unwrap(), "[::1]:42708");
        assert!(normalise_address("robot:notaport").is_err());
        assert!(normalise_address("").is_err());
    }
}

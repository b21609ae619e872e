//! `--robot-link`: the robot's controller (a microcontroller on a UART, or a strategy computer or
//! ROS bridge over UDP) gets a [`link::VisionSummary`] per frame and sends odometry and the IMU's
//! heading back, which enter the frame loop exactly as the protocol's `Odometry` does.
//!
//! The link never stops the server: a device that is missing at start, disappears or errs is
//! reported (log, the frame stats' `link`) and reopened every second; garbage and bad frames on
//! the line are counted and skipped.

mod framing;
mod summary;

pub use framing::{Deframer, FrameError, MAX_PAYLOAD, OVERHEAD, ParseCounts, SYNC, crc16, frame};
pub use summary::{MAX_OBSTACLES, MAX_REPORT_CM, ReportError, odometry_of, vision_summary};

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use omicam_protocol::{link, pb};
use prost::Message;

use crate::core::{CoreCommand, CoreHandle};

/// How long a read waits before the link looks for a newer frame to send.
const POLL: Duration = Duration::from_millis(5);
/// Between attempts to open a missing device.
const RETRY: Duration = Duration::from_secs(1);
/// A frame still unfinished after the line has been quiet this long was noise (255 bytes take
/// 22 ms at 115200 baud, and a sender writes a frame's bytes back to back).
const IDLE: Duration = Duration::from_millis(50);

/// Where the controller is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkTarget {
    /// A serial device (`serial:/dev/ttyS1[?baud=115200]`), 8N1.
    Serial {
        /// The device.
        path: PathBuf,
        /// Bits per second.
        baud: u32,
    },
    /// A UDP peer (`udp:HOST:PORT`): summaries go there, reports are taken only from there.
    Udp {
        /// `HOST:PORT`.
        addr: String,
    },
}

/// Why a `--robot-link` value is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--robot-link `{given}`: {problem}")]
pub struct LinkSpecError {
    given: String,
    problem: String,
}

impl std::str::FromStr for LinkTarget {
    type Err = LinkSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |problem: &str| LinkSpecError { given: s.to_string(), problem: problem.to_string() };
        if let Some(rest) = s.strip_prefix("serial:") {
            let (path, query) = rest.split_once('?').unwrap_or((rest, ""));
            if path.is_empty() {
                return Err(bad("expected serial:/dev/ttyXXX[?baud=N]"));
            }
            let mut baud = 115_200;
            for kv in query.split('&').filter(|kv| !kv.is_empty()) {
                match kv.split_once('=') {
                    Some(("baud", v)) => {
                        baud = v
                            .parse()
                            .ok()
                            .filter(|b| (1200..=4_000_000).contains(b))
                            .ok_or_else(|| bad("baud: expected 1200 to 4000000"))?;
                    }
                    _ => return Err(bad(&format!("unknown option `{kv}`: expected baud=N"))),
                }
            }
            Ok(LinkTarget::Serial { path: PathBuf::from(path), baud })
        } else if let Some(addr) = s.strip_prefix("udp:") {
            if addr.rsplit_once(':').is_none_or(|(h, p)| h.is_empty() || p.parse::<u16>().is_err()) {
                return Err(bad("expected udp:HOST:PORT"));
            }
            Ok(LinkTarget::Udp { addr: addr.to_string() })
        } else {
            Err(bad("expected serial:/dev/ttyXXX[?baud=N] or udp:HOST:PORT"))
        }
    }
}

impl std::fmt::Display for LinkTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkTarget::Serial { path, baud } => write!(f, "serial:{}?baud={baud}", path.display()),
            LinkTarget::Udp { addr } => write!(f, "udp:{addr}"),
        }
    }
}

/// Bytes per second a serial line carries at `baud` (8N1: ten bits a byte).
pub fn serial_bytes_per_s(baud: u32) -> u32 {
    baud / 10
}

/// The link's state as the frame stats report it; shared with the frame loop.
#[derive(Clone, Default)]
pub struct LinkSlot(Arc<Mutex<Option<pb::LinkState>>>);

impl LinkSlot {
    /// The newest state (`None`: no link configured).
    pub fn get(&self) -> Option<pb::LinkState> {
        self.0.lock().ok().and_then(|s| s.clone())
    }

    fn set(&self, state: pb::LinkState) {
        if let Ok(mut s) = self.0.lock() {
            *s = Some(state);
        }
    }
}

/// One open connection to the controller.
trait Port: Read + Write + Send {}
impl<T: Read + Write + Send> Port for T {}

/// A connected UDP socket as a byte stream of datagrams.
struct UdpPort(std::net::UdpSocket);

impl Read for UdpPort {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.0.recv(buf)
    }
}

impl Write for UdpPort {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.send(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn open(target: &LinkTarget) -> std::io::Result<Box<dyn Port>> {
    match target {
        LinkTarget::Serial { path, baud } => {
            let port = serialport::new(path.to_string_lossy(), *baud)
                .timeout(POLL)
                .open()
                .map_err(|e| std::io::Error::other(format!("cannot open {}: {e}", path.display())))?;
            Ok(Box::new(port))
        }
        LinkTarget::Udp { addr } => {
            use std::net::ToSocketAddrs;
            let peer = addr
                .to_socket_addrs()?
                .next()
                .ok_or_else(|| std::io::Error::other(format!("{addr} resolves to no address")))?;
            let bind: std::net::SocketAddr =
                if peer.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
            let socket = std::net::UdpSocket::bind(bind)?;
            // Connected: datagrams from anyone else on the venue network are dropped by the kernel.
            socket.connect(peer)?;
            socket.set_read_timeout(Some(POLL))?;
            Ok(Box::new(UdpPort(socket)))
        }
    }
}

/// The running link; stops when dropped.
pub struct RobotLink {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    slot: LinkSlot,
}

impl RobotLink {
    /// Starts the link to `target` for the core behind `core`, on a thread of its own.
    pub fn start(target: LinkTarget, core: CoreHandle) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let slot = core.link.clone();
        let flag = stop.clone();
        let thread =
            std::thread::Builder::new().name("omicam-link".into()).spawn(move || run(&target, &core, &flag))?;
        Ok(RobotLink { stop, thread: Some(thread), slot })
    }

    /// The link's state now.
    pub fn state(&self) -> Option<pb::LinkState> {
        self.slot.get()
    }
}

impl Drop for RobotLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Events of the last second, for a rate.
#[derive(Default)]
struct Rate(VecDeque<Instant>);

impl Rate {
    fn tick(&mut self, now: Instant) {
        self.0.push_back(now);
    }

    fn per_s(&mut self, now: Instant) -> f32 {
        while self.0.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1)) {
            self.0.pop_front();
        }
        self.0.len() as f32
    }
}

fn run(target: &LinkTarget, core: &CoreHandle, stop: &AtomicBool) {
    let mut frames = core.frames.clone();
    let mut state = pb::LinkState { target: target.to_string(), ..Default::default() };
    let (mut sent, mut received) = (Rate::default(), Rate::default());
    let mut deframer = Deframer::default();
    let mut port: Option<Box<dyn Port>> = None;
    let mut next_open = Instant::now();
    let mut buf = [0u8; 512];
    // Each datagram is one frame: what it leaves unfinished is not continued by the next.
    let datagrams = matches!(target, LinkTarget::Udp { .. });
    let mut last_byte = Instant::now();
    let lost = |state: &mut pb::LinkState, port: &mut Option<Box<dyn Port>>, why: String, next: &mut Instant| {
        if state.error != why {
            tracing::warn!("robot link {}: {why}; retrying every second", state.target);
        }
        state.error = why;
        state.up = false;
        *port = None;
        *next = Instant::now() + RETRY;
    };
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if port.is_none() && now >= next_open {
            match open(target) {
                Ok(p) => {
                    tracing::info!("robot link {} open", state.target);
                    port = Some(p);
                    state.up = true;
                    state.error.clear();
                }
                Err(e) => lost(&mut state, &mut port, e.to_string(), &mut next_open),
            }
        }
        let Some(p) = port.as_mut() else {
            state.sent_hz = sent.per_s(now);
            state.received_hz = received.per_s(now);
            core.link.set(state.clone());
            std::thread::sleep(POLL);
            continue;
        };
        if frames.has_changed().unwrap_or(false) {
            let newest = frames.borrow_and_update().clone();
            if let Some(f) = newest {
                let summary = vision_summary(&f, &core.config.get());
                match frame(&summary.encode_to_vec())
                    .map_err(std::io::Error::other)
                    .and_then(|bytes| p.write_all(&bytes))
                {
                    Ok(()) => {
                        state.sent += 1;
                        state.up = true;
                        sent.tick(now);
                    }
                    // Nobody listening at a UDP peer yet: not a reason to close the socket.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                        state.up = false;
                        state.error = format!("nothing listening: {e}");
                    }
                    Err(e) => lost(&mut state, &mut port, format!("write failed: {e}"), &mut next_open),
                }
            }
        }
        if let Some(p) = port.as_mut() {
            match p.read(&mut buf) {
                Ok(0) => {}
                Ok(n) => {
                    last_byte = now;
                    let payloads = deframer.push(&buf[..n]);
                    if datagrams {
                        deframer.discard_partial();
                    }
                    if !take_reports(payloads, core, &mut state, &mut received, now) {
                        return; // the frame loop has stopped
                    }
                    count_skipped(&mut deframer, &mut state);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                    ) => {}
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    state.up = false;
                    state.error = format!("nothing listening: {e}");
                }
                Err(e) => lost(&mut state, &mut port, format!("read failed: {e}"), &mut next_open),
            }
        }
        if deframer.pending() > 0 && now.duration_since(last_byte) > IDLE {
            let late = deframer.idle();
            take_reports(late, core, &mut state, &mut received, now);
            count_skipped(&mut deframer, &mut state);
        }
        state.sent_hz = sent.per_s(now);
        state.received_hz = received.per_s(now);
        core.link.set(state.clone());
    }
}

/// Applies controller reports (odometry into the frame loop); returns false when the loop has
/// stopped.
fn take_reports(
    payloads: Vec<Vec<u8>>,
    core: &CoreHandle,
    state: &mut pb::LinkState,
    rate: &mut Rate,
    now: Instant,
) -> bool {
    for payload in payloads {
        let report = link::ControllerReport::decode(payload.as_slice()).map_err(|e| e.to_string());
        match report.and_then(|r| odometry_of(&r).map_err(|e| e.to_string())) {
            Ok((delta, imu_heading_deg)) => {
                if core.commands.send(CoreCommand::Odometry { delta, imu_heading_deg }).is_err() {
                    return false;
                }
                state.received += 1;
                rate.tick(now);
                if !state.up || state.error.starts_with("nothing listening") {
                    state.up = true;
                    state.error.clear();
                }
            }
            Err(why) => {
                state.bad_frames += 1;
                tracing::debug!("robot link {}: report skipped: {why}", state.target);
            }
        }
    }
    true
}

/// Moves the parser's skip counts into the link's state.
fn count_skipped(deframer: &mut Deframer, state: &mut pb::LinkState) {
    state.bad_frames += deframer.counts.bad_frames;
    state.garbage_bytes += deframer.counts.garbage_bytes;
    deframer.counts = ParseCounts::default();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_parse_and_bad_ones_name_what_was_expected() {
        assert_eq!(
            "serial:/dev/ttyS1".parse::<LinkTarget>(),
            Ok(LinkTarget::Serial { path: "/dev/ttyS1".into(), baud: 115_200 })
        );
        assert_eq!(
            "serial:/dev/ttyUSB0?baud=921600".parse::<LinkTarget>(),
            Ok(LinkTarget::Serial { path: "/dev/ttyUSB0".into(), baud: 921_600 })
        );
        assert_eq!("udp:10.0.0.2:5005".parse::<LinkTarget>(), Ok(LinkTarget::Udp { addr: "10.0.0.2:5005".into() }));
        for (bad, says) in [
            ("tcp:1.2.3.4:5", "expected serial:"),
            ("serial:/dev/ttyS1?baud=9", "baud: expected"),
            ("serial:/dev/ttyS1?parity=odd", "unknown option `parity=odd`"),
            ("udp:10.0.0.2", "expected udp:HOST:PORT"),
            ("serial:", "expected serial:"),
        ] {
            let e = bad.parse::<LinkTarget>().expect_err(bad).to_string();
            assert!(e.contains(bad) && e.contains(says), "{bad}: {e}");
        }
    }
}

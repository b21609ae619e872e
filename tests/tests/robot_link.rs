//! The link to the robot's controller over real sockets and a real pseudo-terminal: summaries
//! out per frame, odometry back into the localiser, noise on the line counted and skipped, a
//! device that is missing at start opened when it appears.

use std::io::{Read, Write};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use omicam::config::Config;
use omicam::link::{Deframer, LinkTarget, RobotLink, frame};
use omicam_protocol::link::{ControllerReport, VisionSummary};
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect_with_token, serial};
use prost::Message;
use serialport::SerialPort;

/// A server on a still frame: a rendered `match-like` frame, or a black one the localiser can
/// find nothing in (so its pose moves by odometry alone), with a long coast.
fn still_server(black: bool, tag: &str) -> (omicam::net::EmbeddedServer, std::path::PathBuf) {
    let path = if black {
        let dir = std::env::temp_dir().join(format!("omicron-link-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let img = omicam::frame::RgbImage::new(1280, 720);
        let jpeg = omicam::jpeg::default_codec().encode(&img, 90).expect("encodes");
        let path = dir.join("black.jpg");
        std::fs::write(&path, jpeg).expect("written");
        path
    } else {
        omicron_e2e::rendered_still(tag)
    };
    let mut cfg = Config::default();
    cfg.localisation.coast_frames = 10_000;
    let source = omicam::source::open(&omicam::source::SourceSpec::Image(path.clone()), Some(30.0)).expect("source");
    let server =
        omicam::net::EmbeddedServer::start(cfg, source, SocketAddr::from(([127, 0, 0, 1], 0))).expect("server starts");
    (server, path)
}

fn report(forward_cm: f32) -> Vec<u8> {
    let r = ControllerReport { forward_cm, left_cm: 0.0, turn_deg: 0.0, has_imu: false, imu_heading_deg: 0.0 };
    frame(&r.encode_to_vec()).expect("frames")
}

/// Reads summaries from `read` until `want` arrived or `timeout` (a generous bound on waiting,
/// not a rate) passed.
fn summaries(read: &mut dyn FnMut(&mut [u8]) -> usize, want: usize, timeout: Duration) -> Vec<VisionSummary> {
    let (mut d, mut out, mut buf) = (Deframer::default(), Vec::new(), [0u8; 1024]);
    let start = Instant::now();
    while out.len() < want && start.elapsed() < timeout {
        let n = read(&mut buf);
        for p in d.push(&buf[..n]) {
            out.push(VisionSummary::decode(p.as_slice()).expect("a summary"));
        }
    }
    assert_eq!(d.counts.bad_frames, 0, "the server writes clean frames");
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_udp_summaries_go_out_and_odometry_moves_the_pose() {
    let _serial = serial().await;
    let (server, path) = still_server(true, "udp");
    let controller = UdpSocket::bind("127.0.0.1:0").expect("bind");
    controller.set_read_timeout(Some(Duration::from_millis(100))).expect("timeout");
    let target: LinkTarget = format!("udp:{}", controller.local_addr().expect("addr")).parse().expect("target");
    let link = RobotLink::start(target, server.core()).expect("link starts");

    // Place the robot; blind frames then keep it where odometry says.
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let placed = pb::Pose { x_cm: 20.0, y_cm: -10.0, heading_deg: 0.0 };
    let effective = match client.request(Body::SetPose(pb::SetPose { pose: Some(placed) })).await.expect("reply") {
        Body::Ack(a) => a.effective_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    let mut peer = None;
    let got = summaries(
        &mut |buf| match controller.recv_from(buf) {
            Ok((n, from)) => {
                peer = Some(from);
                n
            }
            Err(_) => 0,
        },
        20,
        Duration::from_secs(60),
    );
    assert!(got.len() >= 20, "{} summaries", got.len());
    assert!(got.windows(2).all(|w| w[1].frame > w[0].frame), "one per frame, in order");
    assert!(got.iter().all(|s| s.ball.is_none()), "a black frame shows no ball");
    let placed_seen = got.iter().rev().find(|s| u64::from(s.frame) >= effective).expect("a frame after the placement");
    let p = placed_seen.pose.expect("a pose");
    assert!((p.x_cm - 20.0).abs() < 0.5 && (p.y_cm + 10.0).abs() < 0.5, "{p:?}");

    // The controller drove 15 cm ahead, in three reports, with garbage and a broken frame
    // between them: the garbage is counted, the pose moves by 15 cm.
    let peer = peer.expect("the link's address");
    controller.send_to(&report(5.0), peer).expect("send");
    controller.send_to(&[0x00, 0xA5, 0x5A, 0x03, 0x01], peer).expect("send");
    let mut broken = report(100.0);
    broken[4] ^= 0xFF;
    controller.send_to(&broken, peer).expect("send");
    controller.send_to(&report(5.0), peer).expect("send");
    controller.send_to(&report(5.0), peer).expect("send");
    // A value no controller sends: refused, not applied.
    controller.send_to(&report(f32::NAN), peer).expect("send");
    let start = Instant::now();
    let (pose, stats) = loop {
        let f = client.next_frame().await.expect("frame");
        let pose = f.localisation.as_ref().and_then(|l| l.pose);
        let link_state = f.stats.as_ref().and_then(|s| s.link.clone()).expect("the frame stats carry the link");
        if link_state.received >= 3 && pose.is_some_and(|p| p.x_cm > 34.0) {
            break (pose.expect("pose"), link_state);
        }
        assert!(start.elapsed() < Duration::from_secs(30), "odometry never arrived: {pose:?} {link_state:?}");
    };
    assert!((pose.x_cm - 35.0).abs() < 0.5 && (pose.y_cm + 10.0).abs() < 0.5, "{pose:?}");
    assert!(stats.up && stats.error.is_empty(), "{stats:?}");
    assert_eq!(stats.received, 3, "{stats:?}");
    assert!(stats.bad_frames >= 2, "the broken frame and the NaN: {stats:?}");
    assert!(stats.garbage_bytes >= 1 && stats.sent >= 20 && stats.sent_hz > 0.0, "{stats:?}");
    assert!(stats.target.starts_with("udp:127.0.0.1:"), "{stats:?}");
    drop(link);
    drop(server);
    let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_a_serial_line_that_appears_late_the_summaries_carry_the_ball_and_goals() {
    let _serial = serial().await;
    let (server, still) = still_server(false, "serial");
    // The device does not exist yet: the link says so and keeps trying; the server serves.
    let dir = std::env::temp_dir().join(format!("omicron-link-tty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let device = dir.join("ttyCONTROLLER");
    let link = RobotLink::start(LinkTarget::Serial { path: device.clone(), baud: 115_200 }, server.core())
        .expect("link starts");
    let start = Instant::now();
    let down = loop {
        if let Some(s) = link.state().filter(|s| !s.error.is_empty()) {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no state: {:?}", link.state());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(!down.up && down.error.contains("ttyCONTROLLER"), "{down:?}");
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let f = client.next_frame().await.expect("frames flow while the link is down");
    assert!(f.stats.and_then(|s| s.link).is_some_and(|l| !l.up));

    // The controller is plugged in: a pseudo-terminal stands in for its UART.
    let (mut master, slave) = serialport::TTYPort::pair().expect("a pty pair");
    let slave_path = slave.name().expect("the slave's path");
    drop(slave);
    std::os::unix::fs::symlink(&slave_path, &device).expect("symlink");
    master.set_timeout(Duration::from_millis(50)).expect("timeout");
    let got = summaries(&mut |buf| master.read(buf).unwrap_or(0), 10, Duration::from_secs(60));
    assert!(got.len() >= 10, "{} summaries after the device appeared", got.len());
    let last = got.last().expect("summaries");
    // The same frame over TCP: the summary says what its detections say.
    let f = loop {
        let f = client.next_frame().await.expect("frame");
        if f.stats.as_ref().and_then(|s| s.link.as_ref()).is_some_and(|l| l.up) {
            break f;
        }
    };
    let ball = f.detections.iter().find(|d| d.class_id == 0 && d.rank == 0).expect("the still shows the ball");
    let b = last.ball.expect("the summary has the ball");
    assert!(b.seen && (b.bearing_deg - ball.bearing_deg).abs() < 1e-3, "{b:?} vs {ball:?}");
    assert!((b.distance_cm - ball.distance_cm).abs() < 1e-3);
    assert!(last.yellow_goal.is_some_and(|g| g.seen) || last.blue_goal.is_some_and(|g| g.seen), "{last:?}");
    let bytes = last.encode_to_vec().len() + omicam::link::OVERHEAD;
    // 8N1 at 115200 baud carries 11520 bytes a second: at 60 fps a summary may take 192.
    assert!(bytes * 60 <= omicam::link::serial_bytes_per_s(115_200) as usize, "{bytes} bytes a frame");

    // Reports in, a byte at a time with line noise between them.
    let mut line = vec![0x13, 0x37, 0xA5];
    line.extend(report(2.0));
    line.extend([0xA5, 0x5A, 0x09]);
    line.extend(report(3.0));
    for b in &line {
        master.write_all(std::slice::from_ref(b)).expect("write");
    }
    let start = Instant::now();
    let state = loop {
        if let Some(s) = link.state().filter(|s| s.received >= 2) {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "reports not taken: {:?}", link.state());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(state.up && state.garbage_bytes >= 2, "{state:?}");
    // Unplugged: reported, retried, never fatal.
    drop(master);
    let start = Instant::now();
    let gone = loop {
        if let Some(s) = link.state().filter(|s| !s.up && !s.error.is_empty()) {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "loss not seen: {:?}", link.state());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(gone.error.contains("failed") || gone.error.contains("cannot open"), "{gone:?}");
    assert!(client.next_frame().await.is_ok(), "the server goes on");
    drop(link);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(still.parent().expect("dir"));
}

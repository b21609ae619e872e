//! A robot's server on a shared venue network: idle and watch-only connections cannot lock the
//! owner out, nothing unauthenticated can make it hold large buffers, a read-only robot refuses
//! even the owner, and values that would stop the frame loop are refused by name.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use omicam::config::Config;
use omicam::net::EmbeddedServer;
use omicam::source::SyntheticCamera;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect_with_token, serial};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const TOKEN: &str = "owner-token";

fn server(edit: impl FnOnce(&mut Config)) -> EmbeddedServer {
    let mut cfg = Config::default();
    edit(&mut cfg);
    let store = std::sync::Arc::new(omicam::core::ConfigStore::new(cfg));
    let camera = SyntheticCamera::open("centre-still", Some(10.0)).expect("scene");
    EmbeddedServer::start_with(store, Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0)), TOKEN.into())
        .expect("server starts")
}

async fn try_connect(addr: SocketAddr, token: &str) -> Result<omicam::client::Client, String> {
    omicam::client::Client::connect_with_token(&addr.to_string(), "hardening", token, None, Duration::from_secs(5))
        .await
        .map_err(|e| e.to_string())
}

/// Whether the server closes `s` within `within` (reads EOF or an error).
async fn closed_within(s: &mut tokio::net::TcpStream, within: Duration) -> bool {
    let mut buf = vec![0u8; 4096];
    let deadline = Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, s.read(&mut buf)).await {
            Err(_) => return false,
            Ok(Ok(0) | Err(_)) => return true,
            Ok(Ok(_)) => continue, // an error message before the close
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_and_watch_only_connections_cannot_lock_the_owner_out() {
    let _serial = serial().await;
    let s = server(|c| {
        c.server.max_clients = 6;
        c.server.reserved_control_slots = 2;
        c.server.max_connections_per_address = 64;
    });
    // Twenty connections that never say Hello hold no client slot...
    let mut idle = Vec::new();
    for _ in 0..20 {
        idle.push(tokio::net::TcpStream::connect(s.addr()).await.expect("tcp connect"));
    }
    let owner = try_connect(s.addr(), TOKEN).await.expect("the owner connects past 20 idle sockets");
    drop(owner);
    // ...and are dropped after the handshake budget.
    // Not before the budget (a lower bound, which load cannot break), and within a generous
    // bound on waiting for it.
    let started = Instant::now();
    assert!(closed_within(&mut idle[0], Duration::from_secs(30)).await, "an idle socket is closed");
    assert!(started.elapsed() >= omicam::net::HANDSHAKE_BUDGET - Duration::from_millis(300));
    drop(idle);
    // Watchers take at most max_clients - reserved_control_slots places.
    let mut watchers = Vec::new();
    for _ in 0..4 {
        watchers.push(try_connect(s.addr(), "").await.expect("a watcher"));
    }
    let refused = try_connect(s.addr(), "").await.err().expect("a fifth watcher is refused");
    assert!(refused.contains("watch-only"), "{refused}");
    let mut owners = Vec::new();
    for _ in 0..2 {
        owners.push(try_connect(s.addr(), TOKEN).await.expect("the owner still gets in"));
    }
    let full = try_connect(s.addr(), TOKEN).await.err().expect("past max_clients even the owner waits");
    assert!(full.contains("full"), "{full}");
    drop(watchers);
    tokio::time::sleep(Duration::from_millis(200)).await;
    try_connect(s.addr(), "").await.expect("a freed place is free again");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_address_is_capped() {
    let _serial = serial().await;
    let s = server(|c| c.server.max_connections_per_address = 3);
    let _a = tokio::net::TcpStream::connect(s.addr()).await.expect("1");
    let _b = try_connect(s.addr(), "").await.expect("2");
    let _c = try_connect(s.addr(), TOKEN).await.expect("3");
    let refused = try_connect(s.addr(), TOKEN).await.err().expect("a fourth from the same address");
    assert!(refused.contains("max_connections_per_address"), "{refused}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn large_messages_need_a_handshake_and_the_largest_the_token() {
    let _serial = serial().await;
    let s = server(|_| {});
    // Before Hello: a prefix claiming 16 MiB is refused at once.
    let mut raw = tokio::net::TcpStream::connect(s.addr()).await.expect("tcp");
    let mut prefix = Vec::new();
    prost::encoding::encode_varint((16 << 20) - 1, &mut prefix);
    raw.write_all(&prefix).await.expect("write");
    raw.write_all(&[0u8; 1024]).await.expect("write");
    assert!(closed_within(&mut raw, Duration::from_secs(2)).await, "closed before any Hello");
    // A watcher may not send 300 kB; the owner may, and is told what was wrong with it.
    let big = "x".repeat(300 * 1024);
    let edit = |v: &str| {
        Body::SetConfig(pb::SetConfig {
            edits: vec![pb::ConfigEdit { key: "server.robot_name".into(), value_toml: format!("{v:?}") }],
        })
    };
    let mut watcher = try_connect(s.addr(), "").await.expect("watcher");
    assert!(watcher.request(edit(&big)).await.is_err(), "the watcher is dropped");
    let mut owner = connect_with_token(s.addr(), TOKEN).await;
    match owner.request(edit(&big)).await.expect("a reply") {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "server.robot_name"), "{e:?}"),
        other => panic!("expected a refusal naming the key, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_robot_refuses_even_the_owner_until_it_is_lifted() {
    let _serial = serial().await;
    let s = server(|c| c.server.read_only = true);
    let mut owner = connect_with_token(s.addr(), TOKEN).await;
    let set = |k: &str, v: &str| {
        Body::SetConfig(pb::SetConfig { edits: vec![pb::ConfigEdit { key: k.into(), value_toml: v.into() }] })
    };
    match owner.request(set("stream.max_fps", "7")).await.expect("reply") {
        Body::Error(e) => assert!(e.message.contains("read_only"), "{e:?}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    match owner.request(Body::SetPose(pb::SetPose { pose: Some(pb::Pose::default()) })).await.expect("reply") {
        Body::Error(e) => assert!(e.message.contains("read-only"), "{e:?}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert!(matches!(owner.request(set("server.read_only", "false")).await.expect("reply"), Body::Ack(_)));
    assert!(matches!(owner.request(set("stream.max_fps", "7")).await.expect("reply"), Body::Ack(_)));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn values_that_would_stop_the_frame_loop_are_refused_by_key_and_range() {
    let _serial = serial().await;
    let s = server(|_| {});
    let mut owner = connect_with_token(s.addr(), TOKEN).await;
    let many_boxes = format!("[{}]", vec!["{ min = [0, 0, 0], max = [10, 10, 10] }"; 200].join(", "));
    let cases: &[(&str, &str)] = &[
        ("vision.mirror_radius_px", "1e30"),
        ("vision.mirror_radius_px", "1e7"),
        ("vision.mirror_centre_px", "[1e30, 1e30]"),
        ("server.listen", "\"not an address\""),
        ("vision.classes[ball].max_candidates", "4294967295"),
        ("vision.classes[ball].downscale", "1e-30"),
        ("vision.classes[ball].merge_within_px", "1e30"),
        ("vision.camera_height_cm", "1e30"),
        ("localisation.max_distance_cm", "1e30"),
        ("vision.classes[ball].exclude", &many_boxes),
        ("server.max_clients", "100000"),
    ];
    for (key, value) in cases {
        let body = Body::SetConfig(pb::SetConfig {
            edits: vec![pb::ConfigEdit { key: (*key).into(), value_toml: (*value).into() }],
        });
        match owner.request(body).await.expect("a reply, not a closed connection") {
            Body::Error(e) => {
                let field = e.fields.first().map(|f| (f.field.clone(), f.reason.clone()));
                let (field, reason) = field.unwrap_or_else(|| panic!("{key}: no field named in {e:?}"));
                let stem = key.split('[').next().unwrap_or(key);
                assert!(field.starts_with(stem), "{key}: named {field}");
                assert!(reason.contains("expected"), "{key}: says what is expected: {reason}");
            }
            other => panic!("{key} = {value} was accepted: {other:?}"),
        }
    }
    // The frame loop is still running and streaming.
    let f1 = owner.next_frame().await.expect("a frame").frame_number;
    let f2 = owner.next_frame().await.expect("another").frame_number;
    assert!(f2 > f1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crop_that_runs_off_the_camera_frame_is_refused_by_key() {
    let _serial = serial().await;
    let s = server(|_| {});
    let mut owner = connect_with_token(s.addr(), TOKEN).await;
    let f = owner.next_frame().await.expect("a frame");
    let before = s.core().config.get().vision.crop;
    // The synthetic camera's frame is 1280x720: x = 600 puts a 791 px crop 111 px past its edge.
    let body = Body::SetConfig(pb::SetConfig {
        edits: vec![pb::ConfigEdit { key: "vision.crop.x".into(), value_toml: "600".into() }],
    });
    match owner.request(body).await.expect("a reply") {
        Body::Error(e) => {
            let p = e.fields.first().expect("a field named");
            assert_eq!(p.field, "vision.crop");
            assert!(p.reason.contains(&format!("{}x{}", f.source_width, f.source_height)), "{}", p.reason);
            assert!(p.reason.contains("x + width = 1391") && p.reason.contains("expected"), "{}", p.reason);
        }
        other => panic!("accepted: {other:?}"),
    }
    assert_eq!(s.core().config.get().vision.crop, before, "nothing changed");
    assert!(!s.core().config.read(|e| e.dirty()), "the editor is as it was");
    // One that fits is taken.
    let fits = Body::SetConfig(pb::SetConfig {
        edits: vec![pb::ConfigEdit { key: "vision.crop.x".into(), value_toml: "400".into() }],
    });
    assert!(matches!(owner.request(fits).await.expect("a reply"), Body::Ack(_)));
    assert_eq!(s.core().config.get().vision.crop.x, 400);
}

/// A camera whose driver panics on one frame (late enough that a client is connected).
struct PanicsOnce {
    inner: SyntheticCamera,
    frames: u64,
}

impl omicam::source::FrameSource for PanicsOnce {
    fn next_frame(&mut self) -> Result<omicam::frame::RgbImage, omicam::source::SourceError> {
        self.frames += 1;
        if self.frames == 60 {
            panic!("driver bug on frame 60");
        }
        self.inner.next_frame()
    }
    fn fps(&self) -> f64 {
        self.inner.fps()
    }
    fn describe(&self) -> String {
        "a camera that panics once".into()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_frame_loop_survives_a_panicking_camera() {
    let _serial = serial().await;
    let camera = PanicsOnce { inner: SyntheticCamera::open("centre-still", Some(20.0)).expect("scene"), frames: 0 };
    let s = EmbeddedServer::start(Config::default(), Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0)))
        .expect("server starts");
    let mut c = omicron_e2e::connect(s.addr()).await;
    let mut last = 0;
    let mut events = Vec::new();
    while last < 70 {
        let next = c.next_frame_with_events(|e| events.push(e));
        let f = tokio::time::timeout(Duration::from_secs(10), next).await.expect("frames keep coming");
        last = f.expect("a frame").frame_number;
    }
    // The client was told, with the reason, and told again when frames came back.
    let kinds: Vec<(&str, &str)> = events.iter().map(|e| (e.kind.as_str(), e.message.as_str())).collect();
    assert!(
        matches!(kinds.as_slice(), [("camera_lost", lost), ("camera_back", _)] if lost.contains("driver bug on frame 60")),
        "{kinds:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watching_a_stream_that_stops_returns_instead_of_waiting_forever() {
    let _serial = serial().await;
    let s = server(|_| {});
    let mut c = omicron_e2e::connect(s.addr()).await;
    c.next_frame().await.expect("streaming");
    s.core().paused.store(true, std::sync::atomic::Ordering::Release);
    let gap = Duration::from_millis(800);
    let watched =
        tokio::time::timeout(Duration::from_secs(60), omicam::watch::watch(&mut c, 1000, gap, |_, _| {}, |_| {}))
            .await
            .expect("watch gave up by itself, long before 60 s");
    match watched {
        Err(omicam::watch::WatchError::Stalled(d)) => assert_eq!(d, gap),
        other => panic!("expected Stalled, got {:?}", other.map(|s| s.frames)),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_requests_is_answered_at_the_sustained_rate_and_others_are_not_slowed() {
    let _serial = serial().await;
    let s = server(|_| {});
    let mut flood = omicron_e2e::connect(s.addr()).await;
    // Past the burst, 1,000 more at 200 a second take at least 5 s to answer.
    let past = 1_000u64;
    let n = omicam::net::REQUEST_BURST as u64 + past;
    let started = Instant::now();
    for _ in 0..n {
        flood.send(Body::Ping(pb::Ping { client_time_us: 1 })).await.expect("sent");
    }
    let drained = tokio::spawn(async move {
        let mut pongs = 0;
        while pongs < n {
            if let Some(Body::Pong(_)) = flood.next_message().await.expect("a message").body {
                pongs += 1;
            }
        }
        Instant::now()
    });
    // Another client on the same robot is answered meanwhile: before the flood's last answer,
    // which it would follow if the two shared one queue or one rate.
    let mut other = connect_with_token(s.addr(), TOKEN).await;
    assert!(matches!(other.request(Body::Ping(pb::Ping { client_time_us: 2 })).await.expect("pong"), Body::Pong(_)));
    let answered = Instant::now();
    let last = drained.await.expect("the flood's answers");
    assert!(answered < last, "the other client was answered {:?} after the flood's last", answered - last);
    let least = Duration::from_secs_f64(past as f64 / omicam::net::REQUESTS_PER_S);
    assert!(last - started >= least - Duration::from_millis(100), "{n} answered in {:?}", last - started);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watchers_get_cost_maps_within_a_share_of_a_core_and_the_owner_always() {
    let _serial = serial().await;
    let server = server(|_| {});
    let mut watcher = try_connect(server.addr(), "").await.expect("a watcher connects");
    let mut f = watcher.next_frame().await.expect("a frame");
    while f.localisation.as_ref().is_none_or(|l| l.pose.is_none()) {
        f = watcher.next_frame().await.expect("a frame");
    }
    // The largest cost map, back to back, as a watcher hogging a core would ask; of a frame
    // known to be localised (the newest one may be between fixes), held for 10 s.
    let frame_number = f.frame_number;
    let largest =
        || Body::GetCostmap(pb::GetCostmap { frame_number, window_cm: 100.0, step_cm: 1.0, ..Default::default() });
    let (mut maps, mut refusal) = (0, None);
    for _ in 0..200 {
        match watcher.request(largest()).await.expect("an answer") {
            Body::Costmap(m) => {
                assert_eq!(m.side, 201);
                maps += 1;
            }
            Body::Error(e) => {
                refusal = Some(e);
                break;
            }
            other => panic!("expected a cost map or a refusal, got {}", omicam_protocol::body_name(Some(&other))),
        }
    }
    let refusal = refusal.expect("a watcher asking back to back is refused within 200 cost maps");
    assert!(maps >= 1, "the burst allows a cost map first");
    assert!(
        refusal.message.contains("without the token take at most 10 % of a core")
            && refusal.message.contains("try again in"),
        "{}",
        refusal.message
    );
    // The owner's are not limited, and the watcher was refused, not disconnected.
    let mut owner = try_connect(server.addr(), TOKEN).await.expect("the owner connects");
    assert!(matches!(owner.request(largest()).await.expect("an answer"), Body::Costmap(_)));
    // (Whether the watcher's next is refused depends on how long the owner's took: the budget
    // refills meanwhile.)
    assert!(watcher.next_frame().await.is_ok(), "the watcher still streams");
}

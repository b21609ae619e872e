//! The stream end to end: a real server, real TCP, real JPEG and zlib.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use omicam::watch::verify_frame;
use omicam_protocol::pb::{self, Envelope, envelope::Body};
use omicam_protocol::{EnvelopeCodec, PROTOCOL_VERSION};
use omicron_e2e::{closed_by_server, connect, rendered_still, serial, start_server, start_still};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio_util::codec::Framed;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thirty_frames_arrive_in_order_and_decode() {
    let _serial = serial().await;
    let server = start_server(60.0);
    let mut client = connect(server.addr()).await;
    let w = client.welcome().clone();
    assert_eq!(w.protocol_version, PROTOCOL_VERSION);
    assert_eq!(
        w.classes.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
        ["ball", "yellow_goal", "blue_goal", "line"]
    );
    assert!(w.config_toml.contains("[vision]"), "Welcome carries the config snapshot");
    let mut last = 0;
    let mut saw_ball = 0;
    for _ in 0..30 {
        let f = client.next_frame().await.unwrap();
        verify_frame(&f).unwrap();
        assert!(f.frame_number > last, "frame numbers increase: {} after {last}", f.frame_number);
        last = f.frame_number;
        assert_eq!((f.width, f.height), (791, 711));
        assert_eq!((f.source_width, f.source_height), (1280, 720));
        assert_eq!(f.masks.len(), 4, "default config streams four masks");
        let stats = f.stats.unwrap();
        assert!(stats.stages.iter().any(|s| s.stage == "classify"));
        saw_ball += f.detections.iter().filter(|d| d.class_id == 0 && d.rank == 0).count();
    }
    assert!(saw_ball >= 25, "the synthetic ball is detected in most frames ({saw_ball}/30)");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_client_does_not_slow_another() {
    let _serial = serial().await;
    // A still image at 15 fps costs the server only the vision and one encode per frame, so the
    // test sees the stall and not the CPU, even with a build loading both cores.
    let still = rendered_still("stall");
    let server = start_still(&still, 15.0);
    // Client A handshakes, then never reads: its socket buffers fill and its sends block.
    let tcp = TcpStream::connect(server.addr()).await.unwrap();
    let mut stalled = Framed::new(tcp, EnvelopeCodec::default());
    let hello = pb::Hello { protocol_version: PROTOCOL_VERSION, client_name: "stalled".into(), ..Default::default() };
    stalled.send(Envelope { request_id: 1, body: Some(Body::Hello(hello)) }).await.unwrap();
    // Let A's socket buffers fill, so the server's sends to it block.
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // Whether the frame loop waited on A shows in the frame numbers: the healthy client must see
    // the loop go on (45 frames at 15 fps, with a bound of 20 s for a loaded machine) and get
    // nearly every frame it makes.
    let mut client = connect(server.addr()).await;
    let first = client.next_frame().await.unwrap().frame_number;
    let (n, last) = tokio::time::timeout(Duration::from_secs(20), async {
        let (mut n, mut last) = (1u64, first);
        while n < 45 {
            let f = client.next_frame().await.unwrap();
            assert!(f.frame_number > last, "frames arrive in order");
            (n, last) = (n + 1, f.frame_number);
        }
        (n, last)
    })
    .await
    .expect("the frame loop goes on while a client stalls");
    let produced = last - first + 1;
    assert!(n >= produced * 8 / 10, "the healthy client got {n} of the {produced} frames made meanwhile");
    drop(stalled);
    drop(server);
    std::fs::remove_dir_all(still.parent().expect("dir")).ok();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_and_oversized_clients_are_dropped_and_the_server_keeps_serving() {
    let _serial = serial().await;
    let server = start_server(30.0);
    // Garbage before any Hello.
    let mut g = TcpStream::connect(server.addr()).await.unwrap();
    g.write_all(b"GET / HTTP/1.1\r\nHost: robot\r\n\r\n").await.unwrap();
    // An oversized length prefix (1 TiB).
    let mut o = TcpStream::connect(server.addr()).await.unwrap();
    let mut prefix = bytes::BytesMut::new();
    prost::encoding::encode_varint(1 << 40, &mut prefix);
    o.write_all(&prefix).await.unwrap();
    // Both connections are closed by the server: the oversized one at once, the HTTP one (whose
    // `G` reads as a 71-byte length prefix that never completes) at the 5 s Hello timeout.
    for mut s in [g, o] {
        assert!(closed_by_server(&mut s, Duration::from_secs(30)).await, "server closed the bad connection");
    }
    // A well-behaved client still gets frames.
    let mut client = connect(server.addr()).await;
    verify_frame(&client.next_frame().await.unwrap()).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_after_the_handshake_drops_only_that_client() {
    let _serial = serial().await;
    let server = start_server(30.0);
    let mut good = connect(server.addr()).await;
    let tcp = TcpStream::connect(server.addr()).await.unwrap();
    let mut bad = Framed::new(tcp, EnvelopeCodec::default());
    let hello = pb::Hello { protocol_version: PROTOCOL_VERSION, client_name: "bad".into(), ..Default::default() };
    bad.send(Envelope { request_id: 1, body: Some(Body::Hello(hello)) }).await.unwrap();
    // Five zero bytes: field number 0, which no Envelope can hold.
    let mut raw = bad.into_inner();
    raw.write_all(&[5, 0, 0, 0, 0, 0]).await.unwrap();
    assert!(
        closed_by_server(&mut raw, Duration::from_secs(30)).await,
        "the server closes the client that sent garbage"
    );
    for _ in 0..10 {
        verify_frame(&good.next_frame().await.unwrap()).unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_protocol_version_is_refused_with_both_versions_named() {
    let _serial = serial().await;
    let server = start_server(30.0);
    let tcp = TcpStream::connect(server.addr()).await.unwrap();
    let mut f = Framed::new(tcp, EnvelopeCodec::default());
    let hello = pb::Hello { protocol_version: 99, client_name: "future".into(), ..Default::default() };
    f.send(Envelope { request_id: 7, body: Some(Body::Hello(hello)) }).await.unwrap();
    let reply = f.next().await.unwrap().unwrap();
    assert_eq!(reply.request_id, 7, "the reply echoes the request id");
    match reply.body {
        Some(Body::Error(e)) => {
            assert_eq!(e.code, pb::ErrorCode::VersionMismatch as i32);
            assert!(
                e.message.contains("version 99") && e.message.contains(&format!("version {PROTOCOL_VERSION}")),
                "{}",
                e.message
            );
        }
        other => panic!("expected an Error, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_settings_change_the_stream_and_bad_ones_change_nothing() {
    let _serial = serial().await;
    let server = start_server(30.0);
    let mut client = connect(server.addr()).await;
    let bad = pb::StreamSettings { jpeg_quality: 500, scale: -1.0, ..Default::default() };
    match client.request(Body::SetStreamSettings(pb::SetStreamSettings { settings: Some(bad) })).await.unwrap() {
        Body::Error(e) => {
            let fields: Vec<_> = e.fields.iter().map(|f| f.field.as_str()).collect();
            assert_eq!(fields, ["jpeg_quality", "scale"]);
        }
        other => panic!("expected Error, got {other:?}"),
    }
    let f = client.next_frame().await.unwrap();
    assert_eq!((f.width, f.height), (791, 711), "nothing changed after a refused request");

    let half = pb::StreamSettings { scale: 0.5, mask_classes: vec![0], ..Default::default() };
    let reply = client.request(Body::SetStreamSettings(pb::SetStreamSettings { settings: Some(half) })).await.unwrap();
    assert!(matches!(reply, Body::Ack(_)), "{reply:?}");
    // Frames already in flight may still be full size; the change shows within a few frames.
    let mut changed = None;
    for _ in 0..10 {
        let f = client.next_frame().await.unwrap();
        if f.width == 396 {
            changed = Some(f);
            break;
        }
    }
    let f = changed.expect("scaled frames arrive");
    verify_frame(&f).unwrap();
    assert_eq!((f.width, f.height), (396, 356));
    assert_eq!(f.masks.iter().map(|m| (m.class_id, m.width)).collect::<Vec<_>>(), [(0, 396)]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn several_clients_at_once_all_stream() {
    let _serial = serial().await;
    let server = start_server(30.0);
    let mut clients = Vec::new();
    for _ in 0..4 {
        clients.push(connect(server.addr()).await);
    }
    for c in &mut clients {
        for _ in 0..5 {
            verify_frame(&c.next_frame().await.unwrap()).unwrap();
        }
    }
    let stats = clients[0].next_frame().await.unwrap().stats.unwrap();
    assert_eq!(stats.clients, 4);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ping_is_answered_with_its_request_id() {
    let _serial = serial().await;
    let server = start_server(30.0);
    let mut client = connect(server.addr()).await;
    match client.request(Body::Ping(pb::Ping { client_time_us: 42 })).await.unwrap() {
        Body::Pong(p) => {
            assert_eq!(p.client_time_us, 42);
            assert!(p.server_time_us > 0);
        }
        other => panic!("expected Pong, got {other:?}"),
    }
}

//! Live tuning end to end: a real server editing a real config file, over real TCP.

use omicam_protocol::mask::decode_mask;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect, connect_with_token, serial, start_with_file};

const TOKEN: &str = "0123456789abcdef0123456789abcdef";

fn temp_config(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("omicron-tuning-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("omicam.toml");
    std::fs::write(&path, omicam::config::DEFAULT_CONFIG_TOML).expect("write config");
    path
}

fn set(edits: &[(&str, &str)]) -> Body {
    Body::SetConfig(pb::SetConfig {
        edits: edits.iter().map(|(k, v)| pb::ConfigEdit { key: k.to_string(), value_toml: v.to_string() }).collect(),
    })
}

fn ball_pixels(f: &pb::Frame) -> usize {
    let m = f.masks.iter().find(|m| m.class_id == 0).expect("ball mask streamed");
    decode_mask(&m.zlib, m.width, m.height).expect("mask decodes").iter().filter(|&&v| v != 0).count()
}

/// Reads frames until frame `n`, which must come within 10 s and not be skipped.
async fn frame_numbered(client: &mut omicam::client::Client, n: u64) -> pb::Frame {
    let wait = async {
        loop {
            let f = client.next_frame().await.expect("frames");
            if f.frame_number >= n {
                return f;
            }
        }
    };
    let f = tokio::time::timeout(std::time::Duration::from_secs(10), wait)
        .await
        .unwrap_or_else(|_| panic!("timed out waiting for frame {n}"));
    assert_eq!(f.frame_number, n, "frame {n} was streamed, not skipped");
    f
}

async fn running_config(client: &mut omicam::client::Client) -> pb::ConfigReply {
    match client.request(Body::GetConfig(pb::GetConfig::default())).await.expect("reply") {
        Body::ConfigReply(r) => r,
        other => panic!("expected ConfigReply, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_class_edit_changes_the_next_frame_and_bad_edits_change_nothing() {
    let _serial = serial().await;
    let path = temp_config("edit");
    let server = start_with_file(&path, TOKEN, "centre-still", 30.0);
    let mut client = connect_with_token(server.addr(), TOKEN).await;
    assert!(client.welcome().capabilities.iter().any(|c| c == "control"));
    let before = client.next_frame().await.expect("frame");
    assert!(ball_pixels(&before) > 100, "the ball is in view");

    // A ball class that matches nothing: hue 200-201 (blue) at full saturation only.
    let reply =
        client.request(set(&[("vision.classes[ball].boxes", "[{ min = [200, 99, 99], max = [201, 100, 100] }]")]));
    let ack = match reply.await.expect("reply") {
        Body::Ack(a) => a,
        other => panic!("expected Ack, got {other:?}"),
    };
    assert!(ack.effective_frame > 0);
    // At most the frame already in flight when the edit arrived used the old class.
    assert!(
        ack.effective_frame <= ack.arrived_after_frame + 2,
        "edit arrived after frame {}, first used by frame {}",
        ack.arrived_after_frame,
        ack.effective_frame
    );
    loop {
        let f = client.next_frame().await.expect("frame");
        if f.frame_number >= ack.effective_frame {
            assert_eq!(ball_pixels(&f), 0, "frame {} still shows the old ball class", f.frame_number);
            break;
        }
    }
    let edited = running_config(&mut client).await;
    assert!(edited.dirty && edited.toml.contains("min = [200, 99, 99]"));

    // Bad edits: each named, nothing changes.
    let bad = set(&[("stream.jpeg_quality", "0"), ("vision.mirror_radius_px", "-5")]);
    match client.request(bad).await.expect("reply") {
        Body::Error(e) => {
            assert_eq!(e.code, pb::ErrorCode::InvalidValue as i32);
            let fields: Vec<&str> = e.fields.iter().map(|f| f.field.as_str()).collect();
            assert!(fields.contains(&"stream.jpeg_quality") && fields.contains(&"vision.mirror_radius_px"), "{e:?}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(running_config(&mut client).await.toml, edited.toml, "a refused edit changes nothing");

    // Save: atomic, comments kept, previous file kept as .bak.
    assert!(matches!(client.request(Body::SaveConfig(pb::SaveConfig {})).await.expect("reply"), Body::Ack(_)));
    let saved = std::fs::read_to_string(&path).expect("saved file");
    assert!(saved.contains("min = [200, 99, 99]") && saved.contains("# Name shown in omicontrol's status bar."));
    let mut bak = path.clone().into_os_string();
    bak.push(".bak");
    assert_eq!(std::fs::read_to_string(bak).expect("backup"), omicam::config::DEFAULT_CONFIG_TOML);
    assert!(!running_config(&mut client).await.dirty);

    // An invalid file on reload is refused and the running config stays.
    std::fs::write(&path, "[stream]\njpeg_quality = \"high\"\n").expect("break the file");
    match client.request(Body::ReloadConfig(pb::ReloadConfig {})).await.expect("reply") {
        Body::Error(e) => assert!(e.message.contains("omicam.toml") && e.message.contains("unchanged"), "{e:?}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(running_config(&mut client).await.toml, saved);
    let f = client.next_frame().await.expect("frames still flow");
    assert_eq!(ball_pixels(&f), 0);

    // Revert after an unsaved edit goes back to the saved state.
    client.request(set(&[("stream.max_fps", "10")])).await.expect("reply");
    assert!(matches!(client.request(Body::RevertConfig(pb::RevertConfig {})).await.expect("reply"), Body::Ack(_)));
    assert_eq!(running_config(&mut client).await.toml, saved);
    std::fs::remove_dir_all(path.parent().expect("dir")).ok();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_the_token_a_client_may_watch_but_not_change() {
    let _serial = serial().await;
    let path = temp_config("auth");
    let server = start_with_file(&path, TOKEN, "centre-still", 30.0);
    let mut watcher = connect(server.addr()).await;
    assert!(watcher.welcome().capabilities.iter().any(|c| c == "watch_only"));
    for body in [
        set(&[("stream.max_fps", "10")]),
        Body::SaveConfig(pb::SaveConfig {}),
        Body::SetPaused(pb::SetPaused { paused: true }),
        Body::SetPose(pb::SetPose { pose: Some(pb::Pose::default()) }),
    ] {
        match watcher.request(body).await.expect("reply") {
            Body::Error(e) => {
                assert_eq!(e.code, pb::ErrorCode::Unauthorised as i32);
                assert!(e.message.contains("token"), "{}", e.message);
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }
    let wrong = connect_with_token(server.addr(), "not-the-token").await;
    assert!(wrong.welcome().capabilities.iter().any(|c| c == "watch_only"));
    // Watching still works, and reading the config needs no token.
    assert!(watcher.next_frame().await.is_ok());
    assert!(running_config(&mut watcher).await.toml.contains("[vision]"));
    assert_eq!(std::fs::read_to_string(&path).expect("file"), omicam::config::DEFAULT_CONFIG_TOML);
    std::fs::remove_dir_all(path.parent().expect("dir")).ok();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_paused_robot_reprocesses_its_held_frame_when_a_class_changes() {
    let _serial = serial().await;
    let path = temp_config("paused");
    let server = start_with_file(&path, TOKEN, "match-like", 30.0);
    let mut client = connect_with_token(server.addr(), TOKEN).await;
    let ack = |b: Body| match b {
        Body::Ack(a) => a,
        other => panic!("expected Ack, got {other:?}"),
    };
    let paused = ack(client.request(Body::SetPaused(pb::SetPaused { paused: true })).await.expect("reply"));
    assert!(paused.held_frame > 0, "the pause names the frame it holds: {paused:?}");
    // Frames in flight arrive, then the held one: the newest frame always reaches a client.
    let held = frame_numbered(&mut client, paused.held_frame).await;
    assert!(ball_pixels(&held) > 20, "the ball is in the held frame");
    // A paused camera gives no new frame: a server that waited for one would never answer.
    let a = ack(client
        .request(set(&[("vision.classes[ball].boxes", "[{ min = [200, 99, 99], max = [201, 100, 100] }]")]))
        .await
        .expect("answered while paused"));
    assert_eq!(a.effective_frame, held.frame_number + 1, "the held frame is processed again at once");
    let f = frame_numbered(&mut client, a.effective_frame).await;
    assert_eq!(ball_pixels(&f), 0, "with the new class");
    assert!(!f.jpeg.is_empty() && !held.jpeg.is_empty(), "both frames carry the picture");
    // Same picture: the robot did not move while paused.
    let pose = |f: &pb::Frame| f.localisation.as_ref().and_then(|l| l.pose);
    let (a, b) = (pose(&held).expect("the held frame's pose"), pose(&f).expect("the re-run's pose"));
    assert!((a.x_cm - b.x_cm).abs() < 0.5 && (a.y_cm - b.y_cm).abs() < 0.5, "{a:?} vs {b:?}");
    // Placing the robot while paused is answered at once too, from the held frame.
    let placed = pb::Pose { x_cm: 5.0, y_cm: 5.0, heading_deg: 0.0 };
    let a =
        ack(client.request(Body::SetPose(pb::SetPose { pose: Some(placed) })).await.expect("answered while paused"));
    loop {
        let f = client.next_frame().await.expect("frame");
        if f.frame_number < a.effective_frame {
            continue;
        }
        let l = f.localisation.expect("localisation");
        assert_eq!(l.status, pb::LocaliserStatus::Relocalised as i32, "the placed frame relocalises");
        let e = l.estimate.expect("an estimate");
        assert!((e.x_cm - 5.0).abs() < 0.5 && (e.y_cm - 5.0).abs() < 0.5, "started from the placed pose: {e:?}");
        break;
    }
    std::fs::remove_dir_all(path.parent().expect("dir")).ok();
}

//! A frame set for tuning: the robot saves its newest camera frame into a named set beside its
//! config, and the `dir:` source plays the set.

use omicam::source::SourceSpec;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect, connect_with_token, serial, start_with_file};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn captured_frames_land_in_the_set_and_the_dir_source_plays_them() {
    let _serial = serial().await;
    let dir = std::env::temp_dir().join(format!("omicron-frameset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let config = dir.join("omicam.toml");
    std::fs::write(&config, omicam::config::DEFAULT_CONFIG_TOML).expect("config");
    let server = start_with_file(&config, "tok", "centre-still", 15.0);
    let mut owner = connect_with_token(server.addr(), "tok").await;
    owner.next_frame().await.expect("a frame");
    let mut saved = Vec::new();
    for k in 1..=2u32 {
        match owner.request(Body::CaptureFrame(pb::CaptureFrame { set: "hall-b".into() })).await.expect("reply") {
            Body::CaptureReply(c) => {
                assert_eq!(c.frames_in_set, k, "{c:?}");
                assert!(c.frame_number > 0);
                saved.push(std::path::PathBuf::from(c.path));
            }
            other => panic!("expected CaptureReply, got {other:?}"),
        }
        owner.next_frame().await.expect("a frame");
    }
    let set = dir.join("framesets/hall-b");
    for p in &saved {
        assert!(p.starts_with(&set), "{} outside {}", p.display(), set.display());
        let img = omicam::source::decode_image_file(p).expect("a JPEG");
        assert_eq!([img.width, img.height], [1280, 720], "the camera's whole frame, not the stream's crop");
    }
    // A bad name, and a watcher without the token, are refused.
    match owner.request(Body::CaptureFrame(pb::CaptureFrame { set: "../up".into() })).await.expect("reply") {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "set" && f.reason.contains("expected"))),
        other => panic!("accepted: {other:?}"),
    }
    let mut watcher = connect(server.addr()).await;
    match watcher.request(Body::CaptureFrame(pb::CaptureFrame { set: "x".into() })).await.expect("reply") {
        Body::Error(e) => assert_eq!(e.code, pb::ErrorCode::Unauthorised as i32),
        other => panic!("a watcher captured: {other:?}"),
    }
    assert!(!dir.join("framesets/x").exists());
    // The set checked with the classes in force, then with the ball's boxes made impossible.
    let check = |set: &str| Body::CheckFrameSet(pb::CheckFrameSet { set: set.into() });
    let report = match owner.request(check("hall-b")).await.expect("reply") {
        Body::FrameSetReport(r) => r,
        other => panic!("expected FrameSetReport, got {other:?}"),
    };
    assert_eq!(report.frames.len(), 2);
    for f in &report.frames {
        assert!(f.ball && (f.yellow_goal || f.blue_goal), "{f:?}");
        assert!(f.classes.iter().any(|c| c.class == "ball" && c.pixels > 50), "{f:?}");
    }
    let impossible = pb::ConfigEdit {
        key: "vision.classes[ball].boxes".into(),
        value_toml: "[{ min = [0, 0, 0], max = [1, 1, 1] }]".into(),
    };
    assert!(matches!(
        owner.request(Body::SetConfig(pb::SetConfig { edits: vec![impossible] })).await.expect("reply"),
        Body::Ack(_)
    ));
    match owner.request(check("hall-b")).await.expect("reply") {
        Body::FrameSetReport(r) => assert!(r.frames.iter().all(|f| !f.ball), "the edit is what is checked: {r:?}"),
        other => panic!("expected FrameSetReport, got {other:?}"),
    }
    match owner.request(check("nowhere")).await.expect("reply") {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "set" && f.reason.contains("no frame set"))),
        other => panic!("expected a refusal, got {other:?}"),
    }
    // The set is a source.
    let mut source = omicam::source::open(&SourceSpec::Dir(set.clone()), Some(10.0)).expect("the set plays");
    let frame = source.next_frame().expect("a frame");
    assert_eq!([frame.width, frame.height], [1280, 720]);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_set_frame_is_shown_paused_with_its_thumbnail_and_sampled_as_the_camera_frame() {
    let _serial = serial().await;
    let dir = std::env::temp_dir().join(format!("omicron-frameset-show-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let config = dir.join("omicam.toml");
    std::fs::write(&config, omicam::config::DEFAULT_CONFIG_TOML).expect("config");
    let server = start_with_file(&config, "tok", "lap", 15.0);
    let mut owner = connect_with_token(server.addr(), "tok").await;
    // Two frames from different places on the lap.
    let mut files = Vec::new();
    for _ in 0..2 {
        for _ in 0..8 {
            owner.next_frame().await.expect("a frame");
        }
        match owner.request(Body::CaptureFrame(pb::CaptureFrame { set: "lap".into() })).await.expect("reply") {
            Body::CaptureReply(c) => files.push(std::path::PathBuf::from(c.path)),
            other => panic!("expected CaptureReply, got {other:?}"),
        }
    }
    let report = match owner.request(Body::CheckFrameSet(pb::CheckFrameSet { set: "lap".into() })).await.expect("reply")
    {
        Body::FrameSetReport(r) => r,
        other => panic!("expected FrameSetReport, got {other:?}"),
    };
    for f in &report.frames {
        let thumb = omicam::jpeg::default_codec().decode(&f.thumbnail).expect("a JPEG thumbnail");
        assert_eq!(thumb.width, omicam::frame_set::THUMBNAIL_WIDTH, "{}", f.file);
    }
    // Show the first: the robot pauses on it, and its pixels are the file's.
    let first = &report.frames[0].file;
    let show = |file: &str| Body::ShowSetFrame(pb::ShowSetFrame { set: "lap".into(), file: file.into() });
    let shown = match owner.request(show(first)).await.expect("reply") {
        Body::Ack(a) => a.held_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    assert!(shown > 0);
    let rect = pb::Rect { x: 300, y: 300, width: 40, height: 30 };
    let sample = pb::GetPixels { rect: Some(rect), max_pixels: 0, frame_number: shown };
    let pixels = match owner.request(Body::GetPixels(sample)).await.expect("reply") {
        Body::Pixels(p) => p,
        other => panic!("expected Pixels, got {other:?}"),
    };
    let file = omicam::source::decode_image_file(&files[0]).expect("decodes");
    let crop = omicam::config::Config::default().vision.crop;
    let view = file.crop(crop.clamped(file.width, file.height));
    let expected: Vec<u8> =
        (300..330u32).flat_map(|y| (300..340u32).map(move |x| (x, y))).flat_map(|(x, y)| view.pixel(x, y)).collect();
    assert_eq!(pixels.rgb, expected, "the robot's pixels of frame {shown} are the set file's");
    // The stream shows it, after the frames that were on their way.
    let mut seen = false;
    for _ in 0..30 {
        if owner.next_frame().await.expect("a frame").frame_number == shown {
            seen = true;
            break;
        }
    }
    assert!(seen, "frame {shown} reached the client");
    // A name that is not a frame of the set, or a set that does not exist, is refused by field.
    for (set, file, field) in
        [("lap", "../omicam.toml", "file"), ("lap", "none.jpg", "file"), ("nowhere", "a.jpg", "set")]
    {
        let body = Body::ShowSetFrame(pb::ShowSetFrame { set: set.into(), file: file.into() });
        match owner.request(body).await.expect("reply") {
            Body::Error(e) => assert!(e.fields.iter().any(|p| p.field == field), "{e:?}"),
            other => panic!("{set}/{file} accepted: {other:?}"),
        }
    }
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

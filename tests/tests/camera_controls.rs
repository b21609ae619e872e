//! The camera's controls over the wire: `[camera]` edits reach the (synthetic) camera, the
//! automatic exposure holds the floor through a dimming, and a source without controls says so.

use std::net::SocketAddr;

use omicam::config::Config;
use omicam::net::EmbeddedServer;
use omicam::source::SyntheticCamera;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect_with_token, serial};

fn camera_of(f: &pb::Frame) -> pb::CameraState {
    f.stats.as_ref().and_then(|s| s.camera.clone()).expect("every frame carries the camera's state")
}

fn scene_server(scene: &str, fps: f64, edit: impl FnOnce(&mut Config)) -> EmbeddedServer {
    let mut cfg = Config::default();
    edit(&mut cfg);
    let camera = SyntheticCamera::open(scene, Some(fps)).expect("scene");
    EmbeddedServer::start(cfg, Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0))).expect("server starts")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn halving_the_exposure_halves_the_floor() {
    let _serial = serial().await;
    let server = scene_server("centre-still", 15.0, |_| {});
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let before = camera_of(&client.next_frame().await.expect("frame"));
    assert!(before.exposure == 1.0 && !before.auto_exposure && before.error.is_empty(), "{before:?}");
    let edit = pb::ConfigEdit { key: "camera.exposure".into(), value_toml: "0.5".into() };
    let effective = match client.request(Body::SetConfig(pb::SetConfig { edits: vec![edit] })).await.expect("reply") {
        Body::Ack(a) => a.effective_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    // The frame after the one that applied it is the first taken at the new exposure.
    let after = loop {
        let f = client.next_frame().await.expect("frame");
        if f.frame_number > effective + 1 {
            break camera_of(&f);
        }
    };
    assert_eq!(after.exposure, 0.5);
    let ratio = after.mean_y / before.mean_y;
    assert!((ratio - 0.5).abs() < 0.08, "floor luma {} -> {} ({ratio:.2})", before.mean_y, after.mean_y);
    // Out of range: refused by key.
    let bad = pb::ConfigEdit { key: "camera.exposure".into(), value_toml: "100".into() };
    match client.request(Body::SetConfig(pb::SetConfig { edits: vec![bad] })).await.expect("reply") {
        Body::Error(e) => {
            assert!(e.fields.iter().any(|f| f.field == "camera.exposure" && f.reason.contains("expected")))
        }
        other => panic!("accepted: {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_automatic_exposure_holds_the_floor_when_the_lights_dim() {
    let _serial = serial().await;
    let server = scene_server("lights", 60.0, |c| c.camera.auto_exposure = true);
    let mut client = connect_with_token(server.addr(), server.token()).await;
    // The light is at 30 % from scene frame 90 to 150 (the source counts frames from 1).
    let state = loop {
        let f = client.next_frame().await.expect("frame");
        if f.frame_number >= 130 {
            break camera_of(&f);
        }
        assert!(f.frame_number < 150, "missed the dim part");
    };
    assert!(state.auto_exposure && state.target_y > 20.0, "{state:?}");
    assert!(state.exposure > 2.5, "exposure {} under a 30 % light", state.exposure);
    let off = (state.mean_y / state.target_y - 1.0).abs();
    assert!(off < 0.08, "floor luma {} against {}", state.mean_y, state.target_y);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_source_without_controls_says_so() {
    let _serial = serial().await;
    let still = omicron_e2e::rendered_still("controls");
    let mut cfg = Config::default();
    cfg.camera.exposure = 2.0;
    let source = omicam::source::open(&omicam::source::SourceSpec::Image(still.clone()), Some(15.0)).expect("source");
    let server = EmbeddedServer::start(cfg, source, SocketAddr::from(([127, 0, 0, 1], 0))).expect("server");
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let state = camera_of(&client.next_frame().await.expect("frame"));
    assert!(state.error.contains("no exposure"), "{state:?}");
    drop(server);
    let _ = std::fs::remove_dir_all(still.parent().expect("dir"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_named_control_the_camera_lacks_is_reported_by_name_and_the_rest_still_apply() {
    let _serial = serial().await;
    let server = scene_server("centre-still", 15.0, |_| {});
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let first = camera_of(&client.next_frame().await.expect("frame"));
    assert!(first.source.contains("synthetic scene `centre-still`"), "{first:?}");
    assert!(first.controls.is_empty(), "the synthetic camera has no device controls of its own");
    let edits = vec![
        pb::ConfigEdit { key: "camera.controls.power_line_frequency".into(), value_toml: "1".into() },
        pb::ConfigEdit { key: "camera.gain".into(), value_toml: "2.0".into() },
    ];
    let effective = match client.request(Body::SetConfig(pb::SetConfig { edits })).await.expect("reply") {
        Body::Ack(a) => a.effective_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    let state = loop {
        let f = client.next_frame().await.expect("frame");
        if f.frame_number > effective {
            break camera_of(&f);
        }
    };
    assert!(state.error.contains("power_line_frequency"), "{state:?}");
    assert_eq!(state.gain, 2.0, "the gain is in force beside the refused control");
    // A key that cannot be a control's is refused before it reaches the camera.
    let bad = pb::ConfigEdit { key: "camera.controls.Gain!".into(), value_toml: "1".into() };
    match client.request(Body::SetConfig(pb::SetConfig { edits: vec![bad] })).await.expect("reply") {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field.starts_with("camera.controls")), "{e:?}"),
        other => panic!("accepted: {other:?}"),
    }
}

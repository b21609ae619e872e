//! Every request that changes the robot, sent without the token and with a wrong one, over a
//! real socket: each is refused as UNAUTHORISED and the robot is left exactly as it was.

use omicam::net::handlers::Request;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect_with_token, serial, start_with_file};
use prost::Message;

const TOKEN: &str = "0123456789abcdef0123456789abcdef";

/// One message of every kind the protocol defines: each field number of the envelope decoded
/// from an empty embedded message, so a message added to the `.proto` is walked too.
fn every_message() -> Vec<Body> {
    (1..=536u32)
        .filter_map(|n| {
            let mut buf = Vec::new();
            prost::encoding::encode_key(n, prost::encoding::WireType::LengthDelimited, &mut buf);
            buf.push(0);
            pb::Envelope::decode(buf.as_slice()).ok().and_then(|e| e.body)
        })
        .collect()
}

/// The change with contents that would show if it were carried out.
fn potent(body: Body) -> Body {
    match body {
        Body::SetConfig(_) => Body::SetConfig(pb::SetConfig {
            edits: vec![pb::ConfigEdit { key: "stream.max_fps".into(), value_toml: "7.0".into() }],
        }),
        Body::SetPaused(_) => Body::SetPaused(pb::SetPaused { paused: true }),
        Body::SaveProfile(_) => Body::SaveProfile(pb::SaveProfile { name: "intruder".into() }),
        Body::LoadProfile(_) => Body::LoadProfile(pb::LoadProfile { name: "intruder".into() }),
        Body::SetPose(_) => {
            Body::SetPose(pb::SetPose { pose: Some(pb::Pose { x_cm: 60.0, y_cm: -40.0, heading_deg: 90.0 }) })
        }
        Body::Odometry(_) => {
            Body::Odometry(pb::Odometry { forward_cm: 50.0, left_cm: 30.0, turn_deg: 45.0, ..Default::default() })
        }
        other => other,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_change_without_the_token_is_refused_and_changes_nothing() {
    let _serial = serial().await;
    let dir = std::env::temp_dir().join(format!("omicron-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("omicam.toml");
    std::fs::write(&path, omicam::config::DEFAULT_CONFIG_TOML).expect("config written");
    // An edit the owner made and has not saved: a refused Save, Revert or Reload would lose it.
    let server = start_with_file(&path, TOKEN, "centre-still", 15.0);
    let mut owner = connect_with_token(server.addr(), TOKEN).await;
    let edit =
        pb::SetConfig { edits: vec![pb::ConfigEdit { key: "stream.jpeg_quality".into(), value_toml: "55".into() }] };
    assert!(matches!(owner.request(Body::SetConfig(edit)).await.expect("reply"), Body::Ack(_)));
    let config = |reply: Body| match reply {
        Body::ConfigReply(r) => (r.toml, r.dirty, r.generation),
        other => panic!("expected ConfigReply, got {other:?}"),
    };
    let before = config(owner.request(Body::GetConfig(pb::GetConfig::default())).await.expect("reply"));
    assert!(before.1, "the owner's edit is unsaved");

    let changes: Vec<Body> = every_message()
        .into_iter()
        .filter(|b| matches!(Request::sort(Some(b.clone())), Ok(Request::Change(_))))
        .map(potent)
        .collect();
    let names: Vec<&str> = changes
        .iter()
        .map(|b| match Request::sort(Some(b.clone())) {
            Ok(Request::Change(c)) => c.name(),
            _ => unreachable!("filtered to changes"),
        })
        .collect();
    let known = ["SetConfig", "SaveConfig", "ReloadConfig", "RevertConfig", "SetPaused", "SaveProfile", "LoadProfile"];
    for expected in known.iter().chain(&["SetPose", "Odometry", "StartRecording", "StopRecording", "ReplayControl"]) {
        assert!(names.contains(expected), "{expected} is walked: {names:?}");
    }

    for token in ["", "0123456789abcdef0123456789abcdee"] {
        let mut intruder = connect_with_token(server.addr(), token).await;
        assert!(intruder.welcome().capabilities.iter().any(|c| c == "watch_only"));
        for (body, name) in changes.iter().zip(&names) {
            match intruder.request(body.clone()).await.expect("a reply") {
                Body::Error(e) => {
                    assert_eq!(e.code, pb::ErrorCode::Unauthorised as i32, "{name} with token {token:?}: {e:?}");
                    assert!(e.message.contains(name) && e.message.contains("token"), "{}", e.message);
                }
                other => panic!("{name} with token {token:?} was not refused: {other:?}"),
            }
        }
    }

    // The robot is as it was: config text, dirty edit and generation, the file, no profile,
    // still streaming (not paused), and the pose not moved by the placement or the odometry.
    let after = config(owner.request(Body::GetConfig(pb::GetConfig::default())).await.expect("reply"));
    assert_eq!(after, before, "config text, dirty flag and generation unchanged");
    assert_eq!(std::fs::read_to_string(&path).expect("file"), omicam::config::DEFAULT_CONFIG_TOML);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n != "omicam.toml" && n != "omicam.token")
        .collect();
    assert!(leftovers.is_empty(), "no profile or other file written: {leftovers:?}");
    let first = owner.next_frame().await.expect("frame").frame_number;
    let mut f = owner.next_frame().await.expect("frame");
    while f.frame_number < first + 3 {
        f = owner.next_frame().await.expect("frames keep coming: not paused");
    }
    let l = f.localisation.expect("localisation");
    let pose = l.pose.expect("a pose");
    assert!(pose.x_cm.hypot(pose.y_cm) < 2.0, "the robot still stands on the centre spot: {pose:?}");
    assert_ne!(l.status, pb::LocaliserStatus::Relocalised as i32);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replies_frames_and_handshakes_are_not_requests() {
    for body in every_message() {
        let name = omicam_protocol::body_name(Some(&body));
        let is_reply = matches!(
            body,
            Body::Hello(_)
                | Body::Welcome(_)
                | Body::Error(_)
                | Body::Frame(_)
                | Body::Ack(_)
                | Body::Pong(_)
                | Body::ConfigReply(_)
                | Body::ProfileList(_)
                | Body::ProfileDiff(_)
                | Body::Pixels(_)
                | Body::RecordingReply(_)
                | Body::ReplayReply(_)
                | Body::Costmap(_)
                | Body::FieldReply(_)
                | Body::CaptureReply(_)
                | Body::FrameSetReport(_)
                | Body::Event(_)
        );
        match Request::sort(Some(body)) {
            Err(message) => {
                assert!(is_reply, "{name} is refused as not a request: {message}");
                assert!(message.contains(name), "{message}");
            }
            Ok(_) => assert!(!is_reply, "{name} is answered as a request"),
        }
    }
    assert!(Request::sort(None).is_err());
}

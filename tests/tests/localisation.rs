//! Localisation over the wire: poses in every frame, placing the robot, odometry in.

use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::{connect_with_token, serial, start_scene};

fn status(l: &pb::Localisation) -> pb::LocaliserStatus {
    pb::LocaliserStatus::try_from(l.status).unwrap_or(pb::LocaliserStatus::Unspecified)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_carry_the_pose_and_placing_the_robot_restarts_from_it() {
    let _serial = serial().await;
    // The robot stands on the centre spot facing +x. At 15 fps one frame's encode for this
    // client (about 10 ms) never outlasts the frame period, so no frame is coalesced away.
    let server = start_scene("centre-still", 15.0);
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let mut tracked = 0;
    for _ in 0..20 {
        let f = client.next_frame().await.unwrap();
        let l = f.localisation.expect("every frame carries localisation");
        if status(&l) == pb::LocaliserStatus::Lost {
            continue;
        }
        let p = l.pose.expect("a pose when not lost");
        assert!(p.x_cm.hypot(p.y_cm) < 2.0 && p.heading_deg.abs() < 1.0, "{p:?}");
        assert!(l.points >= 12 && l.line_points_cm.len() == 2 * l.points as usize);
        assert!(l.rays.len() == 96 && l.rays.iter().all(|r| r.expected_cm > 0.0));
        assert_eq!(l.filter, "kalman");
        // The ball lies still ahead-left; its field position comes from the pose.
        let ball = f.detections.iter().find(|d| d.class_id == 0 && d.rank == 0).expect("the ball is seen");
        assert!(ball.has_field_position);
        assert!((ball.field_x_cm - 45.0).hypot(ball.field_y_cm - 20.0) < 6.0, "{ball:?}");
        tracked += 1;
    }
    assert!(tracked >= 15, "tracking in {tracked} of 20 frames");

    let placed = pb::Pose { x_cm: 8.0, y_cm: -6.0, heading_deg: 5.0 };
    let effective = match client.request(Body::SetPose(pb::SetPose { pose: Some(placed) })).await.unwrap() {
        Body::Ack(a) => a.effective_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    assert!(effective > 0);
    loop {
        let f = client.next_frame().await.unwrap();
        if f.frame_number < effective {
            continue;
        }
        assert_eq!(f.frame_number, effective, "the frame the Ack names is streamed");
        let l = f.localisation.expect("localisation");
        assert_eq!(status(&l), pb::LocaliserStatus::Relocalised);
        let e = l.estimate.expect("the solver started from the placed pose");
        assert!((e.x_cm - 8.0).abs() < 0.5 && (e.y_cm + 6.0).abs() < 0.5, "{e:?}");
        // ...and the fit still finds the true pose from there.
        let p = l.pose.expect("pose");
        assert!(p.x_cm.hypot(p.y_cm) < 2.0, "{p:?}");
        break;
    }

    let bad = pb::SetPose { pose: Some(pb::Pose { x_cm: f32::NAN, ..placed }) };
    match client.request(Body::SetPose(bad)).await.unwrap() {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "pose.x_cm"), "{e:?}"),
        other => panic!("expected an error, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn odometry_moves_the_prediction_and_a_bad_value_is_refused_by_name() {
    let _serial = serial().await;
    let server = start_scene("centre-still", 30.0);
    let mut client = connect_with_token(server.addr(), server.token()).await;
    let pose_of = |f: &pb::Frame| f.localisation.as_ref().and_then(|l| l.pose);
    let mut f = client.next_frame().await.unwrap();
    while pose_of(&f).is_none() {
        f = client.next_frame().await.unwrap();
    }
    // The robot stands still; told it drove 10 cm forward, the localiser predicts it 10 cm on
    // from its last pose, then finds it where it is.
    let ok = pb::Odometry { forward_cm: 10.0, left_cm: 0.0, turn_deg: 0.0, has_imu: false, imu_heading_deg: 0.0 };
    assert!(matches!(client.request(Body::Odometry(ok)).await.unwrap(), Body::Ack(_)));
    let mut moved = None;
    for _ in 0..90 {
        let before = pose_of(&f);
        f = client.next_frame().await.unwrap();
        let estimate = f.localisation.as_ref().and_then(|l| l.estimate);
        if let (Some(b), Some(e)) = (before, estimate) {
            let d = (e.x_cm - b.x_cm).hypot(e.y_cm - b.y_cm);
            if d > 5.0 {
                moved = Some(d);
                break;
            }
        }
    }
    let moved = moved.expect("no frame's prediction moved by the odometry");
    assert!((moved - 10.0).abs() < 1.5, "predicted {moved:.2} cm on for 10 cm of odometry");
    let bad = pb::Odometry { turn_deg: f32::INFINITY, has_imu: true, imu_heading_deg: f32::NAN, ..ok };
    match client.request(Body::Odometry(bad)).await.unwrap() {
        Body::Error(e) => {
            let fields: Vec<&str> = e.fields.iter().map(|f| f.field.as_str()).collect();
            assert_eq!(fields, ["turn_deg", "imu_heading_deg"]);
        }
        other => panic!("expected an error, got {other:?}"),
    }
    // The lines say otherwise: within a few frames (the filter refuses one 10 cm jump, then
    // resets to the fix) the pose is back where the robot stands, on the centre spot.
    let mut back = None;
    for _ in 0..30 {
        let f = client.next_frame().await.unwrap();
        back = pose_of(&f).filter(|p| p.x_cm.hypot(p.y_cm) < 1.0);
        if back.is_some() {
            break;
        }
    }
    assert!(back.is_some(), "the pose never came back to the centre spot");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cost_map_field_and_evidence_the_field_view_draws_from() {
    let _serial = serial().await;
    let server = start_scene("centre-still", 15.0);
    // Watch only: reading the cost and the field needs no token.
    let mut watcher = omicron_e2e::connect(server.addr()).await;
    let mut f = watcher.next_frame().await.unwrap();
    // A tracked frame: refined from the prediction (the first is found by search).
    while f.localisation.as_ref().is_none_or(|l| l.pose.is_none() || l.estimate.is_none()) {
        f = watcher.next_frame().await.unwrap();
    }
    let l = f.localisation.clone().expect("localisation");
    // The optimiser's path starts at the estimate and ends at the fix; the ellipse's terms are set.
    let (first, last, fix) = (l.path.first().copied(), l.path.last().copied(), l.fix.expect("fix"));
    assert!(!l.path.is_empty() && l.path.len() <= 62, "{} iterates", l.path.len());
    let e = l.estimate.expect("estimate");
    assert!(first.is_some_and(|p| p == e), "path starts at the estimate: {first:?} vs {e:?}");
    let last = last.expect("last");
    assert!((last.x_cm - fix.x_cm).hypot(last.y_cm - fix.y_cm) < 0.01, "path ends at the fix");
    assert!(l.sigma_x_cm > 0.0 && l.cov_xy_cm2.is_finite() && l.cov_xy_cm2.abs() <= l.sigma_x_cm * l.sigma_y_cm);
    // Both goals are in view here: the pose they imply is sent, near the fix.
    let g = l.goal_pose.expect("the goals' pose");
    assert!((g.x_cm - fix.x_cm).hypot(g.y_cm - fix.y_cm) < 25.0, "goals' pose {g:?} vs fix {fix:?}");

    let get = pb::GetCostmap { frame_number: f.frame_number, ..Default::default() };
    let map = match watcher.request(Body::GetCostmap(get)).await.unwrap() {
        Body::Costmap(m) => m,
        other => panic!("expected a Costmap, got {other:?}"),
    };
    assert_eq!((map.frame_number, map.side, map.costs.len()), (f.frame_number, 101, 101 * 101));
    let pose = l.pose.expect("pose");
    assert!((map.centre_x_cm - pose.x_cm).abs() < 1e-3 && (map.heading_deg - pose.heading_deg).abs() < 1e-3);
    // The robot stands on the centre spot: the cost's minimum is within 1 cm of it and the pose.
    assert!(map.min_x_cm.hypot(map.min_y_cm) <= 1.0, "minimum at ({}, {})", map.min_x_cm, map.min_y_cm);
    assert!((map.min_x_cm - pose.x_cm).hypot(map.min_y_cm - pose.y_cm) <= 1.0);
    let lowest = map.costs.iter().copied().fold(f32::INFINITY, f32::min);
    assert_eq!(lowest, map.min_cost);

    let bad = pb::GetCostmap { window_cm: 200.0, step_cm: 0.1, ..Default::default() };
    match watcher.request(Body::GetCostmap(bad)).await.unwrap() {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "step_cm"), "{e:?}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    let unheld = pb::GetCostmap { frame_number: f.frame_number + 1_000_000, ..Default::default() };
    match watcher.request(Body::GetCostmap(unheld)).await.unwrap() {
        Body::Error(e) => assert!(e.fields.iter().any(|f| f.field == "frame_number"), "{e:?}"),
        other => panic!("expected a refusal, got {}", omicam_protocol::body_name(Some(&other))),
    }

    // The field the scene's localiser runs on, as a field file the app parses.
    let field = match watcher.request(Body::GetField(pb::GetField {})).await.unwrap() {
        Body::FieldReply(r) => omicam::field::FieldModel::from_toml(&r.toml, "FieldReply").expect("a field file"),
        other => panic!("expected a FieldReply, got {other:?}"),
    };
    assert!(field.goals.len() == 2 && !field.lines.is_empty(), "{}", field.name);

    // Relocalise needs the token; with it, the next frame searches the whole field.
    match watcher.request(Body::Relocalise(pb::Relocalise {})).await.unwrap() {
        Body::Error(e) => assert_eq!(e.code, pb::ErrorCode::Unauthorised as i32, "{e:?}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    let mut owner = connect_with_token(server.addr(), server.token()).await;
    let effective = match owner.request(Body::Relocalise(pb::Relocalise {})).await.unwrap() {
        Body::Ack(a) => a.effective_frame,
        other => panic!("expected Ack, got {other:?}"),
    };
    loop {
        let f = owner.next_frame().await.unwrap();
        if f.frame_number < effective {
            continue;
        }
        assert_eq!(f.frame_number, effective);
        let l = f.localisation.expect("localisation");
        assert_eq!(l.method, "search", "the relocalised frame ran the global search");
        assert!(l.estimate.is_none(), "with no estimate");
        let p = l.pose.expect("and found the robot again");
        assert!(p.x_cm.hypot(p.y_cm) < 2.0, "{p:?}");
        break;
    }
}

//! The field view driven through egui_kittest against real servers: several robots at once,
//! drawn where their servers say they are; placing one by dragging it; the cost heatmap; a robot
//! that goes away.

use crate::common;

use common::{Robot, TOKEN, drag, step_until};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicontrol::OmicontrolApp;
use omicontrol::app::MainView;
use omicontrol::recent::RecentRobots;

/// An app connected to every robot in `robots` (in order) with the token, on the field view once
/// each robot's field is known and each is drawn.
fn on_the_field(tag: &str, robots: &[&Robot]) -> Harness<'static, OmicontrolApp> {
    let dir = std::env::temp_dir().join(format!("omicontrol-field-{tag}-{}", std::process::id()));
    let app = OmicontrolApp::new(RecentRobots::load(Some(dir.join("recent.json")))).expect("app starts");
    let mut h =
        Harness::builder().with_size([1400.0, 900.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let ctx = h.ctx.clone();
    for r in robots {
        h.state_mut().connect_with_token(&ctx, r.server.addr().to_string(), TOKEN.into(), false);
        step_until(&mut h, "the robot connected", |app| app.is_connected());
    }
    h.get_by_label("Field").click();
    h.step();
    assert_eq!(h.state().main, MainView::Field);
    let n = robots.len();
    step_until(&mut h, "every robot's field known and every robot drawn", |app| {
        app.robots().iter().all(|e| e.screen.field.is_some()) && app.field_view.drawn.len() == n
    });
    h
}

/// The server's own pose for frame `n` (from the 10 s of evidence it keeps).
fn server_pose(robot: &Robot, n: u64) -> omicam::coords::Pose {
    let held = robot.server.core().evidence.get(n).unwrap_or_else(|| panic!("the server still holds frame {n}"));
    held.step.pose.unwrap_or_else(|| panic!("frame {n} has a pose on the server"))
}

#[test]
fn two_robots_on_different_scenes_are_drawn_where_their_servers_put_them() {
    let still = Robot::scene("field-still", "centre-still", 10.0);
    let lap = Robot::scene("field-lap", "lap", 10.0);
    let mut h = on_the_field("two", &[&still, &lap]);
    // A few frames on: the robot on the lap has moved, and both are still where their servers say.
    let first = h.state().field_view.drawn.iter().find(|d| d.index == 1).map(|d| d.pose).expect("drawn");
    step_until(&mut h, "the lapping robot moved 5 cm on screen", |app| {
        app.field_view
            .drawn
            .iter()
            .find(|d| d.index == 1)
            .is_some_and(|d| (d.pose.x - first.x).hypot(d.pose.y - first.y) > 5.0)
    });
    let app = h.state();
    let t = app.field_view.transform().expect("drawn with a transform");
    for d in &app.field_view.drawn {
        let robot = [&still, &lap][d.index];
        let truth = server_pose(robot, d.frame_number);
        let off = (d.pose.x - truth.x_cm).hypot(d.pose.y - truth.y_cm);
        assert!(off < 1.0, "robot {} drawn {off:.3} cm from its server's pose for frame {}", d.index, d.frame_number);
        assert!((d.pose.heading_deg - truth.heading_deg).abs() < 0.5);
        // ...and on screen where the transform puts that pose.
        assert!(d.screen.distance(t.to_screen([d.pose.x, d.pose.y])) < 0.01);
    }
    // The still robot stands on the centre spot.
    let s = app.field_view.drawn.iter().find(|d| d.index == 0).expect("the still robot is drawn");
    assert!(s.pose.x.hypot(s.pose.y) < 2.0, "{:?}", s.pose);
    // Both are listed with their localiser's status.
    let listed = ["tracking", "relocalised", "lost"].iter().map(|s| h.query_all_by_label(s).count()).sum::<usize>();
    assert_eq!(listed, 2, "each robot's entry names its status");
    // Clicking the lapping robot selects it.
    let at = h.state().field_view.drawn.iter().find(|d| d.index == 1).map(|d| d.screen).expect("drawn");
    common::click_at(&mut h, at, egui::Modifiers::NONE);
    step_until(&mut h, "the clicked robot selected", |app| app.selected() == 1);
}

#[test]
fn dragging_a_robot_places_it_and_its_server_starts_from_there() {
    let robot = Robot::scene("field-drag", "centre-still", 10.0);
    let mut h = on_the_field("drag", &[&robot]);
    let from = h.state().field_view.drawn[0].screen;
    let t = h.state().field_view.transform().expect("transform");
    let to = t.to_screen([40.0, 30.0]);
    drag(&mut h, from, to);
    step_until(&mut h, "the robot acknowledged the placement", |app| app.robot().and_then(|r| r.placed_at).is_some());
    let n = h.state().robot().and_then(|r| r.placed_at).expect("placed");
    let held = robot.server.core().evidence.get(n).expect("the placed frame is held");
    let e = held.step.estimate.expect("the solver started from the placement");
    let dropped = t.to_field(to);
    assert!((e.x_cm - dropped[0]).hypot(e.y_cm - dropped[1]) < 1.0, "estimate {e:?}, dropped at {dropped:?}");
    assert!((e.x_cm - 40.0).hypot(e.y_cm - 30.0) < 1.0, "{e:?}");
    assert_eq!(held.step.status, omicam::localise::TrackStatus::Relocalised);
    assert!(h.query_by_label_contains("placed from frame").is_some(), "the app says the robot took it");

    // Relocalise now: the robot drops the pose and the named frame ran the global search.
    h.get_by_label("Relocalise now").click();
    step_until(&mut h, "the robot acknowledged the relocalisation", |app| {
        app.robot().and_then(|r| r.placed_at).is_some_and(|m| m > n)
    });
    let m = h.state().robot().and_then(|r| r.placed_at).expect("relocalised");
    let held = robot.server.core().evidence.get(m).expect("the relocalised frame is held");
    assert_eq!(held.step.fix.method, omicam::localise::FixMethod::Search);
    assert!(held.step.estimate.is_none(), "searched with no estimate");
    assert!(h.query_by_label_contains("relocalising from frame").is_some());
}

#[test]
fn the_cost_heatmap_has_its_minimum_within_a_centimetre_of_the_pose() {
    let robot = Robot::scene("field-heat", "centre-still", 10.0);
    let mut h = on_the_field("heat", &[&robot]);
    h.get_by_label("Cost heatmap").click();
    step_until(&mut h, "the heatmap arrived", |app| app.field_view.heatmap().is_some());
    let (index, map) = h.state().field_view.heatmap().expect("heatmap");
    assert_eq!((index, map.side, map.costs.len()), (0, 101, 101 * 101));
    let pose = server_pose(&robot, map.frame_number);
    let off = f64::from(map.min_x_cm) - pose.x_cm;
    let off = off.hypot(f64::from(map.min_y_cm) - pose.y_cm);
    assert!(off <= 1.0, "minimum {off:.2} cm from the pose");
    assert!(f64::from(map.min_x_cm).hypot(f64::from(map.min_y_cm)) <= 1.0, "and from the centre spot");
    assert!(h.query_by_label_contains("minimum (").is_some(), "the legend names the minimum");
}

#[test]
fn a_robot_that_goes_away_greys_out_and_its_entry_says_why() {
    let stays = Robot::scene("field-stays", "centre-still", 10.0);
    let leaves = Robot::scene("field-leaves", "centre-still", 10.0);
    let mut h = on_the_field("leaves", &[&stays, &leaves]);
    drop(leaves);
    step_until(&mut h, "the robot's entry marked disconnected", |app| app.robots()[1].closed.is_some());
    let reason = h.state().robots()[1].closed.clone().expect("a reason");
    assert!(!reason.is_empty());
    h.run_steps(2);
    assert!(h.query_by_label("disconnected").is_some(), "its status says so");
    assert!(h.query_by_label(&reason).is_some(), "and why: {reason}");
    assert!(h.query_by_label("Reconnect").is_some());
    // The other robot carries on, selected, and the one that left is still drawn at its last pose.
    assert!(h.state().is_connected() && h.state().selected() == 0);
    assert!(!h.state().robots()[1].is_connected());
    assert!(h.state().field_view.drawn.iter().any(|d| d.index == 1));
}

/// A robot's evidence made by hand on the international field: a pose, line points on the lines
/// seen from it (and three off them), rays with two suspicious, an obstacle, the optimiser's path.
fn hand_made_track(field: &omicam::field::FieldModel) -> omicontrol::field_track::FieldTrack {
    use omicam_protocol::pb;
    let mut track = omicontrol::field_track::FieldTrack::default();
    let roles = omicontrol::field_track::Roles { ball: Some(0), goals: Vec::new() };
    for k in 0..=20u64 {
        let pose = omicam::coords::Pose { x_cm: 10.0 + k as f64, y_cm: -20.0, heading_deg: 40.0 };
        let mut points = Vec::new();
        for i in 0..180 {
            let a = f64::from(i) * 2.0f64.to_radians();
            if let Some(r) = (10..120).find(|r| {
                let p = pose.field_from_robot([f64::from(*r) * a.cos(), f64::from(*r) * a.sin()]);
                field.nearest_line(p).0 < 1.0
            }) {
                points.extend([(f64::from(r) * a.cos()) as f32, (f64::from(r) * a.sin()) as f32]);
            }
        }
        points.extend([20.0, 20.0, -30.0, 15.0, 5.0, -40.0]);
        let p = |x: f64, y: f64| pb::Pose { x_cm: x as f32, y_cm: y as f32, heading_deg: 40.0 };
        let rays = (0..24)
            .map(|i| pb::RayObservation {
                bearing_deg: i as f32 * 15.0,
                observed_cm: if (4..6).contains(&i) { 30.0 } else { 70.0 },
                expected_cm: 75.0,
                suspicious: (4..6).contains(&i),
            })
            .collect();
        let loc = pb::Localisation {
            pose: Some(p(pose.x_cm, pose.y_cm)),
            sigma_x_cm: 3.0,
            sigma_y_cm: 1.5,
            cov_xy_cm2: 2.0,
            status: pb::LocaliserStatus::Tracking as i32,
            fix: Some(p(pose.x_cm, pose.y_cm)),
            estimate: Some(p(pose.x_cm + 6.0, pose.y_cm + 5.0)),
            bound_cm: 50.0,
            path: vec![
                p(pose.x_cm + 6.0, pose.y_cm + 5.0),
                p(pose.x_cm + 2.0, pose.y_cm + 1.0),
                p(pose.x_cm, pose.y_cm),
            ],
            line_points_cm: points,
            rays,
            obstacles: vec![pb::Obstacle {
                bearing_deg: 67.5,
                distance_cm: 30.0,
                width_cm: 12.0,
                field_x_cm: (pose.x_cm + 41.0 * (107.5f64).to_radians().cos()) as f32,
                field_y_cm: (pose.y_cm + 41.0 * (107.5f64).to_radians().sin()) as f32,
                rays: 2,
                ..Default::default()
            }],
            ..Default::default()
        };
        let ball = pb::Detection {
            class_id: 0,
            visible: true,
            has_field_position: true,
            field_x_cm: 60.0,
            field_y_cm: 10.0,
            distance_cm: 50.0,
            ..Default::default()
        };
        track.push(k + 1, 1_000_000 + k * 50_000, &[ball], &loc, &roles);
    }
    track
}

#[test]
fn the_field_view_draws_the_evidence_it_is_given() {
    use omicontrol::views::{FieldView, RobotOnField};
    let field = omicam::field::FieldModel::preset("international").expect("preset");
    let track = hand_made_track(&field);
    let mut view = FieldView::default();
    view.show.path = true;
    view.show.rays = true;
    let state = (view, track, field);
    let mut h = Harness::builder().with_size([720.0, 560.0]).build_ui_state(
        |ui, (view, track, field): &mut (FieldView, omicontrol::field_track::FieldTrack, omicam::field::FieldModel)| {
            let robot = RobotOnField {
                index: 0,
                name: "hand-made",
                colour: egui::Color32::from_rgb(90, 200, 255),
                connected: true,
                can_control: true,
                track,
            };
            view.ui(ui, Some(field), &[robot], 0);
        },
        state,
    );
    h.run();
    let (view, _, _) = h.state();
    let drawn = view.drawn.first().expect("the robot is drawn");
    assert_eq!((drawn.frame_number, drawn.pose.x, drawn.pose.y), (21, 30.0, -20.0));
    let (ball, who) = view.fused_ball.clone().expect("the ball is drawn");
    assert_eq!((ball, who), ([60.0, 10.0], vec![0]));
    h.snapshot("field_view_evidence");
}

#[test]
fn a_lost_robot_lists_the_poses_it_considered_and_why_each_was_refused() {
    use egui_kittest::kittest::Queryable;
    use omicam_protocol::pb;
    use omicontrol::views::{FieldView, RobotOnField};
    let mut track = omicontrol::field_track::FieldTrack::default();
    let roles = omicontrol::field_track::Roles { ball: None, goals: Vec::new() };
    let pose = |x: f32, y: f32, h: f32| Some(pb::Pose { x_cm: x, y_cm: y, heading_deg: h });
    let loc = pb::Localisation {
        status: pb::LocaliserStatus::Lost as i32,
        fix: pose(4.7, -49.1, -95.5),
        candidates: vec![
            pb::Candidate {
                pose: pose(4.7, -49.1, -95.5),
                share_on_lines: 0.48,
                cost: 9.17,
                refusal: pb::CandidateRefusal::FewOnLines as i32,
            },
            pb::Candidate {
                pose: pose(-4.7, 49.1, 84.5),
                share_on_lines: 0.81,
                cost: 2.5,
                refusal: pb::CandidateRefusal::GoalsDisagree as i32,
            },
        ],
        ..Default::default()
    };
    track.push(7, 1_000_000, &[], &loc, &roles);
    let mut h = Harness::builder().with_size([420.0, 700.0]).build_ui_state(
        |ui, (view, track): &mut (FieldView, omicontrol::field_track::FieldTrack)| {
            let robot = RobotOnField {
                index: 0,
                name: "lost",
                colour: egui::Color32::from_rgb(90, 200, 255),
                connected: true,
                can_control: false,
                track,
            };
            view.controls_ui(ui, Some(&robot));
        },
        (FieldView::default(), track),
    );
    h.run();
    assert!(h.query_by_label_contains("Poses considered").is_some(), "the lost robot's candidates are listed");
    assert!(
        h.query_by_label_contains("(4.7, -49.1) cm, -96°: 48 % on lines, cost 9.17: too few points on lines").is_some()
    );
    assert!(
        h.query_by_label_contains(
            "(-4.7, 49.1) cm, 84°: 81 % on lines, cost 2.50: a goal is seen where the pose has none"
        )
        .is_some()
    );
}

//! The app driven through egui_kittest against real servers on loopback ports.

use crate::common;

use std::net::SocketAddr;

use common::{robot_screen, step_until};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::net::EmbeddedServer;
use omicam::source::SyntheticCamera;
use omicontrol::OmicontrolApp;
use omicontrol::recent::RecentRobots;

fn temp_recent(tag: &str) -> RecentRobots {
    let dir = std::env::temp_dir().join(format!("omicontrol-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    RecentRobots::load(Some(dir.join("recent.json")))
}

fn harness(app: OmicontrolApp) -> Harness<'static, OmicontrolApp> {
    Harness::builder().with_size([1000.0, 800.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app)
}

fn server() -> EmbeddedServer {
    EmbeddedServer::start(
        omicam::config::Config::default(),
        Box::new(SyntheticCamera::new(30.0)),
        SocketAddr::from(([127, 0, 0, 1], 0)),
    )
    .expect("embedded server starts")
}

#[test]
fn a_refused_connection_says_so_and_stays_on_the_connect_screen() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut h = harness(OmicontrolApp::new(temp_recent("refused")).unwrap());
    h.run();
    h.state_mut().connect.port = port;
    h.get_by_label("Connect").click();
    h.step();
    step_until(&mut h, "an error message", |app| app.connect.message.is_some());
    let msg = h.state().connect.message.clone().unwrap();
    assert!(msg.contains("Could not connect") && msg.contains(&port.to_string()), "{msg}");
    assert!(msg.to_lowercase().contains("refused"), "{msg}");
    assert!(h.query_by_label_contains("Could not connect").is_some(), "the error is on screen");
    assert!(h.query_by_label("Disconnect").is_none(), "still on the connect screen");
}

#[test]
fn connecting_shows_live_frames_and_remembers_the_robot() {
    let before_the_server = std::time::SystemTime::now();
    let server = server();
    let mut h = harness(OmicontrolApp::new(temp_recent("live")).unwrap());
    h.run();
    let addr = h.get_by_label("Address");
    addr.focus();
    h.step();
    // Replace the default host by typing.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("Address").type_text("127.0.0.1");
    h.state_mut().connect.port = server.addr().port();
    h.step();
    h.get_by_label("Connect").click();
    h.step();
    step_until(&mut h, "five frames on screen", |app| robot_screen(app).camera.frames_shown >= 5);
    assert!(robot_screen(h.state()).camera.frame_number() > 0);
    assert!(h.query_by_label("Disconnect").is_some(), "camera view is up");
    assert!(h.query_by_label_contains("camera").is_some(), "status bar shows the camera rate");
    step_until(&mut h, "a Ping/Pong round trip", |app| {
        app.connection().is_some_and(|c| c.link_stats().rtt_ms.is_some())
    });
    assert!(h.query_by_label_contains("rtt").is_some(), "status bar shows the round trip");
    // From capture to decoded on one host: positive, and no longer than the server has existed
    // (a unit or clock mistake breaks one or the other; a busy machine breaks neither).
    let latency = robot_screen(h.state()).camera.latency_ms();
    let lived_ms = before_the_server.elapsed().expect("the clock runs forward").as_secs_f64() * 1000.0;
    assert!(
        latency > 0.0 && latency <= lived_ms,
        "capture-to-decoded latency {latency} ms, server up {lived_ms:.0} ms"
    );
    h.get_by_label("Overlays").click();
    h.run_steps(2);
    h.get_by_label("Masks").click();
    h.step();
    assert!(!robot_screen(h.state()).camera.show_masks, "mask overlay toggles off");

    h.get_by_label("Disconnect").click();
    h.step();
    h.step();
    assert!(h.query_by_label("Connect").is_some(), "back on the connect screen");
    let remembered = format!("127.0.0.1:{}", server.addr().port());
    assert!(h.query_by_label(&remembered).is_some(), "recent robots lists {remembered}");
    // Remembered on disk too.
    let again = temp_recent_reload("live");
    assert_eq!(again.addresses, [remembered]);
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("omicontrol-test-live-{}", std::process::id())));
}

fn temp_recent_reload(tag: &str) -> RecentRobots {
    let dir = std::env::temp_dir().join(format!("omicontrol-test-{tag}-{}", std::process::id()));
    RecentRobots::load(Some(dir.join("recent.json")))
}

#[test]
fn a_server_that_goes_away_returns_the_app_to_the_connect_screen() {
    let server = server();
    let port = server.addr().port();
    let mut h = harness(OmicontrolApp::new(RecentRobots::in_memory(Vec::new())).unwrap());
    h.state_mut().connect.port = port;
    h.step();
    h.get_by_label("Connect").click();
    h.step();
    step_until(&mut h, "frames", |app| robot_screen(app).camera.frames_shown >= 2);
    drop(server);
    step_until(&mut h, "the disconnect notice", |app| app.connect.message.is_some());
    let msg = h.state().connect.message.clone().unwrap();
    assert!(msg.contains("Disconnected from") && msg.contains(&port.to_string()), "{msg}");
}

#[test]
fn demo_mode_starts_its_own_server_and_streams() {
    let mut app = OmicontrolApp::new(temp_recent("demo")).unwrap();
    let mut h =
        Harness::builder().with_size([1000.0, 800.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), {
            let ctx = egui::Context::default();
            let addr = app.start_demo(&ctx).unwrap();
            assert!(addr.ip().is_loopback(), "demo listens on loopback only");
            app
        });
    step_until(&mut h, "demo frames", |app| robot_screen(app).camera.frames_shown >= 3);
    assert!(h.state().is_connected());
}

#[test]
fn the_status_bar_shows_the_robot_controller_link() {
    let robot = common::Robot::scene("link", "centre-still", 30.0);
    // The controller: a UDP socket on this machine that answers with one report.
    let controller = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    controller.set_read_timeout(Some(std::time::Duration::from_secs(5))).expect("timeout");
    let target = format!("udp:{}", controller.local_addr().expect("addr")).parse().expect("target");
    let link = omicam::link::RobotLink::start(target, robot.server.core()).expect("link");
    let mut buf = [0u8; 512];
    let (_, peer) = controller.recv_from(&mut buf).expect("a summary arrives");
    let report = omicam_protocol::link::ControllerReport { forward_cm: 0.5, ..Default::default() };
    let bytes = omicam::link::frame(&prost::Message::encode_to_vec(&report)).expect("frames");
    controller.send_to(&bytes, peer).expect("report sent");
    let mut h = common::connected(&robot, common::TOKEN, [1400.0, 800.0]);
    step_until(&mut h, "the link's state in the frame stats", |app| {
        robot_screen(app).camera.server_stats().link.as_ref().is_some_and(|l| l.up && l.received >= 1)
    });
    h.run_steps(2);
    assert!(h.query_by_label_contains("Hz out").is_some(), "the status bar shows the controller's rates");
    // Unreachable controller: the bar says it is down.
    drop(link);
    drop(controller);
    let missing = "serial:/nonexistent/ttyNONE".parse().expect("target");
    let _down = omicam::link::RobotLink::start(missing, robot.server.core()).expect("link");
    step_until(&mut h, "the link reported down", |app| {
        robot_screen(app).camera.server_stats().link.as_ref().is_some_and(|l| !l.up)
    });
    h.run_steps(2);
    assert!(h.query_by_label("controller down").is_some(), "the status bar says the controller is down");
}

#[test]
fn capture_saves_the_camera_frame_to_a_set_on_the_robot() {
    let robot = common::Robot::scene("capture", "centre-still", 15.0);
    let mut h = common::connected(&robot, common::TOKEN, [1400.0, 800.0]);
    step_until(&mut h, "frames on screen", |app| robot_screen(app).camera.frames_shown >= 2);
    h.get_by_label("Capture").click();
    h.step();
    step_until(&mut h, "the capture's reply", |app| robot_screen(app).capture_message.is_some());
    let (err, text) = robot_screen(h.state()).capture_message.clone().expect("a message");
    assert!(!err && text.contains("1 in the set"), "{text}");
    let set = robot.dir.join("framesets/venue");
    let files: Vec<_> = std::fs::read_dir(&set).expect("the set's directory").collect();
    assert_eq!(files.len(), 1, "one frame in {}", set.display());
    h.run_steps(2);
    assert!(h.query_by_label_contains("1 in the set").is_some(), "the toolbar says so");
    h.get_by_label("Check set").click();
    h.step();
    step_until(&mut h, "the set's check", |app| robot_screen(app).set_report.is_some());
    let report = robot_screen(h.state()).set_report.clone().expect("a report").expect("not refused");
    assert_eq!(report.frames.len(), 1);
    assert!(report.frames[0].ball, "{report:?}");
    h.run_steps(2);
    assert!(h.query_by_label_contains("ball and both goals found in").is_some(), "the report's window is up");
    // Its thumbnail strip: clicking the frame pauses the robot on it, and the app samples it.
    let file = report.frames[0].file.clone();
    h.get_by_label(&format!("Show {file} on the robot")).click();
    h.step();
    step_until(&mut h, "the robot paused on the set frame", |app| {
        robot_screen(app).session.as_ref().is_some_and(|s| s.paused && s.held_frame.is_some_and(|f| f > 0))
    });
    let held = robot_screen(h.state()).session.as_ref().and_then(|s| s.held_frame).expect("held");
    step_until(&mut h, "the set frame on screen", |app| robot_screen(app).camera.frame_number() >= held);
    h.run_steps(2);
    assert!(h.query_by_label_contains(&format!("Showing {file}")).is_some(), "the notice names the frame");
}

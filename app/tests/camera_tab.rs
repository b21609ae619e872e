//! The Camera settings tab driven through egui_kittest against a real in-process omicam server
//! on the synthetic camera, whose exposure and white balance are modelled: what the tab sets
//! is what the server's config and frame stats end with.

use crate::common;

use common::{Robot, TOKEN, robot_screen, step_until};
use egui_kittest::kittest::Queryable;

fn camera_state(app: &omicontrol::OmicontrolApp) -> omicam_protocol::pb::CameraState {
    robot_screen(app).camera.server_stats().camera.clone().unwrap_or_default()
}

#[test]
fn the_camera_tab_shows_the_source_and_puts_its_settings_in_force() {
    let robot = Robot::scene("camera-tab", "centre-still", 15.0);
    let mut h = common::connected(&robot, TOKEN, [1400.0, 900.0]);
    h.get_by_label("Camera settings").click();
    h.run_steps(2);
    // What the camera is, and that a synthetic one has no device controls of its own.
    assert!(h.query_all_by_label_contains("synthetic scene `centre-still`").next().is_some(), "the source is named");
    assert!(h.query_by_label_contains("has no device controls").is_some());
    assert!(h.query_by_label("off").is_some(), "the controller is off in the shipped config");

    // Turning the controller on: the robot's config, then its frame stats, say so.
    h.get_by_label("Automatic exposure").click();
    step_until(&mut h, "the robot runs the automatic exposure", |app| camera_state(app).auto_exposure);
    assert_eq!(robot.value("camera.auto_exposure"), "true");
    assert!(h.query_by_label("settled").is_some() || h.query_by_label("adjusting").is_some());

    // A fixed white balance: off automatic, at daylight, and the camera takes it.
    h.get_by_label("auto white balance").click();
    step_until(&mut h, "the camera holds 5500 K", |app| camera_state(app).white_balance_k == 5500.0);
    assert_eq!(robot.value("camera.white_balance_k"), "5500.0");
    assert!(camera_state(h.state()).error.is_empty(), "{:?}", camera_state(h.state()).error);

    // Undo goes back through the same edits.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    step_until(&mut h, "automatic white balance again", |app| camera_state(app).white_balance_k == 0.0);
}

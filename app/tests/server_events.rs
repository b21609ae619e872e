//! The robot's events in the app: a camera whose files vanish shows in the status bar with the
//! reason, and the alert goes when frames come back.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicontrol::OmicontrolApp;

use crate::common::{self, Robot, TOKEN};

/// Steps until a label containing `text` is shown (or not, with `shown` false), within 20 s.
fn step_until_label(h: &mut Harness<'_, OmicontrolApp>, text: &str, shown: bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while h.query_by_label_contains(text).is_some() != shown {
        assert!(Instant::now() < deadline, "timed out waiting for `{text}` to be shown: {shown}");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_camera_that_fails_shows_in_the_status_bar_with_the_reason_until_it_is_back() {
    use omicam::world::{Renderer, Scene, Scratch};
    let dir = std::env::temp_dir().join(format!("omicontrol-test-events-frames-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("frames dir");
    let scene = Scene::load("centre-still").expect("scene");
    let (img, _) = Renderer::new(&scene, 1).render(scene.state(0), &mut Scratch::default());
    let jpeg = omicam::jpeg::default_codec().encode(&img, 85).expect("encodes");
    let frame = dir.join("0001.jpg");
    std::fs::write(&frame, &jpeg).expect("frame written");
    let source = omicam::source::DirSource::open(&dir, 15.0).expect("dir source");
    let robot = Robot::start("events", omicam::config::DEFAULT_CONFIG_TOML, Box::new(source));
    let mut h = common::connected(&robot, TOKEN, [1400.0, 900.0]);
    assert!(h.query_by_label_contains("camera lost").is_none());

    std::fs::remove_file(&frame).expect("frame removed");
    step_until_label(&mut h, "camera lost: ", true);
    // One label: what failed, the file and the OS's reason.
    let alert = format!("camera lost: cannot read {}: No such file", frame.display());
    assert!(h.query_by_label_contains(&alert).is_some(), "the status bar shows `{alert}`");

    std::fs::write(&frame, &jpeg).expect("frame put back");
    step_until_label(&mut h, "camera lost: ", false);
    let _ = std::fs::remove_dir_all(&dir);
}

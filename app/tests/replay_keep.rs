//! After the review: B taken from a venue profile beside the recording, B kept as a profile and
//! sent to another robot, A's frame (masks remade from the recorded config) beside B's, and a
//! marked part saved as a recording of its own. On a recording of `kidnap` made by the server's
//! recorder, laid out as on a robot: `ROBOT/recordings/game.mcap` beside `ROBOT/profiles/`.

use crate::common;

use std::path::{Path, PathBuf};

use common::{Robot, TOKEN, settle, step_until};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::record::{RecordOptions, Recording};
use omicontrol::OmicontrolApp;
use omicontrol::recent::RecentRobots;

/// A ball box too narrow for most of the ball's pixels.
const NARROW_BALL: &str = "[{ min = [10, 60, 35], max = [20, 100, 100] }]";

/// A robot directory with 40 frames of `kidnap` in `recordings/game.mcap` and a venue profile
/// `dim` (the shipped calibration with the narrow ball box) in `profiles/`; removed on drop.
struct RobotDir(PathBuf);

impl RobotDir {
    fn make(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("omicontrol-keep-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = omicam::config::Config::default();
        omicam::record::record_scene(
            "kidnap",
            120..160,
            cfg,
            &dir.join("recordings/game.mcap"),
            RecordOptions::default(),
            |_, _| {},
        )
        .expect("the scene records");
        let mut editor =
            omicam::config_edit::ConfigEditor::new(omicam::config::DEFAULT_CONFIG_TOML, None).expect("editor");
        editor.set(&[("vision.classes[ball].boxes".into(), NARROW_BALL.into())]).expect("a valid edit");
        omicam::profiles::write(&dir.join("profiles"), "dim", &editor).expect("profile written");
        Self(dir)
    }

    fn recording(&self) -> PathBuf {
        self.0.join("recordings/game.mcap")
    }
}

impl Drop for RobotDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn app_on(path: &Path) -> Harness<'static, OmicontrolApp> {
    let app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new())).expect("app starts");
    let mut h =
        Harness::builder().with_size([1600.0, 1000.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let ctx = h.ctx.clone();
    h.state_mut().open_recording(&ctx, path).expect("the recording opens");
    step_until(&mut h, "the review paused on its first frame", |app| app.robot().is_some_and(|r| r.review_ready()));
    h
}

fn review(app: &OmicontrolApp) -> &omicontrol::replay::Review {
    app.robot().and_then(|r| r.review.as_deref()).expect("a review")
}

fn review_mut(app: &mut OmicontrolApp) -> &mut omicontrol::replay::Review {
    app.robot_mut().and_then(|r| r.review.as_deref_mut()).expect("a review")
}

fn b_done(h: &mut Harness<'static, OmicontrolApp>) {
    step_until(h, "B re-run", |app| review(app).ab.as_ref().is_some_and(|a| !a.running()));
    let ab = review(h.state()).ab.as_ref().expect("a run");
    assert!(ab.error().is_none(), "{:?}", ab.error());
}

#[test]
fn b_from_a_venue_profile_is_kept_as_a_profile_and_sent_to_another_robot() {
    let robot_dir = RobotDir::make("profile");
    let mut h = app_on(&robot_dir.recording());
    // The profile beside the recording is offered, and B is the recorded config under it.
    let profiles = review(h.state()).profiles.clone();
    assert_eq!(profiles.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(), ["dim"]);
    // The replay server has them too: the Config tab loads one onto the live re-run.
    h.state_mut().robot_mut().and_then(|r| r.session.as_mut()).expect("session").list_profiles();
    step_until(&mut h, "the replay lists the robot's profiles", |app| {
        app.robot().and_then(|r| r.session.as_ref()).is_some_and(|s| s.profiles == ["dim"])
    });
    h.get_by_label("B from a venue profile").click();
    h.run_steps(2);
    h.get_by_label("dim").click();
    b_done(&mut h);
    let result = review(h.state()).ab.as_ref().and_then(|a| a.result()).expect("a result");
    let b = omicam::config::Config::from_toml_str(&result.config_toml, "B").expect("B loads");
    assert_eq!(b.vision.classes[0].boxes[0].max[0], 20.0, "B's ball box is the profile's");
    let rec = Recording::open(&robot_dir.recording()).expect("opens");
    let recorded = omicam::config::Config::from_toml_str(&rec.configs[0].toml, "A").expect("A loads");
    assert_eq!(b.localisation, recorded.localisation, "outside the profile's sections B is the recorded config");
    let ball = result.by_class.iter().find(|c| c.class == "ball").expect("a ball row");
    assert!(ball.differing > 0, "the narrow box changes ball detections");
    assert!(result.by_class.iter().filter(|c| c.class != "ball").all(|c| c.differing == 0));

    // Keep B as a profile of the robot the recording came from.
    review_mut(h.state_mut()).profile_name = "after-game".into();
    h.get_by_label("Save B as profile").click();
    h.run_steps(2);
    let saved = robot_dir.0.join("profiles/after-game.toml");
    let text = std::fs::read_to_string(&saved).expect("the profile is written");
    let table: toml::Table = toml::from_str(&text).expect("TOML");
    assert_eq!(
        table.keys().collect::<Vec<_>>(),
        ["camera", "stream", "vision"],
        "a profile holds the calibration only"
    );
    assert!(review(h.state()).profiles.iter().any(|(n, _)| n == "after-game"), "offered from now on");

    // Send B to a robot connected beside the replay: it runs B's ball box, unsaved.
    let other = Robot::scene("keep-target", "centre-still", 30.0);
    let ctx = h.ctx.clone();
    h.state_mut().connect_with_token(&ctx, other.server.addr().to_string(), TOKEN.into(), false);
    step_until(&mut h, "the second robot connected", |app| app.robots().len() == 2 && app.robots()[1].is_connected());
    h.state_mut().select(0);
    h.run_steps(2);
    let targets = review(h.state()).targets.clone();
    assert_eq!(targets.iter().map(|(i, _)| *i).collect::<Vec<_>>(), [1], "the other robot takes B, the replay not");
    h.get_by_label("Send B to robot").click();
    h.run_steps(2);
    // The menu's entry, drawn last (the robot list names it too).
    h.query_all_by_label(&targets[0].1).last().expect("the menu names the robot").click();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while other.config().vision.classes[0].boxes[0].max[0] != 20.0 {
        assert!(std::time::Instant::now() < deadline, "the other robot never ran B's ball box");
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(other.store.read(|e| e.dirty()), "unsaved there until its team saves it");
    assert_eq!(other.config().localisation, omicam::config::Config::default().localisation, "only the calibration");
}

#[test]
fn a_beside_b_shows_the_masks_the_robot_had_while_b_runs_an_edit() {
    let robot_dir = RobotDir::make("beside");
    let mut h = app_on(&robot_dir.recording());
    let edit = vec![("vision.classes[ball].boxes".to_string(), NARROW_BALL.to_string())];
    h.state_mut()
        .robot_mut()
        .and_then(|r| r.session.as_mut())
        .expect("session")
        .edit("narrow ball", edit, None)
        .expect("valid");
    settle(&mut h);
    h.get_by_label("A beside B").click();
    for _ in 0..5 {
        h.key_press(egui::Key::ArrowRight);
        h.step();
    }
    let rec = Recording::open(&robot_dir.recording()).expect("opens");
    let target = rec.frames[5].frame_number;
    let shows = |app: &OmicontrolApp, n: u64| {
        app.robot().is_some_and(|r| {
            r.camera.server_stats().replay.is_some_and(|s| s.recorded_frame == n)
                && !r.replay_busy()
                && r.a_view().is_some_and(|a| a.frame_number() == n && !a.mask_pixels().is_empty())
        })
    };
    step_until(&mut h, "A and B on the same recorded frame", |app| shows(app, target));
    // A's masks are the recorded config's on the recorded picture, worked out here on its own.
    let at = rec.frames[5].image.expect("a picture");
    let image = omicam::source::decode_recorded(&rec.image(at).expect("read")).expect("decode");
    let cfg = omicam::record::config_from_record(rec.config_at(target).expect("a config")).expect("loads");
    let mut p = omicam::core::Pipeline::new(std::sync::Arc::new(cfg), 1).expect("pipeline");
    let truth = p.step(&omicam::core::FrameInput::new(image, target, rec.frames[5].capture_us));
    // Streamed (and so drawn) at the view's size.
    let view = &truth.vision.view;
    let set =
        |m: &omicam::frame::Mask| m.resize_nearest(view.width, view.height).data.iter().filter(|&&v| v != 0).count();
    let robot = h.state().robot().expect("robot");
    let a: std::collections::BTreeMap<u32, usize> = robot.a_view().expect("A").mask_pixels().into_iter().collect();
    let b: std::collections::BTreeMap<u32, usize> = robot.camera.mask_pixels().into_iter().collect();
    assert_eq!(a.get(&0).copied(), Some(set(&truth.vision.masks[0])), "A's ball mask is the robot's");
    assert!(a[&0] > 0, "the ball is in view at frame {target}");
    assert!(b[&0] < a[&0], "B's narrow box keeps fewer ball pixels: {} vs {}", b[&0], a[&0]);
    for id in a.keys().filter(|&&id| id != 0) {
        assert_eq!(a.get(id), b.get(id), "class {id} is untouched by the ball edit");
    }
    assert!(h.query_by_label_contains("A: as the robot saw it").is_some());
}

#[test]
fn a_marked_part_is_saved_as_a_recording_of_its_own() {
    let robot_dir = RobotDir::make("part");
    let mut h = app_on(&robot_dir.recording());
    let rec = Recording::open(&robot_dir.recording()).expect("opens");
    let on =
        |app: &OmicontrolApp| app.robot().and_then(|r| r.camera.server_stats().replay).map_or(0, |s| s.recorded_frame);
    for (steps, key) in [(3, egui::Key::I), (10, egui::Key::O)] {
        for _ in 0..steps {
            h.key_press(egui::Key::ArrowRight);
            h.step();
        }
        let want = if key == egui::Key::I { rec.frames[3].frame_number } else { rec.frames[13].frame_number };
        step_until(&mut h, "the step landed", |app| on(app) == want && app.robot().is_some_and(|r| !r.replay_busy()));
        h.key_press(key);
        h.step();
    }
    let (a, b) = (rec.frames[3].frame_number, rec.frames[13].frame_number);
    assert_eq!(review(h.state()).marked(), Some((a, b)));
    assert!(h.query_by_label_contains(&format!("frames {a} to {b}")).is_some(), "the part is named on screen");
    let out = robot_dir.0.join("part.mcap");
    review_mut(h.state_mut()).cut_to = out.display().to_string();
    h.get_by_label("Save part .mcap").click();
    h.run_steps(2);
    let said = review(h.state()).message.clone();
    assert!(said.as_ref().is_some_and(|(e, m)| !e && m.contains("11 frames")), "{said:?}");
    let part = Recording::open(&out).expect("the part opens");
    assert_eq!(part.frames.iter().map(|f| f.frame_number).collect::<Vec<_>>(), (a..=b).collect::<Vec<_>>());
    assert!(part.frames.iter().all(|f| f.image.is_some() && f.frame.is_some()));
    assert_eq!(part.configs[0].toml, rec.config_at(a).expect("a config").toml);
}

//! Replay review driven through egui_kittest: a recording of the `kidnap` scene made by the
//! server's own recorder, opened in the app (an embedded replay server plays it), stepped,
//! jumped through by event, re-run with a changed ball threshold (A/B), and opened cut short.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::step_until;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::record::{Rate, RecordOptions, Recording};
use omicontrol::OmicontrolApp;
use omicontrol::recent::RecentRobots;

/// Frames 120 to 199 of `kidnap`: the robot patrols, is carried away at frame 150 (5 s), and
/// finds itself again. Recorded once per test binary.
fn recording() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let path = std::env::temp_dir().join(format!("omicontrol-replay-test-{}.mcap", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let options = RecordOptions { images: Rate::Every, evidence: Rate::Every, frames: Rate::Every };
        omicam::record::record_scene("kidnap", 120..200, omicam::config::Config::default(), &path, options, |_, _| {})
            .expect("the scene records");
        path
    })
}

fn app_on(_tag: &str, path: &Path) -> Harness<'static, OmicontrolApp> {
    let app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new())).expect("app starts");
    let mut h =
        Harness::builder().with_size([1400.0, 1000.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let ctx = h.ctx.clone();
    h.state_mut().open_recording(&ctx, path).expect("the recording opens");
    h
}

/// The recorded frame the replay server has on screen.
fn on_screen(app: &OmicontrolApp) -> u64 {
    app.robot().and_then(|r| r.camera.server_stats().replay).map_or(0, |s| s.recorded_frame)
}

fn paused_on_first(h: &mut Harness<'static, OmicontrolApp>, rec: &Recording) -> u64 {
    let first = rec.frames[0].frame_number;
    step_until(h, "the review paused on the first frame", |app| {
        app.robot().is_some_and(|r| r.review_ready() && on_screen(app) == first)
    });
    first
}

#[test]
fn stepping_ten_frames_shows_what_the_recording_holds_for_that_frame() {
    let path = recording();
    let rec = Recording::open(path).expect("opens");
    let mut h = app_on("step", path);
    let first = paused_on_first(&mut h, &rec);
    for _ in 0..10 {
        h.key_press(egui::Key::ArrowRight);
        h.step();
    }
    let target = rec.frames[10].frame_number;
    assert_eq!(target, first + 10);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while !(on_screen(h.state()) == target && h.state().robot().is_some_and(|r| !r.replay_busy())) {
        assert!(std::time::Instant::now() < deadline, "frame {} on screen, not {target}", on_screen(h.state()));
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let recorded = rec.frames[10].frame.as_ref().expect("frame 10 was recorded");
    let app = h.state();
    let robot = app.robot().expect("the replay robot");
    // The detections on screen are the recording's: the same picture through the same config.
    let key = |d: &omicam_protocol::pb::Detection| (d.class_id, d.rank, d.bbox, d.area_px, d.centroid_x_px.to_bits());
    let shown: Vec<_> = robot.camera.detections().iter().map(key).collect();
    let kept: Vec<_> = recorded.detections.iter().map(key).collect();
    assert_eq!(shown, kept, "frame {target}'s detections");
    // ...and the recorded ones (A) are drawn over them for comparison.
    assert_eq!(robot.camera.reference, recorded.detections, "A is the recording's frame {target}");
    // The recorded pose is the one the timeline names, and the live re-run agrees with it.
    let pose = recorded.localisation.as_ref().and_then(|l| l.pose).expect("a recorded pose");
    let line = format!("({:.1}, {:.1}) cm", pose.x_cm, pose.y_cm);
    assert!(h.query_by_label_contains(&line).is_some(), "the timeline shows the recorded pose {line}");
    let live = robot.track.latest().and_then(|e| e.pose()).expect("the replay localised the frame");
    assert!((live.x - f64::from(pose.x_cm)).hypot(live.y - f64::from(pose.y_cm)) < 1.0, "{live:?} vs {pose:?}");
    assert!(h.query_by_label(&format!("frame {target}")).is_some(), "the frame number is on screen");

    // Save the frame as a picture: the streamed image, with the ball's box in its class colour.
    h.get_by_label("Save frame PNG").click();
    h.run_steps(2);
    let review = h.state().robot().and_then(|r| r.review.as_ref()).expect("review");
    let png = review.png_path(target);
    assert!(review.message.as_ref().is_some_and(|(e, m)| !e && m.contains("saved")), "{:?}", review.message);
    let img = image::open(&png).expect("a PNG").to_rgb8();
    let robot = h.state().robot().expect("robot");
    let (w, hgt) = (robot.camera.pixels().width, robot.camera.pixels().height);
    assert_eq!((img.width(), img.height()), (w, hgt));
    let b = recorded
        .detections
        .iter()
        .find(|d| d.class_id == 0 && d.rank == 0)
        .and_then(|d| d.bbox)
        .expect("the recording's frame shows the ball");
    let k = robot.camera.scale();
    let corner = img.get_pixel((b.x as f32 * k) as u32, (b.y as f32 * k) as u32).0;
    assert_eq!(corner, [255, 255, 255], "the box corner is drawn (A's white over B's)");
    let _ = std::fs::remove_file(&png);
}

#[test]
fn the_next_event_key_lands_on_the_frame_the_recording_marks() {
    let path = recording();
    let rec = Recording::open(path).expect("opens");
    let mut h = app_on("event", path);
    let first = paused_on_first(&mut h, &rec);
    // The kidnap: the first localisation event after the start-up search.
    let marked = rec
        .events
        .iter()
        .find(|e| e.frame_number > first + 5 && ["lost", "relocalised", "jump"].contains(&e.kind.as_str()))
        .expect("the recording marks the kidnap");
    assert!((145..=165).contains(&(marked.frame_number - first + 120)), "marked at {marked:?}");
    // Only that kind is shown and jumped between.
    let kind = match marked.kind.as_str() {
        "lost" => omicontrol::replay::MarkerKind::Lost,
        "relocalised" => omicontrol::replay::MarkerKind::Relocalised,
        _ => omicontrol::replay::MarkerKind::Jump,
    };
    let review = h.state_mut().robot_mut().and_then(|r| r.review.as_deref_mut()).expect("review");
    review.shown = [kind].into_iter().collect();
    // Skip any marker of that kind at start-up.
    let stops: Vec<u64> = review.timeline.markers.iter().filter(|m| m.kind == kind).map(|m| m.frame_number).collect();
    let presses = stops.iter().filter(|&&n| n > first && n <= marked.frame_number).count();
    for _ in 0..presses {
        h.key_press(egui::Key::PageDown);
        step_until(&mut h, "the jump landed", |app| app.robot().is_some_and(|r| !r.replay_busy()));
    }
    step_until(&mut h, "the marked frame on screen", |app| on_screen(app) == marked.frame_number);
}

#[test]
fn ab_with_a_changed_ball_threshold_counts_what_omicam_replay_counts() {
    let path = recording();
    let mut h = app_on("ab", path);
    let rec = Recording::open(path).expect("opens");
    paused_on_first(&mut h, &rec);
    // Tune on the paused frame as on a robot: a narrower ball box.
    let edit =
        vec![("vision.classes[ball].boxes".to_string(), "[{ min = [10, 60, 35], max = [20, 100, 100] }]".to_string())];
    h.state_mut()
        .robot_mut()
        .and_then(|r| r.session.as_mut())
        .expect("session")
        .edit("narrow ball", edit, None)
        .expect("a valid edit");
    common::settle(&mut h);
    h.get_by_label("Re-run with the edited config").click();
    step_until(&mut h, "B re-run", |app| {
        app.robot().and_then(|r| r.review.as_ref()).and_then(|r| r.ab.as_ref()).is_some_and(|a| !a.running())
    });
    let app = h.state();
    let review = app.robot().and_then(|r| r.review.as_ref()).expect("review");
    let ab = review.ab.as_ref().expect("a run");
    assert!(ab.error().is_none(), "{:?}", ab.error());
    let result = ab.result().expect("a result");
    // The same config through `omicam replay`'s re-run, on its own.
    let b = omicam::config::Config::from_toml_str(&result.config_toml, "B").expect("B loads");
    assert_eq!(b.vision.classes[0].boxes[0].max[0], 20.0, "B is the edited config");
    let cli = omicam::record::rerun(&rec, Some(b.clone()), None, |_, _| {}).expect("re-runs");
    assert_eq!(result.differing.len() as u64, cli.frames_differing, "the app and `omicam replay` agree");
    // An oracle of its own: each recorded picture through the vision alone with A (the config it
    // was recorded with) and with B; the frames whose balls differ.
    let a = omicam::config::Config::default();
    let ball_of =
        |cfg: &omicam::config::Config, image: &omicam::frame::RgbImage, n: u64| {
            let out = omicam::core::Pipeline::vision_only(cfg)
                .expect("a pipeline")
                .step(&omicam::core::FrameInput::new(image.clone(), n, 0));
            out.vision.detections.into_iter().filter(|d| d.class_id == 0).collect::<Vec<_>>()
        };
    let mut balls_differ = 0;
    for f in &rec.frames {
        let encoded = rec.image(f.image.expect("every frame kept its picture")).expect("its picture reads");
        let image = omicam::source::decode_recorded(&encoded).expect("its picture decodes");
        balls_differ += u64::from(ball_of(&a, &image, f.frame_number) != ball_of(&b, &image, f.frame_number));
    }
    assert!(balls_differ > 0, "a narrower ball box changes some frames");
    let ball = result.by_class.iter().find(|c| c.class == "ball").expect("a ball row");
    assert_eq!(ball.differing, balls_differ, "frames whose ball differs");
    assert!(ball.differing <= result.differing.len() as u64);
    for other in result.by_class.iter().filter(|c| c.class != "ball") {
        assert_eq!(other.differing, 0, "{} is unchanged by a ball threshold", other.class);
    }
    let summary = format!("{} differ from A", result.differing.len());
    assert!(h.query_by_label_contains(&summary).is_some(), "the app shows: {summary}");
}

#[test]
fn a_recording_cut_short_opens_and_says_how_much_is_missing() {
    let path = recording();
    let cut = std::env::temp_dir().join(format!("omicontrol-replay-cut-{}.mcap", std::process::id()));
    let bytes = std::fs::read(path).expect("read");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("write");
    let mut h = app_on("cut", &cut);
    let rec = Recording::open(&cut).expect("a cut recording still opens");
    assert!(rec.tail.is_some() && rec.frames.len() < 80 && !rec.frames.is_empty());
    paused_on_first(&mut h, &rec);
    let notice = h.state().robot().and_then(|r| r.review.as_ref()).and_then(|r| r.notice.clone()).expect("a notice");
    assert!(notice.contains("cut") && notice.contains("bytes"), "{notice}");
    assert!(h.query_by_label_contains("the recording's end was cut").is_some(), "on screen");
    let _ = std::fs::remove_file(&cut);
}

#[test]
fn the_demo_records_what_it_plays_and_the_recording_opens_for_review() {
    let dir = std::env::temp_dir().join(format!("omicontrol-demo-recordings-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new())).expect("app starts");
    app.recordings = Some(dir.clone());
    let mut h =
        Harness::builder().with_size([1400.0, 900.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let ctx = h.ctx.clone();
    h.state_mut().start_demo_scene(&ctx, Some("centre-still")).expect("demo starts");
    step_until(&mut h, "the demo streaming", |app| app.robot().is_some_and(|r| r.camera.frames_shown >= 3));
    h.get_by_label("Record").click();
    step_until(&mut h, "ten frames recorded", |app| {
        app.robot().and_then(|r| r.camera.server_stats().recording.clone()).is_some_and(|s| s.active && s.frames >= 10)
    });
    h.get_by_label_contains("Stop recording").click();
    step_until(&mut h, "the recording finished", |app| app.robot().is_some_and(|r| r.last_recording.is_some()));
    let path = h.state().robot().and_then(|r| r.last_recording.clone()).expect("a file");
    assert!(path.starts_with(&dir), "{} is in the recordings directory", path.display());
    let rec = Recording::open(&path).expect("the demo's recording opens");
    assert!(rec.frames.len() >= 10 && rec.summary_intact, "{} frames", rec.frames.len());
    // The button appears once the robot's frames say the recording stopped.
    step_until(&mut h, "the robot's stats say it stopped", |app| {
        app.robot().and_then(|r| r.camera.server_stats().recording.clone()).is_none_or(|s| !s.active)
    });
    h.get_by_label("Review it").click();
    step_until(&mut h, "the recording under review", |app| {
        app.robots().len() == 2 && app.robot().is_some_and(|r| r.review.is_some() && r.review_ready())
    });
    let _ = std::fs::remove_dir_all(&dir);
}

//! Writes the screenshots the README and docs/ show: `cargo run -p omicontrol --example screenshots`.
//!
//! Renders the real app with egui_kittest's wgpu renderer (headless; llvmpipe works) against an
//! embedded server on the synthetic camera, drives it with real pointer events, and saves PNGs
//! under `screenshots/`.

use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicontrol::OmicontrolApp;
use omicontrol::app::Tab;
use omicontrol::recent::RecentRobots;
use omicontrol::robot::RobotScreen;

type H = Harness<'static, OmicontrolApp>;

/// The app's robot screen; panics, saying so, if the app is on the connect screen.
pub fn robot_screen(app: &OmicontrolApp) -> &RobotScreen {
    app.robot().expect("a robot screen (the app is on the connect screen)")
}

/// The app's robot screen, mutably.
pub fn robot_screen_mut(app: &mut OmicontrolApp) -> &mut RobotScreen {
    app.robot_mut().expect("a robot screen (the app is on the connect screen)")
}

fn wait(h: &mut H, what: &str, done: impl Fn(&OmicontrolApp) -> bool) -> Result<(), String> {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !done(h.state()) {
        if Instant::now() > deadline {
            return Err(format!("timed out waiting for {what}"));
        }
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }
    h.step();
    Ok(())
}

/// The centroid of the named class's best detection, in image pixels.
fn pixel_of(app: &OmicontrolApp, class: &str) -> Option<[u32; 2]> {
    let id = robot_screen(app).session.as_ref()?.config().class_id(class)?;
    let d = robot_screen(app).camera.detections().iter().find(|d| d.class_id == id && d.rank == 0)?;
    let k = robot_screen(app).camera.scale();
    Some([(d.centroid_x_px * k) as u32, (d.centroid_y_px * k) as u32])
}

fn drag(h: &mut H, from: Pos2, to: Pos2) {
    h.event(Event::PointerMoved(from));
    h.step();
    h.event(Event::PointerButton {
        pos: from,
        button: PointerButton::Primary,
        pressed: true,
        modifiers: Modifiers::NONE,
    });
    h.step();
    for i in 1..=6 {
        h.event(Event::PointerMoved(from + (to - from) * (i as f32 / 6.0)));
        h.step();
    }
    h.event(Event::PointerButton {
        pos: to,
        button: PointerButton::Primary,
        pressed: false,
        modifiers: Modifiers::NONE,
    });
    h.step();
}

/// The calibration view on the rendered tape scene: marks detected along the tape, a fit, its
/// plots and the dewarped preview.
fn calibration(out: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let mut app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new()))?;
    app.start_demo_scene(&egui::Context::default(), Some("tape"))?;
    let mut h: H =
        Harness::builder().with_size([1440.0, 1180.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    wait(&mut h, "tape frames", |app| {
        robot_screen(app).camera.frames_shown >= 10 && robot_screen(app).session.is_some()
    })?;
    robot_screen_mut(h.state_mut()).tab = Tab::Calibration;
    h.run_steps(2);
    // The tape's far end, from the scene's ground truth.
    let scene = omicam::world::Scene::load("tape")?;
    let tape = scene.spec.tape.clone().ok_or("the tape scene has no tape")?;
    let cam = scene.spec.camera.clone();
    let pose = scene.state(0).pose;
    let (s, c) = tape.direction_deg.to_radians().sin_cos();
    let end = tape.first_cm + tape.spacing_cm * (f64::from(tape.count) - 0.5);
    let rel = pose.robot_from_field([tape.origin[0] + c * end, tape.origin[1] + s * end]);
    let p = cam.project([rel[0], rel[1], 0.0]).ok_or("tape end out of view")?;
    let crop = omicam::config::Config::default().vision.crop;
    let far = [p[0] - f64::from(crop.x), p[1] - f64::from(crop.y)];
    h.get_by_label("Detect along a ray").click();
    h.run_steps(2);
    let at = robot_screen(h.state()).camera.crop_to_screen(far).ok_or("no image")?.0;
    h.event(Event::PointerMoved(at));
    h.step();
    for pressed in [true, false] {
        h.event(Event::PointerButton { pos: at, button: PointerButton::Primary, pressed, modifiers: Modifiers::NONE });
    }
    h.run_steps(2);
    let n = robot_screen(h.state()).calibration.proposals.len();
    h.get_by_label(&format!("Accept {n} marks")).click();
    h.run_steps(2);
    robot_screen_mut(h.state_mut()).calibration.model =
        omicam::calibrate::ModelChoice::Kind(omicam::calibrate::ModelKind::ExpOffset);
    h.get_by_label("Fit").click();
    h.run_steps(4);
    h.event(Event::PointerGone);
    h.run_steps(2);
    h.render()?.save(out.join("calibration.png"))?;
    Ok(())
}

/// The camera view on a real 2020 frame (`frame5.jpg`, no ball in it) with the 2020 robot's
/// imported config: the cable and hands its ball thresholds fire on, drawn grey with why each
/// was refused. Skipped, saying so, without `../shared/data/omicron-2020`.
fn real_frame(out: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020");
    if !data.is_dir() {
        eprintln!("real.png not made: {} not found", data.display());
        return Ok(());
    }
    let mut cfg = omicam::ini::import_ini(&std::fs::read_to_string(data.join("config/omicam.ini"))?)?;
    // The v5 frames are saved already cropped.
    cfg.vision.crop = omicam::frame::CropRect { x: 0, y: 0, width: 791, height: 711 };
    cfg.stream.masks = vec!["ball".into()];
    cfg.server.robot_name = "2020 robot, frame5.jpg".into();
    let spec = omicam::source::SourceSpec::Image(data.join("real/frame5.jpg"));
    let source = omicam::source::open(&spec, None)?;
    let server = omicam::net::EmbeddedServer::start(cfg, source, ([127, 0, 0, 1], 0).into())?;
    let mut app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new()))?;
    app.connect_with_token(&egui::Context::default(), server.addr().to_string(), server.token().to_string(), false);
    let mut h: H =
        Harness::builder().with_size([1440.0, 900.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    wait(&mut h, "frames of frame5.jpg", |app| {
        app.robot().is_some_and(|r| r.camera.frames_shown >= 10 && r.session.is_some())
    })?;
    h.run_steps(3);
    h.render()?.save(out.join("real-checks.png"))?;
    Ok(())
}

/// The field view with two demo robots: the match-like robot selected with its line points by
/// residual, the optimiser's path, the prediction and bound, and the cost heatmap.
fn field(out: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let mut app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new()))?;
    let ctx = egui::Context::default();
    app.start_demo_scene(&ctx, Some("centre-still"))?;
    app.start_demo_scene(&ctx, Some("match-like"))?;
    let mut h: H =
        Harness::builder().with_size([1440.0, 900.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    wait(&mut h, "both demo robots connected", |app| {
        app.robots().len() == 2 && app.robots().iter().all(|e| e.is_connected())
    })?;
    h.state_mut().main = omicontrol::app::MainView::Field;
    h.state_mut().field_view.show.path = true;
    h.state_mut().field_view.show.rays = true;
    wait(&mut h, "both robots on the field with a few seconds of trail", |app| {
        app.field_view.drawn.len() == 2 && app.robots().iter().all(|e| e.screen.track.figures().len() >= 60)
    })?;
    h.get_by_label("Cost heatmap").click();
    wait(&mut h, "the heatmap", |app| app.field_view.heatmap().is_some())?;
    let at = h.state().field_view.transform().ok_or("no transform")?.to_screen([60.0, -40.0]);
    h.event(Event::PointerMoved(at));
    h.run_steps(3);
    h.render()?.save(out.join("field.png"))?;
    Ok(())
}

/// Replay review of a recorded `kidnap` stretch: the timeline with its events, the plots, and
/// an A/B re-run with a narrower ball threshold, on the frame of the first kidnap.
fn replay(out: &std::path::Path) -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::temp_dir().join(format!("omicontrol-screenshot-kidnap-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let options = omicam::record::RecordOptions::default();
    omicam::record::record_scene("kidnap", 90..390, omicam::config::Config::default(), &path, options, |_, _| {})?;
    let mut app = OmicontrolApp::new(RecentRobots::in_memory(Vec::new()))?;
    let mut h: H =
        Harness::builder().with_size([1440.0, 1200.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), {
            app.open_recording(&egui::Context::default(), &path)?;
            app
        });
    wait(&mut h, "the review paused on its first frame", |app| app.robot().is_some_and(|r| r.review_ready()))?;
    let edit =
        vec![("vision.classes[ball].boxes".to_string(), "[{ min = [10, 60, 35], max = [22, 100, 100] }]".to_string())];
    robot_screen_mut(h.state_mut())
        .session
        .as_mut()
        .ok_or("no session")?
        .edit("narrow ball", edit, None)
        .map_err(|_| "edit refused")?;
    wait(&mut h, "the edit applied", |app| robot_screen(app).session.as_ref().is_some_and(|s| s.settled()))?;
    h.get_by_label("Re-run with the edited config").click();
    wait(&mut h, "B", |app| {
        robot_screen(app).review.as_ref().and_then(|r| r.ab.as_ref()).is_some_and(|a| !a.running())
    })?;
    let kidnap = robot_screen(h.state())
        .review
        .as_ref()
        .and_then(|r| {
            r.timeline.markers.iter().find(|m| {
                m.frame_number > 40
                    && m.kind != omicontrol::replay::MarkerKind::BallSeen
                    && m.kind != omicontrol::replay::MarkerKind::BallUnseen
            })
        })
        .map(|m| m.frame_number)
        .ok_or("no kidnap marker")?;
    robot_screen_mut(h.state_mut()).replay_action(omicontrol::views::ReplayAction::Seek(kidnap));
    wait(&mut h, "the kidnap on screen", |app| {
        robot_screen(app).camera.server_stats().replay.is_some_and(|s| s.recorded_frame == kidnap)
    })?;
    h.run_steps(4);
    h.render()?.save(out.join("replay.png"))?;
    // A beside B on the same frame, and a part marked around the kidnap for export.
    if let Some(r) = robot_screen_mut(h.state_mut()).review.as_deref_mut() {
        r.beside = true;
        r.range = (Some(kidnap.saturating_sub(30)), Some(kidnap + 60));
    }
    wait(&mut h, "A's frame beside B's", |app| {
        robot_screen(app).a_view().is_some_and(|a| a.frame_number() == kidnap && !a.mask_pixels().is_empty())
    })?;
    h.run_steps(4);
    h.render()?.save(out.join("replay-ab.png"))?;
    let _ = std::fs::remove_file(&path);
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../screenshots");
    std::fs::create_dir_all(&out)?;
    let recent = RecentRobots::in_memory(vec!["robot1.local:42708".into(), "10.0.0.12:42708".into()]);

    let mut h = Harness::builder()
        .with_size([1100.0, 860.0])
        .build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), OmicontrolApp::new(recent.clone())?);
    h.state_mut().connect.message =
        Some("Could not connect: cannot connect to 10.0.0.99:42708: Connection refused (os error 111)".into());
    h.run();
    h.render()?.save(out.join("connect.png"))?;

    let mut app = OmicontrolApp::new(recent)?;
    app.start_demo(&egui::Context::default())?;
    let mut h: H =
        Harness::builder().with_size([1440.0, 900.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    wait(&mut h, "45 frames from the demo server", |app| {
        robot_screen(app).camera.frames_shown >= 45 && robot_screen(app).session.is_some()
    })?;
    h.render()?.save(out.join("camera.png"))?;

    // Pause so the ball stays where the region is drawn.
    h.get_by_label("Pause").click();
    wait(&mut h, "the robot to pause", |app| robot_screen(app).session.as_ref().is_some_and(|s| s.paused))?;
    // The frame in flight when it paused may still arrive.
    for _ in 0..10 {
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }

    // Threshold editor: fit a box to a region around the ball, hovering a ball pixel.
    let ball = pixel_of(h.state(), "ball").ok_or("no ball pixel on screen")?;
    let a = robot_screen(h.state())
        .camera
        .screen_pos([ball[0].saturating_sub(5), ball[1].saturating_sub(4)])
        .ok_or("no image")?;
    let b = robot_screen(h.state()).camera.screen_pos([ball[0] + 5, ball[1] + 4]).ok_or("no image")?;
    drag(&mut h, a, b);
    h.event(Event::PointerMoved(
        robot_screen(h.state()).camera.screen_pos([ball[0] + 2, ball[1] + 2]).ok_or("no image")?,
    ));
    h.run_steps(3);
    h.render()?.save(out.join("threshold.png"))?;

    robot_screen_mut(h.state_mut()).tab = Tab::Config;
    robot_screen_mut(h.state_mut()).config_view.filter = "vision".into();
    h.run_steps(3);
    h.render()?.save(out.join("config.png"))?;
    robot_screen_mut(h.state_mut()).tab = Tab::Camera;
    h.run_steps(3);
    h.render()?.save(out.join("camera-settings.png"))?;
    calibration(&out)?;
    field(&out)?;
    replay(&out)?;
    real_frame(&out)?;
    println!(
        "wrote {}/connect.png, camera.png, threshold.png, config.png, camera-settings.png, calibration.png, field.png, replay.png, replay-ab.png and real-checks.png",
        out.display()
    );
    Ok(())
}

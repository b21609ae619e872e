//! Writes the README's screenshots: `cargo run -p omicontrol --example screenshots`.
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

type H = Harness<'static, OmicontrolApp>;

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
    let id = app.session.as_ref()?.config().class_id(class)?;
    let d = app.camera.detections().iter().find(|d| d.class_id == id && d.rank == 0)?;
    let k = app.camera.scale();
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
    wait(&mut h, "45 frames from the demo server", |app| app.camera.frames_shown >= 45 && app.session.is_some())?;
    h.render()?.save(out.join("camera.png"))?;

    // Pause so the ball stays where the region is drawn.
    h.get_by_label("Pause").click();
    wait(&mut h, "the robot to pause", |app| app.session.as_ref().is_some_and(|s| s.paused))?;
    // The frame in flight when it paused may still arrive.
    for _ in 0..10 {
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }

    // Threshold editor: fit a box to a region around the ball, hovering a ball pixel.
    let ball = pixel_of(h.state(), "ball").ok_or("no ball pixel on screen")?;
    let a = h.state().camera.screen_pos([ball[0].saturating_sub(5), ball[1].saturating_sub(4)]).ok_or("no image")?;
    let b = h.state().camera.screen_pos([ball[0] + 5, ball[1] + 4]).ok_or("no image")?;
    drag(&mut h, a, b);
    h.event(Event::PointerMoved(h.state().camera.screen_pos([ball[0] + 2, ball[1] + 2]).ok_or("no image")?));
    h.run_steps(3);
    h.render()?.save(out.join("threshold.png"))?;

    h.state_mut().tab = Tab::Config;
    h.state_mut().config_view.filter = "vision".into();
    h.run_steps(3);
    h.render()?.save(out.join("config.png"))?;
    println!("wrote {}/connect.png, camera.png, threshold.png and config.png", out.display());
    Ok(())
}

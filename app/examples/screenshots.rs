//! Writes the README's screenshots: `cargo run -p omicontrol --example screenshots`.
//!
//! Renders the real app with egui_kittest's wgpu renderer (headless; llvmpipe works) against an
//! embedded server on the synthetic camera, and saves PNGs under `screenshots/`.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use omicontrol::OmicontrolApp;
use omicontrol::recent::RecentRobots;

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
    let mut h =
        Harness::builder().with_size([1100.0, 860.0]).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let deadline = Instant::now() + Duration::from_secs(30);
    while h.state().camera.frames_shown < 45 {
        if Instant::now() > deadline {
            return Err("no frames from the demo server within 30 s".into());
        }
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }
    h.step();
    h.render()?.save(out.join("camera.png"))?;
    println!("wrote {}/connect.png and camera.png", out.display());
    Ok(())
}

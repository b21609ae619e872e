//! The threshold editor and config view driven through egui_kittest against a real in-process
//! omicam server on a loopback port; every assertion reads the config the server ends with.

use crate::common;

use common::{Robot, TOKEN, click_at, drag, pause, raw_pixel, robot_screen, settle, step_until};
use egui::Modifiers;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::config_edit::ConfigEditor;
use omicontrol::OmicontrolApp;

fn shipped(tag: &str) -> Robot {
    Robot::scene(tag, "match-like", 30.0)
}

fn harness(robot: &Robot, token: &str) -> Harness<'static, OmicontrolApp> {
    common::connected(robot, token, [1400.0, 900.0])
}

fn select_class(h: &mut Harness<'_, OmicontrolApp>, name: &str) {
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "Class").click();
    h.run_steps(2);
    h.get_by_label(name).click();
    h.run_steps(2);
}

/// A pixel of the frame on screen whose colour `blue_goal` does not take in, away from the edges.
fn pixel_outside(app: &OmicontrolApp, class: &str) -> ([u32; 2], [u8; 3]) {
    let session = robot_screen(app).session.as_ref().expect("a session");
    let def = session.config().vision.classes.iter().find(|c| c.name == class).expect("the class").def();
    let px = robot_screen(app).camera.pixels();
    for y in (px.height / 3..px.height * 2 / 3).step_by(7) {
        for x in (px.width / 3..px.width * 2 / 3).step_by(7) {
            let c = px.pixel(x, y);
            if !def.contains(c) && c.iter().any(|&v| v > 40) {
                return ([x, y], c);
            }
        }
    }
    panic!("no pixel outside {class}");
}

#[test]
fn select_a_class_drag_a_slider_and_shift_click_a_pixel_change_the_servers_config() {
    let robot = shipped("drive");
    let mut h = harness(&robot, TOKEN);
    let key = "vision.classes[blue_goal].boxes";
    let original = robot.value(key);

    // Select the class.
    select_class(&mut h, "blue_goal");
    assert_eq!(robot_screen(h.state()).threshold.class, "blue_goal");

    // Drag the first box's H max slider to the left: one undo step, whatever it sent.
    let rect = h.get_all_by_label("H max").next().expect("an H max slider").rect();
    let before_max = robot_screen(h.state()).session.as_ref().unwrap().config().vision.classes[2].boxes[0].max[0];
    drag(&mut h, rect.center(), rect.center() - egui::vec2(rect.width() * 0.3, 0.0));
    settle(&mut h);
    let dragged = robot.value(key);
    assert_ne!(dragged, original, "the drag changed the server's boxes");
    let server_max = robot.config().vision.classes[2].boxes[0].max[0];
    assert!(server_max < before_max, "H max went down on the server: {before_max} -> {server_max}");
    assert_eq!(robot_screen(h.state()).session.as_ref().unwrap().history.undo_len(), 1, "a drag is one undo step");

    // Pause, so the frame on screen is the one the robot holds; then shift-click a pixel
    // outside the class: the server's class takes in that pixel's raw colour (not the JPEG's).
    let held = pause(&mut h);
    let (px, _) = pixel_outside(h.state(), "blue_goal");
    let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    let shown = robot_screen(h.state()).camera.frame_number();
    click_at(&mut h, pos, Modifiers::SHIFT);
    settle(&mut h);
    let sampled = robot_screen(h.state()).threshold.last_colour.expect("a sampled colour");
    let colour = sampled.rgb;
    assert!(sampled.source.raw, "sampled from the robot's raw pixels");
    assert_eq!(sampled.source.frame_number, shown, "sampled the frame on screen");
    assert!(shown >= held, "the frame on screen is the held one (or its re-processing): {shown} vs {held}");
    assert_eq!(colour, raw_pixel(&robot, px, shown), "the colour is the robot's own pixel of frame {shown}");
    let grown = robot.config().vision.classes[2].def();
    assert!(grown.contains(colour), "the server's blue_goal takes in {colour:?} from pixel {px:?}");
    let after_click = robot.value(key);

    // Alt-click the same pixel: an exclusion box on the server removes it again.
    click_at(&mut h, pos, Modifiers::ALT);
    settle(&mut h);
    let shrunk = robot.config().vision.classes[2].def();
    assert!(!shrunk.contains(colour), "excluded again: {:?}", shrunk.exclude);

    // Undo three times restores the exact prior definitions on the server; redo re-applies.
    for _ in 0..3 {
        h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
        h.step();
        settle(&mut h);
    }
    assert_eq!(robot.value(key), original, "undo restores the exact boxes");
    assert_eq!(robot.value("vision.classes[blue_goal].exclude"), "[]");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    settle(&mut h);
    assert_eq!(robot.value(key), dragged, "redo re-applies the drag");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::Z);
    h.step();
    settle(&mut h);
    assert_eq!(robot.value(key), after_click, "and the click");

    // The frame-to-edit delay is measured and shown.
    let delay = robot_screen(h.state()).session.as_ref().unwrap().edit_delay.expect("an edit delay");
    assert!(delay.frames <= 2, "at most the frame in flight used the old class: {delay:?}");
    assert!(h.query_by_label_contains("edit -> frame").is_some());
    assert!(h.query_by_label_contains("unsaved").is_some(), "the dirty marker is up");

    // Ctrl+S saves on the robot; the file has the new boxes and keeps its comments.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::S);
    h.step();
    settle(&mut h);
    step_until(&mut h, "clean after save", |app| robot_screen(app).session.as_ref().is_some_and(|s| !s.dirty));
    let file = std::fs::read_to_string(robot.dir.join("omicam.toml")).unwrap();
    assert!(file.contains("# Colour classes in id order."), "comments kept");
    let saved = ConfigEditor::new(&file, None).unwrap();
    assert_eq!(saved.get(key).unwrap(), after_click);
}

#[test]
fn a_dragged_region_fits_a_box_that_the_server_takes() {
    let robot = shipped("region");
    let mut h = harness(&robot, TOKEN);
    select_class(&mut h, "line");
    let boxes_before = robot.config().vision.classes[3].boxes.len();
    let (px, _) = pixel_outside(h.state(), "line");
    let a = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    let b = robot_screen(h.state()).camera.screen_pos([px[0] + 6, px[1] + 6]).unwrap();
    drag(&mut h, a, b);
    settle(&mut h);
    let region = robot_screen(h.state()).threshold.region.clone().expect("a region was selected");
    assert!(region.raw, "the region's colours are the robot's raw pixels");
    assert_eq!(region.rect[0], px[0], "{:?}", region.rect);
    assert!(!region.colours.is_empty());
    assert!(h.query_by_label_contains("colours").is_some(), "the region's summary is shown");
    h.get_by_label("Add as box").click();
    h.step();
    settle(&mut h);
    let line = robot.config().vision.classes[3].def();
    assert_eq!(line.boxes.len(), boxes_before + 1, "the fitted box is on the server");
    let inside = region.colours.iter().filter(|&&c| line.contains(c)).count();
    assert!(
        inside * 100 >= region.colours.len() * 80,
        "the box holds most of the region: {inside}/{}",
        region.colours.len()
    );
}

#[test]
fn the_colour_space_selector_converts_the_boxes_on_the_server() {
    let robot = shipped("space");
    let mut h = harness(&robot, TOKEN);
    // ball is HSV in the shipped config; show it in Lab.
    let ball_before = robot.config().vision.classes[0].def();
    h.get_by_label("Lab").click();
    h.step();
    settle(&mut h);
    let ball = robot.config().vision.classes[0].def();
    assert_eq!(ball.space, omicam::vision::ColourSpace::Lab);
    // The converted box covers every colour the HSV box did (it is their bounding box).
    let mut covered = 0;
    for r in (0..=255u8).step_by(8) {
        for g in (0..=255u8).step_by(8) {
            for b in (0..=255u8).step_by(8) {
                if ball_before.contains([r, g, b]) {
                    covered += 1;
                    assert!(ball.contains([r, g, b]), "{:?} lost in Lab", [r, g, b]);
                }
            }
        }
    }
    assert!(covered > 10);
}

#[test]
fn the_config_view_validates_as_you_type_and_applies_live() {
    let robot = shipped("config");
    let mut h = harness(&robot, TOKEN);
    h.get_by_label("Config").click();
    h.step();
    h.get_by_label("Filter").focus();
    h.get_by_label("Filter").type_text("max_fps");
    h.step();
    h.step();
    let field = h.get_by_label("max_fps");
    field.focus();
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("max_fps").type_text("-3");
    h.step();
    h.step();
    assert!(h.query_by_label_contains("stream.max_fps:").is_some(), "the problem is named by key");
    assert!(h.query_by_label("invalid").is_some());
    h.get_by_label("max_fps").focus();
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("max_fps").type_text("12.5");
    h.step();
    h.get_by_label("Apply").click();
    h.step();
    settle(&mut h);
    assert_eq!(robot.value("stream.max_fps"), "12.5");
    assert_eq!(robot.config().stream.max_fps, 12.5);
}

#[test]
fn without_the_token_the_editor_is_watch_only_and_the_server_unchanged() {
    let robot = shipped("watch");
    let mut h = harness(&robot, "");
    let original = robot.value("vision.classes[ball].boxes");
    assert!(h.query_by_label_contains("Watch only").is_some());
    assert!(h.query_by_label_contains("watch only").is_some(), "the status bar says so");
    let (px, _) = pixel_outside(h.state(), "ball");
    let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    click_at(&mut h, pos, Modifiers::SHIFT);
    step_until(&mut h, "the refusal", |app| robot_screen(app).threshold.problem.is_some());
    let problem = robot_screen(h.state()).threshold.problem.clone().unwrap_or_default();
    assert!(problem.contains("token"), "{problem}");
    assert_eq!(robot.value("vision.classes[ball].boxes"), original);
    // Frames still flow.
    let n = robot_screen(h.state()).camera.frames_shown;
    step_until(&mut h, "more frames", |app| robot_screen(app).camera.frames_shown > n + 2);
}

#[test]
fn leaving_with_unsaved_changes_asks_first() {
    let robot = shipped("leave");
    let mut h = harness(&robot, TOKEN);
    let (px, _) = pixel_outside(h.state(), "ball");
    let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    click_at(&mut h, pos, Modifiers::SHIFT);
    settle(&mut h);
    step_until(&mut h, "dirty", |app| robot_screen(app).session.as_ref().is_some_and(|s| s.dirty));
    h.get_by_label("Disconnect").click();
    h.step();
    h.step();
    assert!(h.query_by_label("Unsaved changes").is_some(), "a confirmation is shown");
    h.get_by_label("Cancel").click();
    h.step();
    assert!(h.state().is_connected(), "cancel stays");
    h.get_by_label("Disconnect").click();
    h.step();
    h.step();
    h.get_by_label("Save and leave").click();
    step_until(&mut h, "back on the connect screen", |app| !app.is_connected());
    assert!(!robot.store.read(|e| e.dirty()), "saved before leaving");
}

#[test]
fn sampling_on_a_half_scale_stream_reads_the_right_crop_pixel() {
    let shipped = omicam::config::DEFAULT_CONFIG_TOML;
    assert!(shipped.contains("scale = 1.0"));
    let source = omicam::source::SyntheticCamera::open("match-like", Some(30.0)).expect("scene");
    let robot = Robot::start("half", &shipped.replacen("scale = 1.0", "scale = 0.5", 1), Box::new(source));
    let mut h = harness(&robot, TOKEN);
    let scale = f64::from(robot_screen(h.state()).camera.scale());
    assert!((scale - 0.5).abs() < 0.01, "the stream is half the crop: {scale}");
    pause(&mut h);
    let (px, _) = pixel_outside(h.state(), "ball");
    let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    let shown = robot_screen(h.state()).camera.frame_number();
    click_at(&mut h, pos, Modifiers::SHIFT);
    settle(&mut h);
    let sampled = robot_screen(h.state()).threshold.last_colour.expect("a sampled colour");
    let colour = sampled.rgb;
    assert!(sampled.source.raw);
    assert_eq!(sampled.source.frame_number, shown, "sampled the frame on screen");
    // The crop pixel under the image pixel's centre (the stream is rounded to whole pixels, so
    // the ratio is not exactly 0.5).
    let crop_px = [px[0], px[1]].map(|v| ((f64::from(v) + 0.5) / scale).floor() as u32);
    assert!(crop_px[0].abs_diff(px[0] * 2) <= 1 && crop_px[1].abs_diff(px[1] * 2) <= 1, "{px:?} -> {crop_px:?}");
    assert_eq!(colour, raw_pixel(&robot, crop_px, shown), "image pixel {px:?} is crop pixel {crop_px:?}");
    assert!(robot.config().vision.classes[0].def().contains(colour));
}

#[test]
fn after_a_reconnect_hover_and_shift_click_still_sample_and_change_the_server() {
    let robot = shipped("reconnect");
    let mut h = harness(&robot, TOKEN);
    let addr = robot.server.addr().to_string();
    for round in 0..2 {
        select_class(&mut h, "ball");
        let (px, _) = pixel_outside(h.state(), "ball");
        let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
        h.event(egui::Event::PointerMoved(pos));
        step_until(&mut h, "the hovered pixel's raw colour", |app| {
            robot_screen(app).hover_raw.is_some_and(|(p, _)| p == px)
        });
        click_at(&mut h, pos, Modifiers::SHIFT);
        settle(&mut h);
        let sampled = robot_screen(h.state()).threshold.last_colour.expect("a sampled colour");
        assert!(sampled.source.raw, "round {round}: the robot's raw pixel");
        let ball = robot.config().vision.classes[0].def();
        assert!(ball.contains(sampled.rgb), "round {round}: the server's ball takes in {:?}", sampled.rgb);
        if round == 1 {
            break;
        }
        // Hover another pixel and leave while its request is in flight, then come back.
        let other = robot_screen(h.state()).camera.screen_pos([px[0] + 9, px[1] + 9]).unwrap();
        h.event(egui::Event::PointerMoved(other));
        h.step();
        h.get_by_label("Disconnect").click();
        h.step();
        h.step();
        h.get_by_label("Leave without saving").click();
        step_until(&mut h, "back on the connect screen", |app| !app.is_connected());
        let ctx = h.ctx.clone();
        h.state_mut().connect_with_token(&ctx, addr.clone(), TOKEN.into(), false);
        step_until(&mut h, "connected again with frames and a config session", |app| {
            robot_screen(app).camera.frames_shown >= 3
                && robot_screen(app).session.as_ref().is_some_and(|s| !s.path.is_empty())
        });
    }
}

#[test]
fn a_robot_whose_field_file_the_app_does_not_have_still_tunes() {
    // The robot's config names a field file next to it, by a relative path; the app has no
    // such file (nor the robot's directory as its working directory).
    let text =
        omicam::config::DEFAULT_CONFIG_TOML.replacen("field = \"international\"", "field = \"venue-field.toml\"", 1);
    assert_ne!(text, omicam::config::DEFAULT_CONFIG_TOML, "the shipped config names its field");
    let source = omicam::source::SyntheticCamera::open("match-like", Some(30.0)).expect("scene");
    let robot = Robot::start_with_files(
        "fieldfile",
        &text,
        &[("venue-field.toml", omicam::field::preset_toml("international").expect("preset"))],
        Box::new(source),
    );
    assert!(!std::path::Path::new("venue-field.toml").exists(), "not in the app's working directory");
    let frame = common::server_frame(&robot);
    assert!(frame.localisation.and_then(|l| l.pose).is_some(), "the robot localises on its own field file");
    let mut h = harness(&robot, TOKEN);
    assert!(robot_screen(h.state()).session.is_some(), "the tuning session is up");
    assert!(h.query_by_role_and_label(egui::accesskit::Role::ComboBox, "Class").is_some(), "the tuning panel is shown");
    // And an edit goes through.
    select_class(&mut h, "ball");
    let (px, _) = pixel_outside(h.state(), "ball");
    let pos = robot_screen(h.state()).camera.screen_pos(px).unwrap();
    click_at(&mut h, pos, Modifiers::SHIFT);
    settle(&mut h);
    let sampled = robot_screen(h.state()).threshold.last_colour.expect("a sampled colour");
    assert!(robot.config().vision.classes[0].def().contains(sampled.rgb), "the server's ball takes the colour in");
}

//! The mirror calibration view driven through egui_kittest against a real in-process omicam
//! server playing the rendered `tape` scene, whose true mirror is known.

use crate::common;

use common::{Robot, TOKEN, robot_screen, robot_screen_mut, settle, step_until};
use egui::{Modifiers, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::config::Config;
use omicam::vision::DewarpModel;
use omicam::world::Scene;
use omicontrol::OmicontrolApp;

fn tape_robot(tag: &str) -> Robot {
    Robot::scene(tag, "tape", 15.0)
}

/// An app on the Mirror tab, connected to `robot`.
fn harness(robot: &Robot) -> Harness<'static, OmicontrolApp> {
    let mut h = common::connected(robot, TOKEN, [1500.0, 1000.0]);
    h.get_by_label("Mirror").click();
    h.run_steps(2);
    h
}

fn click(h: &mut Harness<'_, OmicontrolApp>, pos: Pos2) {
    common::click_at(h, pos, Modifiers::NONE);
}

/// The tape scene's true mirror and where its strip centres and far end are, in crop pixels.
struct Truth {
    model: DewarpModel,
    marks_crop: Vec<[f64; 2]>,
    far_end_crop: [f64; 2],
    centre_crop: [f64; 2],
}

fn truth() -> Truth {
    let scene = Scene::load("tape").expect("tape scene");
    let tape = scene.spec.tape.clone().expect("tape");
    let cam = scene.spec.camera.clone();
    let pose = scene.state(0).pose;
    let crop = Config::default().vision.crop;
    let to_crop = |field: [f64; 2]| {
        let rel = pose.robot_from_field(field);
        let p = cam.project([rel[0], rel[1], 0.0]).expect("in view");
        [p[0] - f64::from(crop.x), p[1] - f64::from(crop.y)]
    };
    let (s, c) = tape.direction_deg.to_radians().sin_cos();
    let at = |d: f64| to_crop([tape.origin[0] + c * d, tape.origin[1] + s * d]);
    let marks_crop = (0..tape.count).map(|i| at(tape.first_cm + tape.spacing_cm * f64::from(i))).collect();
    let far_end_crop = at(tape.first_cm + tape.spacing_cm * (f64::from(tape.count) - 0.5));
    Truth {
        model: cam.profile.clone(),
        marks_crop,
        far_end_crop,
        centre_crop: [cam.centre_px[0] - f64::from(crop.x), cam.centre_px[1] - f64::from(crop.y)],
    }
}

fn screen(h: &Harness<'_, OmicontrolApp>, crop: [f64; 2]) -> Pos2 {
    robot_screen(h.state()).camera.crop_to_screen(crop).expect("image on screen").0
}

fn choose_model(h: &mut Harness<'_, OmicontrolApp>, name: &str) {
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "Model").click();
    h.run_steps(2);
    h.get_by_label(name).click();
    h.run_steps(2);
}

/// Largest difference between two models over a radius range, cm.
fn max_error(a: &DewarpModel, b: &DewarpModel, range: [f64; 2]) -> f64 {
    (0..=100)
        .map(|i| range[0] + (range[1] - range[0]) * f64::from(i) / 100.0)
        .map(|r| (a.distance_cm(r) - b.distance_cm(r)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn clicking_tape_marks_and_fitting_applies_the_true_mirror_to_the_server() {
    let robot = tape_robot("click");
    let t = truth();
    let mut h = harness(&robot);
    for m in &t.marks_crop {
        let p = screen(&h, *m);
        click(&mut h, p);
    }
    let points = robot_screen(h.state()).calibration.points.clone();
    assert_eq!(points.len(), t.marks_crop.len(), "one point per click");
    let centre = robot.store.get().vision.mirror_centre_px;
    for (i, (p, m)) in points.iter().zip(&t.marks_crop).enumerate() {
        assert_eq!(p.distance_cm, 5.0 * (i as f64 + 1.0), "auto-increment by 5 cm");
        let r = (m[0] - centre[0]).hypot(m[1] - centre[1]);
        assert!((p.radius_px - r).abs() < 0.6, "mark {i}: {} px vs {r} px", p.radius_px);
    }
    choose_model(&mut h, "poly3");
    h.get_by_label("Fit").click();
    h.run_steps(2);
    let report = robot_screen(h.state()).calibration.fit.clone().expect("a fit").expect("fits");
    assert_eq!(report.model, "poly3");
    assert!(report.r2 > 0.999, "R² {}", report.r2);
    assert!(h.query_by_label_contains("R²").is_some(), "the figures are shown");
    h.get_by_label("Apply").click();
    h.step();
    settle(&mut h);
    let applied = robot.store.get().vision.dewarp.clone();
    assert_eq!(applied, report.dewarp, "the server runs the fitted model");
    let err = max_error(&applied, &t.model, report.range_px);
    assert!(err < 1.0, "within 1 cm of the true mirror over the tape: {err:.3} cm");
}

#[test]
fn detecting_marks_along_a_ray_then_saving_persists_the_model() {
    let robot = tape_robot("detect");
    let t = truth();
    let mut h = harness(&robot);
    h.get_by_label("Detect along a ray").click();
    h.run_steps(2);
    let far = screen(&h, t.far_end_crop);
    click(&mut h, far);
    let n = robot_screen(h.state()).calibration.proposals.len();
    assert_eq!(n, t.marks_crop.len(), "every strip is proposed: {:?}", robot_screen(h.state()).calibration.proposals);
    h.get_by_label(&format!("Accept {n} marks")).click();
    h.run_steps(2);
    choose_model(&mut h, "spline");
    h.get_by_label("Fit").click();
    h.run_steps(2);
    let report = robot_screen(h.state()).calibration.fit.clone().expect("a fit").expect("fits");
    let err = max_error(&report.dewarp, &t.model, report.range_px);
    assert!(err < 1.0, "detected marks fit the true mirror within 1 cm: {err:.3} cm");
    h.get_by_label("Apply").click();
    h.step();
    settle(&mut h);
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::S);
    h.step();
    settle(&mut h);
    step_until(&mut h, "saved", |app| robot_screen(app).session.as_ref().is_some_and(|s| !s.dirty));
    let saved = Config::load(&robot.dir.join("omicam.toml")).expect("saved config loads");
    assert_eq!(saved.vision.dewarp, report.dewarp, "save persists the model");
}

#[test]
fn the_mirror_centre_drags_and_the_circle_fit_finds_the_true_one() {
    let robot = tape_robot("centre");
    let t = truth();
    let mut h = harness(&robot);
    let before = robot.store.get().vision.mirror_centre_px;
    let (from, k) = robot_screen(h.state()).camera.crop_to_screen(before).expect("on screen");
    let to = from + egui::vec2(12.0 * k, -8.0 * k);
    common::drag(&mut h, from, to);
    settle(&mut h);
    let moved = robot.store.get().vision.mirror_centre_px;
    assert!(
        (moved[0] - before[0] - 12.0).abs() < 0.6 && (moved[1] - before[1] + 8.0).abs() < 0.6,
        "{before:?} -> {moved:?}"
    );
    h.get_by_label("Fit mirror circle").click();
    h.step();
    settle(&mut h);
    let fitted = robot.store.get().vision.mirror_centre_px;
    let err = (fitted[0] - t.centre_crop[0]).hypot(fitted[1] - t.centre_crop[1]);
    assert!(err < 1.0, "fitted centre {fitted:?} vs true {:?}: {err:.2} px", t.centre_crop);
    // Undo puts the dragged centre back, exactly.
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.step();
    settle(&mut h);
    assert_eq!(robot.store.get().vision.mirror_centre_px, moved);
}

#[test]
fn a_bad_csv_is_refused_by_line_and_the_table_kept() {
    let robot = tape_robot("csv");
    let mut h = harness(&robot);
    let good = robot.dir.join("marks.csv");
    std::fs::write(&good, "Pixel dist,Real dist\n100.5,5\n140,10\n170.25,15\n").expect("csv");
    let bad = robot.dir.join("bad.csv");
    std::fs::write(&bad, "Pixel dist,Real dist\n100,5\nabc,10\n").expect("csv");
    for (path, ok) in [(&good, true), (&bad, false)] {
        robot_screen_mut(h.state_mut()).calibration.csv_path = path.display().to_string();
        h.step();
        h.get_by_label("Import").click();
        h.run_steps(2);
        let (err, msg) = robot_screen(h.state()).calibration.message.clone().expect("a message");
        assert_eq!(err, !ok, "{msg}");
        if !ok {
            assert!(msg.contains("bad.csv:3:") && msg.contains("abc"), "the file, line and cell are named: {msg}");
        }
    }
    assert_eq!(robot_screen(h.state()).calibration.points.len(), 3, "the good table stays");
    // Export writes the 2020 format back.
    let out = robot.dir.join("out.csv");
    robot_screen_mut(h.state_mut()).calibration.csv_path = out.display().to_string();
    h.step();
    h.get_by_label("Export").click();
    h.run_steps(2);
    let back = omicam::calibrate::points::load(&out).expect("exported csv loads");
    assert_eq!(back, robot_screen(h.state()).calibration.points);
}

#[test]
fn calibrating_from_field_lines_recovers_a_wrong_mirror_over_the_stream() {
    // The robot on the centre spot; its mirror and centre are not what the config says.
    let mut spec = Scene::load("centre-still").expect("scene").spec;
    spec.camera.profile = DewarpModel::ExpOffset { a: 2.4, b: 0.0125, c: -2.0 };
    spec.camera.centre_px = [spec.camera.centre_px[0] + 3.0, spec.camera.centre_px[1] - 2.0];
    let scene = Scene::from_spec(spec.clone(), "miscalibrated").expect("scene");
    let pose = scene.state(0).pose;
    let source = Box::new(omicam::source::SyntheticCamera::from_scene(scene, Some(10.0)));
    let robot = Robot::start("lines", omicam::config::DEFAULT_CONFIG_TOML, source);
    let mut h = harness(&robot);
    robot_screen_mut(h.state_mut()).calibration.line_pose = [pose.x_cm, pose.y_cm, pose.heading_deg];
    h.get_by_label("Calibrate from lines").click();
    h.step();
    step_until(&mut h, "the line calibration", |app| robot_screen(app).calibration.line_result.is_some());
    let r = robot_screen(h.state()).calibration.line_result.clone().expect("a result").expect("it fits");
    h.get_by_label("Apply line calibration").click();
    h.step();
    settle(&mut h);
    let v = robot.store.get().vision.clone();
    assert_eq!(v.dewarp, r.model, "the fitted model runs on the server");
    let truth_centre = [spec.camera.centre_px[0] - 248.0, spec.camera.centre_px[1] - 6.0];
    let centre_err = (v.mirror_centre_px[0] - truth_centre[0]).hypot(v.mirror_centre_px[1] - truth_centre[1]);
    let err = max_error(&v.dewarp, &spec.camera.profile, r.radius_range_px);
    let before = max_error(&Config::default().vision.dewarp, &spec.camera.profile, r.radius_range_px);
    eprintln!(
        "line calibration over the stream: {err:.3} cm worst over {:.0}-{:.0} px (config was {before:.2} cm off), centre {centre_err:.2} px off, RMS {:.3} cm",
        r.radius_range_px[0], r.radius_range_px[1], r.rms_cm
    );
    assert!(before > 5.0, "the config started wrong");
    assert!(err < 1.0, "within 1 cm of the true mirror where lines are seen: {err:.3} cm");
    assert!(centre_err < 1.0, "centre within a pixel: {centre_err:.2} px");
}

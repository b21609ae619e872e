//! The localiser on rendered frames of the synthetic world, scored against the true pose.

use omicam::config::Config;
use omicam::coords::Pose;
use omicam::localise::{self, Localiser, Status};
use omicam::vision::Vision;
use omicam::world::{Renderer, Scene, Scratch};

struct Rig {
    scene: Scene,
    renderer: Renderer,
    vision: Vision,
    localiser: Localiser,
}

fn rig(scene: &str) -> Rig {
    let scene = Scene::load(scene).expect("scene");
    let renderer = Renderer::new(&scene, 2);
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let vision = Vision::new(&cfg).expect("vision");
    let localiser = Localiser::new(scene.field.clone(), &cfg.vision);
    Rig { scene, renderer, vision, localiser }
}

fn heading_err(a: f64, b: f64) -> f64 {
    ((a - b + 540.0).rem_euclid(360.0) - 180.0).abs()
}

#[test]
fn refines_a_rough_estimate_to_the_true_pose() {
    let mut r = rig("centre-still");
    for truth in [
        Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 },
        Pose { x_cm: -60.0, y_cm: 35.0, heading_deg: -120.0 },
        Pose { x_cm: 75.0, y_cm: 10.0, heading_deg: 170.0 },
    ] {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let out = r.vision.process(&img);
        let estimate = Pose { x_cm: truth.x_cm + 12.0, y_cm: truth.y_cm - 9.0, heading_deg: truth.heading_deg + 8.0 };
        let fix = r.localiser.locate(&out, Some(estimate), None);
        let s = fix.solution.expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        assert_eq!(fix.status, Status::Tracking, "{truth:?}: {s:?}");
        assert!(err < 2.0 && heading_err(s.pose.heading_deg, truth.heading_deg) < 1.0, "{truth:?}: {s:?}");
    }
}

#[test]
fn finds_the_pose_with_no_estimate_and_the_goals_break_the_symmetry() {
    let mut r = rig("centre-still");
    for truth in
        [Pose { x_cm: 40.0, y_cm: 25.0, heading_deg: 200.0 }, Pose { x_cm: -50.0, y_cm: -30.0, heading_deg: 15.0 }]
    {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let out = r.vision.process(&img);
        let fix = r.localiser.locate(&out, None, None);
        let s = fix.solution.expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        assert!(err < 3.0 && heading_err(s.pose.heading_deg, truth.heading_deg) < 2.0, "{truth:?}: {s:?}");
        assert_eq!(fix.method, "search");
    }
}

#[test]
fn a_blank_line_mask_is_reported_lost() {
    let mut r = rig("centre-still");
    let (img, _) = r.renderer.render(r.scene.state(0), &mut Scratch::default());
    let mut out = r.vision.process(&img);
    for m in &mut out.masks {
        m.data.fill(0);
    }
    let fix = r.localiser.locate(&out, Some(Pose::default()), None);
    assert_eq!(fix.status, Status::Lost);
    assert!(fix.solution.is_none());
}

#[test]
fn tracks_a_lap_with_odometry_as_the_estimate() {
    let mut r = rig("lap");
    let mut estimate = r.scene.state(0).pose;
    let mut errors = Vec::new();
    for n in 0..90 {
        let state = r.scene.state(n).clone();
        // Dead reckoning from the last fix with what odometry reported.
        let o = state.odometry;
        let moved = estimate.field_from_robot([o.forward_cm, o.left_cm]);
        estimate = Pose { x_cm: moved[0], y_cm: moved[1], heading_deg: estimate.heading_deg + o.heading_deg };
        let (img, _) = r.renderer.render(&state, &mut Scratch::default());
        let fix = r.localiser.locate(&r.vision.process(&img), Some(estimate), None);
        let s = fix.solution.expect("a solution");
        estimate = s.pose;
        errors.push((s.pose.x_cm - state.pose.x_cm).hypot(s.pose.y_cm - state.pose.y_cm));
    }
    errors.sort_by(f64::total_cmp);
    let (median, max) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    assert!(median < 1.5 && max < 10.0, "median {median:.2} cm, max {max:.2} cm");
}

#[test]
fn the_2020_parity_method_localises_a_rendered_frame_near_its_start() {
    let mut r = rig("centre-still");
    let truth = Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 };
    let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
    let out = r.vision.process(&img);
    let mut cfg = Config::default();
    r.scene.spec.camera.apply_to(&mut cfg.vision);
    let mask = &out.masks[cfg.class_id("line").expect("line") as usize];
    let v = &cfg.vision;
    let observed = localise::observed_rays(mask, v.mirror_centre_px, v.mirror_radius_px, &v.dewarp, truth.heading_deg);
    assert!(observed.iter().filter(|&&l| l > 0.0).count() > 40);
    let grid = omicam::field::FieldGrid::rasterise(&r.scene.field, 1);
    let start = Pose { x_cm: 36.0, y_cm: -14.0, heading_deg: truth.heading_deg };
    let fixed = localise::ParityConfig { fix_zero_cells: true, ..localise::ParityConfig::default() };
    let s = localise::solve_parity(&grid, &observed, start, &fixed);
    assert!((s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm) < 3.0, "{s:?}");
    assert!(s.evaluations > 3);
}

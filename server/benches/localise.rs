//! The localiser on a rendered frame: observing line points, one LM solve from a 10 cm / 5°
//! estimate, the global search with no estimate (from the goals' pose, and over the grid), the field view's cost heatmap, obstacles, and one
//! whole tracker step.

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::coords::Pose;
use omicam::core::{FrameInput, Pipeline};
use omicam::localise::{self, Localiser};
use omicam::world::{Renderer, Scene, Scratch};

fn bench(c: &mut Criterion) {
    let scene = Scene::load("centre-still").expect("scene");
    let renderer = Renderer::new(&scene, 1);
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let truth = Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 };
    let (img, _) = renderer.render(&scene.state_at_pose(truth), &mut Scratch::default());
    let input = FrameInput::new(img, 1, 0);
    let out = Pipeline::vision_only(&cfg).expect("vision").step(&input).vision;
    let localiser = Localiser::new(scene.field.clone(), &(&cfg.vision).into());
    let fix = localiser.locate(&out, Some(truth), None);
    let points = fix.points.clone();
    let estimate = Pose { x_cm: 38.0, y_cm: -14.0, heading_deg: 45.0 };
    c.bench_function(&format!("localise/lm-solve-{}-points", points.len()), |b| {
        b.iter(|| localise::solve(localiser.map(), &points, estimate, &localiser.solver))
    });
    c.bench_function("localise/locate-with-estimate (observe + solve)", |b| {
        b.iter(|| localiser.locate(&out, Some(estimate), None))
    });
    c.bench_function("localise/global-search (goals in view: their pose, refined)", |b| {
        b.iter(|| localiser.locate(&out, None, None))
    });
    // No goal in view (hidden by robots, or a field without goal colours): the grid.
    let blind = omicam::vision::VisionOutput { detections: Vec::new(), ..out.clone() };
    c.bench_function("localise/global-search (no goals: the grid)", |b| {
        b.iter(|| localiser.locate(&blind, None, None))
    });
    // The field view's heatmap as `GetCostmap` computes it by default: ±50 cm at 1 cm.
    let model = localiser.cost_model();
    c.bench_function(&format!("localise/costmap-101x101-{}-points", points.len()), |b| {
        b.iter(|| model.grid(&points, [truth.x_cm, truth.y_cm], truth.heading_deg, 50.0, 1.0))
    });
    c.bench_function("localise/obstacles (96 rays, free floor + clustering)", |b| {
        b.iter(|| localiser.obstacles(&out, truth))
    });
    // One frame of the server's tracker: odometry prediction, observe + LM, Kalman, obstacles.
    let mut tracker = localise::Tracker::new(scene.field.clone(), &(&cfg.vision).into(), &(&cfg.localisation).into());
    tracker.set_pose(truth);
    let still = localise::Motion { odometry: Some(Default::default()), imu_heading_deg: None };
    c.bench_function("localise/tracker-step (predict, observe, LM, Kalman, obstacles)", |b| {
        b.iter(|| tracker.step(&out, &still))
    });
    // The whole step as the frame loop runs it: vision, then the tracker.
    let mut pipeline =
        Pipeline::with_field(std::sync::Arc::new(cfg.clone()), 1, scene.field.clone()).expect("pipeline");
    let placed = FrameInput { placed: Some(truth), ..input.clone() };
    pipeline.step(&placed);
    let moving = FrameInput { odometry: Some(Default::default()), ..input };
    c.bench_function("pipeline/step (vision + tracker)", |b| b.iter(|| pipeline.step(&moving)));
}

criterion_group!(benches, bench);
criterion_main!(benches);

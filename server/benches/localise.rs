//! The localiser on a rendered frame: observing line points, one LM solve from a 10 cm / 5°
//! estimate, and a global search with no estimate.

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::coords::Pose;
use omicam::localise::{self, Localiser};
use omicam::vision::Vision;
use omicam::world::{Renderer, Scene, Scratch};

fn bench(c: &mut Criterion) {
    let scene = Scene::load("centre-still").expect("scene");
    let renderer = Renderer::new(&scene, 1);
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let mut vision = Vision::new(&cfg).expect("vision");
    let truth = Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 };
    let (img, _) = renderer.render(&scene.state_at_pose(truth), &mut Scratch::default());
    let out = vision.process(&img);
    let localiser = Localiser::new(scene.field.clone(), &cfg.vision);
    let fix = localiser.locate(&out, Some(truth), None);
    let points = fix.points.clone();
    let estimate = Pose { x_cm: 38.0, y_cm: -14.0, heading_deg: 45.0 };
    c.bench_function(&format!("localise/lm-solve-{}-points", points.len()), |b| {
        b.iter(|| localise::solve(localiser.map(), &points, estimate, &localiser.solver))
    });
    c.bench_function("localise/locate-with-estimate (observe + solve)", |b| {
        b.iter(|| localiser.locate(&out, Some(estimate), None))
    });
    c.bench_function("localise/global-search", |b| b.iter(|| localiser.locate(&out, None, None)));
}

criterion_group!(benches, bench);
criterion_main!(benches);

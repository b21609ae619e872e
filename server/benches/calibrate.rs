//! Mirror calibration: fitting models to 12 tape points (one fit, and every model with its
//! leave-one-out figures), finding tape strips along a ray, fitting the mirror circle, and the
//! whole calibration from field lines at a known pose (global grid + LM) on a rendered frame.

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::calibrate::auto::{self, AutoConfig};
use omicam::calibrate::marks::{self, MarkConfig};
use omicam::calibrate::{self, CalPoint, ModelKind, circle};
use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline};
use omicam::field::DistanceMap;
use omicam::vision::DewarpModel;
use omicam::world::{Renderer, Scene, Scratch};

fn bench(c: &mut Criterion) {
    // Twelve marks every 5 cm on the 2020 mirror's fitted profile, as model.csv has.
    let mirror = DewarpModel::Exp { a: 1.70377, b: 0.0132259 };
    let points: Vec<CalPoint> = (1..=12)
        .map(|i| {
            let d = 5.0 * f64::from(i);
            CalPoint { radius_px: mirror.radius_px(d, 384.0).expect("in range"), distance_cm: d }
        })
        .collect();
    c.bench_function("calibrate/fit-poly5-12-points", |b| b.iter(|| calibrate::fit(ModelKind::Poly(5), &points)));
    c.bench_function("calibrate/report-all-11-models (with leave-one-out)", |b| {
        b.iter(|| calibrate::report_all(&points, 384.0))
    });

    // A CSV of 400 marks (eight rays of tape, every 5 cm out to 2.5 m): cross-validated in 32
    // folds, against leaving each point out (400 refits a model), the cost before the folds.
    let many: Vec<CalPoint> = (0..400)
        .map(|i| {
            let d = 5.0 + 245.0 * f64::from(i) / 400.0;
            let noise = 0.3 * ((f64::from(i) * 12.9898).sin() * 43758.5453).fract();
            CalPoint { radius_px: mirror.radius_px(d, 384.0).expect("in range") + noise, distance_cm: d }
        })
        .collect();
    let mut group = c.benchmark_group("calibrate/400-marks");
    group.sample_size(10);
    group.bench_function("report-all (32-fold)", |b| b.iter(|| calibrate::report_all(&many, 384.0)));
    group.bench_function("report-all with leave-one-out (before)", |b| {
        b.iter(|| {
            let reports = calibrate::report_all(&many, 384.0);
            for kind in calibrate::ALL_KINDS {
                let mut ss = 0.0;
                for i in 0..many.len() {
                    let rest: Vec<CalPoint> =
                        many.iter().enumerate().filter(|(k, _)| *k != i).map(|(_, p)| *p).collect();
                    if let Ok(m) = calibrate::fit(kind, &rest) {
                        ss += (m.distance_cm(many[i].radius_px) - many[i].distance_cm).powi(2);
                    }
                }
                std::hint::black_box(ss);
            }
            reports
        })
    });
    group.finish();

    let tape = Scene::load("tape").expect("tape scene");
    let cam = tape.spec.camera.clone();
    let (img, _) = Renderer::new(&tape, 1).render(tape.state(0), &mut Scratch::default());
    let towards = [cam.centre_px[0] + 300.0, cam.centre_px[1]];
    let cfg = MarkConfig { start_px: cam.body_radius_px + 2.0, end_px: 300.0, ..MarkConfig::default() };
    c.bench_function("calibrate/find-marks-along-a-ray", |b| {
        b.iter(|| marks::find_marks(&img, cam.centre_px, towards, &cfg))
    });
    c.bench_function("calibrate/mirror-circle-fit (180 rays)", |b| {
        b.iter(|| {
            circle::fit_mirror_circle(&img, [cam.centre_px[0] + 9.0, cam.centre_px[1] - 8.0], cam.radius_px * 1.15, 180)
        })
    });

    // Field lines: the robot on the centre spot, its mirror not the config's.
    let mut spec = Scene::load("centre-still").expect("scene").spec;
    spec.camera.profile = DewarpModel::ExpOffset { a: 2.4, b: 0.0125, c: -2.0 };
    spec.camera.centre_px = [spec.camera.centre_px[0] + 3.0, spec.camera.centre_px[1] - 2.0];
    let scene = Scene::from_spec(spec, "miscalibrated").expect("scene");
    let state = scene.state(0);
    let (img, _) = Renderer::new(&scene, 1).render(state, &mut Scratch::default());
    let config = Config::default();
    let out = Pipeline::vision_only(&config).expect("vision").step(&FrameInput::new(img, 1, 0)).vision;
    let line = config.vision.classes.iter().position(|c| c.name == "line").expect("line class");
    let acfg = AutoConfig {
        start_px: config.vision.robot_mask_radius_px + 2.0,
        end_px: config.vision.mirror_radius_px - 10.0,
        ..AutoConfig::default()
    };
    let nominal = config.vision.mirror_centre_px;
    let map = DistanceMap::build(&scene.field, 1.0, 100.0);
    let mut group = c.benchmark_group("calibrate");
    group.sample_size(10);
    group.bench_function("lines-at-known-pose (observe + grid + LM)", |b| {
        b.iter(|| {
            let runs = auto::observe_runs(&out.masks[line], nominal, &acfg);
            auto::calibrate_lines(&runs, nominal, &config.vision.dewarp, state.pose, &map, &acfg)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

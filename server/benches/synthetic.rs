//! The synthetic world's renderer: one 1280x720 frame of a scene, on 1 thread and on all the
//! machine's cores (the server's default source needs >= 60 fps, i.e. < 16.7 ms).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use omicam::world::{self, Renderer, Scene, Scratch};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("synthetic");
    g.throughput(Throughput::Elements(1280 * 720));
    for scene_name in ["centre-still", "match-like"] {
        let scene = Scene::load(scene_name).expect("built-in scene");
        for threads in [1, world::default_render_threads()] {
            let renderer = Renderer::new(&scene, threads);
            let mut scratch = Scratch::default();
            let mut n = 0;
            g.bench_function(format!("render-1280x720/{scene_name}/{threads}-thread"), |b| {
                b.iter(|| {
                    n = (n + 7) % scene.len();
                    renderer.render(scene.state(n), &mut scratch)
                })
            });
        }
    }
    g.finish();
    c.bench_function("world/build-renderer-match-like", |b| {
        let scene = Scene::load("match-like").expect("built-in scene");
        b.iter(|| Renderer::new(&scene, 1))
    });
    let field = omicam::field::FieldModel::preset("international").expect("preset");
    c.bench_function("field/distance-map-international-1cm", |b| {
        b.iter(|| omicam::field::DistanceMap::build(&field, 1.0, 100.0))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

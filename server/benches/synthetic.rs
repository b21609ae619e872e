//! The synthetic camera: one 1280x720 frame rendered through the mirror model.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use omicam::source::SyntheticCamera;

fn bench(c: &mut Criterion) {
    let cam = SyntheticCamera::new(30.0);
    let mut g = c.benchmark_group("synthetic");
    g.throughput(Throughput::Elements(1280 * 720));
    let mut n = 0;
    g.bench_function("render-1280x720", |b| {
        b.iter(|| {
            n += 1;
            cam.render(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! What splitting work over the vision's pool can give on this machine: two halves of
//! arithmetic (no memory traffic) the size of the vision's splits (30 and 125 µs, a band of
//! classification), one after the other against `join`ed on the two-thread pool the server
//! makes. Where `join` is not near twice as fast, no split of a 1 ms frame can be either.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

/// A fixed amount of work the optimiser cannot fold away.
fn work(steps: u64) -> u64 {
    let mut x = std::hint::black_box(1u64);
    for i in 0..std::hint::black_box(steps) {
        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(i);
    }
    x
}

fn bench(c: &mut Criterion) {
    let pool = omicam::workers::lend(2).expect("a pool of two");
    let mut g = c.benchmark_group("threads/two halves");
    // About 30 and 125 µs a half on this machine.
    for steps in [100_000u64, 400_000] {
        g.bench_with_input(BenchmarkId::new("one after the other", steps), &steps, |b, &n| {
            b.iter(|| work(n) ^ work(n));
        });
        g.bench_with_input(BenchmarkId::new("joined on the pool", steps), &steps, |b, &n| {
            pool.install(&mut || {
                b.iter(|| {
                    let (mut x, mut y) = (0, 0);
                    pool.join(&mut || x = work(n), &mut || y = work(n));
                    x ^ y
                });
            });
        });
    }
    // As a frame is: the split comes after 300 µs on one thread, long enough for the pool's
    // other thread to have gone to sleep.
    let n = 400_000;
    let gap = 2_000_000;
    g.bench_function("one after the other, after 300 µs alone", |b| b.iter(|| work(gap) ^ work(n) ^ work(n)));
    g.bench_function("joined on the pool, after 300 µs alone", |b| {
        pool.install(&mut || {
            b.iter(|| {
                let lone = work(gap);
                let (mut x, mut y) = (0, 0);
                pool.join(&mut || x = work(n), &mut || y = work(n));
                lone ^ x ^ y
            });
        });
    });
    // The same, with the pool's other thread kept awake through it, as the vision does.
    g.bench_function("joined on the pool, after 300 µs alone, kept awake", |b| {
        pool.install(&mut || {
            b.iter(|| {
                let mut out = 0;
                pool.awake(&mut || {
                    let lone = work(gap);
                    let (mut x, mut y) = (0, 0);
                    pool.join(&mut || x = work(n), &mut || y = work(n));
                    out = lone ^ x ^ y;
                });
                out
            });
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! The whole frame as the frame loop runs it, measured the same way each time (issue 19's
//! baseline): the camera's JPEG bytes decoded, the pipeline with localisation and obstacles, and
//! the frame's message; beside it one client's stream JPEG of the view, which runs per client
//! and off the frame's path. Eight frames of `match-like`, 1280x720, encoded once at quality 90
//! as a camera would, on one thread and on two (the decodes ahead on the pool, as the frame loop
//! does them), each JPEG decoded for the crop alone as the frame loop does. `omicam bench
//! --end-to-end` prints the same per stage.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::core::{Pipeline, PublishedFrame};
use omicam::frame::{EncodedImage, ImageFormat};
use omicam::source::{DecodeAhead, FrameSource, PictureLoop};

fn bench(c: &mut Criterion) {
    let config = Arc::new(Config::default());
    let mut camera = omicam::source::SyntheticCamera::open("match-like", None).expect("scene");
    let pictures: Vec<EncodedImage> = (0..8)
        .map(|n| {
            let image = camera.next_input(n + 1).expect("a frame").image;
            let jpeg = omicam::jpeg::default_codec().encode(&image, 90).expect("encodes");
            EncodedImage { format: ImageFormat::Jpeg, bytes: jpeg.into() }
        })
        .collect();
    let mut last = None;
    for threads in [1, 2] {
        let parallel = omicam::workers::lend(threads).expect("a pool");
        let mut pipeline = Pipeline::new(config.clone(), 1).expect("pipeline");
        pipeline.set_parallel(parallel.clone());
        let mut source = PictureLoop::new(pictures.clone(), "match-like").expect("pictures");
        let mut ahead = DecodeAhead::new(parallel.clone());
        // The crop alone decoded, as the frame loop does.
        ahead.set_region(Some(config.vision.crop));
        let mut k = 0u64;
        let name = format!("frame/end to end (decode, vision, localise, message), 1280x720, {threads} thread(s)");
        c.bench_function(&name, |b| {
            // Many frames per sample, on the pool as the frame loop runs, so decodes ahead overlap.
            b.iter_custom(|iters| {
                let mut took = std::time::Duration::ZERO;
                parallel.install(&mut || {
                    let t = std::time::Instant::now();
                    for _ in 0..iters {
                        k += 1;
                        let input = ahead.next_input(&mut source, k).expect("decodes");
                        let published = PublishedFrame::offline(pipeline.step(&input));
                        std::hint::black_box(omicam::frame_message::frame_message(&published));
                        last = Some(published);
                    }
                    took = t.elapsed();
                });
                took
            })
        });
    }
    let view = last.expect("a frame ran").frame.vision.view;
    c.bench_function("frame/one client's stream JPEG of the view (default quality)", |b| {
        b.iter(|| omicam::jpeg::default_codec().encode(&view, config.stream.jpeg_quality).expect("encodes"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);

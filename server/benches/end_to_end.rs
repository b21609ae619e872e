//! The whole frame as the frame loop runs it, measured the same way each time (issue 19's
//! baseline): the camera's JPEG bytes decoded, the pipeline with localisation and obstacles, and
//! the frame's message; beside it one client's stream JPEG of the view, which runs per client
//! and off the frame's path. Eight frames of `match-like`, 1280x720, encoded once at quality 90
//! as a camera would. `omicam bench --end-to-end` prints the same per stage.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline, PublishedFrame};
use omicam::frame::{EncodedImage, ImageFormat};
use omicam::source::FrameSource;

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
    let mut pipeline = Pipeline::new(config.clone(), 1).expect("pipeline");
    let mut k = 0u64;
    let mut last = None;
    c.bench_function("frame/end to end (decode, vision, localise, message), 1280x720", |b| {
        b.iter(|| {
            k += 1;
            let picture = &pictures[k as usize % pictures.len()];
            let image = omicam::source::decode_recorded(picture).expect("decodes");
            let input = FrameInput { encoded: Some(picture.clone()), ..FrameInput::new(image, k, 0) };
            let frame = pipeline.step(&input);
            let published = PublishedFrame::offline(frame);
            let msg = omicam::frame_message::frame_message(&published);
            last = Some(published);
            msg
        })
    });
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

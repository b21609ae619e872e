//! Seeking in a recording, as the replay view's scrub bar does: read the frame's chunk, decode
//! its picture and run the pipeline step on it (what the server does before the frame can be
//! streamed). The recording is 60 frames of the `kidnap` scene, pictures kept as PNG.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::core::Pipeline;
use omicam::record::{Rate, RecordOptions, Recording};
use omicam::source::{FrameSource, ReplaySource};
use omicam_protocol::pb::replay_control::Op;

fn bench(c: &mut Criterion) {
    let path = std::env::temp_dir().join(format!("omicam-bench-replay-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let options = RecordOptions { images: Rate::Every, evidence: Rate::Every, frames: Rate::Every };
    omicam::record::record_scene("kidnap", 120..180, Config::default(), &path, options, |_, _| {}).expect("records");
    let recording = Arc::new(Recording::open(&path).expect("opens"));
    let frames: Vec<u64> = recording.frames.iter().map(|f| f.frame_number).collect();
    let mut source = ReplaySource::from_recording(recording.clone()).expect("plays");
    let mut k = 0usize;
    c.bench_function("replay/seek (chunk read + PNG decode, 1280x720)", |b| {
        b.iter(|| {
            // Far apart, as a scrub jumps: every seek reads another chunk.
            k = (k + 17) % frames.len();
            source.control(&Op::SeekFrame(frames[k])).expect("seek");
            source.next_input(1).expect("a frame")
        })
    });
    let mut pipeline = Pipeline::new(Arc::new(Config::default()), 1).expect("pipeline");
    c.bench_function("replay/seek + pipeline step", |b| {
        b.iter(|| {
            k = (k + 17) % frames.len();
            source.control(&Op::SeekFrame(frames[k])).expect("seek");
            let input = source.next_input(1).expect("a frame");
            pipeline.step(&input)
        })
    });
    let _ = std::fs::remove_file(&path);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);

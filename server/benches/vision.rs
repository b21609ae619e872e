//! Vision stages per frame: the whole pipeline, classification alone and blobs alone, on the
//! synthetic 1280x720 frame and (when present) the real 2020 frame8 with the 2020 config.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline};
use omicam::frame::CropRect;
use omicam::source::{SyntheticCamera, decode_image_file};
use omicam::vision::find_blobs;

fn cases() -> Vec<(String, Config, omicam::frame::RgbImage)> {
    let mut v = vec![("synthetic-1280x720".to_string(), Config::default(), SyntheticCamera::new(30.0).render(0).0)];
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020");
    match (std::fs::read_to_string(data.join("config/omicam.ini")), decode_image_file(&data.join("real/frame8.jpg"))) {
        (Ok(ini), Ok(img)) => {
            let mut cfg = omicam::ini::import_ini(&ini).expect("2020 ini imports");
            cfg.vision.crop = CropRect { x: 0, y: 0, width: img.width, height: img.height };
            v.push(("real-frame8-791x711-2020cfg".to_string(), cfg, img));
        }
        _ => eprintln!("note: shared data absent; real frame not benchmarked"),
    }
    v
}

fn bench(c: &mut Criterion) {
    for (name, cfg, frame) in cases() {
        let mut pipeline = Pipeline::vision_only(&cfg).expect("config compiles");
        let input = FrameInput::new(frame, 1, 0);
        let out = pipeline.step(&input).vision;
        let mut g = c.benchmark_group(format!("vision/{name}"));
        g.throughput(Throughput::Elements(u64::from(out.view.width * out.view.height)));
        g.bench_function("pipeline", |b| b.iter(|| pipeline.step(&input)));
        let ball = &out.masks[0];
        g.bench_function("blobs/ball-mask", |b| b.iter(|| find_blobs(ball, 1)));
        let line = out.masks.last().expect("line mask");
        g.bench_function("blobs/line-mask", |b| b.iter(|| find_blobs(line, 1)));
        g.bench_function("zlib/line-mask", |b| {
            b.iter(|| omicam_protocol::mask::encode_mask(&line.data, line.width, line.height))
        });
        g.bench_function("zlib/ball-mask", |b| {
            b.iter(|| omicam_protocol::mask::encode_mask(&ball.data, ball.width, ball.height))
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

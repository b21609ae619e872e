//! Vision stages per frame: the whole pipeline, classification alone and blobs alone, on the
//! synthetic 1280x720 frame and (when present) the real 2020 frame8 with the 2020 config; and
//! putting a config edit in force.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline};
use omicam::frame::CropRect;
use omicam::source::{SyntheticCamera, decode_image_file};
use omicam::vision::{Vision, VisionParams, find_blobs};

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

/// Putting an edit in force in the frame loop: a mirror edit recompiled every colour table
/// before (`Vision::new`, the baseline); now only the tables of edited classes are.
fn edit(c: &mut Criterion) {
    let cfg = Config::default();
    let vision = Vision::new(&VisionParams::from(&cfg.vision)).expect("compiles");
    let mut mirror = cfg.vision.clone();
    mirror.mirror_radius_px -= 10.0;
    let mirror = VisionParams::from(&mirror);
    let mut class = cfg.vision.clone();
    class.classes[0].boxes[0].max[0] -= 5.0;
    let class = VisionParams::from(&class);
    let mut g = c.benchmark_group("vision/edit");
    g.bench_function("mirror/full-compile", |b| b.iter(|| Vision::new(&mirror)));
    g.bench_function("mirror/rebuilt", |b| b.iter(|| vision.rebuilt(&mirror)));
    g.bench_function("one-class/full-compile", |b| b.iter(|| Vision::new(&class)));
    g.bench_function("one-class/rebuilt", |b| b.iter(|| vision.rebuilt(&class)));
    g.finish();
}

criterion_group!(benches, bench, edit);
criterion_main!(benches);

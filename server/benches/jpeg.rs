//! JPEG backends compared at 1280x720 quality 80 (and the streamed 791x711 crop at 60):
//! encode and decode, on a synthetic frame and, when present, a real 2020 frame. Then the
//! decoders on a camera's own bytes (the 2020 `real/frame1.jpg`): zune-jpeg, ours whole, ours
//! on the 2020 crop only, and libjpeg-turbo with its feature.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use omicam::frame::{CropRect, RgbImage};
use omicam::jpeg::{JpegCodec, all_codecs};
use omicam::source::{SyntheticCamera, decode_image_file};

fn inputs() -> Vec<(&'static str, RgbImage)> {
    let mut v = vec![("synthetic-1280x720", SyntheticCamera::new(30.0).render(0).0)];
    let real = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020/real/frame1.jpg");
    match decode_image_file(&real) {
        Ok(img) => v.push(("real-frame1-1280x720", img)),
        Err(e) => eprintln!("note: real frame not benchmarked ({e})"),
    }
    v
}

fn bench(c: &mut Criterion) {
    for (name, img) in inputs() {
        let crop = img.crop(CropRect { x: 248, y: 6, width: 791, height: 711 });
        for (label, frame, quality) in [(name.to_string(), &img, 80u8), (format!("{name}-crop791x711"), &crop, 60)] {
            let mut g = c.benchmark_group(format!("jpeg/{label}/q{quality}"));
            g.throughput(Throughput::Elements(u64::from(frame.width * frame.height)));
            g.sample_size(30);
            for codec in all_codecs() {
                let bytes = codec.encode(frame, quality).expect("encode");
                g.bench_function(format!("encode/{}", codec.name()), |b| b.iter(|| codec.encode(frame, quality)));
                g.bench_function(format!("decode/{}", codec.name()), |b| b.iter(|| codec.decode(&bytes)));
            }
            g.finish();
        }
    }
}

fn decoders(c: &mut Criterion) {
    let real = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020/real/frame1.jpg");
    let bytes = match std::fs::read(&real) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("note: decoders not compared on the camera's bytes ({}: {e})", real.display());
            return;
        }
    };
    let mut g = c.benchmark_group("jpeg-decode/real-frame1-1280x720");
    g.throughput(Throughput::Elements(1280 * 720));
    g.sample_size(40);
    let crop = CropRect { x: 248, y: 6, width: 791, height: 711 };
    g.bench_function("zune-jpeg", |b| b.iter(|| omicam::jpeg::decode_zune(&bytes)));
    g.bench_function("ours-whole", |b| b.iter(|| omicam::jpeg::PureRustJpeg.decode(&bytes)));
    g.bench_function("ours-crop791x711", |b| b.iter(|| omicam::jpeg::decode_region(&bytes, crop)));
    for codec in all_codecs().into_iter().filter(|c| c.name() != "pure-rust") {
        g.bench_function(codec.name(), |b| b.iter(|| codec.decode(&bytes)));
    }
    g.finish();
}

criterion_group!(benches, bench, decoders);
criterion_main!(benches);

//! `omicam bench`: the vision pipeline timed per stage on recorded frames.

use std::collections::BTreeMap;

use crate::core::{FrameInput, Pipeline};

/// Per-stage timing of repeated pipeline runs.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    /// Timed runs (after warm-up).
    pub frames: usize,
    /// Worker threads used by the pipeline.
    pub threads: usize,
    /// Median milliseconds per stage.
    pub stages_ms_median: BTreeMap<String, f64>,
    /// Median of the whole pipeline (crop, masks, downscale, classification, blobs).
    pub total_ms_median: f64,
    /// Fastest whole run.
    pub total_ms_min: f64,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

/// Steps the pipeline `frames` times over `inputs` in turn (after 20 warm-up runs).
pub fn bench_vision(pipeline: &mut Pipeline, inputs: &[FrameInput], frames: usize) -> BenchReport {
    // On the pool, as the frame loop runs.
    let par = pipeline.parallel();
    let mut report = None;
    par.install(&mut || report = Some(bench_vision_here(pipeline, inputs, frames)));
    report.unwrap_or_else(|| bench_vision_here(pipeline, inputs, frames))
}

fn bench_vision_here(pipeline: &mut Pipeline, inputs: &[FrameInput], frames: usize) -> BenchReport {
    for i in 0..20 {
        std::hint::black_box(pipeline.step(&inputs[i % inputs.len()]));
    }
    let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut totals = Vec::with_capacity(frames);
    for i in 0..frames {
        let t = std::time::Instant::now();
        let out = std::hint::black_box(pipeline.step(&inputs[i % inputs.len()]));
        totals.push(t.elapsed().as_secs_f64() * 1e3);
        for s in &out.vision.timings {
            stages.entry(s.stage.to_string()).or_default().push(f64::from(s.elapsed_us) / 1e3);
        }
    }
    let total_ms_min = totals.iter().copied().fold(f64::INFINITY, f64::min);
    BenchReport {
        frames,
        threads: pipeline.threads(),
        stages_ms_median: stages.into_iter().map(|(k, mut v)| (k, median(&mut v))).collect(),
        total_ms_median: median(&mut totals),
        total_ms_min,
    }
}

/// The whole frame timed, from the camera's JPEG bytes to the published frame's message.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EndToEndReport {
    /// Timed frames (after warm-up).
    pub frames: usize,
    /// Threads the frame ran on.
    pub threads: usize,
    /// Frames per second of wall time over the timed frames.
    pub fps: f64,
    /// Median milliseconds for the whole frame.
    pub total_ms_median: f64,
    /// 95th percentile of the whole frame.
    pub total_ms_p95: f64,
    /// Median milliseconds per stage: `decode`, the vision's stages, `localise` (observation,
    /// solve, fusion and obstacles), `message` (building the frame's protocol message).
    pub stages_ms_median: BTreeMap<String, f64>,
    /// Median milliseconds of one client's JPEG of the view at the config's stream settings,
    /// which runs per client, off the frame's path, and so is not in the total.
    pub stream_encode_ms_median: f64,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[((v.len() - 1) as f64 * p).round() as usize] }
}

/// Steps the whole frame `frames` times over `pictures` in turn (after 20 warm-up frames): decode,
/// the pipeline with localisation, and the frame message, as the frame loop does per frame.
pub fn bench_end_to_end(
    config: &std::sync::Arc<crate::config::Config>,
    pictures: &[crate::frame::EncodedImage],
    frames: usize,
    parallel: std::sync::Arc<dyn crate::parallel::Parallel>,
) -> Result<EndToEndReport, String> {
    let mut pipeline = Pipeline::new(config.clone(), 1).map_err(|e| e.to_string())?;
    pipeline.set_parallel(parallel.clone());
    // On the pool, as the frame loop runs.
    let mut result = None;
    parallel.install(&mut || result = Some(end_to_end_here(config, &mut pipeline, pictures, frames)));
    result.unwrap_or_else(|| end_to_end_here(config, &mut pipeline, pictures, frames))
}

fn end_to_end_here(
    config: &std::sync::Arc<crate::config::Config>,
    pipeline: &mut Pipeline,
    pictures: &[crate::frame::EncodedImage],
    frames: usize,
) -> Result<EndToEndReport, String> {
    let quality = config.stream.jpeg_quality;
    let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let (mut totals, mut encodes) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
    let mut wall = std::time::Duration::ZERO;
    for i in 0..frames + 20 {
        let picture = &pictures[i % pictures.len()];
        let t0 = std::time::Instant::now();
        let image = crate::source::decode_recorded(picture).map_err(|e| e.to_string())?;
        let decoded = t0.elapsed();
        let input = FrameInput { encoded: Some(picture.clone()), ..FrameInput::new(image, i as u64 + 1, 0) };
        let frame = pipeline.step(&input);
        let stepped = t0.elapsed();
        let published = crate::core::PublishedFrame::offline(frame);
        let msg = std::hint::black_box(crate::frame_message::frame_message(&published));
        let total = t0.elapsed();
        let t1 = std::time::Instant::now();
        let jpeg = crate::jpeg::default_codec().encode(&published.vision.view, quality).map_err(|e| e.to_string())?;
        std::hint::black_box(jpeg);
        let encode = t1.elapsed();
        if i < 20 {
            continue;
        }
        wall += total;
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        totals.push(ms(total));
        encodes.push(ms(encode));
        stages.entry("decode".into()).or_default().push(ms(decoded));
        for s in &published.vision.timings {
            stages.entry(s.stage.to_string()).or_default().push(f64::from(s.elapsed_us) / 1e3);
        }
        if let Some(l) = &published.localisation {
            stages.entry("localise".into()).or_default().push(l.time_us as f64 / 1e3);
        }
        stages.entry("message".into()).or_default().push(ms(total - stepped));
        drop(msg);
    }
    Ok(EndToEndReport {
        frames,
        threads: pipeline.threads(),
        fps: if wall.is_zero() { 0.0 } else { frames as f64 / wall.as_secs_f64() },
        total_ms_median: median(&mut totals.clone()),
        total_ms_p95: percentile(&mut totals, 0.95),
        stages_ms_median: stages.into_iter().map(|(k, mut v)| (k, median(&mut v))).collect(),
        stream_encode_ms_median: median(&mut encodes),
    })
}

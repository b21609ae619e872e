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
    /// Median milliseconds of the frame loop's time per frame, from asking for the frame to its
    /// message: the decode included on one thread; with decodes ahead, only the wait for it.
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
/// the pipeline with localisation, and the frame message, as the frame loop does per frame, the
/// decodes ahead on the pool with two threads or more; `crop_only`: each JPEG decoded for the
/// crop alone, as the frame loop does, else whole.
pub fn bench_end_to_end(
    config: &std::sync::Arc<crate::config::Config>,
    pictures: &[crate::frame::EncodedImage],
    frames: usize,
    parallel: std::sync::Arc<dyn crate::parallel::Parallel>,
    crop_only: bool,
) -> Result<EndToEndReport, String> {
    let mut pipeline = Pipeline::new(config.clone(), 1).map_err(|e| e.to_string())?;
    pipeline.set_parallel(parallel.clone());
    let mut source =
        crate::source::PictureLoop::new(pictures.to_vec(), "the benchmark's pictures").map_err(|e| e.to_string())?;
    let mut ahead = crate::source::DecodeAhead::new(parallel.clone());
    ahead.set_region(crop_only.then_some(config.vision.crop));
    // On the pool, as the frame loop runs.
    let mut result = None;
    parallel.install(&mut || result = Some(end_to_end_here(&mut pipeline, &mut source, &mut ahead, frames)));
    let (mut report, views) =
        result.unwrap_or_else(|| end_to_end_here(&mut pipeline, &mut source, &mut ahead, frames))?;
    // A client's encode runs on its own task, off the frame's path: timed apart, on views the
    // frames made.
    let mut encodes = Vec::with_capacity(views.len());
    for view in &views {
        let t = std::time::Instant::now();
        let jpeg = crate::jpeg::default_codec().encode(view, config.stream.jpeg_quality).map_err(|e| e.to_string())?;
        encodes.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(jpeg);
    }
    report.stream_encode_ms_median = median(&mut encodes);
    Ok(report)
}

/// Views kept for timing the stream's encode afterwards.
const ENCODE_SAMPLES: usize = 50;

fn end_to_end_here(
    pipeline: &mut Pipeline,
    source: &mut crate::source::PictureLoop,
    ahead: &mut crate::source::DecodeAhead,
    frames: usize,
) -> Result<(EndToEndReport, Vec<crate::frame::RgbImage>), String> {
    let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut totals = Vec::with_capacity(frames);
    let mut views = Vec::with_capacity(ENCODE_SAMPLES);
    let every = (frames / ENCODE_SAMPLES).max(1);
    let mut timed_from = std::time::Instant::now();
    for i in 0..frames + 20 {
        if i == 20 {
            timed_from = std::time::Instant::now();
        }
        let t0 = std::time::Instant::now();
        let input = ahead.next_input(source, i as u64 + 1).map_err(|e| e.to_string())?;
        // The decode's own time, on whichever thread ran it. The frame's time is the loop's, from
        // asking for the frame to its message: with decodes ahead, what it waited for its decode
        // instead of the whole decode.
        let decoded = ahead.last_decode();
        let frame = pipeline.step(&input);
        let stepped = t0.elapsed();
        let published = crate::core::PublishedFrame::offline(frame);
        let msg = std::hint::black_box(crate::frame_message::frame_message(&published));
        let total = t0.elapsed();
        drop(msg);
        if i < 20 {
            continue;
        }
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        totals.push(ms(total));
        stages.entry("decode".into()).or_default().push(ms(decoded));
        for s in &published.vision.timings {
            stages.entry(s.stage.to_string()).or_default().push(f64::from(s.elapsed_us) / 1e3);
        }
        if let Some(l) = &published.localisation {
            stages.entry("localise".into()).or_default().push(l.time_us as f64 / 1e3);
        }
        stages.entry("message".into()).or_default().push(ms(total - stepped));
        if (i - 20) % every == 0 && views.len() < ENCODE_SAMPLES {
            views.push(published.frame.vision.view.clone());
        }
    }
    let wall = timed_from.elapsed();
    let report = EndToEndReport {
        frames,
        threads: pipeline.threads(),
        fps: if wall.is_zero() { 0.0 } else { frames as f64 / wall.as_secs_f64() },
        total_ms_median: median(&mut totals.clone()),
        total_ms_p95: percentile(&mut totals, 0.95),
        stages_ms_median: stages.into_iter().map(|(k, mut v)| (k, median(&mut v))).collect(),
        stream_encode_ms_median: 0.0,
    };
    Ok((report, views))
}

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
        threads: 1,
        stages_ms_median: stages.into_iter().map(|(k, mut v)| (k, median(&mut v))).collect(),
        total_ms_median: median(&mut totals),
        total_ms_min,
    }
}

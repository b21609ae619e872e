//! The per-frame vision pipeline: crop -> mirror/robot mask -> colour classes -> blobs ->
//! robot-relative positions. No I/O and no shared state: [`Vision`] is compiled from a
//! [`Config`](crate::config::Config) and [`Vision::process`] is a function of (frame, compiled
//! config), so it runs the same in the server, tests, benches and replays.
//!
//! Classes that share a resolution and a robot-mask setting form a group that is classified in
//! one pass with one table.

mod blobs;
mod classify;
mod colour;
mod dewarp;
mod preprocess;

use std::time::Instant;

pub use blobs::{Blob, find_blobs};
pub use classify::{ClassDef, ClassTable, ClassifyError, ColourBox, MAX_BOXES, MAX_CLASSES};
pub use colour::ColourSpace;
pub use dewarp::DewarpModel;
pub use preprocess::RowSpans;

use crate::config::{Config, VisionConfig};
use crate::coords;
use crate::frame::{CropRect, Mask, RgbImage, scaled_dims, source_index};

/// One detected object candidate.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Class id (index into the config's classes).
    pub class_id: u32,
    /// Class name.
    pub class: String,
    /// Rank among the class's candidates, 0 = best.
    pub rank: u32,
    /// Pixels in the component (in crop pixels, scaled back for downscaled classes).
    pub area_px: u32,
    /// `[x, y, w, h]` in crop pixels.
    pub bbox: [u32; 4],
    /// Centroid in crop pixels.
    pub centroid_px: [f64; 2],
    /// Bearing in degrees counter-clockwise from the robot's front.
    pub bearing_deg: f64,
    /// Ground distance from the robot in cm, by the mirror model.
    pub distance_cm: f64,
    /// Robot-relative position in cm (x ahead, y left).
    pub robot_xy_cm: [f64; 2],
}

/// Time spent in one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime {
    /// Stage name.
    pub stage: &'static str,
    /// Microseconds.
    pub elapsed_us: u32,
}

/// Everything the pipeline produced for one frame.
#[derive(Debug, Clone)]
pub struct VisionOutput {
    /// The cropped view (what is streamed).
    pub view: RgbImage,
    /// One mask per class, in class order, at the class's resolution.
    pub masks: Vec<Mask>,
    /// Ranked candidates of every blob class.
    pub detections: Vec<Detection>,
    /// Per-stage timings.
    pub timings: Vec<StageTime>,
    /// The crop actually applied (clamped to the frame).
    pub crop: CropRect,
}

#[derive(Debug, Clone)]
struct Group {
    scale: f64,
    robot_mask: bool,
    class_ids: Vec<usize>,
    table: ClassTable,
    spans: Option<([u32; 2], RowSpans)>,
}

/// A config compiled for fast per-frame use.
#[derive(Debug, Clone)]
pub struct Vision {
    cfg: VisionConfig,
    groups: Vec<Group>,
}

impl Vision {
    /// Compiles the vision part of a validated config.
    pub fn new(config: &Config) -> Result<Self, ClassifyError> {
        let cfg = config.vision.clone();
        let mut groups: Vec<Group> = Vec::new();
        for (id, c) in cfg.classes.iter().enumerate() {
            match groups.iter_mut().find(|g| g.scale == c.downscale && g.robot_mask == c.robot_mask) {
                Some(g) => g.class_ids.push(id),
                None => groups.push(Group {
                    scale: c.downscale,
                    robot_mask: c.robot_mask,
                    class_ids: vec![id],
                    table: ClassTable::compile(&[])?,
                    spans: None,
                }),
            }
        }
        for g in &mut groups {
            let defs: Vec<ClassDef> = g
                .class_ids
                .iter()
                .map(|&i| {
                    let c = &cfg.classes[i];
                    ClassDef {
                        name: c.name.clone(),
                        space: c.space,
                        boxes: c.boxes.clone(),
                        exclude: c.exclude.clone(),
                    }
                })
                .collect();
            g.table = ClassTable::compile(&defs)?;
        }
        Ok(Self { cfg, groups })
    }

    /// The compiled config.
    pub fn config(&self) -> &VisionConfig {
        &self.cfg
    }

    /// Runs every stage on one camera frame.
    pub fn process(&mut self, frame: &RgbImage) -> VisionOutput {
        let mut timings = Vec::with_capacity(5);
        let mut t = Instant::now();
        let mut lap = |stage: &'static str, timings: &mut Vec<StageTime>| {
            let now = Instant::now();
            timings.push(StageTime { stage, elapsed_us: now.duration_since(t).as_micros() as u32 });
            t = now;
        };
        let crop = self.cfg.crop.clamped(frame.width, frame.height);
        let view = frame.crop(crop);
        lap("crop", &mut timings);
        let mut masks = vec![Mask::new(0, 0); self.cfg.classes.len()];
        let mut downscaled: Option<(f64, RgbImage)> = None;
        for g in &mut self.groups {
            let img = if g.scale == 1.0 {
                &view
            } else {
                if downscaled.as_ref().is_none_or(|(s, _)| *s != g.scale) {
                    downscaled = Some((g.scale, view.downscale_nearest(g.scale)));
                }
                match &downscaled {
                    Some((_, img)) => img,
                    None => unreachable!("downscaled image was just built"),
                }
            };
            ensure_spans(g, &self.cfg, [view.width, view.height]);
            let Some((_, spans)) = &g.spans else { continue };
            let mut out = Vec::new();
            g.table.classify(img, spans, &mut out);
            for (&id, m) in g.class_ids.iter().zip(out) {
                masks[id] = m;
            }
        }
        lap("classify", &mut timings);
        let mut detections = Vec::new();
        for (id, class) in self.cfg.classes.iter().enumerate() {
            if !class.blobs {
                continue;
            }
            let s = class.downscale;
            // Threshold in the class's own pixels, so min_area_px always means crop pixels.
            let min_area = ((f64::from(class.min_area_px) * s * s).round() as u32).max(1);
            let blobs = find_blobs(&masks[id], min_area);
            let round_enough = |b: &Blob| class.min_roundness <= 0.0 || b.roundness() >= class.min_roundness;
            for (rank, b) in blobs.into_iter().filter(round_enough).take(class.max_candidates as usize).enumerate() {
                detections.push(self.detection(id as u32, &class.name, rank as u32, &b, s));
            }
        }
        lap("blobs", &mut timings);
        VisionOutput { view, masks, detections, timings, crop }
    }

    fn detection(&self, class_id: u32, class: &str, rank: u32, b: &Blob, scale: f64) -> Detection {
        let centroid = [b.centroid[0] / scale, b.centroid[1] / scale];
        let dx = centroid[0] - self.cfg.mirror_centre_px[0];
        let dy = centroid[1] - self.cfg.mirror_centre_px[1];
        let (fwd, left, r) = coords::robot_direction_from_image(dx, dy);
        let distance_cm = self.cfg.dewarp.distance_cm(r);
        let up = |v: u32| (f64::from(v) / scale).round() as u32;
        Detection {
            class_id,
            class: class.to_string(),
            rank,
            area_px: (f64::from(b.area_px) / (scale * scale)).round() as u32,
            bbox: [up(b.bbox[0]), up(b.bbox[1]), up(b.bbox[2]), up(b.bbox[3])],
            centroid_px: centroid,
            bearing_deg: coords::bearing_deg(fwd, left),
            distance_cm,
            robot_xy_cm: [fwd * distance_cm, left * distance_cm],
        }
    }
}

/// The pixels a group looks at: inside the mirror and, if it masks the robot, outside the body.
/// Rebuilt when the crop size changes; a config change builds a new `Vision`.
fn ensure_spans(g: &mut Group, cfg: &VisionConfig, view_size: [u32; 2]) {
    if g.spans.as_ref().is_none_or(|(size, _)| *size != view_size) {
        let inner = if g.robot_mask { cfg.robot_mask_radius_px } else { 0.0 };
        let c = cfg.mirror_centre_px;
        let spans = if g.scale == 1.0 {
            RowSpans::annulus(view_size[0], view_size[1], c, cfg.mirror_radius_px, inner)
        } else {
            // A downscaled pixel is looked at when the crop pixel it samples is.
            let (w, h) = scaled_dims(view_size[0], view_size[1], g.scale);
            let (r2_out, r2_in) = (cfg.mirror_radius_px.powi(2), inner.powi(2));
            RowSpans::from_fn(w, h, |w, y| {
                let sy = source_index(y, g.scale, view_size[1]) as f64 - c[1];
                let mut spans = Vec::new();
                let mut open: Option<u32> = None;
                for x in 0..=w {
                    let inside = x < w && {
                        let sx = source_index(x, g.scale, view_size[0]) as f64 - c[0];
                        let d2 = sx * sx + sy * sy;
                        d2 < r2_out && d2 > r2_in
                    };
                    match (inside, open) {
                        (true, None) => open = Some(x),
                        (false, Some(x0)) => {
                            spans.push((x0, x));
                            open = None;
                        }
                        _ => {}
                    }
                }
                spans
            })
        };
        g.spans = Some((view_size, spans));
    }
}

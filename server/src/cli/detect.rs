//! `omicam detect`: the vision on one image, its detections as text or JSON, debug images.

use std::path::PathBuf;

use anyhow::{Context, Result};
use omicam::core::{FrameInput, Pipeline};
use omicam::source;

/// The flags of `omicam detect`.
#[derive(clap::Args)]
pub struct Args {
    /// Image file (JPEG or PNG), a full camera frame or an already cropped one.
    pub image: PathBuf,
    /// Config file (TOML); defaults to the built-in one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write each class mask and an annotated image as PNG into this directory.
    #[arg(long)]
    pub debug_out: Option<PathBuf>,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        run(&self.image, self.config.as_deref(), self.json, self.debug_out.as_deref())
    }
}

/// Runs the vision on `image` and prints what it found.
pub fn run(
    image: &std::path::Path,
    config: Option<&std::path::Path>,
    json: bool,
    debug_out: Option<&std::path::Path>,
) -> Result<()> {
    let cfg = super::load_config(config)?;
    let frame = source::decode_image_file(image)?;
    let processed = Pipeline::vision_only(&cfg)?.step(&FrameInput::new(frame, 1, 0));
    let out = &processed.vision;
    let [width, height] = processed.source_size;
    if out.crop != cfg.vision.crop {
        eprintln!(
            "note: vision.crop {:?} does not fit the {width}x{height} image; used {:?} (set the crop to the whole image for pre-cropped frames)",
            cfg.vision.crop, out.crop
        );
    }
    let [ox, oy] = [f64::from(out.crop.x), f64::from(out.crop.y)];
    let dets: Vec<serde_json::Value> = out
        .detections
        .iter()
        .map(|d| {
            serde_json::json!({
                "class": d.class, "rank": d.rank, "visible": true, "area_px": d.area_px,
                "bbox": [d.bbox[0] + out.crop.x, d.bbox[1] + out.crop.y, d.bbox[2], d.bbox[3]],
                "centroid_px": [d.centroid_px[0] + ox, d.centroid_px[1] + oy],
                "bearing_deg": d.bearing_deg, "distance_cm": d.distance_cm, "robot_xy_cm": d.robot_xy_cm,
                "axes_px": d.axes_px,
            })
        })
        .collect();
    let rejected: Vec<serde_json::Value> = out
        .rejected
        .iter()
        .map(|r| {
            let d = &r.detection;
            serde_json::json!({
                "class": d.class, "rank": d.rank, "reason": r.reason, "area_px": d.area_px,
                "centroid_px": [d.centroid_px[0] + ox, d.centroid_px[1] + oy],
                "axes_px": d.axes_px, "bearing_deg": d.bearing_deg, "distance_cm": d.distance_cm,
            })
        })
        .collect();
    let timings: serde_json::Map<String, serde_json::Value> =
        out.timings.iter().map(|t| (t.stage.to_string(), t.elapsed_us.into())).collect();
    if let Some(dir) = debug_out {
        omicam::debug_images::write_debug_images(dir, &cfg, out)
            .with_context(|| format!("writing {}", dir.display()))?;
    }
    if json {
        println!(
            "{}",
            serde_json::json!({
                "image": image.display().to_string(), "width": width, "height": height, "detections": dets,
                "rejected": rejected, "floor": out.floor, "timings_us": timings,
            })
        );
    } else {
        println!("{} ({width}x{height}), crop {:?}", image.display(), out.crop);
        for d in &out.detections {
            println!(
                "{:<12} #{} area {:>6} px  centroid ({:>7.2}, {:>7.2})  bearing {:>7.2}°  distance {:>7.1} cm",
                d.class,
                d.rank,
                d.area_px,
                d.centroid_px[0] + ox,
                d.centroid_px[1] + oy,
                d.bearing_deg,
                d.distance_cm
            );
        }
        if out.detections.is_empty() {
            println!("no objects found");
        }
        for r in &out.rejected {
            let d = &r.detection;
            println!(
                "refused {:<12} area {:>6} px  centroid ({:>7.2}, {:>7.2})  distance {:>7.1} cm: {}",
                d.class,
                d.area_px,
                d.centroid_px[0] + ox,
                d.centroid_px[1] + oy,
                d.distance_cm,
                r.reason.name()
            );
        }
    }
    Ok(())
}

//! Frame sets for tuning: frames a team captured from several places and lights, checked all at
//! once against the classes being edited.

use omicam_protocol::pb;

use crate::config::{ClassRole, Config};
use crate::core::{FrameInput, Pipeline};

/// Width of a set frame's thumbnail, pixels.
pub const THUMBNAIL_WIDTH: u32 = 160;

/// A small JPEG of `view` (empty when it cannot be encoded: a thumbnail is not worth failing a
/// check for).
fn thumbnail(view: &crate::frame::RgbImage) -> Vec<u8> {
    let small = view.downscale_nearest(f64::from(THUMBNAIL_WIDTH) / f64::from(view.width.max(1)));
    crate::jpeg::default_codec().encode(&small, 70).unwrap_or_default()
}

/// The frames of the set in `dir` (its `.jpg` files, in name order), at most `limit`; `None`
/// when there is no such directory.
pub fn files(dir: &std::path::Path, limit: usize) -> Option<Vec<std::path::PathBuf>> {
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .collect();
    files.sort();
    files.truncate(limit);
    Some(files)
}

/// The vision with `cfg` on each of `files`: every class's mask pixels and whether a ball and
/// each goal were found. A file that does not decode is an error naming it.
pub fn check(cfg: &Config, files: &[std::path::PathBuf]) -> Result<Vec<pb::FrameCheck>, String> {
    let mut vision = Pipeline::vision_only(cfg).map_err(|e| e.to_string())?;
    let role = |r: ClassRole| cfg.class_with_role(r).map(|i| i as u32);
    let (ball, yellow, blue) = (role(ClassRole::Ball), role(ClassRole::YellowGoal), role(ClassRole::BlueGoal));
    files
        .iter()
        .enumerate()
        .map(|(k, path)| {
            let img = crate::source::decode_image_file(path).map_err(|e| e.to_string())?;
            let out = vision.step(&FrameInput::new(img, k as u64 + 1, 0)).vision;
            let found =
                |id: Option<u32>| id.is_some_and(|id| out.detections.iter().any(|d| d.class_id == id && d.rank == 0));
            Ok(pb::FrameCheck {
                file: path.file_name().map_or_else(String::new, |n| n.to_string_lossy().to_string()),
                classes: cfg
                    .vision
                    .classes
                    .iter()
                    .zip(&out.masks)
                    .map(|(c, m)| pb::ClassPixels {
                        class: c.name.clone(),
                        pixels: m.data.iter().filter(|&&v| v != 0).count() as u64,
                    })
                    .collect(),
                ball: found(ball),
                yellow_goal: found(yellow),
                blue_goal: found(blue),
                thumbnail: thumbnail(&out.view),
            })
        })
        .collect()
}

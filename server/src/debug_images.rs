//! PNG dumps of a pipeline run for `omicam detect --debug-out`: each class mask and the crop
//! annotated with every detection's box and centroid.

use std::path::Path;

use crate::config::{Config, parse_hex_colour};
use crate::vision::VisionOutput;

/// Writes `mask_<class>.png` per class and `annotated.png` into `dir` (created if needed).
pub fn write_debug_images(dir: &Path, cfg: &Config, out: &VisionOutput) -> Result<(), image::ImageError> {
    std::fs::create_dir_all(dir)?;
    for (class, m) in cfg.vision.classes.iter().zip(&out.masks) {
        if let Some(img) = image::GrayImage::from_raw(m.width, m.height, m.data.clone()) {
            img.save(dir.join(format!("mask_{}.png", class.name)))?;
        }
    }
    let Some(mut img) = image::RgbImage::from_raw(out.view.width, out.view.height, out.view.data.clone()) else {
        return Ok(());
    };
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    for d in &out.detections {
        let rgb =
            cfg.vision.classes.get(d.class_id as usize).and_then(|c| parse_hex_colour(&c.colour)).unwrap_or(0xFF00FF);
        let c = [(rgb >> 16) as u8, (rgb >> 8) as u8, rgb as u8];
        let [x0, y0, bw, bh] = d.bbox.map(i64::from);
        for x in x0..x0 + bw {
            put(x, y0, c);
            put(x, y0 + bh - 1, c);
        }
        for y in y0..y0 + bh {
            put(x0, y, c);
            put(x0 + bw - 1, y, c);
        }
        let (cx, cy) = (d.centroid_px[0].round() as i64, d.centroid_px[1].round() as i64);
        for k in -4..=4 {
            put(cx + k, cy, c);
            put(cx, cy + k, c);
        }
    }
    img.save(dir.join("annotated.png"))
}

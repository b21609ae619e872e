//! Writes rendered frames of the built-in scenes to `screenshots/`, and one next to a real 2020
//! frame when `../shared/data/omicron-2020` is present:
//! `cargo run --release -p omicam --example world_screenshots`.

use omicam::config::Config;
use omicam::frame::RgbImage;
use omicam::source::decode_image_file;
use omicam::world::{Renderer, Scene, Scratch};
use std::path::Path;

fn save(img: &RgbImage, path: &Path) -> anyhow::Result<()> {
    let buf = image::RgbImage::from_raw(img.width, img.height, img.data.clone())
        .ok_or_else(|| anyhow::anyhow!("bad buffer"))?;
    buf.save(path)?;
    println!("wrote {}", path.display());
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = root.join("screenshots");
    std::fs::create_dir_all(&out)?;
    let crop = Config::default().vision.crop;
    // (scene, frame): the hand reaches in at 20-24 s of match-like.
    let shots = [("centre-still", 0), ("lap", 75), ("match-like", 660), ("realistic-match", 660), ("kidnap", 150)];
    let mut realistic = None;
    for (name, frame) in shots {
        let scene = Scene::load(name)?;
        let renderer = Renderer::new(&scene, 2);
        let (img, _) = renderer.render(scene.state(frame), &mut Scratch::default());
        let view = img.crop(crop);
        save(&view, &out.join(format!("world-{name}.png")))?;
        if name == "realistic-match" {
            realistic = Some(view);
        }
    }
    let real = root.join("../shared/data/omicron-2020/real/frame8.jpg");
    match (real.exists(), realistic) {
        (true, Some(ours)) => {
            let theirs = decode_image_file(&real)?;
            let (w, h) = (theirs.width + 8 + ours.width, theirs.height.max(ours.height));
            let mut both = RgbImage::new(w, h);
            for (img, x0) in [(&theirs, 0), (&ours, theirs.width + 8)] {
                for y in 0..img.height {
                    let src = &img.data[(y * img.width * 3) as usize..((y + 1) * img.width * 3) as usize];
                    let at = ((y * w + x0) * 3) as usize;
                    both.data[at..at + src.len()].copy_from_slice(src);
                }
            }
            save(&both, &out.join("world-vs-real.png"))?;
        }
        _ => println!("{} not found: skipped the side-by-side with a real frame", real.display()),
    }
    Ok(())
}

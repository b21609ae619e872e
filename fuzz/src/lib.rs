//! What the fuzz targets share: running an accepted config's vision once, so "accepted" always
//! means "the frame loop survives it".

use std::cell::RefCell;
use std::sync::{Arc, OnceLock};

use omicam::config::Config;
use omicam::frame::RgbImage;
use omicam_core::pipeline::{FrameInput, Pipeline};

/// A small frame with the field's colours in bands, made once; any crop is clamped to it.
fn frame() -> &'static RgbImage {
    static FRAME: OnceLock<RgbImage> = OnceLock::new();
    FRAME.get_or_init(|| {
        let (w, h) = (96u32, 72u32);
        let colours = [[20, 110, 40], [230, 230, 230], [250, 120, 20], [230, 200, 30], [30, 60, 200]];
        let data = (0..w * h).flat_map(|i| colours[((i % w) / 7 + (i / w) / 9) as usize % colours.len()]).collect();
        RgbImage::from_raw(w, h, data).unwrap_or_else(|| RgbImage::new(w, h))
    })
}

/// Checks what the server checks before putting `cfg` in force; when it passes, puts it in
/// force in a pipeline and runs one frame, as the frame loop does after an edit. A panic here
/// is a value validation let through.
pub fn accept_and_run(cfg: &Config) {
    thread_local! {
        static PIPELINE: RefCell<Option<Pipeline>> = const { RefCell::new(None) };
    }
    if !cfg.validate().is_empty() {
        return;
    }
    // Vision only: building the localiser's maps per execution would be the whole run; the
    // session target runs the full frame loop.
    let mut cfg = cfg.clone();
    cfg.localisation.enabled = false;
    PIPELINE.with_borrow_mut(|slot| {
        let pipeline = match slot {
            Some(p) => {
                p.set_config(Arc::new(cfg), 2).expect("a config that validates compiles");
                p
            }
            None => slot.insert(Pipeline::vision_only(&cfg).expect("a config that validates compiles")),
        };
        let _ = pipeline.step(&FrameInput::new(frame().clone(), 1, 0));
    });
}

/// A scratch path of this process's own, `omicron-fuzz-KIND-PID` in `/dev/shm` (memory) where
/// there is one; those of fuzzing processes that are gone are removed first.
pub fn scratch(kind: &str) -> std::path::PathBuf {
    let shm = std::path::Path::new("/dev/shm");
    let root = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    let prefix = format!("omicron-fuzz-{kind}-");
    for entry in std::fs::read_dir(&root).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix(&prefix).and_then(|rest| rest.split('.').next()) else { continue };
        if pid.parse::<u32>().is_ok() && !std::path::Path::new("/proc").join(pid).exists() {
            let path = entry.path();
            let _ = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
        }
    }
    root.join(format!("{prefix}{}", std::process::id()))
}

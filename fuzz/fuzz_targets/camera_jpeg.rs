//! A camera's bytes: an MJPEG stream split into JPEGs as `--source mjpeg:FILE` does, each
//! decoded as the frame loop decodes camera frames: for a crop (its corners from the input's
//! last bytes), and whole.
#![no_main]

use libfuzzer_sys::fuzz_target;
// Linked for its heap, which stops the run on an allocation over 1 GiB.
use omicron_fuzz as _;

fuzz_target!(|data: &[u8]| {
    // The decoder catches a panic of zune-jpeg's as the stream's error (jpeg.rs), but libFuzzer's
    // panic hook aborts before any catch: the default hook instead, so only a panic that escapes
    // the decoder (libfuzzer-sys aborts on those) is a crash.
    static DEFAULT_HOOK: std::sync::Once = std::sync::Once::new();
    DEFAULT_HOOK.call_once(|| drop(std::panic::take_hook()));
    let tail = |k: usize| u32::from(data.len().checked_sub(k).map_or(0, |i| data[i]));
    let crop = omicam::frame::CropRect { x: tail(1) * 4, y: tail(2) * 4, width: tail(3) * 8 + 1, height: tail(4) * 8 + 1 };
    for (start, end) in omicam::source::split_jpegs(data).into_iter().take(4) {
        if let Ok(img) = omicam::jpeg::default_codec().decode(&data[start..end]) {
            assert_eq!(img.data.len(), img.width as usize * img.height as usize * 3);
        }
        if let Ok(img) = omicam::jpeg::decode_region(&data[start..end], crop) {
            assert_eq!(img.data.len(), img.width as usize * img.height as usize * 3);
        }
    }
    // A single picture as `image:` and `dir:` read it (the magic number picks the decoder).
    let _ = omicam::jpeg::default_codec().decode(data);
});

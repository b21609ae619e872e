//! A camera's bytes: an MJPEG stream split into JPEGs as `--source mjpeg:FILE` does, each
//! decoded as the frame loop decodes camera frames.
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
    for (start, end) in omicam::source::split_jpegs(data).into_iter().take(4) {
        if let Ok(img) = omicam::jpeg::default_codec().decode(&data[start..end]) {
            assert_eq!(img.data.len(), img.width as usize * img.height as usize * 3);
        }
    }
    // A single picture as `image:` and `dir:` read it (the magic number picks the decoder).
    let _ = omicam::jpeg::default_codec().decode(data);
});

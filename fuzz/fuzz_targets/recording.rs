//! Recordings (MCAP): a file as `--source replay:FILE`, `omicam recording info` and the app's
//! replay open it, cut or whole; its pictures decoded and its configs put in force as a replay
//! does.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use omicam::config::Config;
use omicam::field::FieldModel;
use omicam::source::FrameSource;
use omicam::source::ReplaySource;

/// One file per fuzzing process, rewritten per input (the reader takes a path).
fn scratch() -> &'static std::path::PathBuf {
    static PATH: OnceLock<std::path::PathBuf> = OnceLock::new();
    PATH.get_or_init(|| omicron_fuzz::scratch("recording").with_extension("mcap"))
}

fuzz_target!(|data: &[u8]| {
    let path = scratch();
    if std::fs::write(path, data).is_err() {
        return;
    }
    let Ok(mut replay) = ReplaySource::open(path) else { return };
    let recording = replay.recording().clone();
    let _ = (recording.duration_us(), recording.position_of_time(1), recording.position_of_frame(2));
    for c in recording.configs.iter().take(4) {
        if let Ok(cfg) = Config::from_toml_str(&c.toml, "recorded config") {
            omicron_fuzz::accept_and_run(&cfg);
        }
        if !c.field_toml.is_empty() {
            let _ = FieldModel::from_toml(&c.field_toml, "recorded field");
        }
    }
    for n in 1..=8 {
        if replay.next_input(n).is_err() {
            break;
        }
    }
    let _ = replay.fps();
    let _ = replay.period();
});

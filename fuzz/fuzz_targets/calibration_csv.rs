//! The mirror calibration CSV (`radius_px, distance_cm` per tape mark), then every model fitted
//! to what it holds, put in a config and run, as `omicam calibrate` does.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use omicam::calibrate::{choose_auto, points, report_all};
use omicam::config::Config;

/// The default config, parsed once: parsing its TOML per input was a twentieth of the run.
fn base() -> &'static Config {
    static BASE: OnceLock<Config> = OnceLock::new();
    BASE.get_or_init(Config::default)
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(points) = points::parse(text, "fuzz.csv") else { return };
    let base = base();
    let reports = report_all(&points, base.vision.mirror_radius_px);
    let _ = choose_auto(&reports);
    for report in reports.iter().filter_map(|(_, r)| r.as_ref().ok()) {
        let mut cfg = base.clone();
        cfg.vision.dewarp = report.dewarp.clone();
        omicron_fuzz::accept_and_run(&cfg);
    }
});

//! `omicam import-ini`: the 2020 system's INI, turned into our config; what it accepts must
//! validate and compile into a pipeline.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(cfg) = omicam::ini::import_ini(text) {
        omicron_fuzz::accept_and_run(&cfg);
    }
});

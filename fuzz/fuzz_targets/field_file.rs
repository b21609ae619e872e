//! Field files: the 2020 `.ff` grid (protobuf) and our TOML field model, as `--field FILE` and
//! `localisation.field` read them; an accepted field is measured as the localiser would use it.
#![no_main]

use libfuzzer_sys::fuzz_target;
// Linked for its heap, which stops the run on an allocation over 1 GiB.
use omicron_fuzz as _;
use omicam::field::{DistanceMap, FieldGrid, FieldModel};

fuzz_target!(|data: &[u8]| {
    if let Ok(grid) = FieldGrid::decode(data, "fuzz.ff") {
        let _ = grid.line_cells();
        if let Ok(field) = FieldModel::preset("robocup-junior-open") {
            let _ = grid.compare(&field);
        }
    }
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(field) = FieldModel::from_toml(text, "fuzz.toml")
    {
        // The localiser's distance map at its own resolution: an accepted field must build one.
        let map = DistanceMap::build(&field, 2.0, 60.0);
        let _ = map.sample([0.0, 0.0]);
        let _ = field.nearest_line([10.0, -20.0]);
    }
});

//! Our field presets against the 2020 system's own `.ff` field files, cell for cell.
//! Needs `../shared/data/omicron-2020/fields/` (says so and fails under CI when absent).

use omicam::field::{FieldGrid, FieldModel};
use std::path::PathBuf;

fn shared(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020/fields").join(name);
    if p.exists() {
        return Some(p);
    }
    let msg = format!("shared 2020 data missing: {} (this test compares against it)", p.display());
    crate::support::not_run(&msg);
    None
}

fn check(file: &str, preset: &str, expected_line_cells: usize) {
    let Some(path) = shared(file) else { return };
    let grid = FieldGrid::load(&path).expect("field file decodes");
    assert_eq!((grid.unit_cm, grid.length, grid.width), (1, 243, 182));
    assert_eq!(grid.line_cells(), expected_line_cells);
    let field = FieldModel::preset(preset).expect("preset");
    let c = grid.compare(&field);
    eprintln!("{file} vs preset {preset}: {c:?}");
    assert_eq!(c.differ_elsewhere, 0, "{file}: cells that differ away from line edges: {c:?}");
    // The presets reproduce the 2020 files exactly: not even edge cells differ (2 cm lines whose
    // centres fall on cell centres cover exactly 3 cells, as the 2020 files draw them).
    assert_eq!(c.differ_at_edges, 0, "{c:?}");
    assert_eq!(c.agree, c.cells);
    // Exporting our preset writes a file the 2020 format reads back identically.
    let ours = FieldGrid::rasterise(&field, 1);
    assert_eq!(FieldGrid::decode(&ours.encode(), "export").expect("round trip"), ours);
}

#[test]
fn international_preset_matches_ints_standard_field() {
    check("Ints_StandardField.ff", "international", 2476);
}

#[test]
fn australian_preset_matches_aus_standard_field() {
    check("Aus_StandardField.ff", "australian", 1826);
}

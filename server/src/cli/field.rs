//! `omicam field`: inspect a field preset, TOML or 2020 `.ff` file, export `.ff`, compare.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use omicam::field::{FieldGrid, FieldModel};
use std::path::Path;

/// The flags of `omicam field`.
#[derive(clap::Args)]
pub struct Args {
    /// Preset (international, australian, superteam, msl), field TOML, or a .ff file.
    pub field: String,
    /// Write the field rasterised at 1 cm as a 2020 .ff file.
    #[arg(long)]
    pub ff_out: Option<PathBuf>,
    /// Compare the field with a .ff file cell by cell.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        run(&self.field, self.ff_out.as_deref(), self.compare.as_deref(), self.json)
    }
}

/// Prints a summary of `field` and writes or compares `.ff` files.
pub fn run(field: &str, ff_out: Option<&Path>, compare: Option<&Path>, json: bool) -> Result<()> {
    if field.ends_with(".ff") {
        let grid = FieldGrid::load(Path::new(field))?;
        if ff_out.is_some() || compare.is_some() {
            bail!("{field}: --ff-out and --compare take a field model (preset or TOML), not a .ff grid");
        }
        let summary = serde_json::json!({
            "file": field, "unit_cm": grid.unit_cm, "length": grid.length, "width": grid.width,
            "line_cells": grid.line_cells(),
        });
        if json {
            println!("{summary}");
        } else {
            println!(
                "{field}: {} x {} cells of {} cm, {} line cells ({:.1} %)",
                grid.length,
                grid.width,
                grid.unit_cm,
                grid.line_cells(),
                100.0 * grid.line_cells() as f64 / grid.cells.len() as f64
            );
        }
        return Ok(());
    }
    let model = FieldModel::preset_or_file(field)?;
    let start = std::time::Instant::now();
    let map = omicam::field::DistanceMap::build(&model, 1.0, 100.0);
    let map_ms = start.elapsed().as_secs_f64() * 1e3;
    let grid = FieldGrid::rasterise(&model, 1);
    if let Some(out) = ff_out {
        grid.save(out).with_context(|| format!("cannot write {}", out.display()))?;
    }
    let comparison = match compare {
        Some(p) => Some(FieldGrid::load(p)?.compare(&model)),
        None => None,
    };
    if json {
        println!(
            "{}",
            serde_json::json!({
                "name": model.name, "board_cm": model.board_cm, "line_width_cm": model.line_width_cm,
                "primitives": model.primitives().len(), "goals": model.goals.len(),
                "line_cells_1cm": grid.line_cells(), "distance_map_nodes": map.nodes(),
                "distance_map_build_ms": map_ms, "comparison": comparison,
            })
        );
        return Ok(());
    }
    println!("{}: {}", model.name, model.description);
    println!(
        "  board {} x {} cm, lines {} cm wide, {} line primitives, {} goals",
        model.board_cm[0],
        model.board_cm[1],
        model.line_width_cm,
        model.primitives().len(),
        model.goals.len()
    );
    println!(
        "  {} line cells at 1 cm; distance map {:?} nodes built in {map_ms:.1} ms",
        grid.line_cells(),
        map.nodes()
    );
    if let Some(out) = ff_out {
        println!("  wrote {}", out.display());
    }
    if let (Some(c), Some(p)) = (comparison, compare) {
        println!(
            "  vs {}: {} of {} cells agree; {} differ at line edges, {} elsewhere ({} vs {} line cells)",
            p.display(),
            c.agree,
            c.cells,
            c.differ_at_edges,
            c.differ_elsewhere,
            c.model_line_cells,
            c.grid_line_cells
        );
    }
    Ok(())
}

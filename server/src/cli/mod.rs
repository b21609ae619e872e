//! Subcommands of the `omicam` binary that have more than a few lines of output logic.

pub mod calibrate_lines;
pub mod config;
pub mod field;
pub mod fit_dewarp;
pub mod localise;
pub mod render;

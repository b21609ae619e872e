//! The subcommands of the `omicam` binary, one file each; `main.rs` only parses the command line
//! and calls them.

use anyhow::{Context, Result};
use omicam::config::Config;

pub mod bench;
pub mod calibrate_lines;
pub mod cameras;
pub mod config;
pub mod costmap;
pub mod detect;
pub mod field;
pub mod fit_dewarp;
pub mod import_ini;
pub mod landmarks;
pub mod localise;
pub mod recording;
pub mod render;
pub mod rerun_live;
pub mod serve;
pub mod soak;
pub mod watch;

/// The async runtime for the subcommands that talk to a server.
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start the async runtime")
}

/// The config at `path`, or the shipped default.
pub fn load_config(path: Option<&std::path::Path>) -> Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    })
}

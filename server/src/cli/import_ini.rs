//! `omicam import-ini`: the 2020 `omicam.ini` as a config of ours, on standard output.

use std::path::Path;

use std::path::PathBuf;

use anyhow::{Context, Result};

/// The flags of `omicam import-ini`.
#[derive(clap::Args)]
pub struct Args {
    /// The INI file.
    pub ini: PathBuf,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        run(&self.ini)
    }
}

/// Converts `ini` and prints the config TOML.
pub fn run(ini: &Path) -> Result<()> {
    let text = std::fs::read_to_string(ini).with_context(|| format!("cannot read {}", ini.display()))?;
    let cfg = omicam::ini::import_ini(&text).with_context(|| ini.display().to_string())?;
    let problems = cfg.validate();
    if !problems.is_empty() {
        let list: Vec<String> = problems.iter().map(|p| format!("{}: {}", p.field, p.reason)).collect();
        anyhow::bail!("{}: imported values are invalid: {}", ini.display(), list.join("; "));
    }
    print!("# Imported from {} by omicam import-ini.\n{}", ini.display(), cfg.to_toml());
    Ok(())
}

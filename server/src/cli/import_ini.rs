//! `omicam import-ini`: the 2020 `omicam.ini` as a config of ours, on standard output.

use std::path::Path;

use anyhow::{Context, Result};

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

//! Handing recordings to Rerun's own tools. The Rerun viewer and CLI read our MCAP files
//! themselves: pictures as `EncodedImage`, every protobuf topic decoded by its embedded schema.
//! So without the `rerun` feature an `.rrd` is made by Rerun's converter (`rerun mcap convert`),
//! and the SDK, which more than doubles the build, stays out of the robot's binary.

use std::path::{Path, PathBuf};
use std::process::Command;

/// How to get the `rerun` command when it is missing.
pub const INSTALL_HINT: &str =
    "install it with `pip install rerun-sdk==0.36.*` (or `cargo install rerun-cli --locked`)";

/// The `rerun` command: `$OMICAM_RERUN` if set, else the first `rerun` on the PATH.
pub fn find_rerun() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("OMICAM_RERUN").map(PathBuf::from) {
        return p.is_file().then_some(p);
    }
    let paths = std::env::var_os("PATH")?;
    std::env::split_paths(&paths).map(|d| d.join("rerun")).find(|p| p.is_file())
}

/// Converts a recording to an `.rrd` with Rerun's converter and has Rerun verify the result;
/// returns what the converter said. Never overwrites an existing file.
pub fn export_rrd(mcap: &Path, rrd: &Path) -> Result<String, String> {
    let rerun = find_rerun().ok_or_else(|| format!("no `rerun` command on the PATH: {INSTALL_HINT}"))?;
    if rrd.exists() {
        return Err(format!("{} exists: choose a new file name", rrd.display()));
    }
    let run = |args: &[&std::ffi::OsStr]| -> Result<String, String> {
        let out =
            Command::new(&rerun).args(args).output().map_err(|e| format!("cannot run {}: {e}", rerun.display()))?;
        let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
        if out.status.success() { Ok(text) } else { Err(format!("{} failed: {}", rerun.display(), text.trim())) }
    };
    let said = run(&["mcap".as_ref(), "convert".as_ref(), mcap.as_os_str(), "-o".as_ref(), rrd.as_os_str()])?;
    if let Some(Err(e)) = verify_rrd(rrd) {
        let _ = std::fs::remove_file(rrd);
        return Err(format!("Rerun could not verify the file it wrote: {e}"));
    }
    Ok(said)
}

/// Has Rerun check an `.rrd` (`rerun rrd verify`); `None` when the `rerun` command is missing.
pub fn verify_rrd(rrd: &Path) -> Option<Result<(), String>> {
    let rerun = find_rerun()?;
    Some(match Command::new(&rerun).args(["rrd".as_ref(), "verify".as_ref(), rrd.as_os_str()]).output() {
        Ok(out) if out.status.success() => Ok(()),
        Ok(out) => Err(format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
            .trim()
            .to_string()),
        Err(e) => Err(format!("cannot run {}: {e}", rerun.display())),
    })
}

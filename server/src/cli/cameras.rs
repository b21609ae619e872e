//! `omicam cameras`: the machine's V4L2 devices with their formats, sizes, rates and controls.

use anyhow::Result;
use omicam::source::v4l2::{CameraListing, list_cameras};

/// The flags of `omicam cameras`.
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        run(self.json)
    }
}

/// Lists `/dev/video*`; an empty list (not an error) on a machine with none.
pub fn run(json: bool) -> Result<()> {
    let cameras = list_cameras(std::path::Path::new("/dev"));
    if json {
        println!("{}", serde_json::to_string_pretty(&cameras)?);
        return Ok(());
    }
    if cameras.is_empty() {
        println!("no V4L2 devices (/dev/video*) on this machine");
        return Ok(());
    }
    for cam in &cameras {
        print!("{}", describe(cam));
    }
    Ok(())
}

/// One device as text: who it is, then its formats and controls.
fn describe(cam: &CameraListing) -> String {
    let mut out = String::new();
    let Some(id) = &cam.identity else {
        out.push_str(&format!("{}: {}\n", cam.path, cam.error.as_deref().unwrap_or("unreadable")));
        return out;
    };
    if !id.capture {
        out.push_str(&format!("{}: `{}` ({}), not a capture node\n", cam.path, id.card, id.driver));
        return out;
    }
    out.push_str(&format!("{}: `{}` ({}, {}); --source v4l2:{}\n", cam.path, id.card, id.driver, id.bus, cam.path));
    for f in &cam.formats {
        out.push_str(&format!("  {} ({})\n", f.fourcc, f.description));
        for s in &f.sizes {
            let rates: Vec<String> = s.fps.iter().map(|r| format!("{r:.0}")).collect();
            out.push_str(&format!("    {}x{} at {} fps\n", s.width, s.height, rates.join(", ")));
        }
    }
    if !cam.controls.is_empty() {
        out.push_str("  controls ([camera] controls = { KEY = VALUE }):\n");
    }
    for c in &cam.controls {
        let value = c.value.map_or("?".to_string(), |v| v.to_string());
        let menu: Vec<String> = c.menu.iter().map(|(v, n)| format!("{v} {n}")).collect();
        let menu = if menu.is_empty() { String::new() } else { format!(" [{}]", menu.join(", ")) };
        let inactive = if c.inactive { " (inactive)" } else { "" };
        out.push_str(&format!(
            "    {:<32} {} {}..{} step {} default {} now {value}{menu}{inactive}\n",
            c.key, c.kind, c.min, c.max, c.step, c.default
        ));
    }
    out
}

//! `omicam recording info` and `omicam replay`: what a recording holds, and re-running it.

use std::io::Write;
use std::path::Path;

use std::path::PathBuf;

use anyhow::{Context, Result};
use omicam::config::Config;
use omicam::record::{Recording, rerun};

/// The flags of `omicam replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The recording (.mcap).
    pub input: PathBuf,
    /// A config to re-run with instead of the recorded ones.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the re-run as a new recording (same pictures, new results).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON: frames, fps, frames_differing, differing_by_class,
    /// pose_difference_cm {median, max}.
    #[arg(long)]
    pub json: bool,
}

impl ReplayArgs {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        replay(&self.input, self.config.as_deref(), self.out.as_deref(), self.json)
    }
}

/// Subcommands of `omicam recording`.
#[derive(Debug, clap::Subcommand)]
pub enum RecordingCommand {
    /// Duration, frames, topics with message counts and sizes, events, config changes, and
    /// whether the file was closed properly (its summary intact).
    Info {
        /// The recording (.mcap).
        file: std::path::PathBuf,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Converts a recording to a Rerun `.rrd` with Rerun's own converter (`rerun mcap convert`,
    /// which must be on the PATH or in $OMICAM_RERUN), then has Rerun verify it.
    ExportRrd {
        /// The recording (.mcap).
        input: std::path::PathBuf,
        /// The Rerun file to write (.rrd); never overwritten.
        output: std::path::PathBuf,
        #[command(flatten)]
        range: Range,
        /// With the `rerun` feature the export draws the field, robot, masks and boxes with
        /// Rerun's SDK; this converts with Rerun's own MCAP converter instead (what a build
        /// without the feature always does).
        #[arg(long)]
        converter: bool,
    },
    /// Writes a part of a recording as a recording of its own (its pictures, inputs, events and
    /// the config in force at its start), to keep or share the moment that matters.
    Cut {
        /// The recording (.mcap).
        input: std::path::PathBuf,
        /// The new recording (.mcap); never overwritten.
        output: std::path::PathBuf,
        #[command(flatten)]
        range: Range,
    },
}

impl RecordingCommand {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        match self {
            Self::Info { file, json } => info(&file, json),
            Self::ExportRrd { input, output, range, converter } => export_rrd(&input, &output, &range, converter),
            Self::Cut { input, output, range } => cut(&input, &output, &range),
        }
    }
}

/// A part of a recording, by game clock from its first frame.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Range {
    /// Start: `mm:ss.s` or seconds from the recording's first frame, or `#N` for frame N.
    #[arg(long)]
    pub from: Option<String>,
    /// End (included), in the same forms.
    #[arg(long)]
    pub to: Option<String>,
}

impl Range {
    /// Whether a part was asked for.
    fn is_some(&self) -> bool {
        self.from.is_some() || self.to.is_some()
    }

    /// The first and last frame numbers of the range in `rec`.
    fn frames(&self, rec: &Recording) -> Result<(u64, u64)> {
        let first = rec.frames.first().context("the recording holds no frames")?;
        let last = rec.frames.last().map_or(first.frame_number, |f| f.frame_number);
        let at = |flag: &str, text: &Option<String>, default: u64| -> Result<u64> {
            let Some(text) = text else { return Ok(default) };
            if let Some(n) = text.strip_prefix('#') {
                return n.parse().with_context(|| format!("--{flag} `{text}`: expected a frame number after #"));
            }
            let secs = omicam::record::parse_clock(text)
                .with_context(|| format!("--{flag} `{text}`: expected mm:ss.s, seconds, or #FRAME"))?;
            let t = first.capture_us.saturating_add((secs * 1e6) as u64);
            let i = rec.position_of_time(t).min(rec.frames.len() - 1);
            Ok(rec.frames[i].frame_number)
        };
        Ok((at("from", &self.from, first.frame_number)?, at("to", &self.to, last)?))
    }
}

/// Writes a Rerun file of a recording, or of a part of it.
pub fn export_rrd(input: &Path, output: &Path, range: &Range, converter: bool) -> Result<()> {
    let rec = Recording::open(input)?;
    if range.is_some() {
        let (from, to) = range.frames(&rec)?;
        omicam::record::with_part(&rec, from, to, |part| export(part, output, converter).map_err(|e| format!("{e:#}")))
            .map_err(anyhow::Error::msg)?;
        println!("frames {from} to {to}:");
    } else {
        export(&rec, output, converter)?;
    }
    let bytes = std::fs::metadata(output).map(|m| m.len()).unwrap_or(0);
    println!("wrote {} ({:.1} MB), verified by Rerun", output.display(), bytes as f64 / 1e6);
    Ok(())
}

/// One export: drawn by the SDK (the `rerun` feature, unless `converter`), else converted by
/// Rerun's own converter; either way then verified by Rerun when its command is there.
fn export(rec: &Recording, output: &Path, converter: bool) -> Result<()> {
    #[cfg(feature = "rerun")]
    if !converter {
        let frames = omicam::record::export_drawn(rec, output, |_, _| {}).map_err(anyhow::Error::msg)?;
        eprintln!("drew {frames} frames with Rerun's SDK");
        return match omicam::record::verify_rrd(output) {
            Some(Err(e)) => Err(anyhow::Error::msg(e)),
            _ => Ok(()),
        };
    }
    let _ = converter;
    omicam::record::export_rrd(rec.path(), output).map_err(anyhow::Error::msg)?;
    Ok(())
}

/// Writes a part of a recording as its own recording.
pub fn cut(input: &Path, output: &Path, range: &Range) -> Result<()> {
    let rec = Recording::open(input)?;
    let (from, to) = range.frames(&rec)?;
    let s = omicam::record::cut(&rec, from, to, output)?;
    println!(
        "wrote {}: frames {from} to {to}, {} frames ({} with pictures), {} configs, {} events, {:.1} MB",
        output.display(),
        s.frames,
        s.images,
        s.configs,
        s.events,
        s.bytes as f64 / 1e6
    );
    Ok(())
}

/// Prints what a recording holds.
pub fn info(file: &Path, json: bool) -> Result<()> {
    let started = std::time::Instant::now();
    let rec = Recording::open(file)?;
    let open_ms = started.elapsed().as_secs_f64() * 1e3;
    let images = rec.frames.iter().filter(|f| f.image.is_some()).count();
    let compact = rec.frames.iter().filter(|f| f.compact).count();
    let (first, last) = (rec.frames.first().map(|f| f.frame_number), rec.frames.last().map(|f| f.frame_number));
    if json {
        let topics: serde_json::Map<String, serde_json::Value> = rec
            .topics
            .iter()
            .map(|(t, s)| (t.clone(), serde_json::json!({ "messages": s.messages, "bytes": s.bytes })))
            .collect();
        let v = serde_json::json!({
            "file": file.display().to_string(),
            "file_bytes": rec.file_bytes,
            "duration_s": rec.duration_us() as f64 / 1e6,
            "frames": rec.frames.len(),
            "frames_with_images": images,
            "frames_from_track_only": compact,
            "first_frame": first,
            "last_frame": last,
            "topics": topics,
            "events": rec.events.iter().map(|e| serde_json::json!({
                "kind": e.kind, "frame": e.frame_number, "time_us": e.time_us, "message": e.message,
            })).collect::<Vec<_>>(),
            "config_changes": rec.configs.iter().map(|c| serde_json::json!({
                "generation": c.generation, "effective_frame": c.effective_frame,
            })).collect::<Vec<_>>(),
            "summary_intact": rec.summary_intact,
            "tail_cut": rec.tail.as_ref().map(|t| serde_json::json!({ "bytes_dropped": t.bytes_dropped, "reason": t.reason })),
            "open_ms": open_ms,
            "per_45_min": per_45_min(&rec),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("{}: {} bytes", file.display(), rec.file_bytes);
    println!(
        "  {:.1} s, {} frames ({} to {}), {} with pictures",
        rec.duration_us() as f64 / 1e6,
        rec.frames.len(),
        first.unwrap_or(0),
        last.unwrap_or(0),
        images
    );
    if compact > 0 {
        println!("  {compact} frames from /omicam/track alone (figures rounded to its steps, no localiser evidence)");
    }
    if rec.summary_intact {
        println!("  closed properly (summary intact); indexed in {open_ms:.0} ms");
    } else if let Some(t) = &rec.tail {
        println!(
            "  NOT closed properly: {}; {} bytes after the last complete chunk dropped",
            t.reason, t.bytes_dropped
        );
    }
    let p = per_45_min(&rec);
    println!(
        "  45 minutes like this: {:.1} MB at the recorded rate, {:.1} MB at 60 fps ({:.0} bytes a frame, plus {:.0} kB once)",
        p["bytes_at_recorded_rate"].as_f64().unwrap_or(0.0) / 1e6,
        p["bytes_at_60_fps"].as_f64().unwrap_or(0.0) / 1e6,
        p["bytes_per_frame"].as_f64().unwrap_or(0.0),
        p["fixed_bytes"].as_f64().unwrap_or(0.0) / 1e3
    );
    if p["picture_bytes_mean"].as_u64().unwrap_or(0) > 0 {
        println!(
            "  pictures: {:.0} kB each as sent, {:.1} MB per 45 minutes at the recorded picture rate",
            p["picture_bytes_mean"].as_f64().unwrap_or(0.0) / 1e3,
            p["picture_bytes_per_45_min"].as_f64().unwrap_or(0.0) / 1e6
        );
    }
    println!("  topics:");
    for (t, s) in &rec.topics {
        println!("    {t:<16} {:>8} messages {:>12} bytes", s.messages, s.bytes);
    }
    println!("  config changes: {}", rec.configs.len().saturating_sub(1));
    for c in &rec.configs {
        println!("    generation {} from frame {}", c.generation, c.effective_frame);
    }
    println!("  events: {}", rec.events.len());
    for e in &rec.events {
        println!("    frame {:>7} {:<18} {}", e.frame_number, e.kind, e.message);
    }
    Ok(())
}

/// Re-runs a recording and prints how it compares.
pub fn replay(input: &Path, config: Option<&Path>, out: Option<&Path>, json: bool) -> Result<()> {
    let rec = Recording::open(input)?;
    if let Some(t) = &rec.tail {
        eprintln!("{}: {} ({} bytes dropped); re-running what is there", input.display(), t.reason, t.bytes_dropped);
    }
    let config = config.map(Config::load).transpose()?;
    let mut last_shown = std::time::Instant::now();
    let show = !json && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let cmp = rerun(&rec, config, out, |done, total| {
        if show && (last_shown.elapsed().as_millis() > 100 || done == total) {
            last_shown = std::time::Instant::now();
            let width = 40;
            let filled = (done * width).checked_div(total).unwrap_or(width) as usize;
            eprint!("\r[{}{}] {done}/{total}", "#".repeat(filled), " ".repeat(width as usize - filled));
            let _ = std::io::stderr().flush();
        }
    })
    .with_context(|| format!("cannot re-run {}", input.display()))?;
    if show {
        eprintln!();
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&cmp)?);
        return Ok(());
    }
    println!("{} frames re-run at {:.0} fps", cmp.frames, cmp.fps);
    println!("{} frames differ from the recording", cmp.frames_differing);
    for (class, n) in &cmp.differing_by_class {
        println!("  {class}: {n} frames' detections differ");
    }
    println!(
        "  pose: {} frames differ; moved median {:.2} cm, max {:.2} cm",
        cmp.pose_differing, cmp.pose_difference_cm.median, cmp.pose_difference_cm.max
    );
    if cmp.skipped_without_image > 0 {
        println!("  {} recorded frames had no picture and were not re-run", cmp.skipped_without_image);
    }
    if let Some(o) = &cmp.out {
        println!("wrote {}", o.display());
    }
    Ok(())
}

/// The file's size extrapolated to a 45-minute game: at its own frame rate, and at 60 fps with
/// the same bytes per frame. What every file carries once (the header, a schema per topic with
/// the protocol's descriptors, the summary) is measured by writing an empty recording and not
/// multiplied: in a short test recording it is most of the file.
fn per_45_min(rec: &Recording) -> serde_json::Value {
    // The recorder compresses harder without pictures (`Effort`); so must the empty one.
    let effort = if rec.frames.iter().any(|f| f.image.is_some()) {
        omicam::record::Effort::Fast
    } else {
        omicam::record::Effort::Small
    };
    let fixed = empty_recording_bytes(effort).min(rec.file_bytes);
    let secs = rec.duration_us() as f64 / 1e6;
    let frames = rec.frames.len().max(1) as f64;
    let per_frame = (rec.file_bytes - fixed) as f64 / frames;
    let rate = if secs > 0.0 { (rec.file_bytes - fixed) as f64 / secs * 2700.0 + fixed as f64 } else { 0.0 };
    // Pictures as the camera sent them: JPEG does not compress, but a looping file source's
    // repeated pictures do, which would make the file-based figure too low for a real camera.
    let pictures = rec.topics.get(omicam::record::topic::IMAGE).map_or(0, |t| t.bytes);
    let picture_count = rec.topics.get(omicam::record::topic::IMAGE).map_or(0, |t| t.messages);
    serde_json::json!({
        "picture_bytes_mean": pictures.checked_div(picture_count).unwrap_or(0),
        "picture_bytes_per_45_min": if secs > 0.0 { pictures as f64 / secs * 2700.0 } else { 0.0 },
        "bytes_at_recorded_rate": rate,
        "bytes_at_60_fps": per_frame * 60.0 * 2700.0 + fixed as f64,
        "bytes_per_frame": per_frame,
        "fixed_bytes": fixed,
    })
}

/// The size of a recording with nothing in it.
fn empty_recording_bytes(effort: omicam::record::Effort) -> u64 {
    let path = std::env::temp_dir().join(format!("omicam-empty-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let bytes = omicam::record::McapSink::create_with(&path, effort).and_then(|s| s.finish()).unwrap_or(0);
    let _ = std::fs::remove_file(&path);
    bytes
}

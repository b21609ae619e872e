//! `omicam bench` (the vision timed per stage on a source's frames) and `omicam bench-localise`
//! (the localiser tracked over a rendered scene, scored against its ground truth).

use std::path::PathBuf;

use anyhow::Result;
use omicam::core::Pipeline;
use omicam::source::{self, SourceSpec};

/// The flags of `omicam bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Frames to time: `image:PATH`, `dir:PATH`, `mjpeg:PATH` or `synthetic`.
    #[arg(long)]
    pub source: String,
    /// Config file (TOML); defaults to the built-in one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Timed runs after 20 warm-up runs.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Threads the vision is split over (bands of rows, then classes), 1 to 16; the results
    /// are the same as on one.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// The whole frame, from the camera's JPEG bytes to the published message: decode, the
    /// vision, localisation and obstacles, and the message; JSON `fps`, `total_ms_median`,
    /// `total_ms_p95`, `stages_ms_median`, `stream_encode_ms_median`, `threads`.
    #[arg(long)]
    pub end_to_end: bool,
    /// With `--end-to-end`: decode each JPEG whole, as before the decode of the crop alone,
    /// to compare the two in one run.
    #[arg(long)]
    pub whole_decode: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        if self.end_to_end {
            end_to_end(&self.source, self.config.as_deref(), self.frames, self.threads, self.whole_decode, self.json)
        } else {
            vision(&self.source, self.config.as_deref(), self.frames, self.threads, self.json)
        }
    }
}

/// The flags of `omicam bench-exposure`.
#[derive(clap::Args)]
pub struct ExposureArgs {
    /// Built-in scene or scene TOML.
    #[arg(long, default_value = "lights")]
    pub scene: String,
    /// Frames (default: the whole scene).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl ExposureArgs {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        exposure(&self.scene, self.frames, self.json)
    }
}

/// The flags of `omicam bench-localise`.
#[derive(clap::Args)]
pub struct LocaliseArgs {
    /// Built-in scene or scene TOML.
    #[arg(long)]
    pub scene: String,
    /// Frames to render and localise (default: the whole scene).
    #[arg(long)]
    pub frames: Option<u64>,
    /// `all`, `lm` (fixes as is), `lm-kalman`, `lm-average`, `nelder-mead` (the 2020 method, flaws kept) or `nelder-mead-fixed`;
    /// with `--estimate-offset-cm`: `all`, `lm` (coarse to fine, then more starts when few points fit), `lm-wide` (coarse to fine only), `lm-single` (one fine solve, the earlier localiser), `nelder-mead` or `nelder-mead-fixed`.
    #[arg(long, default_value = "all")]
    pub method: String,
    /// Instead of tracking, solve every frame once from its true pose plus a seeded offset
    /// of up to this many cm (the same offsets for every method): the basin of convergence.
    #[arg(long)]
    pub estimate_offset_cm: Option<f64>,
    /// With `--estimate-offset-cm`: offset the heading by up to this many degrees and solve
    /// it (default 0: every method is given the IMU's heading).
    #[arg(long, default_value_t = 0.0)]
    pub heading_offset_deg: f64,
    /// Seed of the offsets.
    #[arg(long, default_value_t = 20)]
    pub seed: u64,
    /// Instead of the scene's frames, one frame rendered at every pose of a grid this many cm
    /// apart over the whole field, localised with no estimate (`search`) and from an estimate
    /// 20 cm off (`estimate-20cm`), and by the 2020 method both ways (`nelder-mead`,
    /// `nelder-mead-20cm`): `poses`, `share_within_cm`, `histogram_10cm`, `median_cm`,
    /// `max_cm`, `search_ms_median`, `search_ms_max` per method.
    #[arg(long, conflicts_with_all = ["estimate_offset_cm", "frames"])]
    pub grid: Option<f64>,
    /// With `--grid`: headings per grid position, evenly spaced from 0.
    #[arg(long, default_value_t = 8, requires = "grid")]
    pub headings: u32,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl LocaliseArgs {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        if let Some(step) = self.grid {
            return survey(&self.scene, step, self.headings, &self.method, self.json);
        }
        match self.estimate_offset_cm {
            Some(d) => {
                let offsets =
                    omicam::world::Offsets { max_cm: d, max_heading_deg: self.heading_offset_deg, seed: self.seed };
                basin(&self.scene, self.frames, &self.method, &offsets, self.json)
            }
            None => localise(&self.scene, self.frames, &self.method, self.json),
        }
    }
}

/// The methods `--method` names from `all`: `all`, or one by its name; an unknown name is
/// refused with the names there are.
fn pick<M: Copy>(all: Vec<(&'static str, M)>, method: &str, mode: &str) -> Result<Vec<(&'static str, M)>> {
    if method == "all" {
        return Ok(all);
    }
    match all.iter().find(|(n, _)| *n == method) {
        Some(m) => Ok(vec![*m]),
        None => {
            let names: Vec<&str> = all.iter().map(|(n, _)| *n).collect();
            anyhow::bail!("--method {method}: {mode}, expected all, {}", names.join(", "))
        }
    }
}

/// Each method's report under its name.
fn by_method<R: serde::Serialize>(reports: Vec<(&str, R)>) -> Result<serde_json::Map<String, serde_json::Value>> {
    reports.into_iter().map(|(name, r)| Ok((name.to_string(), serde_json::to_value(r)?))).collect()
}

/// `v` on one line for `--json`, indented otherwise.
fn print_json(v: &serde_json::Value, json: bool) -> Result<()> {
    if json {
        println!("{v}");
    } else {
        println!("{}", serde_json::to_string_pretty(v)?);
    }
    Ok(())
}

/// `omicam bench-localise --grid`: the localiser at every pose of a grid over the field.
fn survey(scene: &str, step_cm: f64, headings: u32, method: &str, json: bool) -> Result<()> {
    use omicam::world::SurveyMethod;
    if !(step_cm.is_finite() && (5.0..=200.0).contains(&step_cm)) {
        anyhow::bail!("--grid {step_cm}: expected a step of 5 to 200 cm");
    }
    if !(1..=72).contains(&headings) {
        anyhow::bail!("--headings {headings}: expected 1 to 72");
    }
    let methods = pick(SurveyMethod::all(), method, "with --grid")?;
    let scene = omicam::world::Scene::load(scene)?;
    let reports = omicam::world::survey_scene(&scene, step_cm, headings, &methods)?;
    let v = serde_json::json!({
        "scene": scene.spec.name, "grid_cm": step_cm, "headings": headings, "methods": by_method(reports)?,
    });
    print_json(&v, json)
}

/// `omicam bench`: the vision pipeline stepped over eight frames of `source`, per stage.
pub fn vision(source: &str, config: Option<&std::path::Path>, frames: usize, threads: usize, json: bool) -> Result<()> {
    let parallel = omicam::workers::lend(threads).map_err(anyhow::Error::msg)?;
    let cfg = super::load_config(config)?;
    let spec: SourceSpec = source.parse()?;
    let mut src = source::open(&spec, None)?;
    let inputs: Vec<_> = (1..=8).map(|n| src.next_input(n)).collect::<Result<_, _>>()?;
    let mut pipeline = Pipeline::vision_only(&cfg)?;
    pipeline.set_parallel(parallel);
    let report = omicam::bench::bench_vision(&mut pipeline, &inputs, frames.max(1));
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{} frames from {}, {} thread(s)", report.frames, src.describe(), report.threads);
        for (stage, ms) in &report.stages_ms_median {
            println!("  {stage:<10} {ms:>8.3} ms median");
        }
        println!("  total      {:>8.3} ms median, {:.3} ms min", report.total_ms_median, report.total_ms_min);
    }
    Ok(())
}

/// `omicam bench --end-to-end`: the whole frame from the camera's JPEG bytes (a file source's
/// own, up to 64 frames; a synthetic scene's frames encoded once at quality 90, as a camera
/// would) to the published message.
pub fn end_to_end(
    source: &str,
    config: Option<&std::path::Path>,
    frames: usize,
    threads: usize,
    whole_decode: bool,
    json: bool,
) -> Result<()> {
    let parallel = omicam::workers::lend(threads).map_err(anyhow::Error::msg)?;
    let cfg = std::sync::Arc::new(super::load_config(config)?);
    let spec: SourceSpec = source.parse()?;
    let mut src = source::open(&spec, None)?;
    let mut pictures = Vec::new();
    for n in 1..=64 {
        let input = match src.next_input(n) {
            Ok(i) => i,
            Err(_) if !pictures.is_empty() => break,
            Err(e) => return Err(e.into()),
        };
        let picture = match input.encoded {
            Some(e) => e,
            None => {
                let jpeg = omicam::jpeg::default_codec().encode(&input.image, 90)?;
                omicam::frame::EncodedImage { format: omicam::frame::ImageFormat::Jpeg, bytes: jpeg.into() }
            }
        };
        // A file source loops: stop at the first picture seen again.
        if pictures.iter().any(|p: &omicam::frame::EncodedImage| p.bytes == picture.bytes) {
            break;
        }
        pictures.push(picture);
        if matches!(spec, SourceSpec::Synthetic(_)) && pictures.len() >= 8 {
            break;
        }
    }
    let report = omicam::bench::bench_end_to_end(&cfg, &pictures, frames.max(1), parallel, !whole_decode)
        .map_err(anyhow::Error::msg)?;
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{} frames of {} pictures from {}, end to end, {} thread(s)",
            report.frames,
            pictures.len(),
            src.describe(),
            report.threads
        );
        for (stage, ms) in &report.stages_ms_median {
            println!("  {stage:<10} {ms:>8.3} ms median");
        }
        println!(
            "  total      {:>8.3} ms median, {:.3} ms p95: {:.0} fps",
            report.total_ms_median, report.total_ms_p95, report.fps
        );
        println!(
            "  and per client, off the frame's path: the stream's JPEG {:.3} ms median",
            report.stream_encode_ms_median
        );
    }
    Ok(())
}

/// `omicam bench-localise`: each method tracked over `scene`, as JSON.
pub fn localise(scene: &str, frames: Option<u64>, method: &str, json: bool) -> Result<()> {
    use omicam::localise::FilterKind;
    use omicam::world::Method;
    let all = [
        ("lm", Method::Lm { filter: FilterKind::None }),
        ("lm-kalman", Method::Lm { filter: FilterKind::Kalman }),
        ("lm-average", Method::Lm { filter: FilterKind::Average }),
        ("nelder-mead", Method::NelderMead { fix_zero_cells: false }),
        ("nelder-mead-fixed", Method::NelderMead { fix_zero_cells: true }),
    ];
    let methods = pick(all.to_vec(), method, "when tracking")?;
    let scene = omicam::world::Scene::load(scene)?;
    let frames = frames.unwrap_or(scene.len()).min(scene.len());
    let reports = methods
        .into_iter()
        .map(|(name, m)| Ok((name, omicam::world::track_scene(&scene, frames, m)?)))
        .collect::<Result<Vec<_>>>()?;
    let v = serde_json::json!({ "scene": scene.spec.name, "frames": frames, "methods": by_method(reports)? });
    print_json(&v, json)
}

/// `omicam bench-localise --estimate-offset-cm`: each method's basin of convergence on `scene`.
pub fn basin(
    scene: &str,
    frames: Option<u64>,
    method: &str,
    offsets: &omicam::world::Offsets,
    json: bool,
) -> Result<()> {
    use omicam::world::BasinMethod;
    if !(offsets.max_cm.is_finite() && (0.0..=200.0).contains(&offsets.max_cm)) {
        anyhow::bail!("--estimate-offset-cm {}: expected 0 to 200 cm", offsets.max_cm);
    }
    if !(offsets.max_heading_deg.is_finite() && (0.0..=180.0).contains(&offsets.max_heading_deg)) {
        anyhow::bail!("--heading-offset-deg {}: expected 0 to 180 degrees", offsets.max_heading_deg);
    }
    let methods = pick(BasinMethod::all(), method, "with --estimate-offset-cm")?;
    let scene = omicam::world::Scene::load(scene)?;
    let frames = frames.unwrap_or(scene.len()).min(scene.len());
    let reports = omicam::world::basin_scene(&scene, frames, offsets, &methods)?;
    let v = serde_json::json!({
        "scene": scene.spec.name, "frames": frames, "estimate_offset_cm": offsets.max_cm,
        "heading_offset_deg": offsets.max_heading_deg, "seed": offsets.seed, "methods": by_method(reports)?,
    });
    print_json(&v, json)
}

/// `omicam bench-exposure`: the automatic exposure on `scene`, off and on.
pub fn exposure(scene: &str, frames: Option<u64>, json: bool) -> Result<()> {
    let scene = omicam::world::Scene::load(scene)?;
    let frames = frames.unwrap_or(scene.len()).min(scene.len());
    let b = omicam::world::bench_exposure(&scene, frames, omicam::exposure::ExposureConfig::default())?;
    if json {
        println!("{}", serde_json::to_string(&b)?);
        return Ok(());
    }
    println!("{} ({} frames), floor luma target {:.1}", b.scene, b.frames, b.target_y);
    for (on, off) in b.changes.iter().zip(&b.off.changes) {
        let f = |c: Option<u64>| c.map_or("never".to_string(), |c| format!("{c} frames"));
        println!(
            "  light settles at {:.2} on frame {}: back on target after {} (controller off: {})",
            on.level,
            on.frame,
            f(on.frames_to_converge),
            f(off.frames_to_converge)
        );
    }
    println!(
        "  median |luma - target| {:.1} (off {:.1}); ball and goals in view detected in {:.1} % of frames (off {:.1} %)",
        b.mean_y_error,
        b.off.mean_y_error,
        100.0 * b.detected_share_on,
        100.0 * b.detected_share_off
    );
    Ok(())
}

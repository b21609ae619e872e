//! `omicam calibrate-lines`: fit the mirror model and centre from the field lines seen at a
//! known pose, on a rendered scene or a real image.

use std::path::Path;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use omicam::calibrate::auto::{self, AutoConfig};
use omicam::calibrate::snippet;
use omicam::coords::Pose;
use omicam::core::{FrameInput, Pipeline};
use omicam::world::{Renderer, Scene, Scratch};

/// The flags of `omicam calibrate-lines`.
#[derive(clap::Args)]
pub struct Args {
    /// Config to start from (mirror centre, model, line class); default: the built-in one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// `synthetic:SCENE` (rendered at --pose) or `image:PATH` (field from localisation.field).
    #[arg(long)]
    pub source: String,
    /// The robot's pose X,Y,HEADING (cm, cm, degrees).
    #[arg(long, allow_hyphen_values = true)]
    pub pose: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let pose = super::render::parse_pose(&self.pose)?;
        run(self.config.as_deref(), &self.source, pose, self.json)
    }
}

/// Runs the calibration and prints the result.
pub fn run(config: Option<&Path>, source: &str, pose: Pose, json: bool) -> Result<()> {
    let cfg = match config {
        Some(p) => omicam::config::Config::load(p)?,
        None => omicam::config::Config::default(),
    };
    let (img, field, truth) = if let Some(name) = source.strip_prefix("synthetic:") {
        let scene = Scene::load(name)?;
        let (img, truth) = Renderer::new(&scene, omicam::world::default_render_threads())
            .render(&scene.state_at_pose(pose), &mut Scratch::default());
        (img, scene.field.clone(), Some(truth))
    } else if let Some(path) = source.strip_prefix("image:") {
        let img = omicam::source::decode_image_file(Path::new(path))?;
        let field = cfg.load_field().with_context(|| format!("localisation.field `{}`", cfg.localisation.field))?;
        (img, field, None)
    } else {
        bail!("--source {source}: expected synthetic:SCENE or image:PATH");
    };
    let out = Pipeline::vision_only(&cfg)?.step(&FrameInput::new(img, 1, 0)).vision;
    let started = std::time::Instant::now();
    let r = auto::calibrate_frame(&(&cfg.vision).into(), &out, &field, pose)?;
    let secs = started.elapsed().as_secs_f64();
    // On a rendered scene the true mirror is known: say how far off the result is.
    let truth_err = truth.map(|t| {
        let [lo, hi] = r.radius_range_px;
        let err = (0..=200)
            .map(|i| lo + (hi - lo) * f64::from(i) / 200.0)
            .map(|px| (r.model.distance_cm(px) - t.camera.profile.distance_cm(px)).abs())
            .fold(0.0, f64::max);
        let c = [t.camera.centre_px[0] - f64::from(out.crop.x), t.camera.centre_px[1] - f64::from(out.crop.y)];
        (err, (r.centre_px[0] - c[0]).hypot(r.centre_px[1] - c[1]))
    });
    if json {
        let mut v = serde_json::to_value(&r)?;
        v["seconds"] = secs.into();
        v["config"] = snippet::config_line(&r.model).into();
        if let Some((e, c)) = truth_err {
            v["true_model_max_error_cm"] = e.into();
            v["true_centre_error_px"] = c.into();
        }
        println!("{v}");
        return Ok(());
    }
    println!(
        "{} line crossings, {} within {} cm of a line after the fit; RMS {:.3} cm, median {:.3} cm ({:.2} s)",
        r.points,
        r.inliers,
        AutoConfig::default().huber_cm,
        r.rms_cm,
        r.median_cm,
        secs
    );
    println!(
        "mirror centre ({:.2}, {:.2}) px, {:+.2}, {:+.2} px from the config's",
        r.centre_px[0], r.centre_px[1], r.centre_offset_px[0], r.centre_offset_px[1]
    );
    println!(
        "lines seen from {:.0} to {:.0} px: the model holds there only; beyond it extrapolates",
        r.radius_range_px[0], r.radius_range_px[1]
    );
    if let Some((e, c)) = truth_err {
        println!("against the scene's true mirror: {e:.3} cm worst over that range, centre {c:.2} px off");
    }
    println!(
        "\nconfig ([vision] section):\nmirror_centre_px = [{:?}, {:?}]\n{}",
        r.centre_px[0],
        r.centre_px[1],
        snippet::config_line(&r.model)
    );
    Ok(())
}

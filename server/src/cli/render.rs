//! `omicam render`: one synthetic frame and its ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use omicam::coords::Pose;
use omicam::world::{self, Renderer, Scene, Scratch};
use std::path::Path;

/// The flags of `omicam render`.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scene (centre-still, lap, match-like, kidnap, tape) or a scene TOML file.
    #[arg(long)]
    pub scene: String,
    /// Frame of the scene's trajectory (default 0).
    #[arg(long, conflicts_with = "pose")]
    pub frame: Option<u64>,
    /// Place the robot at X,Y,HEADING (cm, cm, degrees) on the scene's field instead.
    #[arg(long, allow_hyphen_values = true)]
    pub pose: Option<String>,
    /// Output image (.png or .jpg).
    #[arg(long)]
    pub out: PathBuf,
    /// Write the ground truth as JSON here.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Rays for the true line points in the truth file.
    #[arg(long, default_value_t = 64)]
    pub rays: usize,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let placement = match self.pose {
            Some(p) => Placement::Pose(parse_pose(&p)?),
            None => Placement::Frame(self.frame.unwrap_or(0)),
        };
        run(&self.scene, placement, &self.out, self.truth.as_deref(), self.rays)
    }
}

/// Where to place the robot.
pub enum Placement {
    /// A frame of the scene's own trajectory.
    Frame(u64),
    /// The robot at this pose, everything else as at frame 0.
    Pose(Pose),
}

/// Parses `X,Y,HEADING`.
pub fn parse_pose(text: &str) -> Result<Pose> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let nums: Vec<f64> =
        parts.iter().map(|p| p.parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
            anyhow::anyhow!("--pose `{text}`: expected X,Y,HEADING in cm, cm, degrees (e.g. 30,-20,90)")
        })?;
    if nums.len() != 3 || nums.iter().any(|v| !v.is_finite()) {
        bail!("--pose `{text}`: expected three numbers X,Y,HEADING");
    }
    Ok(Pose { x_cm: nums[0], y_cm: nums[1], heading_deg: nums[2] })
}

/// Renders and writes the frame (PNG or JPEG by extension) and optionally the truth JSON.
pub fn run(scene: &str, placement: Placement, out: &Path, truth_out: Option<&Path>, rays: usize) -> Result<()> {
    let scene = Scene::load(scene)?;
    let state = match placement {
        Placement::Frame(n) => {
            if n >= scene.len() {
                bail!("--frame {n}: scene `{}` has frames 0 to {}", scene.spec.name, scene.len() - 1);
            }
            scene.state(n).clone()
        }
        Placement::Pose(p) => {
            let [hx, hy] = scene.field.half_board();
            if p.x_cm.abs() > hx || p.y_cm.abs() > hy {
                bail!("--pose: ({}, {}) is off the {} board (±{hx} x ±{hy} cm)", p.x_cm, p.y_cm, scene.field.name);
            }
            scene.state_at_pose(p)
        }
    };
    let renderer = Renderer::new(&scene, world::default_render_threads());
    let (img, mut truth) = renderer.render(&state, &mut Scratch::default());
    truth.line_points = world::line_points(renderer.field(), renderer.camera(), &truth.pose, rays);
    let buf = image::RgbImage::from_raw(img.width, img.height, img.data).context("frame buffer size")?;
    let tmp = out.with_extension(format!("tmp.{}", out.extension().and_then(|e| e.to_str()).unwrap_or("png")));
    buf.save(&tmp).with_context(|| format!("cannot write {}", out.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("cannot write {}", out.display()))?;
    if let Some(t) = truth_out {
        let json = serde_json::to_string_pretty(&truth)?;
        omicam::atomic_file::write(t, json.as_bytes()).with_context(|| format!("cannot write {}", t.display()))?;
    }
    let p = truth.pose;
    eprintln!(
        "{}: scene `{}` frame {} at ({:.1}, {:.1}) cm heading {:.1}°",
        out.display(),
        scene.spec.name,
        truth.frame,
        p.x_cm,
        p.y_cm,
        p.heading_deg
    );
    for o in &truth.objects {
        match o.centroid_px {
            Some(c) => eprintln!(
                "  {:<12} {:>6.1} cm at {:>7.1}°  centroid ({:.1}, {:.1}) px  {:.0} % visible",
                o.id,
                o.distance_cm,
                o.bearing_deg,
                c[0],
                c[1],
                100.0 * o.visible_fraction
            ),
            None => eprintln!("  {:<12} {:>6.1} cm at {:>7.1}°  not in view", o.id, o.distance_cm, o.bearing_deg),
        }
    }
    Ok(())
}

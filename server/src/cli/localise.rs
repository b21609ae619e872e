//! `omicam localise`: where is the robot in this still?

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use omicam::config::Config;
use omicam::coords::Pose;
use omicam::core::{FrameInput, Pipeline};
use omicam::localise::Localiser;
use omicam::source::decode_image_file;
use omicam::world::Scene;
use std::path::Path;

/// The flags of `omicam localise`.
#[derive(clap::Args)]
pub struct Args {
    /// Image file: a full camera frame or a crop, as `detect` takes.
    pub image: PathBuf,
    /// Config file (TOML); defaults to the built-in one.
    #[arg(long, conflicts_with = "scene")]
    pub config: Option<PathBuf>,
    /// Take the camera, mirror model and field from this scene (for frames it rendered).
    #[arg(long)]
    pub scene: Option<String>,
    /// Heading from the IMU, degrees (fixes the heading).
    #[arg(long, allow_hyphen_values = true)]
    pub heading: Option<f64>,
    /// Start from this position, X,Y in cm; without it the whole field is searched.
    #[arg(long, allow_hyphen_values = true)]
    pub estimate: Option<String>,
    /// Correct the mirror's scale, aspect and centre from the lines when the fix is lost
    /// (as the config's `localisation.mirror_fit = true` does): how far the mirror is off.
    #[arg(long)]
    pub mirror_fit: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let estimate = self.estimate.as_deref().map(parse_xy).transpose()?;
        run(
            &self.image,
            self.config.as_deref(),
            self.scene.as_deref(),
            self.heading,
            estimate,
            self.mirror_fit,
            self.json,
        )
    }
}

/// Parses `X,Y` in cm.
pub fn parse_xy(text: &str) -> Result<[f64; 2]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--estimate `{text}`: expected X,Y in cm (e.g. 30,-20)"))?;
    match v[..] {
        [x, y] if x.is_finite() && y.is_finite() => Ok([x, y]),
        _ => bail!("--estimate `{text}`: expected two numbers X,Y"),
    }
}

/// Localises one image and prints the pose.
pub fn run(
    image: &Path,
    config: Option<&Path>,
    scene: Option<&str>,
    heading: Option<f64>,
    estimate: Option<[f64; 2]>,
    mirror_fit: bool,
    json: bool,
) -> Result<()> {
    let mut cfg = match config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let field = match scene {
        Some(s) => {
            let scene = Scene::load(s)?;
            scene.spec.camera.apply_to(&mut cfg.vision);
            scene.field
        }
        None => cfg.load_field().with_context(|| format!("localisation.field `{}`", cfg.localisation.field))?,
    };
    let frame = decode_image_file(image)?;
    // One fix from the given estimate, not tracking: the pipeline's vision, then the solver.
    let processed = Pipeline::vision_only(&cfg).context("vision config")?.step(&FrameInput::new(frame, 1, 0));
    let out = processed.vision;
    let mut localiser = Localiser::with_config(field, &(&cfg.vision).into(), &(&cfg.localisation).into());
    if mirror_fit {
        localiser.mirror_fit = Some(omicam::localise::CorrectionBounds::default());
    }
    let estimate = estimate.map(|[x, y]| Pose { x_cm: x, y_cm: y, heading_deg: heading.unwrap_or(0.0) });
    let fix = localiser.locate(&out, estimate, heading);
    let s = fix.solution.as_ref();
    let goals = goal_bearings(&out, &cfg.vision, localiser.field(), s.map(|s| s.pose));
    let worst = goals.iter().filter_map(|g| g.error_deg.map(f64::abs)).reduce(f64::max);
    if json {
        let v = serde_json::json!({
            "x_cm": s.map(|s| s.pose.x_cm), "y_cm": s.map(|s| s.pose.y_cm),
            "heading_deg": s.map(|s| s.pose.heading_deg), "status": fix.status, "method": fix.method,
            "sigma": s.map(|s| s.sigma), "iterations": s.map(|s| s.iterations), "cost": s.map(|s| s.cost),
            "inliers": s.map(|s| s.inliers), "points": fix.points.len(), "time_us": fix.time_us,
            "goals": goals, "goal_bearing_error_deg_max": worst, "mirror_correction": fix.mirror_correction,
            "line_points": line_points(&fix, &localiser), "candidates": fix.candidates,
        });
        println!("{v}");
    } else {
        match s {
            Some(s) => println!(
                "{:?} by {}: ({:.1}, {:.1}) cm heading {:.1}° ± ({:.1}, {:.1}) cm {:.1}°; {} of {} points on lines, {} iterations, {:.2} ms",
                fix.status,
                fix.method.name(),
                s.pose.x_cm,
                s.pose.y_cm,
                s.pose.heading_deg,
                s.sigma[0],
                s.sigma[1],
                s.sigma[2],
                s.inliers,
                s.points,
                s.iterations,
                fix.time_us as f64 / 1e3
            ),
            None => println!("lost: only {} line points seen", fix.points.len()),
        }
        for c in &fix.candidates {
            println!(
                "  considered ({:.1}, {:.1}) cm heading {:.1}°: {:.0} % of points on lines, cost {:.2}: {}",
                c.pose.x_cm,
                c.pose.y_cm,
                c.pose.heading_deg,
                100.0 * c.share_on_lines,
                c.cost,
                refusal_text(c.refusal)
            );
        }
        if let Some(c) = fix.mirror_correction {
            println!(
                "with the mirror corrected: distances x {:.3}, aspect {:.3}, centre moved ({:+.1}, {:+.1}) px",
                c.scale, c.aspect, c.centre_shift_px[0], c.centre_shift_px[1]
            );
        }
    }
    Ok(())
}

/// Why a candidate was refused, for a person.
fn refusal_text(r: omicam::localise::Refusal) -> &'static str {
    match r {
        omicam::localise::Refusal::FewOnLines => "too few points on lines",
        omicam::localise::Refusal::GoalsDisagree => "a goal is seen where the pose has none",
        omicam::localise::Refusal::Outranked => "another pose fitted better",
    }
}

/// A goal the vision saw, against where the fix puts it.
#[derive(serde::Serialize)]
struct GoalBearing {
    class: String,
    detected_bearing_deg: f64,
    predicted_bearing_deg: Option<f64>,
    error_deg: Option<f64>,
}

/// Each goal class's best detection with the bearing the pose predicts for its mouth.
fn goal_bearings(
    out: &omicam::vision::VisionOutput,
    vision: &omicam::config::VisionConfig,
    field: &omicam::field::FieldModel,
    pose: Option<Pose>,
) -> Vec<GoalBearing> {
    use omicam::field::GoalColour;
    use omicam::vision::ClassRole;
    out.detections
        .iter()
        .filter(|d| d.rank == 0)
        .filter_map(|d| {
            let colour = match vision.classes.get(d.class_id as usize)?.role() {
                ClassRole::YellowGoal => GoalColour::Yellow,
                ClassRole::BlueGoal => GoalColour::Blue,
                _ => return None,
            };
            let predicted = pose.zip(field.goal(colour)).map(|(p, g)| g.bearing_from_deg(&p));
            Some(GoalBearing {
                class: d.class.clone(),
                detected_bearing_deg: d.bearing_deg,
                predicted_bearing_deg: predicted,
                error_deg: predicted.map(|p| omicam::coords::heading_diff_deg(d.bearing_deg, p)),
            })
        })
        .collect()
}

/// The fix's line points, robot-relative and placed on the field by the fix's pose with their
/// distance to the nearest line (what makes a fix trusted or lost).
fn line_points(fix: &omicam::localise::Fix, localiser: &Localiser) -> Vec<serde_json::Value> {
    let pose = fix.solution.as_ref().map(|s| s.pose);
    fix.points
        .iter()
        .map(|p| {
            let field = pose.map(|pose| pose.field_from_robot(p.xy_cm));
            let residual = field.map(|f| localiser.field().nearest_line(f).0);
            serde_json::json!({ "robot_xy_cm": p.xy_cm, "radius_px": p.radius_px, "field_xy_cm": field, "residual_cm": residual })
        })
        .collect()
}

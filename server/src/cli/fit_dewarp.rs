//! `omicam fit-dewarp POINTS.csv`: fit a mirror model to clicked calibration points, show how
//! good it is and where it extrapolates, print the config line, and optionally send it to a
//! running robot.

use std::path::Path;
use std::time::Duration;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use omicam::calibrate::{self, FitReport, ModelChoice, ModelKind, snippet};
use omicam::client::{Client, describe_error};
use omicam::vision::DewarpModel;
use omicam_protocol::pb::{self, envelope::Body};

/// The flags of `omicam fit-dewarp`.
#[derive(clap::Args)]
pub struct Args {
    /// The calibration CSV (as the 2020 Omicontrol and omicontrol save it).
    pub points: PathBuf,
    /// poly1 to poly7, exp, exp_offset, tan, spline, or auto (the monotonic model with the
    /// lowest leave-one-out RMSE).
    #[arg(long, default_value = "auto")]
    pub model: String,
    /// Mirror radius in pixels (default: `vision.mirror_radius_px` of --config or the built-in config).
    #[arg(long)]
    pub mirror_radius: Option<f64>,
    /// Config to take the mirror radius from.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Also print every model's figures.
    #[arg(long)]
    pub all: bool,
    /// Send the model to this server (HOST or HOST:PORT) as a `vision.dewarp` edit.
    #[arg(long)]
    pub apply: Option<String>,
    /// The robot's token for --apply (default: $OMICAM_TOKEN).
    #[arg(long, requires = "apply")]
    pub token: Option<String>,
    /// With --apply, also save the config on the robot.
    #[arg(long, requires = "apply")]
    pub save: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let mirror_radius_px = match self.mirror_radius {
            Some(r) => r,
            None => super::load_config(self.config.as_deref())?.vision.mirror_radius_px,
        };
        let token = self.token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).unwrap_or_default();
        run(&Options {
            points: &self.points,
            model: &self.model,
            mirror_radius_px,
            json: self.json,
            all: self.all,
            apply: self.apply.as_deref(),
            token: &token,
            save: self.save,
        })
    }
}

/// What `fit-dewarp` was asked to do.
pub struct Options<'a> {
    /// The calibration CSV.
    pub points: &'a Path,
    /// `poly5`, ..., `auto`.
    pub model: &'a str,
    /// Mirror radius for the monotonicity check and the edge value.
    pub mirror_radius_px: f64,
    /// Print JSON.
    pub json: bool,
    /// Print every model's figures.
    pub all: bool,
    /// Send the model to this server.
    pub apply: Option<&'a str>,
    /// The robot's token.
    pub token: &'a str,
    /// Also save on the robot.
    pub save: bool,
}

/// The parameters as JSON: a spline's knots as `[r, cm]` pairs, others a flat list.
fn coefficients_json(r: &FitReport) -> serde_json::Value {
    match &r.dewarp {
        DewarpModel::Spline { points } => serde_json::json!(points),
        _ => serde_json::json!(r.coefficients()),
    }
}

/// One model's figures as JSON, the contract's fields first and in its order (a struct keeps
/// field order; a `json!` map would sort the keys).
#[derive(serde::Serialize)]
struct ReportJson {
    model: String,
    coefficients: serde_json::Value,
    r2: f64,
    rmse: f64,
    max_residual: f64,
    loo_rmse: Option<f64>,
    monotonic: bool,
    not_increasing_at_px: Option<f64>,
    range_px: [f64; 2],
    mirror_radius_px: f64,
    edge_cm: f64,
    points: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    dewarp: Option<DewarpModel>,
    #[serde(skip_serializing_if = "Option::is_none")]
    config: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    auto_reason: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    all: Option<Vec<serde_json::Value>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    applied: Option<serde_json::Value>,
}

fn report_json(r: &FitReport) -> ReportJson {
    ReportJson {
        model: r.model.clone(),
        coefficients: coefficients_json(r),
        r2: r.r2,
        rmse: r.rmse,
        max_residual: r.max_residual,
        loo_rmse: r.loo_rmse,
        monotonic: r.monotonic,
        not_increasing_at_px: r.not_increasing_at_px,
        range_px: r.range_px,
        mirror_radius_px: r.mirror_radius_px,
        edge_cm: r.edge_cm,
        points: r.points,
        dewarp: None,
        config: None,
        auto_reason: None,
        all: None,
        applied: None,
    }
}

fn describe_coefficients(r: &FitReport) -> String {
    match &r.dewarp {
        DewarpModel::Polynomial { coefficients } => {
            coefficients.iter().enumerate().map(|(k, c)| format!("c{k} = {c:e}")).collect::<Vec<_>>().join(", ")
        }
        DewarpModel::Exp { a, b } => format!("a = {a}, b = {b}"),
        DewarpModel::ExpOffset { a, b, c } => format!("a = {a}, b = {b}, c = {c}"),
        DewarpModel::Tan { a1, a2 } => format!("a1 = {a1}, a2 = {a2}"),
        DewarpModel::Spline { points } => format!("{} knots (the points themselves)", points.len()),
    }
}

fn print_table(all: &[(ModelKind, Result<FitReport, calibrate::FitError>)]) {
    println!(
        "{:<11} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "model", "R²", "RMSE cm", "max cm", "LOO cm", "monotonic", "edge cm"
    );
    for (k, r) in all {
        match r {
            Ok(r) => println!(
                "{:<11} {:>9.6} {:>9.4} {:>9.4} {:>9} {:>10} {:>10.1}",
                r.model,
                r.r2,
                r.rmse,
                r.max_residual,
                r.loo_rmse.map_or("-".to_string(), |v| format!("{v:.4}")),
                if r.monotonic { "yes" } else { "no" },
                r.edge_cm
            ),
            Err(e) => println!("{:<11} cannot fit: {e}", k.to_string()),
        }
    }
    println!();
}

fn print_report(r: &FitReport, why: Option<&str>) {
    println!("model {} ({} points, {:.1}-{:.1} px)", r.model, r.points, r.range_px[0], r.range_px[1]);
    if let Some(why) = why {
        println!("{why}");
    }
    println!("coefficients: {}", describe_coefficients(r));
    println!(
        "R² {:.6}   RMSE {:.3} cm   max |residual| {:.3} cm   leave-one-out RMSE {}",
        r.r2,
        r.rmse,
        r.max_residual,
        r.loo_rmse.map_or("- (too few points to refit)".to_string(), |v| format!("{v:.3} cm"))
    );
    match r.not_increasing_at_px {
        None => println!("monotonic: yes, increasing over 0-{:.0} px", r.mirror_radius_px),
        Some(at) => println!(
            "monotonic: NO, stops increasing at {at:.1} px (over 0-{:.0} px); distances there are ambiguous",
            r.mirror_radius_px
        ),
    }
    if r.extrapolates(r.mirror_radius_px) {
        println!(
            "warning: beyond {:.0} px the model extrapolates; at the mirror edge (r={:.0} px) it gives {:.0} cm",
            r.range_px[1], r.mirror_radius_px, r.edge_cm
        );
    }
    if r.range_px[0] > 0.0 {
        println!("note: below {:.0} px the model extrapolates too (nearer than any point)", r.range_px[0]);
    }
    println!("\nconfig ([vision] section):\n{}", snippet::config_line(&r.dewarp));
}

/// Fits, prints and applies as asked.
pub fn run(o: &Options<'_>) -> Result<()> {
    let choice: ModelChoice = o.model.parse()?;
    if !(o.mirror_radius_px.is_finite() && o.mirror_radius_px > 0.0) {
        bail!("--mirror-radius {}: expected a positive number of pixels", o.mirror_radius_px);
    }
    let points = calibrate::points::load(o.points)?;
    let all = if o.all || choice == ModelChoice::Auto {
        calibrate::report_all(&points, o.mirror_radius_px)
    } else {
        Vec::new()
    };
    let (chosen, why) = match choice {
        ModelChoice::Kind(k) => (calibrate::report(k, &points, o.mirror_radius_px)?, None),
        ModelChoice::Auto => {
            let a = calibrate::choose_auto(&all).with_context(|| {
                // Say why each model was passed over, so the user knows what to change.
                let why: Vec<String> = all
                    .iter()
                    .map(|(k, r)| match r {
                        Err(e) => format!("  {k}: {e}"),
                        Ok(r) if !r.monotonic => format!("  {k}: not increasing over 0-{:.0} px", o.mirror_radius_px),
                        Ok(_) => format!(
                            "  {k}: no leave-one-out figure (auto needs at least 3 points, and every refit to succeed)"
                        ),
                    })
                    .collect();
                format!("{}: `auto` found no model to choose:\n{}", o.points.display(), why.join("\n"))
            })?;
            (a.chosen, Some(a.reason))
        }
    };
    let applied = match o.apply {
        Some(addr) => Some(apply(addr, o.token, &chosen.dewarp, o.save)?),
        None => None,
    };
    if o.json {
        let mut v = report_json(&chosen);
        v.dewarp = Some(chosen.dewarp.clone());
        v.config = Some(snippet::config_line(&chosen.dewarp));
        v.auto_reason = why.clone();
        if o.all {
            let rows = all
                .iter()
                .map(|(k, r)| match r {
                    Ok(r) => serde_json::to_value(report_json(r)),
                    Err(e) => Ok(serde_json::json!({ "model": k.to_string(), "error": e.to_string() })),
                })
                .collect::<Result<Vec<_>, _>>()?;
            v.all = Some(rows);
        }
        v.applied = applied.map(|frame| serde_json::json!({ "effective_frame": frame, "saved": o.save }));
        let v = serde_json::to_string(&v)?;
        println!("{v}");
    } else {
        if o.all {
            print_table(&all);
        }
        print_report(&chosen, why.as_deref());
        if let (Some(addr), Some(frame)) = (o.apply, applied) {
            println!(
                "\napplied to {addr}: in force from frame {frame}{}",
                if o.save { "; saved on the robot" } else { "" }
            );
        }
    }
    Ok(())
}

/// Sends the model as one `vision.dewarp` edit (and a save); returns the first frame that used
/// it.
async fn apply_async(addr: &str, token: &str, model: &DewarpModel, save: bool) -> Result<u64> {
    let mut client = Client::connect_with_token(addr, "omicam fit-dewarp", token, None, Duration::from_secs(5))
        .await
        .with_context(|| format!("connecting to {addr}"))?;
    let edit = pb::ConfigEdit { key: snippet::DEWARP_KEY.to_string(), value_toml: snippet::inline_table(model) };
    let frame = match client.request(Body::SetConfig(pb::SetConfig { edits: vec![edit] })).await? {
        Body::Ack(a) => a.effective_frame,
        Body::Error(e) => bail!("{addr} refused the model: {}", describe_error(&e)),
        other => bail!("{addr}: unexpected reply {}", omicam_protocol::body_name(Some(&other))),
    };
    if save {
        match client.request(Body::SaveConfig(pb::SaveConfig {})).await? {
            Body::Ack(_) => {}
            Body::Error(e) => {
                bail!("{addr} applied the model from frame {frame} but did not save it: {}", describe_error(&e))
            }
            other => bail!("{addr}: unexpected reply {}", omicam_protocol::body_name(Some(&other))),
        }
    }
    Ok(frame)
}

fn apply(addr: &str, token: &str, model: &DewarpModel, save: bool) -> Result<u64> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?
        .block_on(apply_async(addr, token, model, save))
}

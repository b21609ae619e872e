//! `omicam pose-from-landmarks`: the robot's pose from image points matched to field points by
//! hand (a line corner, a goal post), through the config's mirror model.

use anyhow::{Context, Result, bail};
use omicam::coords;
use omicam::localise::{Landmark, pose_from_landmarks};
use std::path::PathBuf;

/// The command's arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The image the pixels were read off (its size places the crop, as `detect` does).
    pub image: PathBuf,
    /// Config file (TOML) with the crop, mirror centre and model; defaults to the built-in one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A matched pair `U,V=X,Y`: pixel (U, V) of the image shows field point (X, Y) cm. At least 3.
    #[arg(long = "pair", required = true, allow_hyphen_values = true)]
    pub pairs: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// One `--pair` as written.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pair {
    pixel: [f64; 2],
    field_cm: [f64; 2],
}

/// Parses `U,V=X,Y`.
fn parse_pair(text: &str) -> Result<Pair> {
    let expected = || format!("--pair `{text}`: expected U,V=X,Y (image pixel = field cm, e.g. 612,340=96.5,35)");
    let (pixel, field) = text.split_once('=').with_context(expected)?;
    let two = |s: &str| -> Result<[f64; 2]> {
        let v: Vec<f64> =
            s.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().with_context(expected)?;
        match v[..] {
            [a, b] if a.is_finite() && b.is_finite() => Ok([a, b]),
            _ => bail!(expected()),
        }
    };
    Ok(Pair { pixel: two(pixel)?, field_cm: two(field)? })
}

/// Fits and prints the pose.
pub fn run(args: &Args) -> Result<()> {
    let cfg = super::load_config(args.config.as_deref())?;
    let pairs: Vec<Pair> = args.pairs.iter().map(|p| parse_pair(p)).collect::<Result<_>>()?;
    let image = omicam::source::decode_image_file(&args.image)?;
    let v = &cfg.vision;
    let crop = v.crop.clamped(image.width, image.height);
    let robot = |p: &Pair| {
        // Image pixel to view pixel: the crop, then the view's flips.
        let mut x = p.pixel[0] - f64::from(crop.x);
        let mut y = p.pixel[1] - f64::from(crop.y);
        if v.flip_horizontal {
            x = f64::from(crop.width) - 1.0 - x;
        }
        if v.flip_vertical {
            y = f64::from(crop.height) - 1.0 - y;
        }
        let (fwd, left, r) = coords::robot_direction_from_image(x - v.mirror_centre_px[0], y - v.mirror_centre_px[1]);
        let d = v.dewarp.distance_cm(r);
        [fwd * d, left * d]
    };
    let landmarks: Vec<Landmark> =
        pairs.iter().map(|p| Landmark { robot_xy_cm: robot(p), field_xy_cm: p.field_cm }).collect();
    let fit = pose_from_landmarks(&landmarks)?;
    if args.json {
        let per_pair: Vec<serde_json::Value> = pairs
            .iter()
            .zip(&landmarks)
            .zip(&fit.residuals_cm)
            .map(|((p, l), r)| {
                serde_json::json!({ "pixel": p.pixel, "field_cm": p.field_cm, "robot_xy_cm": l.robot_xy_cm, "residual_cm": r })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "x_cm": fit.pose.x_cm, "y_cm": fit.pose.y_cm, "heading_deg": fit.pose.heading_deg,
                "rms_cm": fit.rms_cm, "model_scale": fit.model_scale, "pairs": per_pair,
            })
        );
    } else {
        println!(
            "pose ({:.1}, {:.1}) cm heading {:.1}°; residuals rms {:.1} cm; the mirror model's distances fit best scaled by {:.3}",
            fit.pose.x_cm, fit.pose.y_cm, fit.pose.heading_deg, fit.rms_cm, fit.model_scale
        );
        for (p, r) in pairs.iter().zip(&fit.residuals_cm) {
            println!(
                "  ({:.0}, {:.0}) px = ({:.1}, {:.1}) cm: {:.1} cm off",
                p.pixel[0], p.pixel[1], p.field_cm[0], p.field_cm[1], r
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_parse_and_bad_ones_name_the_flag_and_the_form() {
        assert_eq!(parse_pair("612,340=96.5,-35").unwrap(), Pair { pixel: [612.0, 340.0], field_cm: [96.5, -35.0] });
        for bad in ["612,340", "612=96.5,35", "a,b=1,2", "1,2=3,4,5", "1,2=nan,4"] {
            let err = parse_pair(bad).unwrap_err().to_string();
            assert!(err.contains("--pair") && err.contains("U,V=X,Y"), "{bad}: {err}");
        }
    }
}

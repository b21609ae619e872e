//! `omicam costmap ADDR`: asks a running server for the localiser's cost around its pose (the
//! field view's heatmap) and prints where the minimum is, or the whole grid as JSON.

use std::time::Duration;

use anyhow::{Result, bail};
use omicam_protocol::pb::{self, envelope::Body};

use omicam::client::{Client, describe_error};

/// The flags of `omicam costmap`.
#[derive(clap::Args)]
pub struct Args {
    /// Server address, HOST or HOST:PORT (default port 42708).
    pub addr: String,
    /// Half the window's side, cm.
    #[arg(long, default_value_t = omicam::net::DEFAULT_WINDOW_CM)]
    pub window: f32,
    /// Cell spacing, cm (at most 201 x 201 cells).
    #[arg(long, default_value_t = omicam::net::DEFAULT_STEP_CM)]
    pub step: f32,
    /// Heading to evaluate at, degrees (default: the robot's).
    #[arg(long, allow_negative_numbers = true)]
    pub heading: Option<f32>,
    /// Print the grid as JSON.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let Self { addr, window, step, heading, json } = self;
        let req = Request { window_cm: window, step_cm: step, heading_deg: heading };
        super::runtime()?.block_on(run(&addr, req, json))
    }
}

/// What to ask for.
#[derive(Debug, Clone, Copy)]
pub struct Request {
    /// Half the window's side, cm.
    pub window_cm: f32,
    /// Cell spacing, cm.
    pub step_cm: f32,
    /// Heading to evaluate at (default: the pose's).
    pub heading_deg: Option<f32>,
}

/// Connects, asks, prints.
pub async fn run(addr: &str, req: Request, json: bool) -> Result<()> {
    let mut client = Client::connect_with_token(addr, "omicam costmap", "", None, Duration::from_secs(5)).await?;
    let body = Body::GetCostmap(pb::GetCostmap {
        frame_number: 0,
        window_cm: req.window_cm,
        step_cm: req.step_cm,
        heading_deg: req.heading_deg,
        centre: None,
    });
    let map = match client.request(body).await? {
        Body::Costmap(m) => m,
        Body::Error(e) => bail!("{}", describe_error(&e)),
        other => bail!("unexpected reply {}", omicam_protocol::body_name(Some(&other))),
    };
    let side = map.side as usize;
    if side == 0 || map.costs.len() != side * side {
        bail!("the server sent {} costs for a {side} x {side} grid", map.costs.len());
    }
    if json {
        let rows: Vec<&[f32]> = map.costs.chunks(side).collect();
        let v = serde_json::json!({
            "frame_number": map.frame_number,
            "window_cm": map.window_cm,
            "step_cm": map.step_cm,
            "heading_deg": map.heading_deg,
            "centre_x_cm": map.centre_x_cm,
            "centre_y_cm": map.centre_y_cm,
            "side": side,
            "costs": rows,
            "min_x_cm": map.min_x_cm,
            "min_y_cm": map.min_y_cm,
            "min_cost": map.min_cost,
            "points": map.points,
            "time_ms": f64::from(map.time_us) / 1000.0,
        });
        println!("{v}");
    } else {
        let max = map.costs.iter().copied().fold(f32::MIN, f32::max);
        println!(
            "frame {}: {side} x {side} cells of {} cm around ({:.1}, {:.1}) cm at {:.1} deg, {} line points",
            map.frame_number, map.step_cm, map.centre_x_cm, map.centre_y_cm, map.heading_deg, map.points
        );
        println!(
            "minimum {:.4} at ({:.1}, {:.1}) cm, {:.1} cm from the centre; maximum {max:.4}; computed in {:.1} ms",
            map.min_cost,
            map.min_x_cm,
            map.min_y_cm,
            (map.min_x_cm - map.centre_x_cm).hypot(map.min_y_cm - map.centre_y_cm),
            f64::from(map.time_us) / 1000.0
        );
    }
    Ok(())
}

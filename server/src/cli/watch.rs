//! `omicam watch`: a headless client that prints each frame, or a JSON summary.

use std::time::Duration;

use anyhow::{Context, Result};
use omicam::client::Client;

/// The flags of `omicam watch`.
#[derive(clap::Args)]
pub struct Args {
    /// Server address, HOST or HOST:PORT (default port 42708).
    pub addr: String,
    /// Number of frames to receive (after one warm-up frame).
    #[arg(long, default_value_t = 60)]
    pub frames: u64,
    /// Print one JSON summary instead of a line per frame.
    #[arg(long)]
    pub json: bool,
    /// JPEG quality to request (1-100; default: the server's).
    #[arg(long)]
    pub quality: Option<u32>,
    /// Image scale to request, (0, 1] (default: the server's).
    #[arg(long)]
    pub scale: Option<f32>,
    /// Most frames per second to request (default: the server's).
    #[arg(long)]
    pub max_fps: Option<f32>,
    /// Seconds to wait for the connection and handshake, and for each frame: a stream that
    /// stops for that long ends the run with an error.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let Self { addr, frames, json, quality, scale, max_fps, timeout } = self;
        run(&addr, frames, json, quality, scale, max_fps, timeout)
    }
}

/// Watches `addr` for `frames` frames with the given stream settings (0 = the server's).
pub fn run(
    addr: &str,
    frames: u64,
    json: bool,
    quality: Option<u32>,
    scale: Option<f32>,
    max_fps: Option<f32>,
    timeout: f64,
) -> Result<()> {
    let settings = omicam_protocol::pb::StreamSettings {
        jpeg_quality: quality.unwrap_or(0),
        scale: scale.unwrap_or(0.0),
        max_fps: max_fps.unwrap_or(0.0),
        ..Default::default()
    };
    super::runtime()?.block_on(async move {
        let mut client = Client::connect(addr, "omicam watch", Some(settings), Duration::from_secs_f64(timeout))
            .await
            .with_context(|| format!("watching {addr}"))?;
        let w = client.welcome();
        if !json {
            println!(
                "connected to `{}` (omicam {}, protocol {})",
                w.robot_name, w.server_version, w.protocol_version
            );
        }
        let gap = Duration::from_secs_f64(timeout);
        let summary = omicam::watch::watch(&mut client, frames, gap, |f, latency_ms| {
            if !json {
                let stats = f.stats.clone().unwrap_or_default();
                println!(
                    "frame {:>6}  {}x{}  jpeg {:>6} B  masks {}  detections {:>2}  server {:>5.1} fps  latency {:>5.1} ms",
                    f.frame_number,
                    f.width,
                    f.height,
                    f.jpeg.len(),
                    f.masks.len(),
                    f.detections.len(),
                    stats.fps,
                    latency_ms
                );
            }
        }, |e| {
            // On stderr in both modes: `--json` keeps stdout to the summary. Escaped: the text is
            // the server's, and a terminal obeys control characters.
            eprintln!("event {} at frame {}: {}", e.kind.escape_debug(), e.frame_number, e.message.escape_debug());
        })
        .await?;
        if json {
            println!("{}", serde_json::to_string(&summary)?);
        } else {
            println!(
                "{} frames, {:.1} fps, {:.0} kB/s, {}x{}, median latency {:.1} ms, {} dropped, from {}",
                summary.frames,
                summary.fps,
                summary.bytes_per_s / 1000.0,
                summary.width,
                summary.height,
                summary.latency_ms_median,
                summary.dropped_frames,
                summary.source.escape_debug()
            );
        }
        Ok(())
    })
}

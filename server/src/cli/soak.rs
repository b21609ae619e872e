//! `omicam soak`: a server on the synthetic camera for a given time with three clients (one
//! that reads every frame, one that stops reading after its Hello, one that reconnects every
//! second), sampling the frame loop's rate, the process's memory and its open files: what a
//! robot's server does through a long day at a venue.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use omicam::client::Client;
use omicam::config::Config;
use omicam::net::EmbeddedServer;
use omicam::source::SyntheticCamera;

/// The flags of `omicam soak`.
#[derive(clap::Args)]
pub struct Args {
    /// How long, seconds (after a 20 s measure with no clients).
    #[arg(long, default_value_t = 3600)]
    pub seconds: u64,
    /// Built-in scene or scene TOML.
    #[arg(long, default_value = "match-like")]
    pub scene: String,
    /// Camera rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Seconds per sample.
    #[arg(long, default_value_t = 60)]
    pub sample_s: u64,
    /// Print one JSON summary (with every sample) instead of a line per sample.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        run(self.seconds, &self.scene, self.fps, self.sample_s.max(1), self.json)
    }
}

/// One sample of the run.
#[derive(Debug, Clone, serde::Serialize)]
struct Sample {
    /// Seconds since the clients started.
    at_s: f64,
    /// Frames the loop published per second over the sample's window.
    fps: f64,
    /// Resident memory, MB.
    rss_mb: f64,
    /// Open file descriptors.
    fds: usize,
}

/// The process's resident memory in MB (Linux; 0 elsewhere).
fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// The process's open file descriptors (Linux; 0 elsewhere).
fn fds() -> usize {
    std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count())
}

/// Frames published per second over `window`.
async fn loop_fps(server: &EmbeddedServer, window: Duration) -> f64 {
    let newest = |s: &EmbeddedServer| s.core().frames.borrow().as_ref().map_or(0, |f| f.frame_number);
    let (n0, t0) = (newest(server), Instant::now());
    tokio::time::sleep(window).await;
    (newest(server) - n0) as f64 / t0.elapsed().as_secs_f64()
}

/// Runs the soak for `seconds` on `scene` at `fps` and prints the samples and a summary.
pub fn run(seconds: u64, scene: &str, fps: f64, sample_s: u64, json: bool) -> Result<()> {
    let camera = SyntheticCamera::open(scene, Some(fps)).with_context(|| format!("scene `{scene}`"))?;
    let server = EmbeddedServer::start(Config::default(), Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0)))
        .context("cannot start the server")?;
    let addr = server.addr().to_string();
    super::runtime()?.block_on(async move {
        let baseline = loop_fps(&server, Duration::from_secs(20)).await;
        if !json {
            println!("no clients: {baseline:.2} fps, {:.1} MB, {} fds", rss_mb(), fds());
        }
        let stop = Arc::new(AtomicBool::new(false));
        let (received, reconnects) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        // The one that reads every frame.
        let reader = {
            let (addr, stop, received) = (addr.clone(), stop.clone(), received.clone());
            tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    let Ok(mut c) = Client::connect(&addr, "soak-normal", None, Duration::from_secs(5)).await else {
                        tokio::time::sleep(Duration::from_secs(1)).await;
                        continue;
                    };
                    while !stop.load(Ordering::Relaxed) && c.next_frame().await.is_ok() {
                        received.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
        };
        // The one that never reads after its Hello (its socket's buffers fill, the server must
        // not wait for it).
        let stalled = Client::connect(&addr, "soak-stalled", None, Duration::from_secs(5)).await?;
        // The one that reconnects every second.
        let churn = {
            let (addr, stop, reconnects) = (addr.clone(), stop.clone(), reconnects.clone());
            tokio::spawn(async move {
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(mut c) = Client::connect(&addr, "soak-reconnecting", None, Duration::from_secs(5)).await {
                        let _ = tokio::time::timeout(Duration::from_secs(1), c.next_frame()).await;
                        reconnects.fetch_add(1, Ordering::Relaxed);
                    }
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            })
        };
        let start = Instant::now();
        let mut samples = Vec::new();
        while start.elapsed() < Duration::from_secs(seconds) {
            let fps = loop_fps(&server, Duration::from_secs(sample_s)).await;
            let s = Sample { at_s: start.elapsed().as_secs_f64(), fps, rss_mb: rss_mb(), fds: fds() };
            if !json {
                println!("{:>7.0} s  {:6.2} fps  {:6.1} MB  {:3} fds", s.at_s, s.fps, s.rss_mb, s.fds);
            }
            samples.push(s);
        }
        stop.store(true, Ordering::Relaxed);
        drop(stalled);
        let _ = tokio::time::timeout(Duration::from_secs(5), reader).await;
        let _ = tokio::time::timeout(Duration::from_secs(5), churn).await;
        let mut rates: Vec<f64> = samples.iter().map(|s| s.fps).collect();
        rates.sort_by(f64::total_cmp);
        let median = rates.get(rates.len() / 2).copied().unwrap_or(f64::NAN);
        let lowest = rates.first().copied().unwrap_or(f64::NAN);
        // Memory and files after the first sample (allocators and caches warm up in it).
        let settled = samples.get(1..).filter(|s| !s.is_empty()).unwrap_or(&samples[..]);
        let (first, last) = (settled.first(), settled.last());
        let summary = serde_json::json!({
            "seconds": seconds, "scene": scene, "fps_no_clients": baseline,
            "fps_median": median, "fps_lowest": lowest,
            "fps_median_vs_no_clients": median / baseline,
            "rss_mb_first": first.map(|s| s.rss_mb), "rss_mb_last": last.map(|s| s.rss_mb),
            "rss_mb_max": settled.iter().map(|s| s.rss_mb).fold(0.0, f64::max),
            "fds_first": first.map(|s| s.fds), "fds_last": last.map(|s| s.fds),
            "fds_max": settled.iter().map(|s| s.fds).max(),
            "frames_read_by_the_normal_client": received.load(Ordering::Relaxed),
            "reconnections": reconnects.load(Ordering::Relaxed),
            "samples": samples,
        });
        if json {
            println!("{summary}");
        } else {
            println!(
                "fps {median:.2} median, {lowest:.2} lowest ({:.1} % of the no-client rate); RSS {:.1} -> {:.1} MB; fds {} -> {}; {} reconnections",
                100.0 * median / baseline,
                first.map_or(0.0, |s| s.rss_mb),
                last.map_or(0.0, |s| s.rss_mb),
                first.map_or(0, |s| s.fds),
                last.map_or(0, |s| s.fds),
                reconnects.load(Ordering::Relaxed)
            );
        }
        drop(server);
        Ok(())
    })
}

//! The `omicontrol` command line: flags, logging, then the window.

use anyhow::{Context, Result};
use clap::Parser;
use omicontrol::recent::RecentRobots;
use omicontrol::{EframeApp, OmicontrolApp};

/// Desktop client for omicam: watch the camera, tune vision, calibrate the mirror.
#[derive(Parser)]
#[command(name = "omicontrol", version, about)]
struct Cli {
    /// Start an embedded omicam server with the synthetic camera and connect to it.
    #[arg(long)]
    demo: bool,
    /// With --demo: the synthetic scene to play (`match-like`, `tape` to practise mirror
    /// calibration, `centre-still`, `lap`, `kidnap`, or a scene TOML file).
    #[arg(long)]
    scene: Option<String>,
    /// With --demo: this many demo robots (2 to 4 adds robots playing `lap`, `centre-still` and
    /// `kidnap`), to try the field view with several robots.
    #[arg(long, requires = "demo", default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    robots: u8,
    /// Connect to this robot at start (HOST or HOST:PORT); repeat for several robots.
    #[arg(long, conflicts_with = "demo")]
    connect: Vec<String>,
    /// Open this recording (.mcap) for review: the app replays it through an embedded server.
    #[arg(long, conflicts_with_all = ["demo", "replay_demo"])]
    replay: Option<std::path::PathBuf>,
    /// Record a minute of a synthetic scene (`kidnap` unless --scene says otherwise) to a file in
    /// the temporary directory, then open it for review: replay review without a robot.
    #[arg(long, conflicts_with = "demo")]
    replay_demo: bool,
    /// Log filter (also read from RUST_LOG).
    #[arg(long, default_value = "info")]
    log: String,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    omicam::logging::init(&cli.log);
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("omicontrol: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Records `seconds` of `scene` for --replay-demo, with a progress line.
fn record_demo(scene: &str, seconds: f64) -> Result<std::path::PathBuf> {
    use std::io::Write;
    let path = std::env::temp_dir().join(format!("omicontrol-replay-demo-{scene}-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let fps = omicam::world::Scene::load(scene).with_context(|| format!("scene {scene}"))?.spec.fps;
    let frames = (seconds * fps).round() as u64;
    let options = omicam::record::RecordOptions::default();
    eprintln!("recording {seconds:.0} s of `{scene}` ({frames} frames) to {}", path.display());
    let state =
        omicam::record::record_scene(scene, 0..frames, omicam::config::Config::default(), &path, options, |d, t| {
            if d % 30 == 0 || d == t {
                eprint!("\r  {d} / {t} frames");
                let _ = std::io::stderr().flush();
            }
        })?;
    eprintln!("\n  {} MB", state.bytes / 1_000_000);
    Ok(path)
}

fn run(cli: Cli) -> Result<()> {
    if cli.scene.is_some() && !cli.demo && !cli.replay_demo {
        anyhow::bail!("--scene needs --demo or --replay-demo");
    }
    let replay = match (&cli.replay, cli.replay_demo) {
        (Some(p), _) => Some(p.clone()),
        (None, true) => Some(record_demo(cli.scene.as_deref().unwrap_or("kidnap"), 60.0)?),
        (None, false) => None,
    };
    let mut app = OmicontrolApp::new(RecentRobots::load(RecentRobots::default_path()))
        .context("cannot start the network runtime")?;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1100.0, 860.0]).with_title("omicontrol"),
        ..Default::default()
    };
    eframe::run_native(
        "omicontrol",
        options,
        Box::new(move |cc| {
            if cli.demo {
                app.start_demo_scene(&cc.egui_ctx, cli.scene.as_deref())?;
                for scene in ["lap", "centre-still", "kidnap"].into_iter().take(usize::from(cli.robots) - 1) {
                    app.start_demo_scene(&cc.egui_ctx, Some(scene))?;
                }
                if cli.robots > 1 {
                    app.main = omicontrol::app::MainView::Field;
                    app.select(0);
                }
            }
            if let Some(path) = &replay {
                app.open_recording(&cc.egui_ctx, path).map_err(anyhow::Error::msg)?;
            }
            for addr in cli.connect {
                app.connect.set_address(&addr);
                let addr = app.connect.address();
                app.connect_to(&cc.egui_ctx, addr, true);
            }
            Ok(Box::new(EframeApp(app)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

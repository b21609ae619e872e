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
    #[arg(long, requires = "demo")]
    scene: Option<String>,
    /// With --demo: this many demo robots (2 to 4 adds robots playing `lap`, `centre-still` and
    /// `kidnap`), to try the field view with several robots.
    #[arg(long, requires = "demo", default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    robots: u8,
    /// Connect to this robot at start (HOST or HOST:PORT); repeat for several robots.
    #[arg(long, conflicts_with = "demo")]
    connect: Vec<String>,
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

fn run(cli: Cli) -> Result<()> {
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

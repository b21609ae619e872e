//! The `omicam` command line: parse flags, set up logging, call the library.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

/// Vision server for RoboCup robots with an omnidirectional mirror camera.
#[derive(Parser)]
#[command(name = "omicam", version, about, long_about = None)]
struct Cli {
    /// Log filter, e.g. `info`, `omicam=debug` (also read from RUST_LOG).
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the vision pipeline on a camera and stream results over TCP.
    Serve(cli::serve::Args),
    /// Inspect recordings: `info FILE` (duration, frames, topics, events, config changes),
    /// `export-rrd IN.mcap OUT.rrd` (a Rerun file, made by Rerun's converter).
    Recording {
        #[command(subcommand)]
        command: cli::recording::RecordingCommand,
    },
    /// Re-run a recording through the pipeline as fast as the machine allows (with its recorded
    /// configs, or --config), and count the frames whose detections or pose came out different.
    Replay(cli::recording::ReplayArgs),
    /// Live tuning from a terminal: `get [KEY]`, `set KEY=VALUE...`, `save`, `reload`, `revert`,
    /// `pause`, `resume`, `profile list | save NAME | load NAME | diff A B | apply FILE` (`running` = the running config). Keys are dotted (`stream.max_fps`, `vision.classes[ball].boxes`),
    /// values TOML. Exits non-zero when the server refuses.
    Config(cli::config::Args),
    /// Ask a running server for the localiser's cost over a window around its pose (the field
    /// view's heatmap): where the minimum is, or with --json the grid (`costs`, rows from the
    /// lowest y), `min_x_cm`, `min_y_cm` and the server's `time_ms`.
    Costmap(cli::costmap::Args),
    /// Connect to a server, receive and decode frames, print per-frame lines or a JSON summary.
    Watch(cli::watch::Args),
    /// Run the vision pipeline on one image and print the detections.
    Detect(cli::detect::Args),
    /// Time the vision pipeline per stage on frames from a source.
    Bench(cli::bench::Args),
    /// Render one frame of a synthetic scene and write its ground truth.
    Render(cli::render::Args),
    /// Localise the robot in one image from its line points (and goals).
    Localise(cli::localise::Args),
    /// The robot's pose from three or more image points matched by hand to field points
    /// (`--pair U,V=X,Y`), through the config's mirror model: the pose, each pair's residual and
    /// the scale that would make the mirror model's distances fit
    PoseFromLandmarks(cli::landmarks::Args),
    /// Run a server on the synthetic camera for a long time with three clients (one reading every
    /// frame, one stalled after its Hello, one reconnecting every second), sampling the frame
    /// loop's rate, resident memory and open files.
    Soak(cli::soak::Args),
    /// The automatic exposure on a scene whose lights change (default `lights`), with the
    /// controller off and on: per change the frames until the floor's luma is back on target,
    /// and the share of frames in which the ball and the goals in view are detected.
    BenchExposure(cli::bench::ExposureArgs),
    /// Score the localiser on a rendered scene against its ground truth.
    BenchLocalise(cli::bench::LocaliseArgs),
    /// List the V4L2 cameras (/dev/video*) with their formats, sizes, rates and controls; an
    /// empty list on a machine with none.
    Cameras(cli::cameras::Args),
    /// Show a field (preset, field TOML or 2020 .ff), export it as .ff or compare it with one.
    Field(cli::field::Args),
    /// Fit a mirror model to calibration points (`Pixel dist,Real dist` CSV), print its figures
    /// and config line; `--apply` sends it to a running robot.
    FitDewarp(cli::fit_dewarp::Args),
    /// Fit the mirror model and centre from the field lines seen with the robot at a known pose.
    CalibrateLines(cli::calibrate_lines::Args),
    /// Convert a 2020 Omicam `omicam.ini` into this project's TOML config (printed to stdout).
    ImportIni(cli::import_ini::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    omicam::logging::init(&cli.log);
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("omicam: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve(args) => args.run(),
        Command::Recording { command } => command.run(),
        Command::Replay(args) => args.run(),
        Command::Config(args) => args.run(),
        Command::Costmap(args) => args.run(),
        Command::Watch(args) => args.run(),
        Command::Detect(args) => args.run(),
        Command::Bench(args) => args.run(),
        Command::Render(args) => args.run(),
        Command::Localise(args) => args.run(),
        Command::PoseFromLandmarks(args) => cli::landmarks::run(&args),
        Command::Soak(args) => args.run(),
        Command::BenchExposure(args) => args.run(),
        Command::BenchLocalise(args) => args.run(),
        Command::Cameras(args) => args.run(),
        Command::Field(args) => args.run(),
        Command::FitDewarp(args) => args.run(),
        Command::CalibrateLines(args) => args.run(),
        Command::ImportIni(args) => args.run(),
    }
}

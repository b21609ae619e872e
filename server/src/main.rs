//! The `omicam` command line: parse flags, set up logging, call the library.

use std::net::SocketAddr;
use std::path::PathBuf;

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
    Serve {
        /// Config file (TOML); defaults to the built-in assets/omicam.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Camera: `synthetic` (the `match-like` scene, looped), `synthetic:SCENE` (a built-in
        /// scene name or a scene TOML), `image:PATH` (one image, looped), `dir:PATH` (sorted
        /// images, looped), `mjpeg:PATH` (concatenated JPEGs, looped), `replay:FILE.mcap` (a
        /// recording at its recorded pace; without --config it runs with the recorded config) or
        /// `v4l2:/dev/videoN[?width=1280&height=720&fps=60&format=mjpeg|yuyv]` (a camera; see
        /// `omicam cameras`).
        #[arg(long, default_value = "synthetic")]
        source: String,
        /// Address to listen on; overrides `server.listen` in the config (default 0.0.0.0:42708).
        #[arg(long)]
        listen: Option<SocketAddr>,
        /// Frame rate of file sources (default 30) and synthetic scenes (default: the scene's).
        #[arg(long)]
        fps: Option<f64>,
        /// Token that state-changing commands need (default: $OMICAM_TOKEN, else the one in
        /// omicam.token next to --config, made on first start; without --config a new one per run).
        #[arg(long)]
        token: Option<String>,
        /// The robot's controller: `serial:/dev/ttyS1[?baud=115200]` or `udp:HOST:PORT`. Each frame's
        /// ball, goals, pose and obstacles go there (proto/robot_link.proto, framed with a CRC);
        /// its odometry and IMU heading come back. A missing device is retried every second.
        #[arg(long)]
        robot_link: Option<omicam::link::LinkTarget>,
        #[command(flatten)]
        record: cli::serve::RecordArgs,
        /// Threads the vision is split over (a pool made at start: bands of rows, then classes),
        /// 1 to 16. One leaves the robot's other cores to its other software.
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// Inspect recordings: `info FILE` (duration, frames, topics, events, config changes),
    /// `export-rrd IN.mcap OUT.rrd` (a Rerun file, made by Rerun's converter).
    Recording {
        #[command(subcommand)]
        command: cli::recording::RecordingCommand,
    },
    /// Re-run a recording through the pipeline as fast as the machine allows (with its recorded
    /// configs, or --config), and count the frames whose detections or pose came out different.
    Replay {
        /// The recording (.mcap).
        input: PathBuf,
        /// A config to re-run with instead of the recorded ones.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write the re-run as a new recording (same pictures, new results).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the summary as JSON: frames, fps, frames_differing, differing_by_class,
        /// pose_difference_cm {median, max}.
        #[arg(long)]
        json: bool,
    },
    /// Live tuning from a terminal: `get [KEY]`, `set KEY=VALUE...`, `save`, `reload`, `revert`,
    /// `pause`, `resume`, `profile list | save NAME | load NAME | diff A B | apply FILE` (`running` = the running config). Keys are dotted (`stream.max_fps`, `vision.classes[ball].boxes`),
    /// values TOML. Exits non-zero when the server refuses.
    Config {
        /// Server address, HOST or HOST:PORT (default port 42708).
        addr: String,
        /// The command and its arguments.
        #[arg(required = true, num_args = 1..)]
        command: Vec<String>,
        /// The robot's token (default: $OMICAM_TOKEN); `get` works without one.
        #[arg(long)]
        token: Option<String>,
        /// Print the reply as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Ask a running server for the localiser's cost over a window around its pose (the field
    /// view's heatmap): where the minimum is, or with --json the grid (`costs`, rows from the
    /// lowest y), `min_x_cm`, `min_y_cm` and the server's `time_ms`.
    Costmap {
        /// Server address, HOST or HOST:PORT (default port 42708).
        addr: String,
        /// Half the window's side, cm.
        #[arg(long, default_value_t = omicam::net::DEFAULT_WINDOW_CM)]
        window: f32,
        /// Cell spacing, cm (at most 201 x 201 cells).
        #[arg(long, default_value_t = omicam::net::DEFAULT_STEP_CM)]
        step: f32,
        /// Heading to evaluate at, degrees (default: the robot's).
        #[arg(long, allow_negative_numbers = true)]
        heading: Option<f32>,
        /// Print the grid as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Connect to a server, receive and decode frames, print per-frame lines or a JSON summary.
    Watch {
        /// Server address, HOST or HOST:PORT (default port 42708).
        addr: String,
        /// Number of frames to receive (after one warm-up frame).
        #[arg(long, default_value_t = 60)]
        frames: u64,
        /// Print one JSON summary instead of a line per frame.
        #[arg(long)]
        json: bool,
        /// JPEG quality to request (1-100; default: the server's).
        #[arg(long)]
        quality: Option<u32>,
        /// Image scale to request, (0, 1] (default: the server's).
        #[arg(long)]
        scale: Option<f32>,
        /// Most frames per second to request (default: the server's).
        #[arg(long)]
        max_fps: Option<f32>,
        /// Seconds to wait for the connection and handshake, and for each frame: a stream that
        /// stops for that long ends the run with an error.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// Run the vision pipeline on one image and print the detections.
    Detect {
        /// Image file (JPEG or PNG), a full camera frame or an already cropped one.
        image: PathBuf,
        /// Config file (TOML); defaults to the built-in one.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Write each class mask and an annotated image as PNG into this directory.
        #[arg(long)]
        debug_out: Option<PathBuf>,
    },
    /// Time the vision pipeline per stage on frames from a source.
    Bench {
        /// Frames to time: `image:PATH`, `dir:PATH`, `mjpeg:PATH` or `synthetic`.
        #[arg(long)]
        source: String,
        /// Config file (TOML); defaults to the built-in one.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Timed runs after 20 warm-up runs.
        #[arg(long, default_value_t = 300)]
        frames: usize,
        /// Threads the vision is split over (bands of rows, then classes), 1 to 16; the results
        /// are the same as on one.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// The whole frame, from the camera's JPEG bytes to the published message: decode, the
        /// vision, localisation and obstacles, and the message; JSON `fps`, `total_ms_median`,
        /// `total_ms_p95`, `stages_ms_median`, `stream_encode_ms_median`, `threads`.
        #[arg(long)]
        end_to_end: bool,
        /// With `--end-to-end`: decode each JPEG whole, as before the decode of the crop alone,
        /// to compare the two in one run.
        #[arg(long)]
        whole_decode: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Render one frame of a synthetic scene and write its ground truth.
    Render {
        /// Built-in scene (centre-still, lap, match-like, kidnap, tape) or a scene TOML file.
        #[arg(long)]
        scene: String,
        /// Frame of the scene's trajectory (default 0).
        #[arg(long, conflicts_with = "pose")]
        frame: Option<u64>,
        /// Place the robot at X,Y,HEADING (cm, cm, degrees) on the scene's field instead.
        #[arg(long, allow_hyphen_values = true)]
        pose: Option<String>,
        /// Output image (.png or .jpg).
        #[arg(long)]
        out: PathBuf,
        /// Write the ground truth as JSON here.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Rays for the true line points in the truth file.
        #[arg(long, default_value_t = 64)]
        rays: usize,
    },
    /// Localise the robot in one image from its line points (and goals).
    Localise {
        /// Image file: a full camera frame or a crop, as `detect` takes.
        image: PathBuf,
        /// Config file (TOML); defaults to the built-in one.
        #[arg(long, conflicts_with = "scene")]
        config: Option<PathBuf>,
        /// Take the camera, mirror model and field from this scene (for frames it rendered).
        #[arg(long)]
        scene: Option<String>,
        /// Heading from the IMU, degrees (fixes the heading).
        #[arg(long, allow_hyphen_values = true)]
        heading: Option<f64>,
        /// Start from this position, X,Y in cm; without it the whole field is searched.
        #[arg(long, allow_hyphen_values = true)]
        estimate: Option<String>,
        /// Correct the mirror's scale, aspect and centre from the lines when the fix is lost
        /// (as the config's `localisation.mirror_fit = true` does): how far the mirror is off.
        #[arg(long)]
        mirror_fit: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The robot's pose from three or more image points matched by hand to field points
    /// (`--pair U,V=X,Y`), through the config's mirror model: the pose, each pair's residual and
    /// the scale that would make the mirror model's distances fit
    PoseFromLandmarks(cli::landmarks::Args),
    /// Run a server on the synthetic camera for a long time with three clients (one reading every
    /// frame, one stalled after its Hello, one reconnecting every second), sampling the frame
    /// loop's rate, resident memory and open files.
    Soak {
        /// How long, seconds (after a 20 s measure with no clients).
        #[arg(long, default_value_t = 3600)]
        seconds: u64,
        /// Built-in scene or scene TOML.
        #[arg(long, default_value = "match-like")]
        scene: String,
        /// Camera rate.
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Seconds per sample.
        #[arg(long, default_value_t = 60)]
        sample_s: u64,
        /// Print one JSON summary (with every sample) instead of a line per sample.
        #[arg(long)]
        json: bool,
    },
    /// The automatic exposure on a scene whose lights change (default `lights`), with the
    /// controller off and on: per change the frames until the floor's luma is back on target,
    /// and the share of frames in which the ball and the goals in view are detected.
    BenchExposure {
        /// Built-in scene or scene TOML.
        #[arg(long, default_value = "lights")]
        scene: String,
        /// Frames (default: the whole scene).
        #[arg(long)]
        frames: Option<u64>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Score the localiser on a rendered scene against its ground truth.
    BenchLocalise {
        /// Built-in scene or scene TOML.
        #[arg(long)]
        scene: String,
        /// Frames to render and localise (default: the whole scene).
        #[arg(long)]
        frames: Option<u64>,
        /// `all`, `lm` (fixes as is), `lm-kalman`, `lm-average`, `nelder-mead` (the 2020 method, flaws kept) or `nelder-mead-fixed`;
        /// with `--estimate-offset-cm`: `all`, `lm` (coarse to fine, then more starts when few points fit), `lm-wide` (coarse to fine only), `lm-single` (one fine solve, the earlier localiser), `nelder-mead` or `nelder-mead-fixed`.
        #[arg(long, default_value = "all")]
        method: String,
        /// Instead of tracking, solve every frame once from its true pose plus a seeded offset
        /// of up to this many cm (the same offsets for every method): the basin of convergence.
        #[arg(long)]
        estimate_offset_cm: Option<f64>,
        /// With `--estimate-offset-cm`: offset the heading by up to this many degrees and solve
        /// it (default 0: every method is given the IMU's heading).
        #[arg(long, default_value_t = 0.0)]
        heading_offset_deg: f64,
        /// Seed of the offsets.
        #[arg(long, default_value_t = 20)]
        seed: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// List the V4L2 cameras (/dev/video*) with their formats, sizes, rates and controls; an
    /// empty list on a machine with none.
    Cameras {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show a field (preset, field TOML or 2020 .ff), export it as .ff or compare it with one.
    Field {
        /// Preset (international, australian, superteam, msl), field TOML, or a .ff file.
        field: String,
        /// Write the field rasterised at 1 cm as a 2020 .ff file.
        #[arg(long)]
        ff_out: Option<PathBuf>,
        /// Compare the field with a .ff file cell by cell.
        #[arg(long)]
        compare: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Fit a mirror model to calibration points (`Pixel dist,Real dist` CSV), print its figures
    /// and config line; `--apply` sends it to a running robot.
    FitDewarp {
        /// The calibration CSV (as the 2020 Omicontrol and omicontrol save it).
        points: PathBuf,
        /// poly1 to poly7, exp, exp_offset, tan, spline, or auto (the monotonic model with the
        /// lowest leave-one-out RMSE).
        #[arg(long, default_value = "auto")]
        model: String,
        /// Mirror radius in pixels (default: `vision.mirror_radius_px` of --config or the built-in config).
        #[arg(long)]
        mirror_radius: Option<f64>,
        /// Config to take the mirror radius from.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Also print every model's figures.
        #[arg(long)]
        all: bool,
        /// Send the model to this server (HOST or HOST:PORT) as a `vision.dewarp` edit.
        #[arg(long)]
        apply: Option<String>,
        /// The robot's token for --apply (default: $OMICAM_TOKEN).
        #[arg(long, requires = "apply")]
        token: Option<String>,
        /// With --apply, also save the config on the robot.
        #[arg(long, requires = "apply")]
        save: bool,
    },
    /// Fit the mirror model and centre from the field lines seen with the robot at a known pose.
    CalibrateLines {
        /// Config to start from (mirror centre, model, line class); default: the built-in one.
        #[arg(long)]
        config: Option<PathBuf>,
        /// `synthetic:SCENE` (rendered at --pose) or `image:PATH` (field from localisation.field).
        #[arg(long)]
        source: String,
        /// The robot's pose X,Y,HEADING (cm, cm, degrees).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Convert a 2020 Omicam `omicam.ini` into this project's TOML config (printed to stdout).
    ImportIni {
        /// The INI file.
        ini: PathBuf,
    },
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
        Command::Detect { image, config, json, debug_out } => {
            cli::detect::run(&image, config.as_deref(), json, debug_out.as_deref())
        }
        Command::Bench { source, config, frames, threads, end_to_end: false, json, .. } => {
            cli::bench::vision(&source, config.as_deref(), frames, threads, json)
        }
        Command::Bench { source, config, frames, threads, end_to_end: true, whole_decode, json } => {
            cli::bench::end_to_end(&source, config.as_deref(), frames, threads, whole_decode, json)
        }
        Command::Render { scene, frame, pose, out, truth, rays } => {
            let placement = match pose {
                Some(p) => cli::render::Placement::Pose(cli::render::parse_pose(&p)?),
                None => cli::render::Placement::Frame(frame.unwrap_or(0)),
            };
            cli::render::run(&scene, placement, &out, truth.as_deref(), rays)
        }
        Command::Localise { image, config, scene, heading, estimate, mirror_fit, json } => {
            let estimate = estimate.as_deref().map(cli::localise::parse_xy).transpose()?;
            cli::localise::run(&image, config.as_deref(), scene.as_deref(), heading, estimate, mirror_fit, json)
        }
        Command::PoseFromLandmarks(args) => cli::landmarks::run(&args),
        Command::BenchExposure { scene, frames, json } => cli::bench::exposure(&scene, frames, json),
        Command::Soak { seconds, scene, fps, sample_s, json } => {
            cli::soak::run(seconds, &scene, fps, sample_s.max(1), json)
        }
        Command::BenchLocalise {
            scene,
            frames,
            method,
            estimate_offset_cm: Some(d),
            heading_offset_deg,
            seed,
            json,
        } => {
            let offsets = omicam::world::Offsets { max_cm: d, max_heading_deg: heading_offset_deg, seed };
            cli::bench::basin(&scene, frames, &method, &offsets, json)
        }
        Command::BenchLocalise { scene, frames, method, json, .. } => {
            cli::bench::localise(&scene, frames, &method, json)
        }
        Command::Cameras { json } => cli::cameras::run(json),
        Command::Field { field, ff_out, compare, json } => {
            cli::field::run(&field, ff_out.as_deref(), compare.as_deref(), json)
        }
        Command::ImportIni { ini } => cli::import_ini::run(&ini),
        Command::FitDewarp { points, model, mirror_radius, config, json, all, apply, token, save } => {
            let mirror_radius_px = match mirror_radius {
                Some(r) => r,
                None => cli::load_config(config.as_deref())?.vision.mirror_radius_px,
            };
            let token = token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).unwrap_or_default();
            cli::fit_dewarp::run(&cli::fit_dewarp::Options {
                points: &points,
                model: &model,
                mirror_radius_px,
                json,
                all,
                apply: apply.as_deref(),
                token: &token,
                save,
            })
        }
        Command::CalibrateLines { config, source, pose, json } => {
            let pose = cli::render::parse_pose(&pose)?;
            cli::calibrate_lines::run(config.as_deref(), &source, pose, json)
        }
        Command::Serve { config, source, listen, fps, token, robot_link, record, threads } => {
            cli::serve::run(config, &source, listen, fps, token, robot_link, &record, threads)
        }
        Command::Recording { command: cli::recording::RecordingCommand::Info { file, json } } => {
            cli::recording::info(&file, json)
        }
        Command::Recording {
            command: cli::recording::RecordingCommand::ExportRrd { input, output, range, converter },
        } => cli::recording::export_rrd(&input, &output, &range, converter),
        Command::Recording { command: cli::recording::RecordingCommand::Cut { input, output, range } } => {
            cli::recording::cut(&input, &output, &range)
        }
        Command::Replay { input, config, out, json } => {
            cli::recording::replay(&input, config.as_deref(), out.as_deref(), json)
        }
        Command::Config { addr, command, token, json } => {
            let action = cli::config::parse_action(&command)?;
            let token = token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).unwrap_or_default();
            cli::runtime()?.block_on(cli::config::run(&addr, action, &token, json))
        }
        Command::Costmap { addr, window, step, heading, json } => {
            let req = cli::costmap::Request { window_cm: window, step_cm: step, heading_deg: heading };
            cli::runtime()?.block_on(cli::costmap::run(&addr, req, json))
        }
        Command::Watch { addr, frames, json, quality, scale, max_fps, timeout } => {
            cli::watch::run(&addr, frames, json, quality, scale, max_fps, timeout)
        }
    }
}

//! `omicam serve`: the frame loop on a source and the TCP server, until Ctrl+C.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use omicam::config::Config;
use omicam::core::{ConfigStore, Core};
use omicam::record::{Rate, RecordOptions, Recorder};
use omicam::source::{self, SourceSpec};
use tokio_util::sync::CancellationToken;

/// The flags of `omicam serve`.
#[derive(clap::Args)]
pub struct Args {
    /// Config file (TOML); defaults to the built-in assets/omicam.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Camera: `synthetic` (the `match-like` scene, looped), `synthetic:SCENE` (a built-in
    /// scene name or a scene TOML), `image:PATH` (one image, looped), `dir:PATH` (sorted
    /// images, looped), `mjpeg:PATH` (concatenated JPEGs, looped), `replay:FILE.mcap` (a
    /// recording at its recorded pace; without --config it runs with the recorded config) or
    /// `v4l2:/dev/videoN[?width=1280&height=720&fps=60&format=mjpeg|yuyv]` (a camera; see
    /// `omicam cameras`).
    #[arg(long, default_value = "synthetic")]
    pub source: String,
    /// Address to listen on; overrides `server.listen` in the config (default 0.0.0.0:42708).
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// Frame rate of file sources (default 30) and synthetic scenes (default: the scene's).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Token that state-changing commands need (default: $OMICAM_TOKEN, else the one in
    /// omicam.token next to --config, made on first start; without --config a new one per run).
    #[arg(long)]
    pub token: Option<String>,
    /// The robot's controller: `serial:/dev/ttyS1[?baud=115200]` or `udp:HOST:PORT`. Each frame's
    /// ball, goals, pose and obstacles go there (proto/robot_link.proto, framed with a CRC);
    /// its odometry and IMU heading come back. A missing device is retried every second.
    #[arg(long)]
    pub robot_link: Option<omicam::link::LinkTarget>,
    #[command(flatten)]
    pub record: RecordArgs,
    /// Threads the vision is split over (a pool made at start: bands of rows, then classes),
    /// 1 to 16. One leaves the robot's other cores to its other software.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

impl Args {
    /// Runs the command.
    pub fn run(self) -> Result<()> {
        let Self { config, source, listen, fps, token, robot_link, record, threads } = self;
        run(config, &source, listen, fps, token, robot_link, &record, threads)
    }
}

/// Recording and replay flags of `omicam serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// Record every frame from the start to this MCAP file (it must not exist yet).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Pictures to keep: `every` frame, a rate in Hz such as `10`, or `off`.
    #[arg(long, default_value = "every")]
    pub record_images: Rate,
    /// The localiser's evidence (line points, rays) to keep: `every`, Hz, or `off`.
    #[arg(long, default_value = "every")]
    pub record_evidence: Rate,
    /// Whole `/omicam/frame` messages to keep: `every`, Hz, or `off`. Every frame's pose and
    /// detections are on `/omicam/track` either way (`off` with `--record-images off` is the
    /// smallest recording: 45 minutes at 60 fps in a few MB).
    #[arg(long, default_value = "every")]
    pub record_frames: Rate,
    /// Where recordings started over the protocol go (default: `recordings/` beside --config,
    /// else in the working directory).
    #[arg(long)]
    pub record_dir: Option<PathBuf>,
    /// Replay speed, 0.25 to 8 (with a `replay:` source).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f32,
    /// Replay in a loop (with a `replay:` source).
    #[arg(long = "loop")]
    pub looping: bool,
    /// Stream live to a Rerun viewer: `rerun+http://HOST:9876/proxy`, or nothing for one on this
    /// machine (needs the `rerun` feature; the frame loop never waits for it).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub rerun_connect: Option<String>,
    /// Write what would be streamed to Rerun to this `.rrd` file instead (the `rerun` feature).
    #[arg(long, conflicts_with = "rerun_connect")]
    pub rerun_save: Option<PathBuf>,
    /// Pictures (the cropped view with its masks) sent to Rerun per second; the figures go
    /// every frame.
    #[arg(long, default_value_t = 5.0)]
    pub rerun_images: f64,
}

/// Serves `source` with the config at `config` (or the shipped one, or a replay's recorded
/// one) on `listen`.
#[allow(clippy::too_many_arguments)] // one per flag of `omicam serve`, as clap parsed them
pub fn run(
    config: Option<PathBuf>,
    source: &str,
    listen: Option<SocketAddr>,
    fps: Option<f64>,
    token: Option<String>,
    robot_link: Option<omicam::link::LinkTarget>,
    record: &RecordArgs,
    threads: usize,
) -> Result<()> {
    let parallel = omicam::workers::lend(threads).map_err(anyhow::Error::msg)?;
    let spec: SourceSpec = source.parse()?;
    let (src, recorded) = open_source(&spec, fps, record, config.is_some())?;
    let (cfg, editor) = config_and_editor(config.as_deref(), recorded)?;
    let control_token = control_token(token, config.as_deref())?;
    let listen: SocketAddr = match listen {
        Some(a) => a,
        None => cfg
            .server
            .listen
            .parse()
            .with_context(|| format!("server.listen `{}` is not an address", cfg.server.listen))?,
    };
    let recorder = recorder(record)?;
    let record_dir = record.record_dir.clone().unwrap_or_else(|| match &config {
        Some(p) => p.parent().unwrap_or(std::path::Path::new(".")).join("recordings"),
        None => PathBuf::from("recordings"),
    });
    let core = Core::start_with(Arc::new(ConfigStore::with_editor(cfg, editor)), src, recorder, parallel)
        .context("cannot start the frame loop")?;
    core.handle().recording.set_dir(record_dir);
    let link = match robot_link {
        Some(target) => {
            tracing::info!("robot link to {target}");
            Some(omicam::link::RobotLink::start(target, core.handle()).context("cannot start the robot link")?)
        }
        None => None,
    };
    super::runtime()?.block_on(async move {
        let listener =
            tokio::net::TcpListener::bind(listen).await.with_context(|| format!("cannot listen on {listen}"))?;
        tracing::info!("omicam {} listening on {}", env!("CARGO_PKG_VERSION"), listener.local_addr()?);
        let shutdown = CancellationToken::new();
        let token = shutdown.clone();
        tokio::spawn(async move {
            let why = stop_signal().await;
            tracing::info!("{why}: shutting down");
            token.cancel();
        });
        let rerun = super::rerun_live::start(record, core.handle())?;
        omicam::net::run(listener, core.handle(), shutdown, control_token).await?;
        drop(rerun);
        drop(link);
        drop(core);
        Ok(())
    })
}

/// The source `spec` names and, for a replay run without `--config`, the config it recorded.
fn open_source(
    spec: &SourceSpec,
    fps: Option<f64>,
    record: &RecordArgs,
    config_given: bool,
) -> Result<(Box<dyn source::FrameSource>, Option<Config>)> {
    Ok(match spec {
        SourceSpec::Replay(path) => {
            use omicam_protocol::pb::replay_control::Op;
            use source::FrameSource;
            let mut replay = source::ReplaySource::open(path)?;
            replay.control(&Op::Speed(record.speed)).map_err(anyhow::Error::msg).context("--speed")?;
            replay.control(&Op::Looping(record.looping)).map_err(anyhow::Error::msg)?;
            let recorded = if config_given {
                None
            } else {
                let first = replay.recording().configs.first();
                let first = first.with_context(|| format!("{} holds no /omicam/config message", path.display()))?;
                tracing::info!("running with the config recorded in {}", path.display());
                Some(omicam::record::config_from_record(first).map_err(anyhow::Error::msg)?)
            };
            (Box::new(replay), recorded)
        }
        // A camera or file that is not there yet is waited for: the server serves meanwhile.
        _ => (source::open_or_wait(spec, fps)?, None),
    })
}

/// The config at `config` with an editor that saves to it, else `recorded` (or the shipped
/// one) with a detached editor.
fn config_and_editor(
    config: Option<&std::path::Path>,
    recorded: Option<Config>,
) -> Result<(Config, omicam::config_edit::ConfigEditor)> {
    Ok(match (config, recorded) {
        (Some(p), _) => {
            let stale = omicam::atomic_file::remove_stale_temporaries(p)
                + omicam::atomic_file::remove_stale_temporaries(&omicam::token::path_for(p));
            if stale > 0 {
                tracing::info!("removed {stale} temporary files an interrupted save left beside {}", p.display());
            }
            let cfg = Config::load(p)?;
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            (cfg, omicam::config_edit::ConfigEditor::new(&text, Some(p.to_path_buf()))?)
        }
        (None, recorded) => {
            let cfg = recorded.unwrap_or_default();
            let editor = omicam::config_edit::ConfigEditor::detached(&cfg);
            (cfg, editor)
        }
    })
}

/// The control token: `--token`, else `$OMICAM_TOKEN`, else the file beside `config` (made on
/// first start), else a fresh one for this run, printed once.
fn control_token(token: Option<String>, config: Option<&std::path::Path>) -> Result<String> {
    Ok(match token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).filter(|t| !t.is_empty()) {
        Some(t) => t,
        None => match config {
            Some(p) => {
                let (t, created) = omicam::token::load_or_create(p)
                    .with_context(|| format!("cannot read or create {}", omicam::token::path_for(p).display()))?;
                // The path, never the token: logs travel further than a 0600 file.
                let where_ = omicam::token::path_for(p);
                let made = if created { "made now, " } else { "" };
                tracing::info!("control token in {} ({made}mode 0600)", where_.display());
                t
            }
            None => {
                let t = omicam::token::generate().context("cannot make a token")?;
                // Nowhere else to find it: on the terminal once, not in the log.
                println!("control token for this run: {t} (pass --config to keep one in a file)");
                tracing::info!("control token made for this run (printed on standard output, not logged)");
                t
            }
        },
    })
}

/// The recorder `--record` asks for.
fn recorder(record: &RecordArgs) -> Result<Option<Recorder>> {
    Ok(match &record.record {
        Some(path) => {
            let options = RecordOptions {
                images: record.record_images,
                evidence: record.record_evidence,
                frames: record.record_frames,
            };
            Some(Recorder::start(path, options)?)
        }
        None => None,
    })
}

/// Waits for Ctrl-C or, on Unix, SIGTERM (what systemd and `kill` send to stop a robot's
/// service): either way the recording is closed with its summary and the clients are told.
async fn stop_signal() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => tokio::select! {
                _ = tokio::signal::ctrl_c() => "interrupted",
                _ = term.recv() => "terminated",
            },
            Err(e) => {
                tracing::warn!("cannot listen for SIGTERM ({e}); Ctrl-C still stops the server cleanly");
                let _ = tokio::signal::ctrl_c().await;
                "interrupted"
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "interrupted"
    }
}

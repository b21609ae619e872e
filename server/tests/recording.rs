//! Recording and replay end to end: `omicam serve --record` killed with SIGKILL mid-write, the
//! `mcap` Python package reading what is left, re-runs that reproduce the recording bit for bit,
//! seek and step over the protocol, and a full disk that stops the recording but not the stream.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use omicam::config::Config;
use omicam::core::{ConfigStore, Core, now_us};
use omicam::record::{RecordOptions, Recorder, Recording, kind, rerun, topic};
use omicam::source::{FrameSource, MjpegFileSource, ReplaySource, SyntheticCamera};
use omicam_protocol::pb::{self, envelope::Body, replay_control::Op};

const BIN: &str = env!("CARGO_BIN_EXE_omicam");

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("omicam-rec-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// `frames` rendered frames of the moving `match-like` scene as an MJPEG file (q85 JPEGs).
fn mjpeg_file(dir: &Path, frames: u64) -> PathBuf {
    use omicam::world::{Renderer, Scene, Scratch};
    let scene = Scene::load("match-like").expect("scene");
    let renderer = Renderer::new(&scene, 2);
    let mut scratch = Scratch::default();
    let mut data = Vec::new();
    for i in 0..frames {
        let (img, _) = renderer.render(scene.state(i), &mut scratch);
        data.extend(omicam::jpeg::default_codec().encode(&img, 85).expect("encodes"));
    }
    let path = dir.join("camera.mjpg");
    std::fs::write(&path, data).expect("written");
    path
}

/// Runs `source` through the frame loop recording everything until `frames` frames are
/// published, then stops (closing the file properly).
fn record(source: Box<dyn FrameSource>, config: Config, path: &Path, frames: u64) {
    let recorder = Recorder::start(path, RecordOptions::default()).expect("recording starts");
    let core = Core::start_recording(Arc::new(ConfigStore::new(config)), source, Some(recorder)).expect("core");
    let rx = core.handle().frames;
    let deadline = Instant::now() + Duration::from_secs(60);
    while rx.borrow().as_ref().is_none_or(|f| f.frame_number < frames) {
        assert!(Instant::now() < deadline, "{frames} frames were not processed within 60 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(core);
}

struct Server(Child, String);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `omicam serve` on 127.0.0.1:0 through `bash -c PREFIX exec ...`, collecting its log.
fn serve(prefix: &str, args: &[&str], log: Arc<std::sync::Mutex<String>>) -> Server {
    let mut cmd = format!("{prefix} exec '{BIN}' serve --listen 127.0.0.1:0");
    for a in args {
        cmd.push_str(&format!(" '{a}'"));
    }
    let mut child = Command::new("bash")
        .args(["-c", &cmd])
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("omicam starts");
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(addr) = line.split("listening on ").nth(1) {
                let _ = tx.send(addr.trim().to_string());
            }
            let mut l = log.lock().unwrap_or_else(|p| p.into_inner());
            l.push_str(&line);
            l.push('\n');
        }
    });
    let addr = rx.recv_timeout(Duration::from_secs(30)).expect("server logs its address");
    Server(child, addr)
}

/// What the `mcap` Python package reads from a file (server/tests/py/read_mcap.py).
fn python_reads(path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/read_mcap.py");
    let out = Command::new("python3").arg(&script).arg(path).output().expect("python3 runs");
    assert!(
        out.status.success(),
        "the mcap Python package could not read {}: {}\n(needs `pip install mcap mcap-protobuf-support`, which .ci/run does)",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

/// Records with `omicam serve --record` until the file on disk already holds `frames` frames
/// (the writer writes and syncs as it goes, not only at the end), kills it with SIGKILL, and
/// checks that every frame written before the kill is there, for our reader and for the `mcap`
/// Python package.
fn killed_mid_write(tag: &str, source: &str, fps: &str, frames: usize, with_input: bool) {
    // One at a time: two servers recording pictures at once would only test the two cores.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = temp_dir(tag);
    let source = source.replace("DIR", &dir.display().to_string());
    let file = dir.join("game.mcap");
    let out = file.display().to_string();
    let mut server = serve("", &["--source", &source, "--fps", fps, "--record", &out], Arc::default());
    // A generous bound on reaching a state, not a speed: the file read while it is written.
    let deadline = Instant::now() + Duration::from_secs(120);
    let on_disk = loop {
        let n = Recording::open(&file).map_or(0, |r| r.frames.len());
        if n >= frames {
            break n;
        }
        assert!(Instant::now() < deadline, "{tag}: {n} frames on disk after 120 s, waiting for {frames}");
        std::thread::sleep(Duration::from_millis(100));
    };
    let killed_at = now_us();
    server.0.kill().expect("SIGKILL");
    let _ = server.0.wait();

    let rec = Recording::open(&file).expect("a recording cut by SIGKILL opens");
    assert!(!rec.summary_intact && rec.tail.is_some(), "{tag}: the writer died, so there is no summary");
    assert!(
        rec.frames.len() >= on_disk,
        "{tag}: {} frames after the kill, {on_disk} were on disk before it",
        rec.frames.len()
    );
    let last = rec.frames.last().expect("frames were recovered");
    // What the kill cost is a figure of the machine's load, not a property: said, not asserted.
    eprintln!("{tag}: the last {} ms before the kill were not on disk", (killed_at - last.capture_us) / 1000);
    let numbers: Vec<u64> = rec.frames.iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, (1..=numbers.len() as u64).collect::<Vec<_>>(), "{tag}: every frame up to the cut");
    assert!(rec.frames.iter().all(|f| f.frame.is_some() && f.image.is_some()), "{tag}: each with result and picture");
    assert_eq!(rec.events.first().map(|e| e.kind.as_str()), Some(kind::RECORDING_STARTED));
    assert_eq!(rec.configs.len(), 1, "{tag}: the config at the start");

    let py = python_reads(&file);
    let channels: Vec<&str> = py["channels"].as_array().expect("channels").iter().filter_map(|c| c.as_str()).collect();
    for t in [topic::IMAGE, topic::FRAME, topic::INPUT, topic::CONFIG, topic::EVENT] {
        assert!(channels.contains(&t), "{tag}: Python sees channel {t}: {py}");
    }
    let count = |t: &str| py["topics"][t].as_u64().unwrap_or(0);
    assert!(count(topic::FRAME) + 1 >= rec.frames.len() as u64, "{tag}: Python reads the frames we do: {py}");
    assert_eq!(count(topic::INPUT) > 0, with_input, "{tag}: odometry is recorded only when the source has it");
    assert_eq!(py["schemas"][topic::FRAME], "omicam.v1.Frame");
    assert_eq!(py["schemas"][topic::IMAGE], "foxglove.CompressedImage");
    assert_eq!(py["frame"]["frame_number"], 1, "{tag}: decoded with the embedded schema: {py}");
    assert!(py["frame"]["has_localisation"].as_bool().unwrap_or(false), "{tag}: {py}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Poses and detections alone (`--record-images off --record-evidence off --record-frames off`):
/// every frame is still there, read from `/omicam/track`, equal to the whole frames to within
/// the track's steps, in a small part of the bytes; the `mcap` Python package decodes the track
/// with the embedded schema.
#[test]
fn a_poses_only_recording_keeps_every_frame_in_a_fraction_of_the_bytes() {
    let dir = temp_dir("poses-only");
    let (whole, compact) = (dir.join("whole.mcap"), dir.join("compact.mcap"));
    let off = omicam::record::Rate::Off;
    for (path, frames) in [(&whole, omicam::record::Rate::Every), (&compact, off)] {
        let options = RecordOptions { images: off, evidence: off, frames };
        omicam::record::record_scene("match-like", 0..240, Config::default(), path, options, |_, _| {})
            .expect("records");
    }
    let (a, b) = (Recording::open(&whole).expect("opens"), Recording::open(&compact).expect("opens"));
    assert!(!b.topics.contains_key(topic::FRAME) && b.topics.contains_key(topic::TRACK), "{:?}", b.topics);
    assert_eq!(a.frames.len(), 240);
    assert_eq!(
        a.frames.iter().map(|f| f.frame_number).collect::<Vec<_>>(),
        b.frames.iter().map(|f| f.frame_number).collect::<Vec<_>>()
    );
    assert!(a.frames.iter().all(|f| !f.compact) && b.frames.iter().all(|f| f.compact));
    let mut detections = 0;
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        let (x, y) = (fa.frame.as_ref().expect("a frame"), fb.frame.as_ref().expect("a frame"));
        let (la, lb) = (x.localisation.as_ref().expect("loc"), y.localisation.as_ref().expect("loc"));
        assert_eq!(la.status, lb.status, "frame {}", fa.frame_number);
        assert_eq!(la.pose.is_some(), lb.pose.is_some());
        if let (Some(p), Some(q)) = (la.pose, lb.pose) {
            assert!(
                (p.x_cm - q.x_cm).abs() <= 0.0051 && (p.heading_deg - q.heading_deg).abs() <= 0.0051,
                "{p:?} {q:?}"
            );
        }
        assert_eq!(x.detections.len(), y.detections.len(), "frame {}", fa.frame_number);
        for (d, e) in x.detections.iter().zip(&y.detections) {
            assert_eq!((d.class_id, d.rank, d.bbox, d.area_px), (e.class_id, e.rank, e.bbox, e.area_px));
            assert!((d.distance_cm - e.distance_cm).abs() <= 0.051 && (d.bearing_deg - e.bearing_deg).abs() <= 0.051);
            assert!((d.field_x_cm - e.field_x_cm).abs() < 0.5, "{d:?} {e:?}");
            detections += 1;
        }
        assert_eq!(
            fa.input.as_ref().and_then(|i| i.odometry).is_some(),
            fb.input.as_ref().and_then(|i| i.odometry).is_some()
        );
    }
    assert!(detections > 240, "the scene's ball and goals are seen: {detections}");
    // What each frame costs beyond what every file carries (the header, schemas and summary).
    let empty = dir.join("empty.mcap");
    let fixed = omicam::record::McapSink::create_with(&empty, omicam::record::Effort::Small)
        .and_then(|s| s.finish())
        .expect("an empty recording");
    let per_frame = |r: &Recording| (r.file_bytes - fixed) as f64 / r.frames.len() as f64;
    let (pa, pb) = (per_frame(&a), per_frame(&b));
    // Each frame's stage times are kept as measured, so the bytes grow with the machine's load,
    // but by at most the 5 bytes of a u32 varint per stage (before compression): 105-115 bytes
    // compact on an idle machine, so the bound holds on any machine, however loaded.
    let stages = a.frames[0].frame.as_ref().and_then(|f| f.stats.as_ref()).map_or(0, |s| s.stages.len());
    assert!(stages > 0, "the frames carry their stage times");
    let bound = 120.0 + 5.0 * stages as f64;
    assert!(pb * 3.0 < pa, "{pb:.0} bytes a frame compact, {pa:.0} whole");
    assert!(
        pb < bound,
        "{pb:.0} bytes a frame (bound {bound:.0}): 45 minutes at 60 fps would take {:.1} MB",
        pb * 162_000.0 / 1e6
    );
    // Without pictures there is nothing to play through the pipeline, and the error says what
    // still reads it.
    let err = omicam::source::ReplaySource::from_recording(Arc::new(b)).err().expect("no pictures to play");
    assert!(err.to_string().contains("holds no pictures") && err.to_string().contains("export-rrd"), "{err}");
    let py = python_reads(&compact);
    assert_eq!(py["schemas"][topic::TRACK], "omicam.v1.TrackBatch", "{py}");
    assert_eq!(py["track"]["first_frame"], 1, "{py}");
    assert!(py["track"]["columns"].as_array().is_some_and(|c| c.iter().any(|n| n == "x_cm")), "{py}");
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM (how systemd stops the robot's service) ends the server cleanly: the recording gets
/// its summary and a `recording_stopped` event, and the process exits 0.
#[test]
fn sigterm_closes_the_recording_properly() {
    let dir = temp_dir("sigterm");
    let file = dir.join("game.mcap");
    let out = file.display().to_string();
    let log = Arc::new(std::sync::Mutex::new(String::new()));
    let args = ["--source", "synthetic:centre-still", "--fps", "10", "--record", &out, "--record-images", "off"];
    let mut server = serve("", &args, log.clone());
    let deadline = Instant::now() + Duration::from_secs(30);
    while Recording::open(&file).map_or(0, |r| r.frames.len()) < 5 {
        assert!(Instant::now() < deadline, "no frames recorded: {}", log.lock().map(|l| l.clone()).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(100));
    }
    let kill = Command::new("kill").args(["-TERM", &server.0.id().to_string()]).status().expect("kill runs");
    assert!(kill.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = server.0.try_wait().expect("wait") {
            break s;
        }
        assert!(Instant::now() < deadline, "the server did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "exit {status:?}: {}", log.lock().map(|l| l.clone()).unwrap_or_default());
    let rec = Recording::open(&file).expect("opens");
    assert!(rec.summary_intact && rec.tail.is_none(), "closed with its summary");
    assert_eq!(rec.events.last().map(|e| e.kind.as_str()), Some(kind::RECORDING_STOPPED));
    assert!(log.lock().map(|l| l.contains("terminated: shutting down")).unwrap_or(false), "the log says why");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_scene_recording_keeps_every_frame_it_had_written() {
    // 5 fps: the synthetic camera's pictures are kept losslessly (PNG), the costliest case.
    killed_mid_write("scene", "synthetic:match-like", "5", 20, true);
}

#[test]
fn a_killed_mjpeg_recording_keeps_every_frame_it_had_written() {
    let dir = temp_dir("mjpeg-src");
    let file = mjpeg_file(&dir, 60);
    killed_mid_write("mjpeg", &format!("mjpeg:{}", file.display()), "30", 90, false);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_replay_reproduces_the_recording_and_a_new_ball_threshold_changes_only_ball() {
    let dir = temp_dir("rerun");
    let cam = mjpeg_file(&dir, 30);
    let file = dir.join("game.mcap");
    record(Box::new(MjpegFileSource::open(&cam, 200.0).expect("mjpeg")), Config::default(), &file, 40);
    let rec = Recording::open(&file).expect("opens");
    assert!(rec.summary_intact, "closed properly");
    assert!(rec.frames.len() >= 40);
    let same = rerun(&rec, None, None, |_, _| {}).expect("re-runs");
    assert_eq!(same.frames, rec.frames.len() as u64);
    assert_eq!(same.frames_differing, 0, "the recorded config reproduces every detection and pose: {same:?}");

    let mut cfg = Config::default();
    let ball = cfg.vision.classes.iter_mut().find(|c| c.name == "ball").expect("a ball class");
    ball.boxes[0].min[2] = 75.0; // only bright orange: the shaded underside drops out
    let changed = rerun(&rec, Some(cfg), Some(&dir.join("b.mcap")), |_, _| {}).expect("re-runs");
    let classes: Vec<&str> = changed.differing_by_class.keys().map(String::as_str).collect();
    assert_eq!(classes, ["ball"], "a ball threshold changes ball detections only: {changed:?}");
    assert!(changed.differing_by_class["ball"] > 20, "{changed:?}");
    assert_eq!(changed.pose_differing, 0, "the localiser does not look at the ball: {changed:?}");
    let out = Recording::open(&dir.join("b.mcap")).expect("the re-run is a recording too");
    assert_eq!(out.frames.len(), rec.frames.len());
    assert!(out.frames.iter().all(|f| f.image.is_some()), "with the same pictures");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_replay_of_the_synthetic_camera_reproduces_it_from_lossless_pictures_and_odometry() {
    let dir = temp_dir("rerun-synthetic");
    let file = dir.join("game.mcap");
    let cam = SyntheticCamera::open("match-like", Some(60.0)).expect("scene");
    record(Box::new(cam), Config::default(), &file, 20);
    let rec = Recording::open(&file).expect("opens");
    assert!(rec.frames.iter().all(|f| f.input.as_ref().is_some_and(|i| i.odometry.is_some())), "odometry kept");
    let same = rerun(&rec, None, None, |_, _| {}).expect("re-runs");
    assert_eq!(same.frames_differing, 0, "{same:?}");
    std::fs::remove_dir_all(&dir).ok();
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime")
}

/// Reads frames until the one numbered `n` (or later) arrives.
async fn frame_numbered(client: &mut omicam::client::Client, n: u64) -> pb::Frame {
    loop {
        let f =
            tokio::time::timeout(Duration::from_secs(10), client.next_frame()).await.expect("a frame").expect("frame");
        if f.frame_number >= n {
            return f;
        }
    }
}

async fn replay_op(client: &mut omicam::client::Client, op: Op) -> Result<pb::ReplayReply, pb::Error> {
    match client.request(Body::ReplayControl(pb::ReplayControl { op: Some(op) })).await.expect("a reply") {
        Body::ReplayReply(r) => Ok(r),
        Body::Error(e) => Err(e),
        other => panic!("unexpected reply {other:?}"),
    }
}

#[test]
fn seek_and_step_over_the_protocol_land_on_the_asked_frame() {
    let dir = temp_dir("seek");
    let cam = mjpeg_file(&dir, 40);
    let file = dir.join("game.mcap");
    record(Box::new(MjpegFileSource::open(&cam, 200.0).expect("mjpeg")), Config::default(), &file, 40);
    let replay = ReplaySource::open(&file).expect("replay opens");
    let time_of_30 = replay.recording().frames.iter().find(|f| f.frame_number == 30).expect("frame 30").capture_us;
    let server = omicam::net::EmbeddedServer::start(
        Config::default(),
        Box::new(replay),
        std::net::SocketAddr::from(([127, 0, 0, 1], 0)),
    )
    .expect("server");
    runtime().block_on(async {
        let addr = server.addr().to_string();
        let mut watcher =
            omicam::client::Client::connect(&addr, "watcher", None, Duration::from_secs(5)).await.expect("connects");
        let refused = replay_op(&mut watcher, Op::SeekFrame(5)).await.expect_err("needs the token");
        assert_eq!(refused.code, pb::ErrorCode::Unauthorised as i32);

        let mut c =
            omicam::client::Client::connect_with_token(&addr, "e2e", server.token(), None, Duration::from_secs(5))
                .await
                .expect("connects");
        let paused = c.request(Body::SetPaused(pb::SetPaused { paused: true })).await.expect("reply");
        assert!(matches!(paused, Body::Ack(_)), "{paused:?}");
        for (op, want) in
            [(Op::SeekFrame(20), 20), (Op::Step(-1), 19), (Op::Step(3), 22), (Op::SeekTimeUs(time_of_30), 30)]
        {
            let r = replay_op(&mut c, op).await.unwrap_or_else(|e| panic!("{op:?} refused: {e:?}"));
            let state = r.state.expect("state");
            assert_eq!(state.recorded_frame, want, "{op:?}");
            let shown = frame_numbered(&mut c, r.effective_frame).await;
            assert_eq!(shown.frame_number, r.effective_frame, "{op:?}: the frame named is streamed");
            let replay = shown.stats.and_then(|s| s.replay).expect("replay state in the stats");
            assert_eq!(replay.recorded_frame, want, "{op:?}: the stream shows the asked frame");
        }
        let bad = replay_op(&mut c, Op::SeekFrame(10_000)).await.expect_err("outside the recording");
        assert!(bad.fields.iter().any(|f| f.field == "op" && f.reason.contains("1 to")), "{bad:?}");
        let slow = replay_op(&mut c, Op::Speed(0.5)).await.expect("speed");
        assert_eq!(slow.state.expect("state").speed, 0.5);
        let bad = replay_op(&mut c, Op::Speed(100.0)).await.expect_err("too fast");
        assert!(bad.fields[0].reason.contains("0.25 to 8"), "{bad:?}");
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn recordings_started_over_the_protocol_stay_in_the_recording_directory() {
    let dir = temp_dir("protocol");
    let cam = mjpeg_file(&dir, 5);
    let source = MjpegFileSource::open(&cam, 30.0).expect("mjpeg");
    let server = omicam::net::EmbeddedServer::start(
        Config::default(),
        Box::new(source),
        std::net::SocketAddr::from(([127, 0, 0, 1], 0)),
    )
    .expect("server");
    let recordings = dir.join("recordings");
    server.core().recording.set_dir(recordings.clone());
    runtime().block_on(async {
        let addr = server.addr().to_string();
        let mut watcher =
            omicam::client::Client::connect(&addr, "watcher", None, Duration::from_secs(5)).await.expect("connects");
        let start = || Body::StartRecording(pb::StartRecording { label: "../../etc/x".into(), ..Default::default() });
        let refused = watcher.request(start()).await.expect("reply");
        assert!(matches!(refused, Body::Error(ref e) if e.code == pb::ErrorCode::Unauthorised as i32), "{refused:?}");

        let mut c =
            omicam::client::Client::connect_with_token(&addr, "e2e", server.token(), None, Duration::from_secs(5))
                .await
                .expect("connects");
        let Body::RecordingReply(started) = c.request(start()).await.expect("reply") else { panic!("not started") };
        let path = PathBuf::from(started.state.expect("state").path);
        assert_eq!(path.parent(), Some(recordings.as_path()), "named by the server, inside its directory");
        assert!(path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.ends_with("-etcx.mcap")), "{path:?}");
        let again = c.request(start()).await.expect("reply");
        assert!(matches!(again, Body::Error(ref e) if e.message.contains("already running")), "{again:?}");
        let mut active = false;
        for _ in 0..30 {
            let f = c.next_frame().await.expect("frame");
            active |= f.stats.and_then(|s| s.recording).is_some_and(|r| r.active && r.frames > 0);
        }
        assert!(active, "each frame's stats show the recording");
        let Body::RecordingReply(stopped) = c.request(Body::StopRecording(pb::StopRecording {})).await.expect("reply")
        else {
            panic!("not stopped")
        };
        let state = stopped.state.expect("state");
        assert!(!state.active && state.frames > 0 && state.error.is_empty(), "{state:?}");
        let rec = Recording::open(&path).expect("opens");
        assert!(rec.summary_intact && !rec.frames.is_empty());
        let kinds: Vec<&str> = rec.events.iter().map(|e| e.kind.as_str()).collect();
        assert_eq!(kinds.first(), Some(&kind::RECORDING_STARTED));
        assert_eq!(kinds.last(), Some(&kind::RECORDING_STOPPED));
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_disk_stops_the_recording_and_the_stream_goes_on() {
    let dir = temp_dir("full");
    let cam = mjpeg_file(&dir, 20);
    let file = dir.join("game.mcap");
    let log = Arc::new(std::sync::Mutex::new(String::new()));
    // A 2 MiB file size limit: writes past it fail with EFBIG, as on a full disk (SIGXFSZ,
    // which would kill the process instead, is ignored as a robot's service would).
    let (src, out) = (format!("mjpeg:{}", cam.display()), file.display().to_string());
    let server =
        serve("trap '' XFSZ; ulimit -f 2048;", &["--source", &src, "--fps", "30", "--record", &out], log.clone());
    runtime().block_on(async {
        let mut c =
            omicam::client::Client::connect(&server.1, "e2e", None, Duration::from_secs(5)).await.expect("connects");
        let deadline = Instant::now() + Duration::from_secs(30);
        let failed = loop {
            assert!(Instant::now() < deadline, "the recording never hit the limit");
            let f = c.next_frame().await.expect("frames keep coming");
            if let Some(r) = f.stats.and_then(|s| s.recording).filter(|r| !r.error.is_empty()) {
                break r;
            }
        };
        assert!(!failed.active, "{failed:?}");
        assert!(failed.error.contains("game.mcap"), "the error names the file: {}", failed.error);
        let before = c.next_frame().await.expect("frame").frame_number;
        for _ in 0..20 {
            c.next_frame().await.expect("the stream goes on");
        }
        let after = c.next_frame().await.expect("frame").frame_number;
        assert!(after > before + 20, "frames keep being processed");
    });
    let log = log.lock().unwrap_or_else(|p| p.into_inner()).clone();
    assert!(log.contains("recording stopped"), "the log says why: {log}");
    drop(server);
    let rec = Recording::open(&file).expect("what was written before the limit opens");
    assert!(!rec.frames.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

/// Rerun (the viewer and CLI, 0.36) reads our recordings itself, and `export-rrd` makes an
/// `.rrd` of one that Rerun verifies. Needs the `rerun` command (`.ci/run` installs it with pip);
/// without it the test says so and checks nothing, and under CI fails.
#[test]
fn rerun_reads_our_recordings_and_export_rrd_writes_a_verified_file() {
    let Some(rerun) = omicam::record::find_rerun() else {
        crate::support::not_run(&format!("no `rerun` on the PATH ({})", omicam::record::RERUN_INSTALL_HINT));
        return;
    };
    let dir = std::env::temp_dir().join(format!("omicam-rerun-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mcap = dir.join("kidnap.mcap");
    let options = omicam::record::RecordOptions::default();
    omicam::record::record_scene("kidnap", 140..150, omicam::config::Config::default(), &mcap, options, |_, _| {})
        .expect("records");
    // Rerun's own structural check of every topic.
    let check = Command::new(&rerun).args(["mcap", "check"]).arg(&mcap).output().expect("runs");
    let text = String::from_utf8_lossy(&check.stdout).to_string() + &String::from_utf8_lossy(&check.stderr);
    assert!(check.status.success(), "{text}");
    for topic in ["/camera/image", "/omicam/frame", "/omicam/input", "/omicam/config", "/omicam/event"] {
        assert!(text.lines().any(|l| l.contains(topic) && l.trim_start().starts_with("ok")), "{topic}: {text}");
    }
    let rrd = dir.join("kidnap.rrd");
    omicam::record::export_rrd(&mcap, &rrd).expect("exports");
    assert!(omicam::record::export_rrd(&mcap, &rrd).is_err(), "never overwrites");
    // What the viewer gets: the pictures as images, our messages decoded by their schemas.
    let stats = Command::new(&rerun).args(["rrd", "stats"]).arg(&rrd).output().expect("runs");
    let stats = String::from_utf8_lossy(&stats.stdout).to_string();
    for component in [
        "EncodedImage:blob",
        "omicam.v1.Frame:message",
        "omicam.v1.ConfigRecord:message",
        "omicam.v1.EventRecord:message",
    ] {
        assert!(stats.contains(component), "{component} missing from:\n{stats}");
    }
    // A part only: `--from`/`--to` cut the frames first, then convert; Rerun verifies it too.
    let first = Recording::open(&mcap).expect("opens").frames[2].frame_number;
    let part = dir.join("part.rrd");
    let out = Command::new(env!("CARGO_BIN_EXE_omicam"))
        .args(["recording", "export-rrd"])
        .arg(&mcap)
        .arg(&part)
        .args(["--from", &format!("#{first}"), "--to", &format!("#{}", first + 2)])
        .output()
        .expect("runs");
    let said = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{said}");
    assert!(said.contains(&format!("frames {first} to {}", first + 2)) && said.contains("verified"), "{said}");
    let size = |p: &std::path::Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    assert!(size(&part) > 0 && size(&part) < size(&rrd) / 2, "3 of 10 frames: {} vs {}", size(&part), size(&rrd));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `omicam recording cut` keeps the asked part, by game clock or by frame, with the config in
/// force at its start; a range with no frames is refused with the recording's span.
#[test]
fn recording_cut_writes_the_part_asked_for() {
    let dir = std::env::temp_dir().join(format!("omicam-cut-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mcap = dir.join("kidnap.mcap");
    let options = RecordOptions::default();
    omicam::record::record_scene("kidnap", 140..170, omicam::config::Config::default(), &mcap, options, |_, _| {})
        .expect("records");
    let rec = Recording::open(&mcap).expect("opens");
    let omicam = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_omicam")).args(args).output().expect("runs");
        (out.status.success(), String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr))
    };
    let (m, part) = (mcap.display().to_string(), dir.join("part.mcap").display().to_string());
    // From 0.5 s after the first frame to the 25th frame, by number.
    let to = rec.frames[24].frame_number;
    let (ok, said) = omicam(&["recording", "cut", &m, &part, "--from", "0:00.5", "--to", &format!("#{to}")]);
    assert!(ok, "{said}");
    let p = Recording::open(std::path::Path::new(&part)).expect("the part opens");
    let from = rec.frames[rec.position_of_time(rec.frames[0].capture_us + 500_000)].frame_number;
    assert_eq!(p.frames.first().map(|f| f.frame_number), Some(from));
    assert_eq!(p.frames.last().map(|f| f.frame_number), Some(to));
    assert!(said.contains(&format!("{} frames", to - from + 1)), "{said}");
    let (ok, said) = omicam(&[
        "recording",
        "cut",
        &m,
        &dir.join("none.mcap").display().to_string(),
        "--from",
        "#1000000",
        "--to",
        "#2000000",
    ]);
    assert!(!ok && said.contains("no recorded frame between 1000000"), "{said}");
    let (ok, said) = omicam(&["recording", "cut", &m, &dir.join("bad.mcap").display().to_string(), "--from", "soon"]);
    assert!(!ok && said.contains("--from `soon`: expected mm:ss.s"), "{said}");
    let _ = std::fs::remove_dir_all(&dir);
}

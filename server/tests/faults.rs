//! Faults around a running server: a frame source whose files vanish, and a full disk or a
//! read-only directory under its config and recordings. Each is reported to the clients with its
//! reason, the files already there stay whole, and the server serves on.
//!
//! The full disk and the read-only directory are real: a small tmpfs mounted in a mount namespace
//! of the server's own (`unshare` of util-linux, in a user namespace), so nothing outside it is
//! touched and no root is needed. The test reads the server's files through `/proc/PID/root`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use omicam::client::Client;
use omicam::config::DEFAULT_CONFIG_TOML;
use omicam_protocol::pb::{self, envelope::Body};

use crate::support::{BIN, Server, serve, spawn, temp_dir};

const TOKEN: &str = "faults-token";

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime")
}

async fn connect(addr: &str, token: &str) -> Client {
    Client::connect_with_token(addr, "faults test", token, None, Duration::from_secs(10)).await.expect("connects")
}

/// Reads messages until an event of `kind` arrives, within `within`.
async fn event(client: &mut Client, kind: &str, within: Duration) -> pb::EventRecord {
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, client.next_message()).await {
            Err(_) => panic!("no `{kind}` event within {within:?}"),
            Ok(Err(e)) => panic!("the connection failed while waiting for `{kind}`: {e}"),
            Ok(Ok(env)) => {
                if let Some(Body::Event(e)) = env.body
                    && e.kind == kind
                {
                    return e;
                }
            }
        }
    }
}

/// Two frames in a row, the second newer: the frame loop runs.
async fn streams(client: &mut Client) -> pb::Frame {
    let ten = Duration::from_secs(10);
    let a = tokio::time::timeout(ten, client.next_frame()).await.expect("a frame within 10 s").expect("a frame");
    let b = tokio::time::timeout(ten, client.next_frame()).await.expect("a frame within 10 s").expect("a frame");
    assert!(b.frame_number > a.frame_number, "frames {} then {}", a.frame_number, b.frame_number);
    b
}

#[test]
fn a_frame_source_whose_files_vanish_is_reported_to_clients_and_streams_again_once_they_are_back() {
    use omicam::world::{Renderer, Scene, Scratch};
    let frames = temp_dir("faults-vanish").join("frames");
    std::fs::create_dir_all(&frames).expect("frames dir");
    let scene = Scene::load("match-like").expect("scene");
    let renderer = Renderer::new(&scene, 1);
    let files: Vec<(PathBuf, Vec<u8>)> = (0..3)
        .map(|i| {
            let (img, _) = renderer.render(scene.state(i * 10), &mut Scratch::default());
            let jpeg = omicam::jpeg::default_codec().encode(&img, 85).expect("encodes");
            (frames.join(format!("{i:04}.jpg")), jpeg)
        })
        .collect();
    for (path, jpeg) in &files {
        std::fs::write(path, jpeg).expect("frame written");
    }
    let spec = format!("dir:{}", frames.display());
    let server = serve(&["--source", &spec, "--fps", "20"]);
    runtime().block_on(async {
        let mut c = connect(&server.1, "").await;
        let before = streams(&mut c).await;
        for (path, _) in &files {
            std::fs::remove_file(path).expect("frame removed");
        }
        let lost = event(&mut c, "camera_lost", Duration::from_secs(10)).await;
        assert!(
            lost.message.contains(&frames.display().to_string()) && lost.message.contains("No such file"),
            "the event names the file and why: {lost:?}"
        );
        // Serving on: a request is answered, and another client gets in.
        let pong = c.request(Body::Ping(pb::Ping { client_time_us: 1 })).await.expect("answered");
        assert!(matches!(pong, Body::Pong(_)), "{pong:?}");
        let mut other = connect(&server.1, "").await;
        for (path, jpeg) in &files {
            std::fs::write(path, jpeg).expect("frame put back");
        }
        let back = event(&mut other, "camera_back", Duration::from_secs(10)).await;
        assert!(back.frame_number > before.frame_number, "{back:?} after frame {}", before.frame_number);
        let after = streams(&mut c).await;
        assert!(after.frame_number >= back.frame_number);
    });
}

#[test]
fn a_recording_cut_short_under_its_replay_is_reported_to_clients_and_the_server_serves_on() {
    use omicam::core::{ConfigStore, Core};
    use omicam::record::{RecordOptions, Recorder};
    let dir = temp_dir("faults-replay-cut");
    let path = dir.join("game.mcap");
    {
        let source = omicam::source::SyntheticCamera::open("centre-still", Some(60.0)).expect("scene");
        let recorder = Recorder::start(&path, RecordOptions::default()).expect("recording starts");
        let store = Arc::new(ConfigStore::new(omicam::config::Config::default()));
        let core = Core::start_recording(store, Box::new(source), Some(recorder)).expect("core");
        let rx = core.handle().frames;
        let deadline = Instant::now() + Duration::from_secs(60);
        while rx.borrow().as_ref().is_none_or(|f| f.frame_number < 40) {
            assert!(Instant::now() < deadline, "40 frames were not recorded within 60 s");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let spec = format!("replay:{}", path.display());
    let server = serve(&["--source", &spec, "--fps", "20"]);
    runtime().block_on(async {
        let mut c = connect(&server.1, "").await;
        streams(&mut c).await;
        // Cut under the server to its first tenth (copied over, or a disk failing): a replay
        // reads each picture from the file when it plays it.
        let len = std::fs::metadata(&path).expect("recording").len();
        std::fs::OpenOptions::new().write(true).open(&path).and_then(|f| f.set_len(len / 10)).expect("cut");
        let lost = event(&mut c, "camera_lost", Duration::from_secs(20)).await;
        assert!(lost.message.contains(&path.display().to_string()), "the event names the recording: {lost:?}");
        let pong = c.request(Body::Ping(pb::Ping { client_time_us: 1 })).await.expect("answered");
        assert!(matches!(pong, Body::Pong(_)), "{pong:?}");
    });
}

/// Whether this machine lets a process mount a tmpfs of its own; where it does not, the tests
/// below say so (and fail under CI, which must run them).
fn private_mounts() -> bool {
    let ok = Command::new("unshare")
        .args(["--user", "--map-root-user", "--mount", "true"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        let msg = "`unshare --user --map-root-user --mount` is refused here (util-linux missing, or user \
                   namespaces disabled): the full-disk and read-only tests need a tmpfs of their own";
        crate::support::not_run(msg);
    }
    ok
}

/// `omicam serve` (the synthetic camera, the token from `$OMICAM_TOKEN`) in a mount namespace of
/// its own, with its config and an old `.bak` of it in `dir` on a tmpfs of `kib` KiB; `then` is
/// shell run once they are there, before the server starts (`$1` is `dir`).
fn serve_on_tmpfs(dir: &Path, kib: u32, then: &str) -> Server {
    let config = dir.with_extension("toml");
    std::fs::write(&config, DEFAULT_CONFIG_TOML).expect("config written");
    let script = format!(
        "set -e\n\
         mount -t tmpfs -o size={kib}k omicam-faults \"$1\"\n\
         cp \"$2\" \"$1/omicam.toml\"\n\
         cp \"$2\" \"$1/omicam.toml.bak\"\n\
         {then}\n\
         exec \"$3\" serve --listen 127.0.0.1:0 --config \"$1/omicam.toml\" --source synthetic:centre-still --fps 30"
    );
    let mut cmd = Command::new("unshare");
    cmd.args(["--user", "--map-root-user", "--mount", "sh", "-c", &script, "sh"]);
    cmd.arg(dir).arg(&config).arg(BIN).env("OMICAM_TOKEN", TOKEN);
    spawn(cmd)
}

/// `path` as the server sees it, inside its mount namespace (`unshare` and `sh` exec, so the
/// child is the server).
fn seen_by(server: &Server, path: &Path) -> PathBuf {
    PathBuf::from(format!("/proc/{}/root", server.0.id())).join(path.strip_prefix("/").unwrap_or(path))
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("the server's directory lists")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_save_to_a_full_disk_or_a_read_only_directory_is_refused_with_the_reason_and_the_files_stay() {
    if !private_mounts() {
        return;
    }
    let cases = [
        ("full", r#"cat /dev/zero > "$1/filler" 2>/dev/null || true"#, "No space left on device"),
        ("read-only", r#"mount -o remount,ro "$1""#, "Read-only file system"),
    ];
    for (case, then, reason) in cases {
        let dir = temp_dir(&format!("faults-{case}")).join("robot");
        std::fs::create_dir_all(&dir).expect("mount point");
        let server = serve_on_tmpfs(&dir, 1024, then);
        runtime().block_on(async {
            let mut c = connect(&server.1, TOKEN).await;
            streams(&mut c).await;
            let edit = pb::ConfigEdit { key: "stream.max_fps".into(), value_toml: "7".into() };
            let reply = c.request(Body::SetConfig(pb::SetConfig { edits: vec![edit] })).await.expect("answered");
            assert!(matches!(reply, Body::Ack(_)), "{case}: the edit goes in force: {reply:?}");
            let reply = c.request(Body::SaveConfig(pb::SaveConfig {})).await.expect("answered");
            let Body::Error(e) = reply else { panic!("{case}: a save that cannot be written is refused: {reply:?}") };
            assert!(
                e.message.contains(&dir.join("omicam.toml").display().to_string()) && e.message.contains(reason),
                "{case}: the refusal names the file and why: {}",
                e.message
            );
            // The config and its backup as they were, and no temporary file beside them.
            let seen = seen_by(&server, &dir);
            for name in ["omicam.toml", "omicam.toml.bak"] {
                let text = std::fs::read_to_string(seen.join(name)).expect("the server's file reads");
                assert_eq!(text, DEFAULT_CONFIG_TOML, "{case}: {name} is untouched");
            }
            let names = names_in(&seen);
            assert!(names.iter().all(|n| !n.contains(".tmp")), "{case}: {names:?}");
            // Serving on, with the edit in force (and unsaved).
            let key = pb::GetConfig { key: "stream.max_fps".into() };
            let reply = c.request(Body::GetConfig(key)).await.expect("answered");
            let Body::ConfigReply(r) = reply else { panic!("{case}: {reply:?}") };
            assert_eq!((r.toml.trim(), r.dirty), ("7", true), "{case}");
            streams(&mut c).await;
        });
    }
}

#[test]
fn a_recording_that_fills_the_disk_stops_with_the_reason_keeps_what_it_wrote_and_the_server_serves_on() {
    if !private_mounts() {
        return;
    }
    let dir = temp_dir("faults-record-full").join("robot");
    std::fs::create_dir_all(&dir).expect("mount point");
    // 4 MiB: a second or two of every frame's picture.
    let server = serve_on_tmpfs(&dir, 4096, "");
    runtime().block_on(async {
        let mut c = connect(&server.1, TOKEN).await;
        let start = pb::StartRecording { label: "full".into(), ..Default::default() };
        let reply = c.request(Body::StartRecording(start)).await.expect("answered");
        let Body::RecordingReply(pb::RecordingReply { state: Some(state) }) = reply else {
            panic!("the recording starts: {reply:?}")
        };
        let stopped = event(&mut c, "recording_stopped", Duration::from_secs(60)).await;
        assert!(
            stopped.message.contains(&state.path) && stopped.message.contains("No space left on device"),
            "the event names the file and why: {stopped:?}"
        );
        let f = streams(&mut c).await;
        let shown = f.stats.and_then(|s| s.recording).expect("the frames still show the recording");
        assert!(!shown.active && shown.error.contains("No space left on device"), "{shown:?}");
        // What it wrote before the disk filled reads back, and the config beside it is whole.
        let recording = omicam::record::Recording::open(&seen_by(&server, Path::new(&state.path)))
            .expect("the recording cut short opens");
        assert!(!recording.frames.is_empty() && !recording.summary_intact, "{recording:?}");
        let config = std::fs::read_to_string(seen_by(&server, &dir.join("omicam.toml"))).expect("config reads");
        assert_eq!(config, DEFAULT_CONFIG_TOML);
    });
}

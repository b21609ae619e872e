//! With the `rerun` feature (`cargo test -p omicam --features rerun --test rerun_sdk`): a
//! recording exported with Rerun's SDK, and a live server's frames saved by `--rerun-save`, hold
//! the drawn entities, as Rerun's own `rerun rrd print` lists them. Needs the `rerun` command
//! (`pip install rerun-sdk==0.36.*`); without it each test says so and checks nothing, and
//! under CI fails.
#![cfg(feature = "rerun")]

use std::process::Command;

/// Entity path to the components Rerun lists for it.
fn entities(rrd: &std::path::Path) -> Option<std::collections::BTreeMap<String, String>> {
    let Some(rerun) = omicam::record::find_rerun() else {
        let why = format!("no `rerun` on the PATH ({})", omicam::record::RERUN_INSTALL_HINT);
        // A binary of its own (the `rerun` feature), so the integration tests' helper is not here.
        assert!(std::env::var_os("CI").is_none(), "{why} (CI must run this test)");
        eprintln!("SKIPPED: {why}");
        return None;
    };
    let verify = Command::new(&rerun).args(["rrd", "verify"]).arg(rrd).output().expect("rerun runs");
    assert!(verify.status.success(), "{}", String::from_utf8_lossy(&verify.stderr));
    let out = Command::new(&rerun).args(["rrd", "print"]).arg(rrd).output().expect("rerun runs");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let mut found = std::collections::BTreeMap::<String, String>::new();
    for line in text.lines().filter(|l| l.starts_with("Chunk(")) {
        let mut parts = line.split(" - ");
        let (Some(_), Some(path), Some(cols)) = (parts.next(), parts.next(), parts.next()) else { continue };
        found.entry(path.trim().to_string()).or_default().push_str(cols);
    }
    Some(found)
}

fn expect(found: &std::collections::BTreeMap<String, String>, path: &str, component: &str) {
    let cols = found.get(path).unwrap_or_else(|| panic!("no {path} in {:?}", found.keys().collect::<Vec<_>>()));
    assert!(cols.contains(component), "{path}: {cols}");
}

#[test]
fn an_export_draws_camera_field_and_stats() {
    let dir = std::env::temp_dir().join(format!("omicam-rerun-sdk-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mcap = dir.join("kidnap.mcap");
    let options = omicam::record::RecordOptions::default();
    omicam::record::record_scene("kidnap", 140..150, omicam::config::Config::default(), &mcap, options, |_, _| {})
        .expect("records");
    let rec = omicam::record::Recording::open(&mcap).expect("opens");
    let rrd = dir.join("kidnap.rrd");
    let frames = omicam::record::export_drawn(&rec, &rrd, |_, _| {}).expect("exports");
    assert_eq!(frames, 10);
    assert!(omicam::record::export_drawn(&rec, &rrd, |_, _| {}).is_err(), "never overwrites");
    let Some(found) = entities(&rrd) else { return };
    expect(&found, "/camera/image", "EncodedImage:blob");
    expect(&found, "/camera", "AnnotationContext");
    expect(&found, "/camera/masks/ball", "SegmentationImage");
    expect(&found, "/camera/masks/line", "SegmentationImage");
    expect(&found, "/camera/detections", "Boxes2D");
    expect(&found, "/field/lines", "LineStrips2D");
    expect(&found, "/field/robot", "Points2D");
    expect(&found, "/field/robot/heading", "Arrows2D");
    expect(&found, "/field/robot/uncertainty", "LineStrips2D");
    expect(&found, "/field/line_points", "Points2D");
    expect(&found, "/stats/fps", "Scalars");
    expect(&found, "/stats/cost", "Scalars");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn serve_saves_live_frames_for_rerun() {
    let dir = std::env::temp_dir().join(format!("omicam-rerun-live-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let rrd = dir.join("live.rrd");
    let bin = env!("CARGO_BIN_EXE_omicam");
    let mut child = Command::new(bin)
        .args(["serve", "--listen", "127.0.0.1:0", "--source", "synthetic:centre-still", "--fps", "10"])
        .arg("--rerun-save")
        .arg(&rrd)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("omicam starts");
    // Its address from its log; the rest of the log is drained so the server never blocks on it.
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(addr) = line.split("listening on ").nth(1) {
                let _ = tx.send(addr.trim().to_string());
            }
        }
    });
    let addr = rx.recv_timeout(std::time::Duration::from_secs(60)).expect("the server logs its address");
    // Twenty frames streamed to a watcher were twenty frames processed, and logged to Rerun.
    let watched = Command::new(bin).args(["watch", &addr, "--frames", "20", "--timeout", "60"]).output().expect("runs");
    assert!(watched.status.success(), "{}", String::from_utf8_lossy(&watched.stderr));
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let status = child.wait().expect("exits");
    assert!(status.success(), "{status:?}");
    let Some(found) = entities(&rrd) else { return };
    expect(&found, "/camera/image", "EncodedImage:blob");
    expect(&found, "/camera/masks/ball", "SegmentationImage");
    expect(&found, "/field/robot", "Points2D");
    expect(&found, "/stats/fps", "Scalars");
    let _ = std::fs::remove_dir_all(&dir);
}

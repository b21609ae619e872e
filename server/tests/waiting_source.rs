//! A source that is not there when the server starts (a camera that enumerates late, a file
//! still being copied) is waited for, not fatal; one that is there but wrong is still refused.

use std::sync::Arc;
use std::time::{Duration, Instant};

use omicam::config::Config;
use omicam::core::{ConfigStore, Core};
use omicam::source::{SourceSpec, SyntheticCamera, open_or_wait};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("omicam-waiting-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn a_file_that_appears_after_the_start_is_played_from_then_on() {
    let dir = temp_dir("appears");
    let path = dir.join("later.jpg");
    let spec: SourceSpec = format!("image:{}", path.display()).parse().expect("spec");
    let source = open_or_wait(&spec, Some(30.0)).expect("a missing file is waited for, not fatal");
    assert!(source.describe().contains("waiting for it"), "{}", source.describe());
    let core = Core::start(Arc::new(ConfigStore::new(Config::default())), source).expect("the frame loop starts");
    let frames = core.handle().frames;
    std::thread::sleep(Duration::from_millis(1500));
    assert!(frames.borrow().is_none(), "no frame while the file is missing");

    let (picture, _) = SyntheticCamera::new(30.0).render(0);
    let jpeg = omicam::jpeg::default_codec().encode(&picture, 90).expect("encodes");
    // Written whole, then renamed: the source must not catch it half written.
    std::fs::write(dir.join("later.tmp"), jpeg).expect("written");
    std::fs::rename(dir.join("later.tmp"), &path).expect("renamed");
    // A generous bound on the wait, not a speed claim: the retry is every second.
    let deadline = Instant::now() + Duration::from_secs(30);
    while frames.borrow().is_none() {
        assert!(Instant::now() < deadline, "no frame within 30 s of the file appearing");
        std::thread::sleep(Duration::from_millis(20));
    }
    let frame = frames.borrow().clone().expect("a frame");
    assert_eq!(frame.source_size, [picture.width, picture.height], "the file's picture is what was processed");
    drop(core);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_source_that_is_there_but_wrong_is_still_refused() {
    let dir = temp_dir("wrong");
    let bad = dir.join("not-a-picture.jpg");
    std::fs::write(&bad, b"this is text").expect("written");
    let spec: SourceSpec = format!("image:{}", bad.display()).parse().expect("spec");
    let err = open_or_wait(&spec, None).err().expect("a corrupt file is an error, not a wait").to_string();
    assert!(err.contains("not-a-picture.jpg"), "{err}");
    let spec: SourceSpec = "synthetic:no-such-scene".parse().expect("spec");
    assert!(open_or_wait(&spec, None).is_err(), "an unknown scene is an error");
    let _ = std::fs::remove_dir_all(&dir);
}

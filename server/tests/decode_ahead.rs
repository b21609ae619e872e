//! The frame loop on two threads decodes a file's next frames while it steps this one: each
//! published frame is still the picture of its number, in the file's order, as decoding in turn
//! gives it.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::{Duration, Instant};

use omicam::config::Config;
use omicam::core::{ConfigStore, Core};
use omicam::source::{MjpegFileSource, SyntheticCamera};

#[test]
fn frames_decoded_ahead_on_two_threads_are_published_in_the_files_order() {
    let dir = std::env::temp_dir().join(format!("omicam-decode-ahead-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut camera = SyntheticCamera::new(30.0);
    let codec = omicam::jpeg::default_codec();
    let (mut file, mut pictures) = (Vec::new(), Vec::new());
    // Frames far enough apart in the scene that each picture differs from the others.
    for n in [0, 40, 80, 120, 160] {
        let jpeg = codec.encode(&camera.render(n).0, 90).expect("encodes");
        pictures.push(codec.decode(&jpeg).expect("decodes"));
        file.extend(jpeg);
    }
    assert!(pictures.windows(2).all(|w| w[0] != w[1]), "five different pictures");
    let path = dir.join("camera.mjpg");
    std::fs::write(&path, &file).expect("written");

    let config = Config::default();
    let crop = config.vision.crop;
    let source = MjpegFileSource::open(&path, 200.0).expect("opens");
    let parallel = omicam::workers::lend(2).expect("a pool");
    let core = Core::start_with(Arc::new(ConfigStore::new(config)), Box::new(source), None, parallel).expect("starts");
    let mut frames = core.handle().frames;
    let (mut seen, deadline) = (BTreeSet::new(), Instant::now() + Duration::from_secs(20));
    while seen.len() < 40 {
        assert!(Instant::now() < deadline, "only {} frames in 20 s", seen.len());
        let Some(frame) = frames.borrow_and_update().clone() else {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        let n = frame.frame_number;
        if seen.insert(n) {
            let want = pictures[(n as usize - 1) % pictures.len()].crop(crop);
            assert!(frame.vision.view == want, "frame {n} is not picture {} of the file", (n - 1) % 5 + 1);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    drop(core);
    let _ = std::fs::remove_dir_all(&dir);
}

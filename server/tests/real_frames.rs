//! The vision on real 2020 frames with the 2020 thresholds, against OpenCV's reference results
//! (`../shared/bench/opencv_reference.py`). Needs `../shared/data/omicron-2020`; without it these
//! tests say so on stderr and, under CI, fail.

use std::path::PathBuf;

use omicam::config::Config;
use omicam::frame::CropRect;
use omicam::vision::{Detection, Vision};

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/omicron-2020");
    if p.is_dir() {
        return Some(p);
    }
    let msg = format!("shared data not found at {}: real-frame tests did not run", p.display());
    if std::env::var_os("CI").is_some() {
        panic!("{msg}");
    }
    eprintln!("SKIPPED: {msg}");
    None
}

/// The 2020 config imported from its INI, applied to an already cropped 791x711 frame.
fn config_2020(data: &std::path::Path) -> Config {
    let text = std::fs::read_to_string(data.join("config/omicam.ini")).expect("omicam.ini readable");
    let mut cfg = omicam::ini::import_ini(&text).expect("2020 ini imports");
    cfg.vision.crop = CropRect { x: 0, y: 0, width: 791, height: 711 };
    for c in &mut cfg.vision.classes {
        // The 2020 system had no minimum area and took the largest component.
        c.min_area_px = 1;
        c.max_candidates = 5;
    }
    cfg
}

fn best<'a>(dets: &'a [Detection], class: &str) -> &'a Detection {
    dets.iter().find(|d| d.class == class && d.rank == 0).unwrap_or_else(|| panic!("no {class} found"))
}

#[test]
fn frame8_matches_opencv_to_the_pixel_for_the_ball_and_yellow_goal_and_within_two_for_blue() {
    let Some(data) = shared() else { return };
    let cfg = config_2020(&data);
    let frame = omicam::source::decode_image_file(&data.join("real/frame8.jpg")).unwrap();
    assert_eq!((frame.width, frame.height), (791, 711));
    let out = Vision::new(&(&cfg.vision).into()).unwrap().process(&frame);
    let ball = best(&out.detections, "ball");
    let dist = |d: &Detection, x: f64, y: f64| (d.centroid_px[0] - x).hypot(d.centroid_px[1] - y);
    // OpenCV 5.1 reference: area 3670, centroid (591.71, 354.52).
    // Our decoder interpolates chroma as libjpeg does, so the ball comes out as OpenCV's to the
    // pixel (zune-jpeg's decode gave 3699 px, 0.1 px off).
    assert!(dist(ball, 591.71, 354.52) < 0.05, "ball at {:?}", ball.centroid_px);
    assert!((i64::from(ball.area_px) - 3670).abs() <= 2, "ball area {}", ball.area_px);
    let yellow = best(&out.detections, "yellow_goal");
    let blue = best(&out.detections, "blue_goal");
    assert!(dist(yellow, 88.47, 329.63) < 0.05, "yellow at {:?}", yellow.centroid_px);
    assert!(dist(blue, 678.17, 348.75) < 2.0, "blue at {:?}", blue.centroid_px);
}

#[test]
fn frame5_cable_is_what_the_2020_thresholds_call_the_ball_and_checks_report_it() {
    let Some(data) = shared() else { return };
    let frame = omicam::source::decode_image_file(&data.join("real/frame5.jpg")).unwrap();
    let mut cfg = config_2020(&data);
    let raw = Vision::new(&(&cfg.vision).into()).unwrap().process(&frame);
    let balls: Vec<_> = raw.detections.iter().filter(|d| d.class == "ball").collect();
    eprintln!(
        "frame5 ball candidates with no checks: {:?}",
        balls.iter().map(|d| (d.area_px, d.centroid_px, d.bbox)).collect::<Vec<_>>()
    );
    assert!(!balls.is_empty(), "the 2020 thresholds fire on frame5");
    let ball_class = cfg.vision.classes.iter_mut().find(|c| c.name == "ball").unwrap();
    ball_class.min_area_px = 12;
    ball_class.min_roundness = 0.5;
    let checked = Vision::new(&(&cfg.vision).into()).unwrap().process(&frame);
    let kept: Vec<_> = checked.detections.iter().filter(|d| d.class == "ball").collect();
    eprintln!(
        "frame5 ball candidates with min area 12 px and roundness 0.5: {:?}",
        kept.iter().map(|d| (d.area_px, d.centroid_px)).collect::<Vec<_>>()
    );
    // The largest unchecked candidate is the elongated cable; the roundness check rejects it.
    let cable = balls[0];
    assert!(cable.area_px > 1000, "the cable is the largest orange component ({} px)", cable.area_px);
    assert!(
        kept.iter()
            .all(|d| (d.centroid_px[0] - cable.centroid_px[0]).hypot(d.centroid_px[1] - cable.centroid_px[1]) > 20.0),
        "the cable at {:?} is no longer a ball candidate",
        cable.centroid_px
    );
}

#[test]
fn the_2020_frames_decoded_for_a_crop_alone_have_the_whole_decodes_pixels_in_it() {
    let Some(data) = shared() else { return };
    let mut seen = 0;
    for entry in std::fs::read_dir(data.join("real")).expect("real frames") {
        let path = entry.expect("entry").path();
        let bytes = std::fs::read(&path).expect("readable");
        let whole = omicam::jpeg::default_codec().decode(&bytes).expect("decodes");
        // The 2020 crop on the full frames; a crop off centre on the ones saved cropped.
        let crop = if whole.width == 1280 {
            CropRect { x: 248, y: 6, width: 791, height: 711 }
        } else {
            CropRect { x: 101, y: 57, width: 500, height: 401 }
        };
        let part = omicam::jpeg::decode_region(&bytes, crop).expect("decodes");
        assert_eq!(part.crop(crop).data, whole.crop(crop).data, "{}", path.display());
        seen += 1;
    }
    assert_eq!(seen, 6);
}

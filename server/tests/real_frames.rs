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
    crate::support::not_run(&msg);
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
    // Nor did it check its candidates.
    cfg.vision.checks.enabled = false;
    cfg
}

/// The 2020 config as `omicam import-ini` gives it to a user (its minimum areas, the candidate
/// checks on), on the already cropped frames.
fn imported(data: &std::path::Path) -> Config {
    let text = std::fs::read_to_string(data.join("config/omicam.ini")).expect("omicam.ini readable");
    let mut cfg = omicam::ini::import_ini(&text).expect("2020 ini imports");
    cfg.vision.crop = CropRect { x: 0, y: 0, width: 791, height: 711 };
    assert!(cfg.vision.checks.enabled, "checks are on by default");
    cfg
}

fn vision_on(data: &std::path::Path, cfg: &Config, frame: &str) -> omicam::vision::VisionOutput {
    let image = omicam::source::decode_image_file(&data.join("real").join(frame)).expect("frame decodes");
    Vision::new(&(&cfg.vision).into()).expect("compiles").process(&image)
}

#[test]
fn on_real_frames_the_checks_leave_the_real_ball_first_no_cable_as_a_ball_and_one_goal_of_each_colour() {
    let Some(data) = shared() else { return };
    let cfg = imported(&data);
    // Where the goals are in each frame (the 2020 thresholds' largest components, checked by eye).
    let goals = [
        ("frame5.jpg", [695.9, 457.6], [114.6, 487.6]),
        ("frame6.jpg", [705.3, 380.1], [100.1, 394.0]),
        ("frame8.jpg", [88.5, 329.6], [677.9, 347.7]),
    ];
    for (frame, yellow, blue) in goals {
        let out = vision_on(&data, &cfg, frame);
        let of = |class: &str| out.detections.iter().filter(|d| d.class == class).collect::<Vec<_>>();
        for (class, at) in [("yellow_goal", yellow), ("blue_goal", blue)] {
            let found = of(class);
            assert_eq!(
                found.len(),
                1,
                "{frame}: one {class}, got {:?}",
                found.iter().map(|d| d.centroid_px).collect::<Vec<_>>()
            );
            let d = found[0];
            assert!(
                (d.centroid_px[0] - at[0]).hypot(d.centroid_px[1] - at[1]) < 1.0,
                "{frame} {class} at {:?}",
                d.centroid_px
            );
        }
        let balls = of("ball");
        if frame == "frame8.jpg" {
            // The real ball, as OpenCV finds it with the 2020 thresholds.
            assert!((balls[0].centroid_px[0] - 591.71).hypot(balls[0].centroid_px[1] - 354.52) < 0.05, "{balls:?}");
            assert!(
                balls.len() <= 1,
                "frame8: only the ball, got {:?}",
                balls.iter().map(|d| d.centroid_px).collect::<Vec<_>>()
            );
        } else {
            assert!(
                balls.is_empty(),
                "{frame} has no ball, got {:?}",
                balls.iter().map(|d| d.centroid_px).collect::<Vec<_>>()
            );
        }
        // Whatever was refused says why, and nothing refused is also reported as found.
        for r in &out.rejected {
            assert!(
                !out.detections
                    .iter()
                    .any(|d| d.class == r.detection.class && d.centroid_px == r.detection.centroid_px)
            );
        }
    }
    // frame5's cable, the largest orange component, is refused for its shape.
    let out = vision_on(&data, &cfg, "frame5.jpg");
    let cable =
        out.rejected.iter().find(|r| r.detection.class == "ball" && r.detection.rank == 0).expect("cable refused");
    assert!(cable.detection.area_px > 1000, "{cable:?}");
    assert!(
        matches!(
            cable.reason,
            omicam::vision::Rejection::TooLarge
                | omicam::vision::Rejection::Elongated
                | omicam::vision::Rejection::NotSolid
        ),
        "{:?}",
        cable.reason
    );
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

//! The pipeline step is deterministic: the same config and the same inputs give the same
//! processed frames, whatever the renderer's thread count, including a config change applied
//! mid-sequence. Replay depends on this.

use std::hash::{Hash, Hasher};
use std::sync::Arc;

use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline, ProcessedFrame};
use omicam::world::{Renderer, Scene, Scratch};

const FRAMES: u64 = 100;
/// The frame from which a threshold edit is in force.
const EDIT_AT: u64 = 50;

/// Every output of a step but its timings, in a form that compares bit for bit.
fn fingerprint(f: &ProcessedFrame) -> String {
    let mut localisation = serde_json::to_value(&f.localisation).expect("serialises");
    strip_timings(&mut localisation);
    // The pixels by a hash of every byte: printing megabytes per frame would be the test's cost.
    let mut h = std::hash::DefaultHasher::new();
    for m in &f.vision.masks {
        (m.width, m.height, &m.data).hash(&mut h);
    }
    (f.vision.view.width, f.vision.view.height, &f.vision.view.data).hash(&mut h);
    format!(
        "{} {} {:?} {:?} {} {:?} {:?} pixels {:x} {localisation}",
        f.frame_number,
        f.capture_us,
        f.source_size,
        f.mirror,
        f.config_generation,
        f.vision.crop,
        f.vision.detections,
        h.finish()
    )
}

fn strip_timings(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            map.retain(|k, _| k != "time_us" && k != "solve_us");
            map.values_mut().for_each(strip_timings);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

/// `match-like` rendered on `threads` threads, as pipeline inputs with the scene's odometry.
fn inputs(scene: &Scene, threads: usize) -> Vec<FrameInput> {
    let renderer = Renderer::new(scene, threads);
    let mut scratch = Scratch::default();
    (0..FRAMES)
        .map(|n| {
            let state = scene.state(n);
            let (image, _) = renderer.render(state, &mut scratch);
            FrameInput {
                odometry: Some(state.odometry),
                imu_heading_deg: Some(state.imu_heading_deg),
                ..FrameInput::new(image, n + 1, 1_000_000 + n * 33_333)
            }
        })
        .collect()
}

/// Steps a fresh pipeline through `inputs`, with the ball's boxes narrowed from frame
/// [`EDIT_AT`]; returns each frame's fingerprint.
fn run(cfg: &Config, edited: &Config, inputs: &[FrameInput]) -> Vec<(u64, String)> {
    run_on(cfg, edited, inputs, 1)
}

/// As [`run`], the vision split over a pool of `threads`.
fn run_on(cfg: &Config, edited: &Config, inputs: &[FrameInput], threads: usize) -> Vec<(u64, String)> {
    let mut p = Pipeline::new(Arc::new(cfg.clone()), 1).expect("pipeline");
    p.set_parallel(omicam::workers::lend(threads).expect("a pool"));
    inputs
        .iter()
        .map(|input| {
            if input.frame_number == EDIT_AT {
                p.set_config(Arc::new(edited.clone()), 2).expect("the edit compiles");
            }
            let f = p.step(input);
            (f.config_generation, fingerprint(&f))
        })
        .collect()
}

#[test]
fn the_same_inputs_give_the_same_frames_on_one_or_two_threads_across_a_config_change() {
    let scene = Scene::load("match-like").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let mut edited = cfg.clone();
    edited.vision.classes[0].boxes[0].max[0] -= 5.0;
    let one = inputs(&scene, 1);
    let two = inputs(&scene, 2);
    assert!(
        one.iter().zip(&two).all(|(a, b)| a.image == b.image),
        "the renderer gives the same bytes on 1 and 2 threads"
    );
    let a = run(&cfg, &edited, &one);
    let b = run(&cfg, &edited, &two);
    let again = run(&cfg, &edited, &one);
    for (n, ((a, b), c)) in a.iter().zip(&b).zip(&again).enumerate() {
        assert_eq!(a, b, "frame {}: 1 vs 2 render threads", n + 1);
        assert_eq!(a, c, "frame {}: a second run", n + 1);
    }
    // The runs localised and the edit took effect: the fingerprints carry real content.
    assert!(a.iter().filter(|(_, f)| f.contains("\"pose\":{")).count() > 90, "localised in most frames");
    assert!(a.iter().all(|(g, _)| *g == 1 || *g == 2), "generations 1 and 2 only");
    assert_eq!(a.iter().position(|(g, _)| *g == 2), Some(EDIT_AT as usize - 1), "the edit from frame {EDIT_AT}");
}

#[test]
fn the_vision_split_over_two_or_three_threads_gives_the_same_frames_bit_for_bit() {
    let scene = Scene::load("match-like").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    // A class with a downscale, so a second group of tables runs on the half-size image too.
    cfg.vision.classes[1].downscale = 0.5;
    let mut edited = cfg.clone();
    edited.vision.classes[0].boxes[0].max[0] -= 5.0;
    let frames = inputs(&scene, 2);
    let one = run_on(&cfg, &edited, &frames, 1);
    for threads in [2, 3] {
        let split = run_on(&cfg, &edited, &frames, threads);
        for (n, (a, b)) in one.iter().zip(&split).enumerate() {
            assert_eq!(a, b, "frame {}: 1 vs {threads} vision threads", n + 1);
        }
    }
    assert!(one.iter().filter(|(_, f)| f.contains("\"pose\":{")).count() > 90, "localised in most frames");
}

#[test]
fn the_crop_read_in_place_gives_what_the_same_crop_copied_out_first_gives() {
    let scene = Scene::load("match-like").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    cfg.localisation.enabled = false;
    cfg.vision.classes[1].downscale = 0.5;
    let frames = inputs(&scene, 2);
    let crop = cfg.vision.crop;
    for flips in [(false, false), (true, false), (true, true)] {
        let mut cfg = cfg.clone();
        (cfg.vision.flip_horizontal, cfg.vision.flip_vertical) = flips;
        // The oracle: the crop copied out of the frame first, then processed whole.
        let mut whole = cfg.clone();
        whole.vision.crop = omicam::frame::CropRect { x: 0, y: 0, ..crop };
        let mut shared = Pipeline::new(Arc::new(cfg), 1).expect("pipeline");
        shared.set_parallel(omicam::workers::lend(2).expect("a pool"));
        let mut copied = Pipeline::new(Arc::new(whole), 1).expect("pipeline");
        for input in frames.iter().step_by(10) {
            let a = shared.step(input);
            let b = copied.step(&FrameInput::new(input.image.crop(crop), input.frame_number, input.capture_us));
            let n = input.frame_number;
            assert!(a.vision.view == b.vision.view, "{flips:?} frame {n}: the view");
            assert!(a.vision.masks == b.vision.masks, "{flips:?} frame {n}: the masks");
            assert_eq!(a.vision.detections, b.vision.detections, "{flips:?} frame {n}: the detections");
            assert!(!a.vision.detections.is_empty(), "{flips:?} frame {n}: something was found");
        }
    }
}

#[test]
fn an_edited_pipeline_that_reuses_unchanged_colour_tables_matches_a_fresh_compile() {
    let scene = Scene::load("match-like").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let input = &inputs(&scene, 1)[10];
    // One class edited (its table is recompiled), the mirror moved (no table depends on it):
    // every other class's table is carried over.
    let mut edited = cfg.clone();
    edited.vision.classes[1].boxes[0].min[1] += 10.0;
    edited.vision.mirror_radius_px -= 12.0;
    edited.vision.robot_mask_radius_px += 4.0;
    let mut p = Pipeline::new(Arc::new(cfg.clone()), 1).expect("pipeline");
    p.step(input);
    p.set_config(Arc::new(edited.clone()), 2).expect("the edit compiles");
    let reused = p.step(input);
    let mut fresh = Pipeline::new(Arc::new(edited), 2).expect("pipeline");
    let compiled = fresh.step(input);
    assert_eq!(reused.vision.masks, compiled.vision.masks, "the same masks");
    assert_eq!(reused.vision.detections, compiled.vision.detections, "the same detections");
    assert_ne!(p.step(input).vision.masks, Pipeline::new(Arc::new(cfg), 1).expect("p").step(input).vision.masks);
}

#[test]
fn a_renamed_line_class_with_its_role_still_localises() {
    let text = omicam::config::DEFAULT_CONFIG_TOML
        .replacen("name = \"line\"", "name = \"field_lines\"", 1)
        .replace("\"line\"]", "\"field_lines\"]");
    let mut cfg = Config::from_toml_str(&text, "renamed.toml").expect("valid with the role written out");
    assert!(cfg.class_id("line").is_none());
    let scene = Scene::load("centre-still").expect("scene");
    scene.spec.camera.apply_to(&mut cfg.vision);
    let (image, _) = Renderer::new(&scene, 1).render(scene.state(0), &mut Scratch::default());
    let mut p = Pipeline::with_field(Arc::new(cfg), 1, scene.field.clone()).expect("pipeline");
    let f = p.step(&FrameInput::new(image, 1, 0));
    let step = f.localisation.expect("the localiser runs");
    assert!(step.fix.points.len() >= 12, "line points from `field_lines`: {}", step.fix.points.len());
    let pose = step.pose.expect("a pose");
    let truth = scene.state(0).pose;
    assert!((pose.x_cm - truth.x_cm).hypot(pose.y_cm - truth.y_cm) < 2.0, "{pose:?} vs {truth:?}");
}

#[test]
fn moving_the_line_role_to_another_class_rebuilds_the_localiser() {
    let scene = Scene::load("centre-still").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let (image, _) = Renderer::new(&scene, 1).render(scene.state(0), &mut Scratch::default());
    let input = FrameInput::new(image, 1, 0);
    let mut p = Pipeline::with_field(Arc::new(cfg.clone()), 1, scene.field.clone()).expect("pipeline");
    let points = |f: &ProcessedFrame| f.localisation.as_ref().map_or(0, |l| l.fix.points.len());
    let on_lines = points(&p.step(&input));
    assert!(on_lines >= 12, "{on_lines} line points");
    // Same names, the roles swapped: the localiser now reads the blue goal's mask.
    use omicam::config::ClassRole;
    cfg.vision.classes[3].role = Some(ClassRole::Other);
    cfg.vision.classes[2].role = Some(ClassRole::Line);
    p.set_config(Arc::new(cfg), 2).expect("compiles");
    let on_goal = points(&p.step(&FrameInput { frame_number: 2, ..input }));
    assert!(on_goal < on_lines / 2, "line points now come from the blue goal's mask: {on_goal} vs {on_lines}");
}

/// `match-like` as a camera sends it: JPEGs at quality 90, kept with their bytes, decoded for
/// `region` alone (`None`: whole) as the frame loop's decodes are.
fn jpeg_inputs(scene: &Scene, region: Option<omicam::frame::CropRect>) -> Vec<FrameInput> {
    inputs(scene, 2)
        .into_iter()
        .map(|input| {
            let bytes = omicam::jpeg::default_codec().encode(&input.image, 90).expect("encodes");
            let image = match region {
                Some(r) => omicam::jpeg::decode_region(&bytes, r),
                None => omicam::jpeg::default_codec().decode(&bytes),
            }
            .expect("decodes");
            FrameInput {
                encoded: Some(omicam::frame::EncodedImage {
                    format: omicam::frame::ImageFormat::Jpeg,
                    bytes: bytes.into(),
                }),
                decoded: region,
                ..FrameInput { image: Arc::new(image), ..input }
            }
        })
        .collect()
}

#[test]
fn decoding_the_crop_alone_gives_the_frames_a_whole_decode_gives_across_a_crop_edit() {
    let scene = Scene::load("match-like").expect("scene");
    let cfg = Config::default();
    // From frame 50 the crop is wider and taller than the one the frames were decoded for, as
    // after an edit with frames decoded ahead, or a held frame re-run: those are decoded again.
    let mut edited = cfg.clone();
    let c = cfg.vision.crop;
    edited.vision.crop = omicam::frame::CropRect { x: c.x - 40, y: 0, width: c.width + 80, height: 720 };
    edited.vision.mirror_centre_px = [cfg.vision.mirror_centre_px[0] + 40.0, cfg.vision.mirror_centre_px[1] + 6.0];
    let whole = run(&cfg, &edited, &jpeg_inputs(&scene, None));
    let part = run(&cfg, &edited, &jpeg_inputs(&scene, Some(c)));
    assert_eq!(whole.len(), FRAMES as usize);
    for (w, p) in whole.iter().zip(&part) {
        assert_eq!(w, p);
    }
    // The region decode did leave the frame black outside the crop, so the test saw both paths.
    let first = &jpeg_inputs(&scene, Some(c))[0];
    assert_eq!(first.image.pixel(c.x - 1, 300), [0; 3]);
}

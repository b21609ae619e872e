//! Any config that validation accepts runs: random values within every documented range, put
//! through the whole pipeline (vision, localisation, obstacles) on a rendered frame and edited
//! live on top of the previous one, never panic the step.

use std::sync::{Arc, OnceLock};

use omicam::config::Config;
use omicam::core::{FrameInput, Pipeline};
use omicam::frame::RgbImage;
use omicam::world::{Renderer, Scene, Scratch};
use proptest::prelude::*;

fn frame() -> &'static RgbImage {
    static FRAME: OnceLock<RgbImage> = OnceLock::new();
    FRAME.get_or_init(|| {
        let scene = Scene::load("match-like").expect("scene");
        Renderer::new(&scene, 1).render(scene.state(30), &mut Scratch::default()).0
    })
}

/// Values for the keys whose extremes used to stop the frame loop, each across its whole range.
#[derive(Debug, Clone)]
struct Knobs {
    radius_share: f64,
    centre: [f64; 2],
    mask_share: f64,
    downscale: f64,
    merge_share: f64,
    max_candidates: u32,
    min_area_px: u32,
    camera_height_cm: Option<f64>,
    max_distance_cm: f64,
    max_run_cm: f64,
    rays: u32,
    obstacle_rays: u32,
}

fn knobs() -> impl Strategy<Value = Knobs> {
    (
        (1e-3f64..=1.0, [0.0f64..=1.0, 0.0f64..=1.0], 0.0f64..0.999, 0.05f64..=1.0, 0.0f64..=1.0),
        (1u32..=64, 0u32..200_000, proptest::option::of(1.0f64..=500.0)),
        (1e-3f64..=2500.0, 1e-3f64..=2500.0, 4u32..=1024, 4u32..=1024),
    )
        .prop_map(
            |(
                (radius_share, centre, mask_share, downscale, merge_share),
                (max_candidates, min_area_px, camera_height_cm),
                (max_distance_cm, max_run_cm, rays, obstacle_rays),
            )| Knobs {
                radius_share,
                centre,
                mask_share,
                downscale,
                merge_share,
                max_candidates,
                min_area_px,
                camera_height_cm,
                max_distance_cm,
                max_run_cm,
                rays,
                obstacle_rays,
            },
        )
}

fn config(k: &Knobs) -> Config {
    let mut c = Config::default();
    let v = &mut c.vision;
    let (w, h) = (f64::from(v.crop.width), f64::from(v.crop.height));
    let diagonal = w.hypot(h);
    v.mirror_radius_px = (k.radius_share * diagonal).max(1e-3);
    v.mirror_centre_px = [k.centre[0] * w, k.centre[1] * h];
    v.robot_mask_radius_px = k.mask_share * v.mirror_radius_px;
    v.camera_height_cm = k.camera_height_cm;
    for class in &mut v.classes {
        class.downscale = k.downscale;
        class.merge_within_px = k.merge_share * diagonal;
        class.max_candidates = k.max_candidates;
        class.min_area_px = k.min_area_px;
        if let Some(h) = k.camera_height_cm {
            class.height_cm = class.height_cm.min(h * 0.5);
        }
    }
    c.localisation.max_distance_cm = k.max_distance_cm;
    c.localisation.max_run_cm = k.max_run_cm;
    c.localisation.rays = k.rays;
    c.localisation.obstacle_rays = k.obstacle_rays;
    c
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn every_accepted_config_runs_the_whole_step(a in knobs(), b in knobs()) {
        let (ca, cb) = (config(&a), config(&b));
        let problems = ca.validate();
        prop_assume!(problems.is_empty() && cb.validate().is_empty());
        let mut p = Pipeline::new(Arc::new(ca), 1).expect("an accepted config builds");
        let input = FrameInput::new(frame().clone(), 1, 0);
        p.step(&input);
        // The same frame again after a live edit to another accepted config.
        p.set_config(Arc::new(cb), 2).expect("an accepted config is put in force");
        let out = p.step(&FrameInput { frame_number: 2, ..input });
        prop_assert_eq!(out.config_generation, 2);
    }
}

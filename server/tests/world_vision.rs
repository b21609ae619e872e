//! The vision pipeline on rendered frames of the synthetic world, scored against its ground
//! truth: what a user relies on when they trust a distance the robot reports.

use omicam::config::Config;
use omicam::coords::Pose;
use omicam::vision::Vision;
use omicam::world::{self, Renderer, Scene, Scratch};

fn crop_offset(cfg: &Config) -> [f64; 2] {
    [f64::from(cfg.vision.crop.x), f64::from(cfg.vision.crop.y)]
}

fn crop_rect(cfg: &Config) -> [u32; 4] {
    let c = cfg.vision.crop;
    [c.x, c.y, c.width, c.height]
}

/// A scene, its renderer and the default vision, as each test starts.
fn rig(scene: &str) -> (Scene, Renderer, Config, Vision) {
    let scene = Scene::load(scene).expect("scene");
    let renderer = Renderer::new(&scene, 2);
    let cfg = Config::default();
    let vision = Vision::new(&(&cfg.vision).into()).expect("vision");
    (scene, renderer, cfg, vision)
}

#[test]
fn ball_distance_is_within_2cm_or_2_percent_up_to_150cm() {
    let (scene, renderer, cfg, mut vision) = rig("centre-still");
    let mut scratch = Scratch::default();
    let off = crop_offset(&cfg);
    let crop = crop_rect(&cfg);
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    // From near one corner, every placement stays on the field up to 150 cm.
    let robot = [-80.0, -50.0];
    for (i, d) in [15.0, 20.0, 30.0, 45.0, 60.0, 80.0, 100.0, 125.0, 150.0].into_iter().enumerate() {
        for (j, field_angle) in [0.0f64, 15.0, 30.0, 45.0, 60.0].into_iter().enumerate() {
            let heading = 37.0 * i as f64 + 71.0 * j as f64;
            let mut state = scene.state_at_pose(Pose { x_cm: robot[0], y_cm: robot[1], heading_deg: heading });
            let a = field_angle.to_radians();
            state.ball = Some([robot[0] + d * a.cos(), robot[1] + d * a.sin()]);
            let bearing = field_angle - heading;
            let (img, truth) = renderer.render(&state, &mut scratch);
            let t = truth.object("ball").expect("ball truth");
            let px = t.centroid_px.expect("ball in view");
            // Part of a ball beyond the crop is not in the image vision gets.
            if !t.within(crop) {
                continue;
            }
            let out = vision.process(&img);
            let ball = out
                .detections
                .iter()
                .find(|det| det.class == "ball" && det.rank == 0)
                .unwrap_or_else(|| panic!("no ball at {d} cm, {bearing}°; refused: {:?}", out.rejected));
            let got = [ball.centroid_px[0] + off[0], ball.centroid_px[1] + off[1]];
            assert!((got[0] - px[0]).hypot(got[1] - px[1]) < 1.0, "{d} cm {bearing}°: {got:?} vs truth {px:?}");
            let err = (ball.distance_cm - t.distance_cm).abs();
            assert!(err <= 2.0f64.max(0.02 * d), "{d} cm {bearing}°: vision {:.2} cm", ball.distance_cm);
            let bearing_err = (ball.bearing_deg - t.bearing_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(bearing_err.abs() < 1.0, "{d} cm {bearing}°: bearing {}", ball.bearing_deg);
            worst = worst.max(err / d);
            checked += 1;
        }
    }
    eprintln!("{checked} ball placements, worst distance error {:.2} %", 100.0 * worst);
    assert!(checked >= 40, "only {checked} placements inside the crop");
}

#[test]
fn goal_blobs_sit_where_the_truth_says_along_a_lap() {
    let (scene, renderer, cfg, mut vision) = rig("lap");
    let mut scratch = Scratch::default();
    let off = crop_offset(&cfg);
    let crop = crop_rect(&cfg);
    let mut checked = 0;
    for n in (0..scene.len()).step_by(40) {
        let (img, truth) = renderer.render(scene.state(n), &mut scratch);
        let out = vision.process(&img);
        for class in ["yellow_goal", "blue_goal"] {
            let t = truth.object(class).expect("goal truth");
            // A goal seen edge-on or cut by the mirror's edge is a sliver; score clear views.
            let clear = t.pixels >= 300 && t.visible_fraction > 0.95 && t.within(crop);
            let Some(px) = t.centroid_px.filter(|_| clear) else { continue };
            let det = out
                .detections
                .iter()
                .find(|d| d.class == class && d.rank == 0)
                .unwrap_or_else(|| panic!("frame {n}: {class} not found ({} px in truth)", t.pixels));
            let got = [det.centroid_px[0] + off[0], det.centroid_px[1] + off[1]];
            assert!((got[0] - px[0]).hypot(got[1] - px[1]) < 3.0, "frame {n} {class}: {got:?} vs {px:?}");
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} clear goal views");
}

#[test]
fn true_line_points_fall_on_the_rendered_line_mask() {
    let (scene, renderer, cfg, mut vision) = rig("centre-still");
    let line = cfg.class_id("line").expect("line class") as usize;
    let off = crop_offset(&cfg);
    for pose in [Pose { x_cm: 0.0, y_cm: 0.0, heading_deg: 0.0 }, Pose { x_cm: 55.0, y_cm: -30.0, heading_deg: 133.0 }]
    {
        let state = scene.state_at_pose(pose);
        let (img, truth) = renderer.render(&state, &mut Scratch::default());
        let mask = &vision.process(&img).masks[line];
        let points = world::line_points(renderer.field(), renderer.camera(), &truth.pose, 64);
        let near: Vec<_> = points.iter().filter(|p| p.distance_cm <= 120.0).collect();
        assert!(near.len() >= 40, "{pose:?}: only {} line points", near.len());
        let hits = near
            .iter()
            .filter(|p| {
                let Some(px) = renderer.camera().project([p.robot_xy_cm[0], p.robot_xy_cm[1], 0.0]) else {
                    return false;
                };
                let (cx, cy) = ((px[0] - off[0]).round() as i64, (px[1] - off[1]).round() as i64);
                (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (x, y) = (cx + dx, cy + dy);
                        x >= 0
                            && y >= 0
                            && (x as u32) < mask.width
                            && (y as u32) < mask.height
                            && mask.data[y as usize * mask.width as usize + x as usize] != 0
                    })
                })
            })
            .count();
        assert!(hits * 100 >= near.len() * 95, "{pose:?}: {hits} of {} true line points on the mask", near.len());
    }
}

#[test]
fn rendering_is_identical_on_one_thread_and_many() {
    let scene = Scene::load("match-like").expect("scene");
    let one = Renderer::new(&scene, 1);
    let many = Renderer::new(&scene, 3);
    for n in [0, 613, 1207] {
        let (a, ta) = one.render(scene.state(n), &mut Scratch::default());
        let (b, tb) = many.render(scene.state(n), &mut Scratch::default());
        assert!(a == b, "frame {n} differs between thread counts");
        assert_eq!(ta, tb);
    }
}

#[test]
fn flipped_cameras_and_sampled_classes_find_the_same_ball() {
    let scene = Scene::load("centre-still").expect("scene");
    let renderer = Renderer::new(&scene, 2);
    let (img, _) = renderer.render(scene.state(0), &mut Scratch::default());
    let mut cfg = Config::default();
    let view = Vision::new(&(&cfg.vision).into()).expect("vision").process(&img).view;
    // Work on the crop itself from here on.
    cfg.vision.crop = omicam::frame::CropRect { x: 0, y: 0, width: view.width, height: view.height };
    let ball = |cfg: &Config, image: &omicam::frame::RgbImage| {
        let out = Vision::new(&(&cfg.vision).into()).expect("vision").process(image);
        out.detections.into_iter().find(|d| d.class == "ball" && d.rank == 0).expect("ball")
    };
    let plain = ball(&cfg, &view);
    // A camera that delivers the image mirrored, undone by the config.
    let mut mirrored = view.clone();
    mirrored.flip(true, false);
    let mut flip_cfg = cfg.clone();
    flip_cfg.vision.flip_horizontal = true;
    let flipped = ball(&flip_cfg, &mirrored);
    assert_eq!(plain.area_px, flipped.area_px);
    assert!((plain.centroid_px[0] - flipped.centroid_px[0]).abs() < 1e-9);
    assert!((plain.distance_cm - flipped.distance_cm).abs() < 1e-9);
    // The ball class grown from two painted samples instead of a box.
    let mut sampled = cfg.clone();
    let class = sampled.vision.classes.iter_mut().find(|c| c.name == "ball").expect("ball class");
    class.boxes.clear();
    class.samples = vec![[255, 105, 20], [200, 80, 15]];
    class.sample_radius = 30.0;
    assert!(sampled.validate().is_empty(), "{:?}", sampled.validate());
    let from_samples = ball(&sampled, &view);
    assert!(
        (from_samples.centroid_px[0] - plain.centroid_px[0]).hypot(from_samples.centroid_px[1] - plain.centroid_px[1])
            < 1.0
    );
    assert!(from_samples.area_px * 10 > plain.area_px * 9, "{} vs {}", from_samples.area_px, plain.area_px);
}

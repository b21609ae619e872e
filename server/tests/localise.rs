//! The localiser on rendered frames of the synthetic world, scored against the true pose.

use omicam::config::Config;
use omicam::coords::Pose;
use omicam::localise::{self, Localiser, Status};
use omicam::vision::Vision;
use omicam::world::{Renderer, Scene, Scratch};

struct Rig {
    scene: Scene,
    renderer: Renderer,
    vision: Vision,
    localiser: Localiser,
}

fn rig(scene: &str) -> Rig {
    let scene = Scene::load(scene).expect("scene");
    let renderer = Renderer::new(&scene, 2);
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let vision = Vision::new(&(&cfg.vision).into()).expect("vision");
    let localiser = Localiser::new(scene.field.clone(), &(&cfg.vision).into());
    Rig { scene, renderer, vision, localiser }
}

/// A rig with the tracker the server runs, on the default localisation settings.
fn tracking(scene: &str) -> (Rig, omicam::localise::Tracker, Config) {
    let r = rig(scene);
    let mut cfg = Config::default();
    r.scene.spec.camera.apply_to(&mut cfg.vision);
    let tracker =
        omicam::localise::Tracker::new(r.scene.field.clone(), &(&cfg.vision).into(), &(&cfg.localisation).into());
    (r, tracker, cfg)
}

fn heading_err(a: f64, b: f64) -> f64 {
    ((a - b + 540.0).rem_euclid(360.0) - 180.0).abs()
}

#[test]
fn refines_a_rough_estimate_to_the_true_pose() {
    let mut r = rig("centre-still");
    for truth in [
        Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 },
        Pose { x_cm: -60.0, y_cm: 35.0, heading_deg: -120.0 },
        Pose { x_cm: 75.0, y_cm: 10.0, heading_deg: 170.0 },
    ] {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let out = r.vision.process(&img);
        let estimate = Pose { x_cm: truth.x_cm + 12.0, y_cm: truth.y_cm - 9.0, heading_deg: truth.heading_deg + 8.0 };
        let fix = r.localiser.locate(&out, Some(estimate), None);
        let s = fix.solution.expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        assert_eq!(fix.status, Status::Tracking, "{truth:?}: {s:?}");
        assert!(err < 2.0 && heading_err(s.pose.heading_deg, truth.heading_deg) < 1.0, "{truth:?}: {s:?}");
    }
}

#[test]
fn finds_the_pose_with_no_estimate_and_the_goals_break_the_symmetry() {
    let mut r = rig("centre-still");
    for truth in
        [Pose { x_cm: 40.0, y_cm: 25.0, heading_deg: 200.0 }, Pose { x_cm: -50.0, y_cm: -30.0, heading_deg: 15.0 }]
    {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let out = r.vision.process(&img);
        let fix = r.localiser.locate(&out, None, None);
        let s = fix.solution.expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        assert!(err < 3.0 && heading_err(s.pose.heading_deg, truth.heading_deg) < 2.0, "{truth:?}: {s:?}");
        assert_eq!(fix.method, omicam::localise::FixMethod::Search);
    }
}

#[test]
fn a_blank_line_mask_is_reported_lost() {
    let mut r = rig("centre-still");
    let (img, _) = r.renderer.render(r.scene.state(0), &mut Scratch::default());
    let mut out = r.vision.process(&img);
    for m in &mut out.masks {
        m.data.fill(0);
    }
    let fix = r.localiser.locate(&out, Some(Pose::default()), None);
    assert_eq!(fix.status, Status::Lost);
    assert!(fix.solution.is_none());
}

#[test]
fn tracks_a_lap_with_odometry_as_the_estimate() {
    let mut r = rig("lap");
    let mut estimate = r.scene.state(0).pose;
    let mut errors = Vec::new();
    for n in 0..90 {
        let state = r.scene.state(n).clone();
        // Dead reckoning from the last fix with what odometry reported.
        let o = state.odometry;
        let moved = estimate.field_from_robot([o.forward_cm, o.left_cm]);
        estimate = Pose { x_cm: moved[0], y_cm: moved[1], heading_deg: estimate.heading_deg + o.heading_deg };
        let (img, _) = r.renderer.render(&state, &mut Scratch::default());
        let fix = r.localiser.locate(&r.vision.process(&img), Some(estimate), None);
        let s = fix.solution.expect("a solution");
        estimate = s.pose;
        errors.push((s.pose.x_cm - state.pose.x_cm).hypot(s.pose.y_cm - state.pose.y_cm));
    }
    errors.sort_by(f64::total_cmp);
    let (median, max) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    assert!(median < 1.5 && max < 10.0, "median {median:.2} cm, max {max:.2} cm");
}

#[test]
fn the_2020_parity_method_localises_a_rendered_frame_near_its_start() {
    let mut r = rig("centre-still");
    let truth = Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 };
    let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
    let out = r.vision.process(&img);
    let mut cfg = Config::default();
    r.scene.spec.camera.apply_to(&mut cfg.vision);
    let mask = &out.masks[cfg.class_id("line").expect("line") as usize];
    let v = &cfg.vision;
    let observed = localise::observed_rays(mask, v.mirror_centre_px, v.mirror_radius_px, &v.dewarp, truth.heading_deg);
    assert!(observed.iter().filter(|&&l| l > 0.0).count() > 40);
    let grid = omicam::field::FieldGrid::rasterise(&r.scene.field, 1);
    let start = Pose { x_cm: 36.0, y_cm: -14.0, heading_deg: truth.heading_deg };
    let fixed = localise::ParityConfig { fix_zero_cells: true, ..localise::ParityConfig::default() };
    let s = localise::Parity2020::new(grid, fixed).solve(&observed, Some(start), truth.heading_deg);
    assert!((s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm) < 3.0, "{s:?}");
    assert!(s.evaluations > 3);
}

#[test]
fn obstacles_are_found_where_the_other_robots_stand() {
    // Every 4 s of the match-like scene: three robots (dark, white, red), a hand, worn lines
    // with dark marks; obstacles are sought at the true pose.
    let mut r = rig("match-like");
    let (mut found, mut expected, mut false_positives) = (0, 0, Vec::new());
    let near = |p: [f64; 2], q: [f64; 2], tol: f64| (p[0] - q[0]).hypot(p[1] - q[1]) < tol;
    for n in (0..1800).step_by(60) {
        let state = r.scene.state(n).clone();
        let (img, truth) = r.renderer.render(&state, &mut Scratch::default());
        let out = r.vision.process(&img);
        let (_, obstacles) = r.localiser.obstacles(&out, state.pose);
        // Robots in range that are not mostly hidden behind another robot or a hand.
        for robot in truth.objects.iter().filter(|o| o.class == "robot") {
            if (25.0..=110.0).contains(&robot.distance_cm) && robot.visible_fraction > 0.6 {
                expected += 1;
                let tol = 15.0f64.max(0.15 * robot.distance_cm);
                found += usize::from(obstacles.iter().any(|o| near(o.field_xy_cm, robot.field_xy_cm, tol)));
            }
        }
        for o in &obstacles {
            let explained = truth
                .objects
                .iter()
                .filter(|t| t.class == "robot" || t.class == "hand")
                .any(|t| near(o.field_xy_cm, t.field_xy_cm, 30.0));
            if !explained {
                false_positives.push((n, *o));
            }
        }
    }
    eprintln!("obstacles: {found} of {expected} visible robots found, {} unexplained", false_positives.len());
    assert!(expected >= 40, "the scene keeps robots in view ({expected})");
    assert!(found * 20 >= expected * 19, "found {found} of {expected} visible robots");
    assert!(false_positives.len() <= 1, "obstacles where nothing stands: {false_positives:?}");
}

#[test]
fn the_tracker_recovers_from_a_kidnap_and_reports_lost_when_blind() {
    use omicam::localise::{Motion, TrackStatus};
    let (Rig { scene, renderer, mut vision, .. }, mut tracker, cfg) = tracking("kidnap");
    let kidnap = scene.spec.kidnap[0].frame;
    tracker.set_pose(scene.state(kidnap - 10).pose);
    let mut recovered = None;
    for n in kidnap - 10..kidnap + 15 {
        let state = scene.state(n).clone();
        let (img, _) = renderer.render(&state, &mut Scratch::default());
        let motion = Motion { odometry: Some(state.odometry), imu_heading_deg: Some(state.imu_heading_deg) };
        let step = tracker.step(&vision.process(&img), &motion);
        let err = step.pose.map_or(f64::INFINITY, |p| (p.x_cm - state.pose.x_cm).hypot(p.y_cm - state.pose.y_cm));
        if n == kidnap - 10 {
            assert_eq!(step.status, TrackStatus::Relocalised, "placing the robot restarts the track");
        }
        if n < kidnap {
            assert!(err < 2.0, "frame {n}: {err:.2} cm before the kidnap");
        } else if recovered.is_none() && err < 3.0 && step.status != TrackStatus::Lost {
            recovered = Some(n - kidnap);
        }
    }
    let recovered = recovered.expect("recovers from the kidnap");
    assert!(recovered <= 1, "recovered {recovered} frames after the kidnap, not within one");
    // Blind (blank masks): coasts on odometry, then says it is lost and gives no pose.
    let state = scene.state(kidnap + 15).clone();
    let (img, _) = renderer.render(&state, &mut Scratch::default());
    let mut out = vision.process(&img);
    for m in &mut out.masks {
        m.data.fill(0);
    }
    let mut statuses = Vec::new();
    for _ in 0..=cfg.localisation.coast_frames + 1 {
        statuses.push(tracker.step(&out, &Motion::default()));
    }
    assert_eq!(statuses[0].status, TrackStatus::Tracking, "one blind frame coasts");
    let last = statuses.last().expect("steps");
    assert_eq!(last.status, TrackStatus::Lost);
    assert!(last.pose.is_none());
}

/// The nearest point, seen from `robot`, where a goal's coloured inside meets the floor: 2D
/// rays against the goal's wall boxes (as the renderer builds them), keeping the first hit of
/// each ray when it lands on an inside face.
fn nearest_inside_floor_cm(goal: &omicam::field::Goal, robot: [f64; 2]) -> f64 {
    let o = goal.outward();
    let (m, d, w, hw) = (goal.mouth_x_cm, goal.depth_cm, goal.wall_cm, goal.width_cm / 2.0);
    let xs = |a: f64, b: f64| if o > 0.0 { (a, b) } else { (-b, -a) };
    let (bx0, bx1) = xs(m.abs() + d, m.abs() + d + w);
    let (sx0, sx1) = xs(m.abs(), m.abs() + d + w);
    // (min, max, inside normal)
    let boxes = [
        ([bx0, -hw - w], [bx1, hw + w], [-o, 0.0]),
        ([sx0, hw], [sx1, hw + w], [0.0, -1.0]),
        ([sx0, -hw - w], [sx1, -hw], [0.0, 1.0]),
    ];
    let mut best = f64::INFINITY;
    for k in 0..36_000 {
        let a = (f64::from(k) * 0.01).to_radians();
        let u = [a.cos(), a.sin()];
        // Slab method: the entry distance and the normal of the face entered.
        let hit = boxes
            .iter()
            .filter_map(|(lo, hi, inside)| {
                let mut t_in = (f64::NEG_INFINITY, [0.0, 0.0]);
                let mut t_out = f64::INFINITY;
                for ax in 0..2 {
                    if u[ax].abs() < 1e-12 {
                        if robot[ax] < lo[ax] || robot[ax] > hi[ax] {
                            return None;
                        }
                        continue;
                    }
                    let (t0, t1) = ((lo[ax] - robot[ax]) / u[ax], (hi[ax] - robot[ax]) / u[ax]);
                    let (near, far, sign) = if t0 < t1 { (t0, t1, -1.0) } else { (t1, t0, 1.0) };
                    if near > t_in.0 {
                        let mut n = [0.0, 0.0];
                        n[ax] = sign;
                        t_in = (near, n);
                    }
                    t_out = t_out.min(far);
                }
                (t_in.0 <= t_out && t_in.0 > 0.0).then_some((t_in.0, t_in.1 == *inside))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((t, true)) = hit {
            best = best.min(t);
        }
    }
    best
}

#[test]
fn a_goal_is_placed_where_it_meets_the_floor_not_at_its_centroid() {
    let mut r = rig("centre-still");
    let field = r.scene.field.clone();
    let mut checked = 0;
    for truth in [
        Pose { x_cm: 40.0, y_cm: 0.0, heading_deg: 0.0 },
        Pose { x_cm: 0.0, y_cm: 20.0, heading_deg: 90.0 },
        Pose { x_cm: -50.0, y_cm: -30.0, heading_deg: 15.0 },
        Pose { x_cm: 60.0, y_cm: 40.0, heading_deg: -150.0 },
    ] {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let out = r.vision.process(&img);
        for goal in &field.goals {
            let Some(d) = out.detections.iter().find(|d| d.rank == 0 && d.class == goal.colour.class_name()) else {
                continue;
            };
            let expected = nearest_inside_floor_cm(goal, [truth.x_cm, truth.y_cm]);
            assert!(
                (d.distance_cm - expected).abs() <= 0.02 * expected + 1.5,
                "{truth:?} {}: {:.1} cm, where it meets the floor {expected:.1} cm",
                d.class,
                d.distance_cm
            );
            checked += 1;
        }
    }
    assert!(checked >= 6, "only {checked} goals seen");
}

#[test]
fn with_goals_in_view_the_search_starts_from_the_pose_they_imply() {
    let mut r = rig("centre-still");
    let truth = Pose { x_cm: -35.0, y_cm: 45.0, heading_deg: 120.0 };
    let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
    let out = r.vision.process(&img);
    let fix = r.localiser.locate(&out, None, None);
    let guess = fix.goal_estimate.expect("both goals seen give a pose");
    assert!((guess.x_cm - truth.x_cm).hypot(guess.y_cm - truth.y_cm) < 20.0, "goals' pose {guess:?}");
    let s = fix.solution.expect("a solution");
    assert!((s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm) < 1.0, "{s:?}");
    assert!(heading_err(s.pose.heading_deg, truth.heading_deg) < 1.0, "{s:?}");
}

#[test]
fn with_no_goal_in_view_the_imu_heading_breaks_the_symmetry() {
    let mut r = rig("centre-still");
    for truth in
        [Pose { x_cm: 45.0, y_cm: 30.0, heading_deg: 160.0 }, Pose { x_cm: -20.0, y_cm: -50.0, heading_deg: -70.0 }]
    {
        let (img, _) = r.renderer.render(&r.scene.state_at_pose(truth), &mut Scratch::default());
        let mut out = r.vision.process(&img);
        // Goals hidden (robots in front of them, or a field without goal colours).
        out.detections.clear();
        let fix = r.localiser.locate(&out, None, Some(truth.heading_deg + 1.5));
        assert_eq!(fix.goal_estimate, None);
        let s = fix.solution.expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        assert!(err < 2.0, "{truth:?}: {s:?}, not its twin at ({:.0}, {:.0})", -truth.x_cm, -truth.y_cm);
    }
}

#[test]
fn estimates_30_cm_and_15_degrees_off_converge_and_the_single_solve_did_not() {
    use omicam::world::{BasinMethod, Offsets, basin_scene};
    let scene = Scene::load("lap").expect("scene");
    let offsets = Offsets { max_cm: 30.0, max_heading_deg: 15.0, seed: 20 };
    let methods: Vec<_> = BasinMethod::all().into_iter().filter(|(n, _)| *n == "lm" || *n == "lm-single").collect();
    let reports = basin_scene(&scene, 40, &offsets, &methods).expect("bench");
    let get = |name: &str| &reports.iter().find(|(n, _)| *n == name).expect("method").1;
    let (lm, single) = (get("lm"), get("lm-single"));
    assert_eq!(lm.frames, 40);
    assert!(lm.within_1cm_share >= 0.99, "{lm:?}");
    assert_eq!(lm.over_5cm_20_points, 0, "{lm:?}");
    // The same offsets defeat one fine solve: the bench tells the two apart.
    assert!(single.over_5cm >= 4, "{single:?}");
}

#[test]
fn kidnapped_while_the_goals_are_hidden_it_recovers_within_the_frame() {
    use omicam::localise::{Motion, TrackStatus};
    let (Rig { scene, renderer, mut vision, .. }, mut tracker, _) = tracking("hidden-goals");
    let kidnap = scene.spec.kidnap[0].frame;
    assert!(scene.state(kidnap).goals_hidden, "the scene hides the goals over its first kidnap");
    tracker.set_pose(scene.state(kidnap - 5).pose);
    for n in kidnap - 5..kidnap + 6 {
        let state = scene.state(n).clone();
        let (img, _) = renderer.render(&state, &mut Scratch::default());
        let out = vision.process(&img);
        assert!(out.detections.iter().all(|d| !d.class.ends_with("_goal")), "frame {n}: a goal in view");
        let motion = Motion { odometry: Some(state.odometry), imu_heading_deg: Some(state.imu_heading_deg) };
        let step = tracker.step(&out, &motion);
        let err = step.pose.map_or(f64::INFINITY, |p| (p.x_cm - state.pose.x_cm).hypot(p.y_cm - state.pose.y_cm));
        // From the kidnap frame itself: the failed fit triggers the search in the same frame.
        assert!(err < 2.0 && step.status != TrackStatus::Lost, "frame {n}: {err:.1} cm, {:?}", step.status);
    }
}

#[test]
fn the_2020_method_tracks_as_the_2020_code_did_and_fails_where_it_failed() {
    use omicam::world::{Method, track_scene};
    // Tracking the still robot. The real 2020 code, run once outside this repository on these
    // renders, gave a 0.29 cm median here (`../shared/reference/omicam-2020-facts.md`, "Measured:
    // the real 2020 localiser on this project's renders"; cells of 1 cm, the true heading). This
    // repository cannot run that code: the test checks that the re-implemented method lands in
    // a band around that figure (its cells alone cost it a tenth of a cm or more, so it cannot
    // match the cell-free LM), not that it reproduces it.
    let still = Scene::load("centre-still").expect("scene");
    let r = track_scene(&still, 30, Method::NelderMead { fix_zero_cells: false }).expect("track");
    assert!(r.median_cm > 0.1 && r.median_cm < 0.6, "{r:?}");
    let lm = track_scene(&still, 30, Method::Lm { filter: omicam::localise::FilterKind::None }).expect("track");
    assert!(lm.median_cm < r.median_cm / 2.0, "the cell-free LM is far closer: {lm:?} vs {r:?}");
    // With no estimate the 2020 code started at the field centre over the whole grid and
    // stopped on the first zero of its objective (a line or an edge cell): it never finds the
    // robot of `kidnap`, whose first frame has no estimate.
    let kidnap = Scene::load("kidnap").expect("scene");
    let r = track_scene(&kidnap, 20, Method::NelderMead { fix_zero_cells: false }).expect("track");
    assert!(r.median_cm.is_nan(), "never within 5 cm: {r:?}");
    let lm = track_scene(&kidnap, 20, Method::Lm { filter: omicam::localise::FilterKind::None }).expect("track");
    assert!(lm.max_cm < 1.0, "{lm:?}");
}

#[test]
fn a_mirror_that_moved_since_calibration_is_corrected_from_the_lines_and_the_pose_found() {
    // The config keeps the calibrated model; the rendered mirror reads distances 7 % farther
    // and is squeezed to an ellipse of 0.97 (a knocked, slightly tilted mirror).
    let mut scene = Scene::load("centre-still").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let omicam::vision::DewarpModel::Exp { a, b } = scene.spec.camera.profile else { panic!("exp profile") };
    scene.spec.camera.profile = omicam::vision::DewarpModel::Exp { a: a * 1.07, b };
    scene.spec.camera.ellipse_ratio = 0.97;
    let renderer = Renderer::new(&scene, 2);
    let mut vision = Vision::new(&(&cfg.vision).into()).expect("vision");
    let params: omicam::localise::TrackerParams = (&cfg.localisation).into();
    let mut localiser = Localiser::with_config(scene.field.clone(), &(&cfg.vision).into(), &params);
    let truths = [
        Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 },
        Pose { x_cm: -45.0, y_cm: 25.0, heading_deg: -120.0 },
        Pose { x_cm: 10.0, y_cm: 5.0, heading_deg: 95.0 },
    ];
    for truth in truths {
        let (img, _) = renderer.render(&scene.state_at_pose(truth), &mut Scratch::default());
        let out = vision.process(&img);
        localiser.mirror_fit = None;
        let plain = localiser.locate(&out, None, None);
        localiser.mirror_fit = Some(localise::CorrectionBounds::default());
        let fix = localiser.locate(&out, None, None);
        let s = fix.solution.as_ref().expect("a solution");
        let err = (s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm);
        eprintln!(
            "{truth:?}: uncorrected {:?} {:?}; corrected {:?} {:?} ({err:.2} cm)",
            plain.status,
            plain.solution.as_ref().map(|s| (s.pose, s.inliers, s.points)),
            fix.mirror_correction,
            (s.pose, s.inliers, s.points)
        );
        assert_eq!(plain.status, Status::Lost, "the moved mirror loses the plain localiser at {truth:?}");
        // Lost, it still says what it considered: the refused fix first, each pose once, each
        // with why (here too few points on lines, since both goals agree with every one).
        let refused = plain.solution.as_ref().expect("a refused fix");
        let first = plain.candidates.first().expect("candidates when lost");
        assert_eq!(first.pose, refused.pose);
        assert!(plain.candidates.len() <= localise::MAX_CANDIDATES);
        for (i, c) in plain.candidates.iter().enumerate() {
            let on_lines = (c.share_on_lines < 0.75) == (c.refusal == localise::Refusal::FewOnLines);
            assert!(on_lines || c.refusal == localise::Refusal::GoalsDisagree, "{c:?}");
            for d in &plain.candidates[..i] {
                assert!(
                    (c.pose.x_cm - d.pose.x_cm).hypot(c.pose.y_cm - d.pose.y_cm) >= 5.0
                        || heading_err(c.pose.heading_deg, d.pose.heading_deg) >= 5.0,
                    "listed twice: {c:?}"
                );
            }
        }
        assert_eq!(fix.status, Status::Tracking, "{truth:?}");
        assert!(fix.candidates.is_empty(), "a trusted fix lists none");
        let c = fix.mirror_correction.expect("corrected");
        assert!((c.scale - 1.07).abs() < 0.03, "{c:?}");
        assert!(err < 2.0 && heading_err(s.pose.heading_deg, truth.heading_deg) < 1.0, "{truth:?}: {s:?}");
    }
}

#[test]
fn at_a_venue_the_hall_in_the_mirrors_rim_gives_no_line_points_and_the_lines_still_place_the_robot() {
    // `realistic-match`: the hall (ceiling lights, banners, people) beyond the horizon at 0.92 of
    // the mirror's radius, glare at the rim, the robot's cables, blur, noise and the camera's JPEG.
    let scene = Scene::load("realistic-match").expect("scene");
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let renderer = Renderer::new(&scene, 2);
    let mut vision = Vision::new(&(&cfg.vision).into()).expect("vision");
    let params: omicam::localise::TrackerParams = (&cfg.localisation).into();
    let localiser = Localiser::with_config(scene.field.clone(), &(&cfg.vision).into(), &params);
    let horizon_px = scene.spec.venue.horizon_share * scene.spec.camera.radius_px;
    let state = scene.state(300);
    let (img, truth) = renderer.render(state, &mut Scratch::default());
    let out = vision.process(&img);
    // The robot's orange cable is refused as the ball (elongated); the real ball comes first.
    assert!(
        out.rejected.iter().any(|r| r.detection.class == "ball" && r.reason == omicam::vision::Rejection::Elongated),
        "{:?}",
        out.rejected
    );
    let ball = out.detections.iter().find(|d| d.class == "ball" && d.rank == 0).expect("the ball");
    let true_ball = truth.objects.iter().find(|o| o.class == "ball").expect("the ball's truth");
    assert!(
        (ball.distance_cm - true_ball.distance_cm).abs() < 0.1 * true_ball.distance_cm,
        "{ball:?} vs {true_ball:?}"
    );
    let line = cfg.class_with_role(omicam::config::ClassRole::Line).expect("a line class");
    let [cx, cy] = cfg.vision.mirror_centre_px;
    let mask = &out.masks[line];
    let in_hall = (0..mask.height)
        .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
        .filter(|&(x, y)| mask.data[(y * mask.width + x) as usize] != 0)
        .filter(|&(x, y)| (f64::from(x) - cx).hypot(f64::from(y) - cy) > horizon_px)
        .count();
    assert!(in_hall > 1000, "the hall's lights are what a line class takes for lines: {in_hall} px");
    // Its yellow and blue banners are goal-coloured, and refused as goals (a goal stands on the
    // carpet, and there is one of each colour).
    let refused_in_hall = out
        .rejected
        .iter()
        .filter(|r| r.detection.class.ends_with("_goal"))
        .filter(|r| (r.detection.centroid_px[0] - cx).hypot(r.detection.centroid_px[1] - cy) > horizon_px)
        .count();
    assert!(refused_in_hall > 0, "no banner among the refused goals: {:?}", out.rejected);
    for d in out.detections.iter().filter(|d| d.class.ends_with("_goal")) {
        let r = (d.centroid_px[0] - cx).hypot(d.centroid_px[1] - cy);
        assert!(r < horizon_px, "a goal reported in the hall: {d:?}");
    }
    let fix = localiser.locate(&out, None, None);
    let s = fix.solution.as_ref().expect("a fix");
    assert_eq!(fix.status, Status::Tracking, "{fix:?}");
    assert!(fix.points.iter().all(|p| p.radius_px < horizon_px), "a line point from the hall");
    let err = (s.pose.x_cm - state.pose.x_cm).hypot(s.pose.y_cm - state.pose.y_cm);
    assert!(err < 3.0 && heading_err(s.pose.heading_deg, state.pose.heading_deg) < 2.0, "{err:.2} cm: {s:?}");
    // Here a yellow banner outranked the real yellow goal, and the right pose was refused for
    // disagreeing with it, until a goal had to stand on the carpet.
    let truth = Pose { x_cm: 40.0, y_cm: 20.0, heading_deg: 45.0 };
    let (img, _) = renderer.render(&scene.state_at_pose(truth), &mut Scratch::default());
    let fix = localiser.locate(&vision.process(&img), None, None);
    assert_eq!(fix.status, Status::Tracking, "{:?}", fix.candidates);
    let s = fix.solution.as_ref().expect("a fix");
    assert!((s.pose.x_cm - truth.x_cm).hypot(s.pose.y_cm - truth.y_cm) < 3.0, "{s:?}");
}

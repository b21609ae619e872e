//! The localiser over the whole field: one frame rendered at every pose of a grid (every
//! heading of several), localised by each method with no estimate and from an estimate 20 cm
//! off, scored against the pose it was rendered at. LAR@MSL scored theirs this way, on 40,000
//! poses in 10 cm bins with a robot's radius (25 cm) as the reference. Used by
//! `omicam bench-localise --grid`.

use std::collections::BTreeMap;

use crate::{Renderer, Scene, Scratch};
use omicam_core::config::{ClassRole, Config};
use omicam_core::coords::{Pose, heading_diff_deg};
use omicam_core::field::FieldModel;
use omicam_core::localise::{self, Localiser, Parity2020, ParityConfig};
use omicam_core::pipeline::{FrameInput, Pipeline, PipelineError};
use omicam_core::rng::Rng;

/// The error bounds a survey counts poses within, cm.
pub const WITHIN_CM: [f64; 5] = [1.0, 2.0, 5.0, 10.0, 25.0];

/// Bins of the error histogram: 10 cm each, the last open-ended (and the poses without a fix).
pub const HISTOGRAM_BINS: usize = 21;

/// How far from the true pose the estimated start is, cm.
pub const ESTIMATE_OFFSET_CM: f64 = 20.0;

/// How close to a wall or a goal the robot's centre may stand, cm (a robot's radius).
const ROBOT_MARGIN_CM: f64 = 12.0;

/// A way of localising one frame the survey compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurveyMethod {
    /// The localiser with no estimate (its global search), the IMU's heading as a hint.
    Search,
    /// The localiser from an estimate [`ESTIMATE_OFFSET_CM`] off, from the IMU's heading.
    Estimate,
    /// The 2020 method with no estimate: from the field's centre over the whole grid.
    NelderMead,
    /// The 2020 method from the same estimate as [`SurveyMethod::Estimate`].
    NelderMeadEstimate,
}

impl SurveyMethod {
    /// Every method, with the name it is reported under.
    pub fn all() -> Vec<(&'static str, SurveyMethod)> {
        vec![
            ("search", SurveyMethod::Search),
            ("estimate-20cm", SurveyMethod::Estimate),
            ("nelder-mead", SurveyMethod::NelderMead),
            ("nelder-mead-20cm", SurveyMethod::NelderMeadEstimate),
        ]
    }
}

/// One method's figures over the grid.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SurveyReport {
    /// Poses localised (every grid pose and heading).
    pub poses: usize,
    /// Poses that got no fix at all (too few line points, or nothing converged).
    pub no_fix: usize,
    /// Share of poses within each of [`WITHIN_CM`], keyed by the bound (`"1"`, `"2"`, ...).
    pub share_within_cm: BTreeMap<String, f64>,
    /// Poses per 10 cm of error: `[0, 10)`, `[10, 20)`, ..., the last bin 200 cm and over
    /// together with the poses without a fix.
    pub histogram_10cm: Vec<usize>,
    /// Median position error, cm (a pose without a fix counts as infinitely far).
    pub median_cm: f64,
    /// Largest error of the poses with a fix, cm.
    pub max_cm: f64,
    /// Median heading error of the poses with a fix, degrees.
    pub heading_median_deg: f64,
    /// Median time of the solve or search, ms (observing the line points excluded).
    pub search_ms_median: f64,
    /// Longest, ms.
    pub search_ms_max: f64,
    /// The poses with the largest errors (at most [`WORST_KEPT`]), worst first: where to look.
    pub worst: Vec<WorstPose>,
}

/// How many of the worst poses a report keeps.
pub const WORST_KEPT: usize = 10;

/// A pose the method localised badly, and how badly.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WorstPose {
    /// Where the frame was rendered.
    pub pose: Pose,
    /// Position error, cm (`null` in JSON: no fix).
    pub error_cm: Option<f64>,
}

/// The grid: positions `step_cm` apart through the field's centre, at least a robot's radius
/// from the board's walls and outside the goals, each at `headings` headings from 0.
pub fn grid_poses(field: &FieldModel, step_cm: f64, headings: u32) -> Vec<Pose> {
    let [lx, ly] = field.board_cm.map(|s| s / 2.0 - ROBOT_MARGIN_CM);
    let ks = |half: f64| {
        let n = (half / step_cm).floor() as i64;
        (-n..=n).map(move |k| k as f64 * step_cm)
    };
    let in_goal = |x: f64, y: f64| {
        field.goals.iter().any(|g| {
            let inward = g.mouth_x_cm.signum();
            let x_past_mouth = (x - g.mouth_x_cm) * inward > -ROBOT_MARGIN_CM;
            x_past_mouth && y.abs() < g.width_cm / 2.0 + g.wall_cm + ROBOT_MARGIN_CM
        })
    };
    let mut poses = Vec::new();
    for x in ks(lx) {
        for y in ks(ly) {
            if in_goal(x, y) {
                continue;
            }
            for h in 0..headings.max(1) {
                let heading_deg = f64::from(h) * 360.0 / f64::from(headings.max(1));
                poses.push(Pose { x_cm: x, y_cm: y, heading_deg: heading_diff_deg(heading_deg, 0.0) });
            }
        }
    }
    poses
}

/// The estimate pose `n` starts from: [`ESTIMATE_OFFSET_CM`] off in a seeded direction, at the
/// IMU's (the true) heading.
fn estimate_for(truth: Pose, n: usize) -> Pose {
    let a = Rng::new(20, n as u64).range(0.0, std::f64::consts::TAU);
    Pose {
        x_cm: truth.x_cm + ESTIMATE_OFFSET_CM * a.cos(),
        y_cm: truth.y_cm + ESTIMATE_OFFSET_CM * a.sin(),
        heading_deg: truth.heading_deg,
    }
}

/// Per method: position error (infinite without a fix), heading error, solve time, and the
/// pose of each error.
#[derive(Default, Clone)]
struct Samples {
    poses: Vec<Pose>,
    errors: Vec<f64>,
    headings: Vec<f64>,
    times_ms: Vec<f64>,
}

/// Whether a robot at `pose` would stand inside one of the scene's other robots or on its ball,
/// where they are at its start: such a pose is not one a robot can be at.
fn collides(scene: &Scene, pose: &Pose) -> bool {
    let state = scene.state(0);
    let near = |c: [f64; 2], r: f64| (c[0] - pose.x_cm).hypot(c[1] - pose.y_cm) < ROBOT_MARGIN_CM + r;
    let robot = state.robots.iter().zip(&scene.spec.robots).any(|(c, spec)| near(*c, spec.radius_cm));
    robot || state.ball.is_some_and(|b| near(b, crate::BALL_RADIUS_CM))
}

/// Renders `scene` at every pose of the grid (less those inside its other robots or on its
/// ball) and localises each frame with each of `methods`.
pub fn survey_scene(
    scene: &Scene,
    step_cm: f64,
    headings: u32,
    methods: &[(&'static str, SurveyMethod)],
) -> Result<Vec<(&'static str, SurveyReport)>, PipelineError> {
    let renderer = Renderer::new(scene, crate::default_render_threads());
    let mut cfg = Config::default();
    scene.spec.camera.apply_to(&mut cfg.vision);
    let mut vision = Pipeline::vision_only(&cfg)?;
    let localiser = Localiser::with_config(scene.field.clone(), &(&cfg.vision).into(), &(&cfg.localisation).into());
    let grid = omicam_core::field::FieldGrid::rasterise(&scene.field, 1);
    let mut parity = Parity2020::new(grid, ParityConfig::default());
    let line_class = cfg.class_with_role(ClassRole::Line);
    let mut scratch = Scratch::default();
    let mut samples = vec![Samples::default(); methods.len()];
    let poses = grid_poses(&scene.field, step_cm, headings).into_iter().filter(|p| !collides(scene, p));
    for (n, truth) in poses.enumerate() {
        let (img, _) = renderer.render(&scene.state_at_pose(truth), &mut scratch);
        let out = vision.step(&FrameInput::new(img, n as u64 + 1, 0)).vision;
        let estimate = estimate_for(truth, n);
        let fixed = cfg.localisation.use_imu_heading.then_some(truth.heading_deg);
        for ((_, method), s) in methods.iter().zip(samples.iter_mut()) {
            let (pose, ms) = match method {
                SurveyMethod::Search | SurveyMethod::Estimate => {
                    let start = (*method == SurveyMethod::Estimate).then_some(estimate);
                    let fix = localiser.locate_hinted(&out, start, fixed, Some(truth.heading_deg));
                    (fix.solution.map(|s| s.pose), fix.solve_us as f64 / 1e3)
                }
                SurveyMethod::NelderMead | SurveyMethod::NelderMeadEstimate => {
                    let Some(mask) = line_class.and_then(|i| out.masks.get(i)) else { continue };
                    let v = &cfg.vision;
                    let observed = localise::observed_rays(
                        mask,
                        v.mirror_centre_px,
                        v.mirror_radius_px,
                        &v.dewarp,
                        truth.heading_deg,
                    );
                    let start = (*method == SurveyMethod::NelderMeadEstimate).then_some(estimate);
                    let t = std::time::Instant::now();
                    let sol = parity.solve(&observed, start, truth.heading_deg);
                    (Some(sol.pose), t.elapsed().as_secs_f64() * 1e3)
                }
            };
            s.times_ms.push(ms);
            s.poses.push(truth);
            match pose {
                Some(p) => {
                    s.errors.push((p.x_cm - truth.x_cm).hypot(p.y_cm - truth.y_cm));
                    s.headings.push(heading_diff_deg(p.heading_deg, truth.heading_deg).abs());
                }
                None => s.errors.push(f64::INFINITY),
            }
        }
    }
    Ok(methods.iter().zip(samples).map(|((name, _), s)| (*name, report(&s))).collect())
}

fn report(s: &Samples) -> SurveyReport {
    let poses = s.errors.len();
    let share = |cm: f64| s.errors.iter().filter(|e| **e <= cm).count() as f64 / poses.max(1) as f64;
    let mut histogram_10cm = vec![0; HISTOGRAM_BINS];
    for e in &s.errors {
        let bin = if e.is_finite() { ((e / 10.0) as usize).min(HISTOGRAM_BINS - 1) } else { HISTOGRAM_BINS - 1 };
        histogram_10cm[bin] += 1;
    }
    let finite: Vec<f64> = s.errors.iter().copied().filter(|e| e.is_finite()).collect();
    let mut order: Vec<usize> = (0..poses).collect();
    order.sort_by(|&a, &b| s.errors[b].total_cmp(&s.errors[a]));
    let worst = order
        .iter()
        .take(WORST_KEPT)
        .filter_map(|&i| {
            Some(WorstPose { pose: *s.poses.get(i)?, error_cm: Some(s.errors[i]).filter(|e| e.is_finite()) })
        })
        .collect();
    SurveyReport {
        poses,
        no_fix: poses - finite.len(),
        share_within_cm: WITHIN_CM.iter().map(|&cm| (format!("{cm}"), share(cm))).collect(),
        histogram_10cm,
        median_cm: median(&s.errors),
        max_cm: finite.iter().copied().fold(f64::NAN, f64::max),
        heading_median_deg: median(&s.headings),
        search_ms_median: median(&s.times_ms),
        search_ms_max: s.times_ms.iter().copied().fold(f64::NAN, f64::max),
        worst,
    }
}

fn median(v: &[f64]) -> f64 {
    crate::track::percentile(&mut v.to_vec(), 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_covers_the_field_through_its_centre_and_keeps_off_walls_and_goals() {
        let field = FieldModel::preset("international").expect("preset");
        let poses = grid_poses(&field, 20.0, 4);
        assert!(poses.contains(&Pose { x_cm: 0.0, y_cm: 0.0, heading_deg: 0.0 }), "through the centre");
        assert_eq!(poses.len() % 4, 0, "every position at every heading");
        let headings: std::collections::BTreeSet<i64> = poses.iter().map(|p| p.heading_deg.round() as i64).collect();
        assert_eq!(headings.into_iter().collect::<Vec<_>>(), [-180, -90, 0, 90]);
        let [hx, hy] = field.board_cm.map(|s| s / 2.0);
        for p in &poses {
            assert!(p.x_cm.abs() <= hx - ROBOT_MARGIN_CM && p.y_cm.abs() <= hy - ROBOT_MARGIN_CM, "{p:?} at a wall");
            for g in &field.goals {
                let in_mouth = p.y_cm.abs() < g.width_cm / 2.0;
                assert!(!(in_mouth && p.x_cm.abs() > g.mouth_x_cm.abs()), "{p:?} inside a goal");
            }
        }
        // 20 cm apart: x -100..100 (11) by y -60..60 (7), less x = +-100 within a robot's
        // radius of a goal (|y| <= 40 for a 60 cm mouth).
        assert_eq!(poses.len() / 4, 11 * 7 - 2 * 5);
    }

    #[test]
    fn the_report_counts_every_pose_once_and_the_shares_grow_with_the_bound() {
        let at = |x| Pose { x_cm: x, y_cm: 0.0, heading_deg: 0.0 };
        let s = Samples {
            poses: (0..8).map(|k| at(f64::from(k))).collect(),
            errors: vec![0.5, 1.5, 4.0, 9.0, 20.0, 30.0, f64::INFINITY, 250.0],
            headings: vec![0.1; 7],
            times_ms: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
        };
        let r = report(&s);
        assert_eq!((r.poses, r.no_fix), (8, 1));
        assert_eq!(r.histogram_10cm.iter().sum::<usize>(), 8);
        let h = &r.histogram_10cm;
        assert_eq!((h[0], h[1], h[2], h[3], h[HISTOGRAM_BINS - 1]), (4, 0, 1, 1, 2), "{h:?}");
        let shares: Vec<f64> = WITHIN_CM.iter().map(|cm| r.share_within_cm[&format!("{cm}")]).collect();
        assert_eq!(shares, [1.0, 2.0, 3.0, 4.0, 5.0].map(|n| n / 8.0));
        // Nearest rank; the pose without a fix counts as the farthest.
        assert_eq!((r.median_cm, r.max_cm), (20.0, 250.0));
        assert_eq!((r.search_ms_median, r.search_ms_max), (5.0, 8.0));
        let worst: Vec<(f64, Option<f64>)> = r.worst.iter().map(|w| (w.pose.x_cm, w.error_cm)).collect();
        assert_eq!(worst[..3], [(6.0, None), (7.0, Some(250.0)), (5.0, Some(30.0))], "worst first");
    }

    #[test]
    fn the_search_finds_the_robot_anywhere_on_a_coarse_grid_and_the_2020_method_does_not() {
        let scene = Scene::load("centre-still").expect("scene");
        let methods = SurveyMethod::all();
        let reports: BTreeMap<&str, SurveyReport> =
            survey_scene(&scene, 60.0, 2, &methods).expect("survey").into_iter().collect();
        let search = &reports["search"];
        // x and y -60..60 at 60 cm (the ball at (45, 20) is clear of all of them), two headings.
        assert_eq!(search.poses, 18, "{search:?}");
        assert_eq!(search.share_within_cm["5"], 1.0, "{search:?}");
        assert_eq!(reports["estimate-20cm"].share_within_cm["5"], 1.0, "{:?}", reports["estimate-20cm"]);
        // The 2020 method stops on the first zero of its objective when it has no estimate.
        assert!(reports["nelder-mead"].share_within_cm["5"] < 0.5, "{:?}", reports["nelder-mead"]);
        for r in reports.values() {
            assert_eq!(r.histogram_10cm.iter().sum::<usize>(), r.poses);
        }
    }
}

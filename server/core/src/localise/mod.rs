//! Self-localisation: line points seen along rays, matched to the field's distance map by robust
//! least squares (Levenberg-Marquardt), with a global search when there is no estimate.
//!
//! Each stage is a pure function: [`observe`] turns a line mask into robot-relative points,
//! [`solve`] refines a pose from an estimate, [`search`] finds one from nothing.

mod costmap;
mod filter;
mod goal_fix;
mod landmarks;
mod mirror_fit;
mod observe;
mod obstacles;
mod parity;
mod search;
mod solver;
mod tracker;

pub use costmap::{CostGrid, CostMapError, CostModel, MAX_CELLS};
pub use filter::{FilterConfig, FilterKind, PoseFilter, Update};
pub use goal_fix::goal_estimate;
pub use landmarks::{Landmark, LandmarkError, LandmarkFit, pose_from_landmarks};
pub use mirror_fit::{CorrectionBounds, MirrorCorrection, fit_mirror};
pub use observe::{LinePoint, ObserveConfig, RayTable, observe};
pub use obstacles::{FloorTable, FreeRay, Obstacle, ObstacleConfig, detect, expected_floor, free_floor, quartiles};
pub use parity::{Parity2020, ParityConfig, ParitySolution, RAYS_2020, observed_rays};
pub use search::{GoalSighting, SearchConfig, SearchMap, search};
pub use solver::{Basin, Loss, Solution, SolverConfig, cost, refine, solve};
pub use tracker::{Motion, Step, TrackStatus, Tracker};

use std::sync::Arc;

use crate::coords::Pose;
use crate::field::{DistanceMap, FieldModel, GoalColour};
use crate::vision::VisionOutput;
use crate::vision::{ClassRole, VisionParams};

/// Least share of line points on lines for a fix found with a mirror correction.
const MIRROR_FIT_MIN_SHARE: f64 = 0.85;

/// Whether the localiser knows where it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The fit is good.
    Tracking,
    /// Too few points or too few of them on lines: the pose is not to be trusted.
    Lost,
}

/// Where the green-white-green test's carpet colour comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FloorSource {
    /// Learnt from each frame by the vision (the dominant colour around the robot).
    #[default]
    Learnt,
    /// The fixed `floor_hsv_min` to `floor_hsv_max` box.
    Hsv,
}

/// How a fix was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FixMethod {
    /// Refined from an estimate by Levenberg-Marquardt.
    Lm,
    /// Global search over the field, then refined.
    Search,
    /// Not attempted (too few line points, or waiting between searches).
    None,
}

impl FixMethod {
    /// The name in output and on the wire (`lm`, `search`, `none`).
    pub fn name(self) -> &'static str {
        match self {
            FixMethod::Lm => "lm",
            FixMethod::Search => "search",
            FixMethod::None => "none",
        }
    }
}

/// The localiser's answer for one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Fix {
    /// The solved pose and its fit, if any.
    pub solution: Option<Solution>,
    /// Tracking or lost.
    pub status: Status,
    /// How the pose was found.
    pub method: FixMethod,
    /// Line points observed, robot-relative.
    #[serde(skip)]
    pub points: Vec<LinePoint>,
    /// Time to observe and solve, microseconds.
    pub time_us: u64,
    /// Of that, the solve (or search) alone, microseconds.
    pub solve_us: u64,
    /// The pose the seen goals imply (both goals, or one with the IMU's heading): the global
    /// search's first guess, and evidence to compare a fix with.
    pub goal_estimate: Option<Pose>,
    /// The mirror correction the fix was found with, if one was needed (`points` are then the
    /// corrected ones).
    pub mirror_correction: Option<MirrorCorrection>,
    /// When lost: the best poses considered (the refused fix first), each with why it was not
    /// trusted, at most [`MAX_CANDIDATES`]; empty otherwise.
    pub candidates: Vec<Candidate>,
}

/// The most candidate poses a lost fix reports.
pub const MAX_CANDIDATES: usize = 3;

/// Why a pose the localiser considered was not trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Refusal {
    /// Too few of its line points lie on lines.
    FewOnLines,
    /// A goal is seen where the pose says no goal of its colour is.
    GoalsDisagree,
    /// It fits, but another pose fitted better (the field's symmetry, or two close fits).
    Outranked,
}

/// A pose the localiser considered and did not take: what a user sees of a lost robot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Candidate {
    /// The pose.
    pub pose: Pose,
    /// Share of the line points it puts on lines.
    pub share_on_lines: f64,
    /// Its robust cost per point.
    pub cost: f64,
    /// Why it was not taken.
    pub refusal: Refusal,
}

/// Localises frames on one field with one vision config.
pub struct Localiser {
    field: Arc<FieldModel>,
    map: Arc<DistanceMap>,
    /// The loss at the map's nodes for the global search (built on its first use).
    lookup: std::sync::OnceLock<SearchMap>,
    observe: ObserveConfig,
    rays: RayTable,
    obstacle_rays: RayTable,
    /// Carpet colour and obstacle rules (private: `floor_table` is built from it).
    floor: ObstacleConfig,
    floor_table: FloorTable,
    /// Keep line points only with carpet on both sides.
    pub green_white_green: bool,
    /// What the carpet is to that test.
    pub floor_source: FloorSource,
    /// Solver settings.
    pub solver: SolverConfig,
    /// Global search settings.
    pub search: SearchConfig,
    line_class: Option<usize>,
    ball_class: Option<usize>,
    goal_classes: Vec<(usize, GoalColour)>,
    /// Least share of points within `inlier_cm` of a line for a fix to count as tracking.
    pub min_inlier_share: f64,
    /// Fewest points for a fix.
    pub min_points: usize,
    /// A seen goal this far (degrees) from where the pose puts it makes the fix lost.
    pub max_goal_error_deg: f64,
    /// When a fix is lost, correct the mirror's scale, aspect and centre from the lines (within
    /// these bounds) and take the corrected fix if it is trusted; `None`: never.
    pub mirror_fit: Option<CorrectionBounds>,
}

/// What the localiser and the tracker need beyond the vision's geometry (made from the
/// config's `[localisation]` by `config.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerParams {
    /// Rays cast from the robot for line points.
    pub rays: u32,
    /// Line points further than this are dropped, cm.
    pub max_distance_cm: f64,
    /// A white run longer than this along a ray is not a line, cm.
    pub max_run_cm: f64,
    /// Keep a line point only with carpet on both sides.
    pub green_white_green: bool,
    /// Where that test's carpet colour comes from.
    pub floor: FloorSource,
    /// Correct the mirror from the lines when a fix is lost.
    pub mirror_fit: bool,
    /// The carpet's HSV box, low corner.
    pub floor_hsv_min: [f64; 3],
    /// The carpet's HSV box, high corner.
    pub floor_hsv_max: [f64; 3],
    /// Solve x and y only, with the IMU's heading.
    pub use_imu_heading: bool,
    /// How fixes are fused with odometry.
    pub filter: FilterKind,
    /// Fixes in the moving average.
    pub average_window: u32,
    /// Odometry noise, as a share of the motion.
    pub odometry_noise: f64,
    /// Disagreeing fixes in a row that reset the filter.
    pub persistence_frames: u32,
    /// Share of line points on lines for a fix to be trusted.
    pub min_inlier_share: f64,
    /// Frames dead-reckoned without a trusted fix before the robot is lost.
    pub coast_frames: u32,
    /// Look for obstacles.
    pub obstacles: bool,
    /// Rays cast for obstacles.
    pub obstacle_rays: u32,
    /// How much shorter than expected a ray must end to be suspicious, cm.
    pub obstacle_min_shortfall_cm: f64,
}

impl Localiser {
    /// A localiser for `field` with default localisation settings.
    pub fn new(field: FieldModel, vision: &VisionParams) -> Self {
        Self::with_config(field, vision, &TrackerParams::default())
    }

    /// A localiser for `field`, reading the classes with the `line`, `ball`, `yellow_goal` and
    /// `blue_goal` roles (whatever they are called).
    pub fn with_config(field: FieldModel, vision: &VisionParams, loc: &TrackerParams) -> Self {
        let map = DistanceMap::build(&field, 1.0, 100.0);
        let find = |role: ClassRole| vision.class_with_role(role);
        let goal_classes = [(GoalColour::Yellow, ClassRole::YellowGoal), (GoalColour::Blue, ClassRole::BlueGoal)]
            .into_iter()
            .filter_map(|(g, role)| find(role).map(|i| (i, g)))
            .collect();
        let observe = ObserveConfig {
            rays: loc.rays as usize,
            centre_px: vision.mirror_centre_px,
            start_px: vision.robot_mask_radius_px,
            end_px: vision.mirror_radius_px,
            max_distance_cm: loc.max_distance_cm,
            dewarp: vision.dewarp.clone(),
            max_run_cm: loc.max_run_cm,
        };
        let rays = RayTable::new(&observe, vision.crop.width, vision.crop.height);
        let obstacle_observe = ObserveConfig { rays: loc.obstacle_rays as usize, ..observe.clone() };
        let obstacle_rays = RayTable::new(&obstacle_observe, vision.crop.width, vision.crop.height);
        let floor = ObstacleConfig {
            floor_hsv_min: loc.floor_hsv_min,
            floor_hsv_max: loc.floor_hsv_max,
            min_shortfall_cm: loc.obstacle_min_shortfall_cm,
            ..ObstacleConfig::default()
        };
        let ball_class = find(ClassRole::Ball);
        Localiser {
            field: Arc::new(field),
            map: Arc::new(map),
            lookup: std::sync::OnceLock::new(),
            observe,
            rays,
            obstacle_rays,
            floor_table: FloorTable::new(&floor),
            floor,
            green_white_green: loc.green_white_green,
            floor_source: loc.floor,
            ball_class,
            solver: SolverConfig::default(),
            search: SearchConfig::default(),
            line_class: find(ClassRole::Line),
            goal_classes,
            min_inlier_share: loc.min_inlier_share,
            min_points: 12,
            max_goal_error_deg: 30.0,
            mirror_fit: loc.mirror_fit.then(CorrectionBounds::default),
        }
    }

    /// The field's distance map.
    pub fn map(&self) -> &DistanceMap {
        &self.map
    }

    /// The field.
    pub fn field(&self) -> &FieldModel {
        &self.field
    }

    /// The field, distance map and loss, shared (for cost maps of published frames).
    pub fn cost_model(&self) -> CostModel {
        CostModel { field: self.field.clone(), map: self.map.clone(), loss: self.solver.loss }
    }

    /// Free floor per obstacle ray against the empty field at `pose`, and the obstacles found.
    pub fn obstacles(&self, out: &VisionOutput, pose: Pose) -> (Vec<FreeRay>, Vec<Obstacle>) {
        let line = self.line_class.and_then(|i| out.masks.get(i));
        let ball: Vec<&crate::frame::Mask> = self.ball_class.and_then(|i| out.masks.get(i)).into_iter().collect();
        let observed =
            free_floor(&out.view, line, &ball, &self.obstacle_rays, &self.observe, &self.floor, &self.floor_table);
        let cap = self.observe.max_distance_cm.min(self.observe.dewarp.distance_cm(self.observe.end_px));
        detect(&observed, &self.field, pose, cap, &self.floor)
    }

    /// What a lost fix reports: the poses `considered` (the refused fix first), each once and at
    /// most [`MAX_CANDIDATES`], with why each was not trusted.
    fn candidates<'a>(
        &self,
        considered: impl Iterator<Item = &'a Solution>,
        goals_agree: &dyn Fn(&Pose) -> bool,
    ) -> Vec<Candidate> {
        let mut listed: Vec<Candidate> = Vec::new();
        for s in considered {
            // Searches from several seeds often end on one pose.
            let same = |c: &Candidate| {
                (c.pose.x_cm - s.pose.x_cm).hypot(c.pose.y_cm - s.pose.y_cm) < 5.0
                    && crate::coords::heading_diff_deg(c.pose.heading_deg, s.pose.heading_deg).abs() < 5.0
            };
            if listed.len() == MAX_CANDIDATES {
                break;
            }
            if listed.iter().any(same) {
                continue;
            }
            let share_on_lines = s.inliers as f64 / s.points.max(1) as f64;
            let refusal = if !goals_agree(&s.pose) {
                Refusal::GoalsDisagree
            } else if share_on_lines < self.min_inlier_share {
                Refusal::FewOnLines
            } else {
                Refusal::Outranked
            };
            listed.push(Candidate { pose: s.pose, share_on_lines, cost: s.cost, refusal });
        }
        listed
    }

    /// Localises one frame: from `estimate` if given, else by global search; `heading_deg` (the
    /// IMU's) fixes the heading when given.
    pub fn locate(&self, out: &VisionOutput, estimate: Option<Pose>, heading_deg: Option<f64>) -> Fix {
        self.locate_hinted(out, estimate, heading_deg, None)
    }

    /// [`Localiser::locate`], with the IMU's heading as a hint for the global search when it
    /// is not trusted to fix the pose's (`heading_deg` is `None`): it tells the true pose from
    /// its half-turn twin when no goal is in view.
    pub fn locate_hinted(
        &self,
        out: &VisionOutput,
        estimate: Option<Pose>,
        heading_deg: Option<f64>,
        hint_deg: Option<f64>,
    ) -> Fix {
        let start = std::time::Instant::now();
        let points = match self.line_class.and_then(|i| out.masks.get(i)) {
            Some(mask) if mask.width > 0 => {
                let hsv = |p: [u8; 3]| self.floor_table.contains(p);
                let learnt = |p: [u8; 3]| out.floor.is_some_and(|f| f.contains(p));
                let is_floor: &dyn Fn([u8; 3]) -> bool = match self.floor_source {
                    FloorSource::Learnt => &learnt,
                    FloorSource::Hsv => &hsv,
                };
                let green = self.green_white_green.then_some((&out.view, is_floor));
                self.rays.observe(mask, &self.observe, green).unwrap_or_else(|| observe(mask, &self.observe))
            }
            _ => Vec::new(),
        };
        let goals: Vec<GoalSighting> = out
            .detections
            .iter()
            .filter(|d| d.rank == 0)
            .filter_map(|d| {
                let (_, colour) = self.goal_classes.iter().find(|(i, _)| *i == d.class_id as usize)?;
                Some(GoalSighting { colour: *colour, bearing_deg: d.bearing_deg, distance_cm: d.distance_cm })
            })
            .collect();
        let goal_estimate = goal_estimate(&self.field, &goals, heading_deg);
        let solve_start = std::time::Instant::now();
        let mut considered = Vec::new();
        let (solution, method) = if points.len() < self.min_points {
            (None, FixMethod::None)
        } else {
            match estimate {
                Some(mut e) => {
                    let cfg = SolverConfig { solve_heading: heading_deg.is_none(), ..self.solver.clone() };
                    if let Some(h) = heading_deg {
                        e.heading_deg = h;
                    }
                    (Some(refine(&self.map, &points, e, &cfg)), FixMethod::Lm)
                }
                None => {
                    let heading_hint_deg = hint_deg.filter(|h| h.is_finite() && heading_deg.is_none());
                    let cfg = SearchConfig { heading_deg, heading_hint_deg, ..self.search.clone() };
                    let built = self.lookup.get_or_init(|| SearchMap::new(&self.map, self.solver.loss));
                    // The solver's loss is public and may have changed since.
                    let fresh;
                    let lookup = if built.loss() == self.solver.loss {
                        built
                    } else {
                        fresh = SearchMap::new(&self.map, self.solver.loss);
                        &fresh
                    };
                    considered = search(&self.map, lookup, &self.field, &points, &goals, &cfg, &self.solver);
                    (considered.first().cloned(), FixMethod::Search)
                }
            }
        };
        let solve_us = solve_start.elapsed().as_micros() as u64;
        // Lines alone fit the field's symmetric twin pose as well as the true one; a goal seen
        // where the pose says the other goal is means the pose is the twin.
        let goals_agree = |pose: &Pose| {
            goals.iter().all(|g| {
                self.field.goal(g.colour).is_none_or(|goal| {
                    crate::coords::heading_diff_deg(goal.bearing_from_deg(pose), g.bearing_deg).abs()
                        <= self.max_goal_error_deg
                })
            })
        };
        let trusted = |s: &Solution| {
            s.points > 0 && s.inliers as f64 >= self.min_inlier_share * s.points as f64 && goals_agree(&s.pose)
        };
        let (mut solution, mut points, mut mirror_correction) = (solution, points, None);
        if let (Some(bounds), Some(s)) = (&self.mirror_fit, &solution)
            && !trusted(s)
        {
            let (c, fit) = fit_mirror(&self.map, &points, &self.observe, s.pose, &self.solver, bounds);
            // Four more unknowns bend a wrong pose onto the lines too: a corrected fix needs
            // more of its points on lines than a plain one.
            let share = self.min_inlier_share.max(MIRROR_FIT_MIN_SHARE);
            if trusted(&fit) && fit.inliers as f64 >= share * fit.points as f64 {
                points = c.apply(&points, &self.observe);
                (solution, mirror_correction) = (Some(fit), Some(c));
            }
        }
        let status = if solution.as_ref().is_some_and(trusted) { Status::Tracking } else { Status::Lost };
        let candidates = match status {
            Status::Tracking => Vec::new(),
            Status::Lost => self.candidates(solution.iter().chain(&considered), &goals_agree),
        };
        let time_us = start.elapsed().as_micros() as u64;
        Fix { solution, status, method, points, time_us, solve_us, goal_estimate, mirror_correction, candidates }
    }
}

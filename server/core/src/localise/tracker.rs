//! Localisation over time, as the robot runs it: predict with odometry, refine with the solver
//! from the prediction, relocalise by global search when the fit says the robot is lost, fuse
//! trusted fixes in the filter, and look for obstacles at the fused pose.

use std::time::Instant;

use super::TrackerParams;
use super::{FilterConfig, FilterKind, Fix, FixMethod, FreeRay, Localiser, Obstacle, PoseFilter, Status, Update};
use crate::coords::{OdometryDelta, Pose};
use crate::field::FieldModel;
use crate::vision::VisionOutput;
use crate::vision::VisionParams;

/// What the robot's body reports between two frames.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Odometry since the previous frame.
    pub odometry: Option<OdometryDelta>,
    /// Absolute IMU heading, degrees counter-clockwise from field +x.
    pub imu_heading_deg: Option<f64>,
}

/// Whether the tracker knows where the robot is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackStatus {
    /// The pose is trusted (a fix fused recently; dead reckoning in between).
    Tracking,
    /// No trusted pose.
    Lost,
    /// The pose was restarted this frame (global search, persistent disagreement or placed by hand).
    Relocalised,
}

impl TrackStatus {
    /// Name used in output.
    pub fn name(self) -> &'static str {
        match self {
            TrackStatus::Tracking => "tracking",
            TrackStatus::Lost => "lost",
            TrackStatus::Relocalised => "relocalised",
        }
    }
}

/// One frame's localisation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Step {
    /// The fused pose, if trusted.
    pub pose: Option<Pose>,
    /// Its standard deviations: x, y (cm), heading (deg).
    pub sigma: [f64; 3],
    /// Covariance of x and y, cm² (0 without a pose).
    pub cov_xy_cm2: f64,
    /// Tracking, lost or relocalised.
    pub status: TrackStatus,
    /// The solver's own answer this frame, before fusion.
    pub fix: Fix,
    /// What the filter did with the fix (none when the fix was not trusted).
    pub update: Option<Update>,
    /// The prediction the solver started from (`None`: global search).
    pub estimate: Option<Pose>,
    /// How far the solver may move from the estimate, cm.
    pub bound_cm: f64,
    /// Free floor per obstacle ray (empty without a pose or with obstacles off).
    pub rays: Vec<FreeRay>,
    /// Obstacles found.
    pub obstacles: Vec<Obstacle>,
    /// Time for the whole step, microseconds.
    pub time_us: u64,
    /// The filter in use.
    pub filter: FilterKind,
}

/// Frames skipped between global searches while lost (a search over the grid costs about 2 ms).
const SEARCH_INTERVAL: u32 = 5;

/// Tracks the robot's pose from frame to frame.
pub struct Tracker {
    localiser: Localiser,
    filter: PoseFilter,
    use_imu: bool,
    coast_frames: u32,
    obstacles: bool,
    since_fix: u32,
    search_wait: u32,
    placed: bool,
    /// What the last fix considered, while the robot is lost (empty once it is not).
    last_candidates: Vec<super::Candidate>,
}

impl Tracker {
    /// A tracker for `field` with the config's vision and localisation settings.
    pub fn new(field: FieldModel, vision: &VisionParams, loc: &TrackerParams) -> Self {
        let filter = PoseFilter::new(FilterConfig {
            kind: loc.filter,
            odometry_noise: loc.odometry_noise,
            persistence: loc.persistence_frames,
            average_window: loc.average_window as usize,
            ..FilterConfig::default()
        });
        Tracker {
            localiser: Localiser::with_config(field, vision, loc),
            filter,
            use_imu: loc.use_imu_heading,
            coast_frames: loc.coast_frames,
            obstacles: loc.obstacles,
            since_fix: u32::MAX,
            search_wait: 0,
            placed: false,
            last_candidates: Vec::new(),
        }
    }

    /// The localiser (field, distance map, solver settings).
    pub fn localiser(&self) -> &Localiser {
        &self.localiser
    }

    /// The settings of the filter.
    pub fn filter_config(&self) -> &FilterConfig {
        self.filter.config()
    }

    /// Keeps the pose of another tracker (after a config change rebuilt this one).
    pub fn carry_over(&mut self, old: &Tracker) {
        if let Some(p) = old.filter.pose() {
            self.filter.reset(p, old.filter.sigma());
            self.since_fix = old.since_fix;
        }
    }

    /// Places the robot by hand: the next frame starts from `pose`.
    pub fn set_pose(&mut self, pose: Pose) {
        self.filter.reset(pose, [5.0, 5.0, 5.0]);
        self.since_fix = 0;
        self.search_wait = 0;
        self.placed = true;
    }

    /// Drops the pose: the next frame runs the global search (a user who sees the robot is
    /// wrong, or a robot carried across the field).
    pub fn relocalise(&mut self) {
        self.filter.clear();
        self.since_fix = u32::MAX;
        self.search_wait = 0;
    }

    /// Localises one frame.
    pub fn step(&mut self, out: &VisionOutput, motion: &Motion) -> Step {
        let started = Instant::now();
        if let Some(o) = motion.odometry.filter(OdometryDelta::is_finite) {
            self.filter.predict(&o);
        }
        let imu = motion.imu_heading_deg.filter(|h| h.is_finite());
        let heading = if self.use_imu { imu } else { None };
        let estimate = self.filter.pose();
        let mut searched = estimate.is_none();
        let mut fix = if estimate.is_none() && self.search_wait > 0 {
            self.search_wait -= 1;
            Fix {
                solution: None,
                status: Status::Lost,
                method: FixMethod::None,
                points: Vec::new(),
                time_us: 0,
                solve_us: 0,
                goal_estimate: None,
                mirror_correction: None,
                // Between searches a lost robot still shows what the last search considered.
                candidates: self.last_candidates.clone(),
            }
        } else {
            self.localiser.locate_hinted(out, estimate, heading, imu)
        };
        // A bad fit from the prediction: the robot may have been moved; look everywhere.
        if fix.status == Status::Lost && fix.method == FixMethod::Lm && self.search_wait == 0 {
            let (t, st) = (fix.time_us, fix.solve_us);
            let again = self.localiser.locate_hinted(out, None, heading, imu);
            searched = true;
            if again.status == Status::Tracking || again.solution.is_some() {
                fix = Fix { time_us: t + again.time_us, solve_us: st + again.solve_us, ..again };
            } else {
                fix.time_us += again.time_us;
                fix.solve_us += again.solve_us;
            }
        }
        self.last_candidates.clone_from(&fix.candidates);
        let mut update = None;
        let placed = std::mem::take(&mut self.placed);
        match (&fix.solution, fix.status) {
            (Some(s), Status::Tracking) => {
                let u = if searched {
                    self.filter.reset(s.pose, s.sigma);
                    Update::Reset
                } else {
                    self.filter.update(s.pose, s.sigma)
                };
                update = Some(u);
                if u != Update::Rejected {
                    self.since_fix = 0;
                }
                self.search_wait = 0;
            }
            _ => {
                if searched && fix.method == FixMethod::Search {
                    self.search_wait = SEARCH_INTERVAL;
                }
            }
        }
        if update.is_none() || update == Some(Update::Rejected) {
            self.since_fix = self.since_fix.saturating_add(1);
        }
        let status = if update == Some(Update::Reset) || placed {
            TrackStatus::Relocalised
        } else if self.since_fix <= self.coast_frames {
            TrackStatus::Tracking
        } else {
            TrackStatus::Lost
        };
        if status == TrackStatus::Lost {
            self.filter.clear();
        }
        let pose = if status == TrackStatus::Lost { None } else { self.filter.pose() };
        let (rays, obstacles) = match pose {
            Some(p) if self.obstacles => self.localiser.obstacles(out, p),
            _ => (Vec::new(), Vec::new()),
        };
        Step {
            pose,
            sigma: if pose.is_some() { self.filter.sigma() } else { [f64::INFINITY; 3] },
            cov_xy_cm2: if pose.is_some() { self.filter.cov_xy() } else { 0.0 },
            status,
            fix,
            update,
            estimate,
            bound_cm: self.localiser.solver.bound_cm,
            rays,
            obstacles,
            time_us: started.elapsed().as_micros() as u64,
            filter: self.filter.config().kind,
        }
    }
}

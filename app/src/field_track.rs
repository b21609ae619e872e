//! What the field view knows about one robot: its newest localisation and detections, a trail of
//! poses, per-frame figures for the plots (30 s) and whole frames of evidence (10 s) to inspect
//! after the fact. Fed from the frames the connection decodes; pure data, no UI.

use std::collections::VecDeque;

use omicam::field::GoalColour;
use omicam_protocol::pb;

/// Seconds of figures kept for the plots and the trail.
pub const HISTORY_S: f64 = 30.0;
/// Seconds of whole frames of evidence kept for inspection.
pub const EVIDENCE_S: f64 = 10.0;

/// A pose in field coordinates (cm, degrees counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldPose {
    /// x, cm.
    pub x: f64,
    /// y, cm.
    pub y: f64,
    /// Heading, degrees.
    pub heading_deg: f64,
}

impl FieldPose {
    /// From the protocol's pose.
    pub fn of(p: &pb::Pose) -> Self {
        Self { x: f64::from(p.x_cm), y: f64::from(p.y_cm), heading_deg: f64::from(p.heading_deg) }
    }

    /// A robot-relative point (cm, +x ahead, +y left) in field coordinates.
    pub fn field_from_robot(&self, rel: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        [self.x + c * rel[0] - s * rel[1], self.y + s * rel[0] + c * rel[1]]
    }
}

/// One frame's localisation and what the robot saw, as the field view draws it.
#[derive(Debug, Clone)]
pub struct Evidence {
    /// The server's frame number.
    pub frame_number: u64,
    /// Capture time on the robot, seconds since the Unix epoch.
    pub time_s: f64,
    /// The localisation as sent.
    pub localisation: pb::Localisation,
    /// The ball (best candidate) in field cm, with its distance from the robot.
    pub ball: Option<([f64; 2], f64)>,
    /// The seen goals' field positions.
    pub goals: Vec<(GoalColour, [f64; 2])>,
}

impl Evidence {
    /// The fused pose, if the robot knows where it is.
    pub fn pose(&self) -> Option<FieldPose> {
        self.localisation.pose.as_ref().map(FieldPose::of)
    }

    /// Tracking, lost or relocalised.
    pub fn status(&self) -> pb::LocaliserStatus {
        pb::LocaliserStatus::try_from(self.localisation.status).unwrap_or(pb::LocaliserStatus::Unspecified)
    }
}

/// Per-frame figures for the plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// The server's frame number.
    pub frame_number: u64,
    /// Capture time, seconds since the Unix epoch.
    pub time_s: f64,
    /// The fused pose, if any.
    pub pose: Option<FieldPose>,
    /// Its standard deviations (x, y cm; heading deg), when there is a pose.
    pub sigma: [f64; 3],
    /// Mean robust cost per point of the fix.
    pub cost: f64,
    /// Line points within the inlier distance, and all used.
    pub inliers: u32,
    /// Line points observed.
    pub points: u32,
    /// Observe and solve time, ms.
    pub solve_ms: f64,
    /// How far the fused pose moved since the previous frame with one, cm.
    pub jump_cm: Option<f64>,
    /// Odometry against vision: the prediction the solver started from to the fix, cm.
    pub prediction_gap_cm: Option<f64>,
    /// Tracking, lost or relocalised.
    pub status: pb::LocaliserStatus,
}

/// One robot's localisation over time.
#[derive(Debug, Default)]
pub struct FieldTrack {
    figures: VecDeque<Figures>,
    evidence: VecDeque<Evidence>,
}

/// The ball and goal classes of a robot's config, for reading detections.
#[derive(Debug, Clone, Default)]
pub struct Roles {
    /// The class with the ball role.
    pub ball: Option<u32>,
    /// The goal classes.
    pub goals: Vec<(u32, GoalColour)>,
}

impl FieldTrack {
    /// Adds one frame; drops what is older than the windows kept.
    pub fn push(
        &mut self,
        frame_number: u64,
        capture_us: u64,
        detections: &[pb::Detection],
        loc: &pb::Localisation,
        roles: &Roles,
    ) {
        let time_s = capture_us as f64 / 1e6;
        // A replay sought backwards, or a restarted server: the old history belongs to another time.
        if self.figures.back().is_some_and(|f| f.frame_number >= frame_number || f.time_s > time_s) {
            self.figures.clear();
            self.evidence.clear();
        }
        let best =
            |id: u32| detections.iter().find(|d| d.class_id == id && d.rank == 0 && d.visible && d.has_field_position);
        let ball = roles
            .ball
            .and_then(best)
            .map(|d| ([f64::from(d.field_x_cm), f64::from(d.field_y_cm)], f64::from(d.distance_cm)));
        let goals = roles
            .goals
            .iter()
            .filter_map(|&(id, colour)| best(id).map(|d| (colour, [f64::from(d.field_x_cm), f64::from(d.field_y_cm)])))
            .collect();
        let evidence = Evidence { frame_number, time_s, localisation: loc.clone(), ball, goals };
        let pose = evidence.pose();
        let previous = self.figures.iter().rev().find_map(|f| f.pose);
        let gap = match (&loc.estimate, &loc.fix) {
            (Some(e), Some(f)) => Some(f64::from(e.x_cm - f.x_cm).hypot(f64::from(e.y_cm - f.y_cm))),
            _ => None,
        };
        self.figures.push_back(Figures {
            frame_number,
            time_s,
            pose,
            sigma: [f64::from(loc.sigma_x_cm), f64::from(loc.sigma_y_cm), f64::from(loc.sigma_heading_deg)],
            cost: f64::from(loc.cost),
            inliers: loc.inliers,
            points: loc.points,
            solve_ms: f64::from(loc.solve_us) / 1000.0,
            jump_cm: pose.zip(previous).map(|(a, b)| (a.x - b.x).hypot(a.y - b.y)),
            prediction_gap_cm: gap,
            status: evidence.status(),
        });
        self.evidence.push_back(evidence);
        while self.figures.front().is_some_and(|f| time_s - f.time_s > HISTORY_S) {
            self.figures.pop_front();
        }
        while self.evidence.front().is_some_and(|e| time_s - e.time_s > EVIDENCE_S) {
            self.evidence.pop_front();
        }
    }

    /// The newest frame's evidence.
    pub fn latest(&self) -> Option<&Evidence> {
        self.evidence.back()
    }

    /// A held frame's evidence (the last 10 s).
    pub fn evidence(&self, frame_number: u64) -> Option<&Evidence> {
        self.evidence.iter().find(|e| e.frame_number == frame_number)
    }

    /// The frame numbers whose evidence is held, oldest first.
    pub fn evidence_span(&self) -> Option<(u64, u64)> {
        Some((self.evidence.front()?.frame_number, self.evidence.back()?.frame_number))
    }

    /// Per-frame figures, oldest first (the last 30 s).
    pub fn figures(&self) -> &VecDeque<Figures> {
        &self.figures
    }

    /// Poses of the last `seconds`, oldest first.
    pub fn trail(&self, seconds: f64) -> Vec<FieldPose> {
        let Some(now) = self.figures.back().map(|f| f.time_s) else { return Vec::new() };
        self.figures.iter().filter(|f| now - f.time_s <= seconds).filter_map(|f| f.pose).collect()
    }

    /// The held frame nearest a capture time (for a click on a plot).
    pub fn nearest_frame(&self, time_s: f64) -> Option<u64> {
        self.figures
            .iter()
            .min_by(|a, b| (a.time_s - time_s).abs().total_cmp(&(b.time_s - time_s).abs()))
            .map(|f| f.frame_number)
    }
}

/// The ball from several robots' sightings, weighted by 1/distance² (a near robot's estimate is
/// sharper: the dewarp's error grows with distance); returns the position and who saw it.
pub fn fuse_ball(sightings: &[(usize, [f64; 2], f64)]) -> Option<([f64; 2], Vec<usize>)> {
    let mut sum = [0.0; 2];
    let mut total = 0.0;
    for (_, p, d) in sightings {
        let w = 1.0 / d.max(10.0).powi(2);
        sum[0] += w * p[0];
        sum[1] += w * p[1];
        total += w;
    }
    (total > 0.0).then(|| ([sum[0] / total, sum[1] / total], sightings.iter().map(|s| s.0).collect()))
}

/// The 1-sigma ellipse of a 2-D covariance: semi-axes (cm) and the major axis's angle (radians).
pub fn ellipse(sx: f64, sy: f64, cxy: f64) -> ([f64; 2], f64) {
    let (a, b, c) = (sx * sx, cxy, sy * sy);
    let mean = (a + c) / 2.0;
    let root = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = (mean + root, (mean - root).max(0.0));
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    ([l1.sqrt(), l2.sqrt()], angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loc(x: f32, frame: u64) -> pb::Localisation {
        pb::Localisation {
            pose: Some(pb::Pose { x_cm: x, y_cm: 0.0, heading_deg: 0.0 }),
            status: pb::LocaliserStatus::Tracking as i32,
            estimate: Some(pb::Pose { x_cm: x + 3.0, y_cm: 4.0, heading_deg: 0.0 }),
            fix: Some(pb::Pose { x_cm: x, y_cm: 0.0, heading_deg: 0.0 }),
            iterations: frame as u32,
            ..Default::default()
        }
    }

    #[test]
    fn keeps_thirty_seconds_of_figures_and_ten_of_evidence_and_measures_jumps() {
        let mut t = FieldTrack::default();
        let roles = Roles::default();
        for k in 0..=400u64 {
            // 10 frames a second for 40 s.
            t.push(k + 1, 1_000_000 + k * 100_000, &[], &loc(k as f32, k), &roles);
        }
        let f = t.figures();
        assert!((f.back().unwrap().time_s - f.front().unwrap().time_s - 30.0).abs() < 0.11, "30 s of figures");
        assert_eq!(t.evidence_span(), Some((301, 401)));
        assert!(t.evidence(300).is_none() && t.evidence(350).is_some());
        assert_eq!(f.back().unwrap().jump_cm, Some(1.0));
        assert_eq!(f.back().unwrap().prediction_gap_cm, Some(5.0));
        assert_eq!(t.trail(1.0).len(), 11);
        assert_eq!(t.nearest_frame(1.0 + 35.04), Some(351));
        // A replay sought back: the history starts again.
        t.push(5, 1_000_000, &[], &loc(0.0, 0), &roles);
        assert_eq!(t.figures().len(), 1);
    }

    #[test]
    fn the_fused_ball_leans_to_the_nearer_robot_and_the_ellipse_follows_the_covariance() {
        let (p, who) = fuse_ball(&[(0, [0.0, 0.0], 20.0), (1, [30.0, 0.0], 60.0)]).unwrap();
        // Weights 1/400 and 1/3600: 30 * 0.1 = 3.
        assert!((p[0] - 3.0).abs() < 1e-9 && p[1] == 0.0 && who == [0, 1]);
        assert!(fuse_ball(&[]).is_none());
        let (axes, angle) = ellipse(2.0, 1.0, 0.0);
        assert!((axes[0] - 2.0).abs() < 1e-9 && (axes[1] - 1.0).abs() < 1e-9 && angle.abs() < 1e-9);
        // Fully correlated equal sigmas: a line along 45 degrees.
        let (axes, angle) = ellipse(1.0, 1.0, 1.0);
        assert!((axes[0] - 2f64.sqrt()).abs() < 1e-9 && axes[1] < 1e-6);
        assert!((angle - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
    }
}

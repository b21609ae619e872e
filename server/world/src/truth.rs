//! Ground truth of a rendered frame: what a perfect vision and localisation would report.

use super::camera::MirrorCamera;
use super::scene::OdometryDelta;
use omicam_core::coords::Pose;
use omicam_core::field::FieldModel;
use serde::Serialize;

/// One object as the frame shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectTruth {
    /// `ball`, `yellow_goal`, `blue_goal`, `robot` or `hand`.
    pub class: String,
    /// Unique within the frame (`ball`, `robot0`, ...).
    pub id: String,
    /// Field position (a goal's mouth centre), cm.
    pub field_xy_cm: [f64; 2],
    /// Robot-relative position, cm (+x ahead, +y left).
    pub robot_xy_cm: [f64; 2],
    /// Distance from the robot centre, cm.
    pub distance_cm: f64,
    /// Bearing, degrees counter-clockwise from ahead.
    pub bearing_deg: f64,
    /// Mean frame pixel of the pixels that show it (for a goal: its coloured inside, what a
    /// goal class should find); `null` when none do.
    pub centroid_px: Option<[f64; 2]>,
    /// `[x, y, w, h]` frame pixels around the pixels that show it; `null` when none do.
    pub bbox_px: Option<[u32; 4]>,
    /// Number of pixels that show it (for a goal: its coloured inside).
    pub pixels: u64,
    /// Shown pixels over pixels it would cover with no other object in front (0 when it is
    /// outside the mirror).
    pub visible_fraction: f64,
}

/// A line crossing along one of the localiser's rays.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinePoint {
    /// Ray index (ray 0 points straight ahead; rays go counter-clockwise).
    pub ray: usize,
    /// Bearing of the ray, degrees.
    pub bearing_deg: f64,
    /// Centre of the line crossing, robot-relative cm.
    pub robot_xy_cm: [f64; 2],
    /// The same point on the field, cm.
    pub field_xy_cm: [f64; 2],
    /// Distance from the robot centre, cm.
    pub distance_cm: f64,
    /// Pixel radius from the mirror centre where the crossing is seen.
    pub radius_px: f64,
}

/// Everything true about one rendered frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameTruth {
    /// Frame number in the scene.
    pub frame: u64,
    /// Seconds since the scene started.
    pub time_s: f64,
    /// The robot's pose.
    pub pose: Pose,
    /// What odometry reported for the motion into this frame.
    pub odometry: OdometryDelta,
    /// What the IMU reported as heading.
    pub imu_heading_deg: f64,
    /// The robot was kidnapped into this frame.
    pub kidnapped: bool,
    /// The exact camera and mirror model the frame was drawn with.
    pub camera: MirrorCamera,
    /// Ball, goals, robots and hands.
    pub objects: Vec<ObjectTruth>,
    /// True line crossings along evenly spaced rays (filled by [`line_points`] on request).
    pub line_points: Vec<LinePoint>,
}

impl ObjectTruth {
    /// Whether every pixel showing the object lies inside the frame rectangle `[x, y, w, h]`
    /// (false when it shows no pixel).
    pub fn within(&self, rect: [u32; 4]) -> bool {
        self.bbox_px.is_some_and(|[x, y, w, h]| {
            x >= rect[0] && y >= rect[1] && x + w <= rect[0] + rect[2] && y + h <= rect[1] + rect[3]
        })
    }
}

impl FrameTruth {
    /// The first object of a class.
    pub fn object(&self, class: &str) -> Option<&ObjectTruth> {
        self.objects.iter().find(|o| o.class == class)
    }
}

/// Line crossings along `rays` evenly spaced rays from the robot, over the floor distances the
/// mirror shows (body edge to mirror edge). Pure geometry: a crossing behind a robot is listed.
pub fn line_points(field: &FieldModel, camera: &MirrorCamera, pose: &Pose, rays: usize) -> Vec<LinePoint> {
    let prims = field.primitives();
    let on_line = |p: [f64; 2]| prims.iter().any(|q| q.nearest(p).0 <= q.half_width(field.line_width_cm));
    let [near, far] = camera.floor_range_cm();
    let step = 0.25;
    let mut out = Vec::new();
    for ray in 0..rays {
        let bearing = 360.0 * ray as f64 / rays as f64;
        let (sb, cb) = bearing.to_radians().sin_cos();
        let at = |s: f64| pose.field_from_robot([cb * s, sb * s]);
        let refine = |mut a: f64, mut b: f64, inside_at_b: bool| {
            for _ in 0..20 {
                let m = 0.5 * (a + b);
                if on_line(at(m)) == inside_at_b {
                    b = m;
                } else {
                    a = m;
                }
            }
            0.5 * (a + b)
        };
        let mut s = near;
        let mut inside = on_line(at(s));
        let mut entry = if inside { Some(s) } else { None };
        while s < far {
            let next = (s + step).min(far);
            let now = on_line(at(next));
            if now != inside {
                let edge = refine(s, next, now);
                if now {
                    entry = Some(edge);
                } else if let Some(e) = entry.take() {
                    let mid = 0.5 * (e + edge);
                    let rel = [cb * mid, sb * mid];
                    out.push(LinePoint {
                        ray,
                        bearing_deg: bearing,
                        robot_xy_cm: rel,
                        field_xy_cm: pose.field_from_robot(rel),
                        distance_cm: mid,
                        radius_px: camera.profile.radius_px(mid, camera.radius_px).unwrap_or(camera.radius_px),
                    });
                }
                inside = now;
            }
            s = next;
        }
    }
    out
}

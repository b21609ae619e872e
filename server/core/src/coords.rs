//! The project's one coordinate convention, written in one place.
//!
//! - Field: origin at the field centre, +x along the long axis toward the blue goal, +y to the
//!   left of +x, centimetres. Heading in degrees counter-clockwise from +x.
//! - Robot: +x straight ahead, +y to the robot's left, centimetres; bearing in degrees
//!   counter-clockwise from straight ahead.
//! - Image: pixels, x right, y down, about the mirror centre. The camera looks up into the mirror,
//!   so the robot's front is image up and the robot's left is image left.

/// A robot pose on the field.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// Field x in cm.
    pub x_cm: f64,
    /// Field y in cm.
    pub y_cm: f64,
    /// Heading in degrees, counter-clockwise from field +x.
    pub heading_deg: f64,
}

impl Pose {
    /// Field point of a robot-relative point seen from this pose.
    pub fn field_from_robot(&self, robot_xy_cm: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let [x, y] = robot_xy_cm;
        [self.x_cm + c * x - s * y, self.y_cm + s * x + c * y]
    }

    /// Robot-relative point of a field point seen from this pose.
    pub fn robot_from_field(&self, field_xy_cm: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let dx = field_xy_cm[0] - self.x_cm;
        let dy = field_xy_cm[1] - self.y_cm;
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

/// Robot-frame motion since the previous frame, as odometry reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct OdometryDelta {
    /// Forward, cm.
    pub forward_cm: f64,
    /// Left, cm.
    pub left_cm: f64,
    /// Heading change, degrees.
    pub heading_deg: f64,
}

impl OdometryDelta {
    /// Where a robot at `pose` ends up after this motion (translation in the start frame).
    pub fn apply(&self, pose: Pose) -> Pose {
        let [x, y] = pose.field_from_robot([self.forward_cm, self.left_cm]);
        Pose { x_cm: x, y_cm: y, heading_deg: pose.heading_deg + self.heading_deg }
    }

    /// This motion followed by `next` (given in the frame this one ends in), as one motion.
    pub fn then(&self, next: &OdometryDelta) -> OdometryDelta {
        let end = next.apply(self.apply(Pose::default()));
        OdometryDelta { forward_cm: end.x_cm, left_cm: end.y_cm, heading_deg: end.heading_deg }
    }

    /// Whether every component is a finite number.
    pub fn is_finite(&self) -> bool {
        self.forward_cm.is_finite() && self.left_cm.is_finite() && self.heading_deg.is_finite()
    }
}

/// Smallest signed difference `a - b` between two headings, degrees in [-180, 180).
pub fn heading_diff_deg(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// Unit direction (robot frame) of an image offset from the mirror centre, and its radius in px.
///
/// `dx_px`, `dy_px` are image offsets (x right, y down). Returns `(forward, left, radius_px)`.
pub fn robot_direction_from_image(dx_px: f64, dy_px: f64) -> (f64, f64, f64) {
    let r = dx_px.hypot(dy_px);
    if r == 0.0 {
        return (1.0, 0.0, 0.0);
    }
    (-dy_px / r, -dx_px / r, r)
}

/// Image offset (x right, y down) from the mirror centre of a robot-frame direction at radius r.
pub fn image_from_robot_direction(forward: f64, left: f64, radius_px: f64) -> (f64, f64) {
    let n = forward.hypot(left);
    if n == 0.0 {
        return (0.0, 0.0);
    }
    (-left / n * radius_px, -forward / n * radius_px)
}

/// Bearing in degrees, counter-clockwise from straight ahead, of a robot-frame vector.
pub fn bearing_deg(forward: f64, left: f64) -> f64 {
    left.atan2(forward).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_transforms_are_inverse() {
        let pose = Pose { x_cm: 30.0, y_cm: -12.0, heading_deg: 73.0 };
        let p = [41.0, -7.5];
        let f = pose.field_from_robot(p);
        let back = pose.robot_from_field(f);
        assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9);
    }

    #[test]
    fn odometry_composes_like_applying_twice() {
        let a = OdometryDelta { forward_cm: 10.0, left_cm: 2.0, heading_deg: 30.0 };
        let b = OdometryDelta { forward_cm: -3.0, left_cm: 5.0, heading_deg: -12.0 };
        let start = Pose { x_cm: 5.0, y_cm: -7.0, heading_deg: 100.0 };
        let (one, two) = (a.then(&b).apply(start), b.apply(a.apply(start)));
        assert!((one.x_cm - two.x_cm).abs() < 1e-9 && (one.y_cm - two.y_cm).abs() < 1e-9);
        assert!((one.heading_deg - two.heading_deg).abs() < 1e-9);
        assert!((heading_diff_deg(-170.0, 170.0) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn heading_90_turns_forward_into_field_plus_y() {
        let pose = Pose { x_cm: 0.0, y_cm: 0.0, heading_deg: 90.0 };
        let f = pose.field_from_robot([10.0, 0.0]);
        assert!(f[0].abs() < 1e-9 && (f[1] - 10.0).abs() < 1e-9);
    }

    #[test]
    fn image_up_is_forward_and_image_left_is_left() {
        let (f, l, r) = robot_direction_from_image(0.0, -5.0);
        assert_eq!((f, l, r), (1.0, 0.0, 5.0));
        let (f, l, _) = robot_direction_from_image(-5.0, 0.0);
        assert_eq!((f, l), (0.0, 1.0));
        assert!((bearing_deg(0.0, 1.0) - 90.0).abs() < 1e-12);
        let (dx, dy) = image_from_robot_direction(0.0, 1.0, 5.0);
        assert_eq!((dx, dy), (-5.0, 0.0));
    }
}

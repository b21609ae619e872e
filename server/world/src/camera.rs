//! The catadioptric camera: a viewpoint `height_cm` above the floor looking through a
//! rotationally symmetric mirror.
//!
//! The mirror profile is given the way calibration measures it: the floor distance `d(r)` a ray
//! through pixel radius `r` lands at. The ray's depression angle is then `atan(h / d(r))`, so a
//! point at height `z` and horizontal distance `s` is seen where `d(r) = s * h / (h - z)`. The
//! renderer and the ground truth both use this one model.

use omicam_core::coords;
use omicam_core::vision::DewarpModel;
use serde::{Deserialize, Serialize};

/// The camera and mirror of a synthetic robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MirrorCamera {
    /// Frame size in pixels.
    pub frame_size: [u32; 2],
    /// Mirror centre in frame pixels.
    pub centre_px: [f64; 2],
    /// Mirror radius in pixels (along the ellipse's major axis).
    pub radius_px: f64,
    /// Radius of the robot's own body seen in the mirror centre.
    pub body_radius_px: f64,
    /// Height of the effective viewpoint above the floor.
    pub height_cm: f64,
    /// Floor distance of pixel radius (increasing over the mirror).
    pub profile: DewarpModel,
    /// Mirror ellipse: ratio of minor to major axis (1 = circle).
    pub ellipse_ratio: f64,
    /// Direction of the major axis, degrees from image +x.
    pub ellipse_angle_deg: f64,
}

impl Default for MirrorCamera {
    /// The 2020 robot: 1280x720 frame, mirror at (643, 361) (the default crop (248, 6) plus the
    /// default config's centre), radius 384 px, body 55 px, the 2020 mirror's fitted profile.
    /// Viewpoint height 20 cm is picked (RoboCupJunior robots are at most 22 cm tall).
    fn default() -> Self {
        MirrorCamera {
            frame_size: [1280, 720],
            centre_px: [643.0, 361.0],
            radius_px: 384.0,
            body_radius_px: 55.0,
            height_cm: 20.0,
            profile: DewarpModel::default(),
            ellipse_ratio: 1.0,
            ellipse_angle_deg: 0.0,
        }
    }
}

/// A pixel's viewing ray in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelRay {
    /// Unit horizontal direction: forward component.
    pub forward: f64,
    /// Unit horizontal direction: left component.
    pub left: f64,
    /// Radius on the (circular) mirror in pixels.
    pub radius_px: f64,
    /// Where the ray meets the floor, horizontal distance in cm.
    pub floor_cm: f64,
}

impl MirrorCamera {
    /// Checks the camera is usable; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.frame_size[0] == 0 || self.frame_size[1] == 0 || self.frame_size[0] > 8192 || self.frame_size[1] > 8192
        {
            return Err("frame_size: expected two sizes in 1..=8192".into());
        }
        if !(self.radius_px > 1.0 && self.body_radius_px >= 0.0 && self.body_radius_px < self.radius_px) {
            return Err("radius_px / body_radius_px: expected 0 <= body < radius".into());
        }
        if self.height_cm.is_nan() || self.height_cm <= 0.0 {
            return Err("height_cm: expected a positive height".into());
        }
        if !(self.ellipse_ratio > 0.5 && self.ellipse_ratio <= 1.0) {
            return Err("ellipse_ratio: expected a value in (0.5, 1]".into());
        }
        self.profile.validate().map_err(|e| format!("profile: {e}"))?;
        let mut prev = f64::NEG_INFINITY;
        for i in 0..=64 {
            let r = self.body_radius_px + (self.radius_px - self.body_radius_px) * f64::from(i) / 64.0;
            let d = self.profile.distance_cm(r);
            if !(d > prev && d > 0.0) {
                return Err(format!("profile: must be positive and increasing over the mirror, fails at {r:.0} px"));
            }
            prev = d;
        }
        Ok(())
    }

    fn axes(&self) -> (f64, f64) {
        let (s, c) = self.ellipse_angle_deg.to_radians().sin_cos();
        (c, s)
    }

    /// Offset on the circular mirror of a frame pixel (undoing the ellipse).
    pub fn mirror_offset(&self, px: [f64; 2]) -> [f64; 2] {
        let (c, s) = self.axes();
        let (dx, dy) = (px[0] - self.centre_px[0], px[1] - self.centre_px[1]);
        let (a, b) = (c * dx + s * dy, -s * dx + c * dy);
        let b = b / self.ellipse_ratio;
        [c * a - s * b, s * a + c * b]
    }

    /// Frame pixel of an offset on the circular mirror (applying the ellipse).
    pub fn frame_px(&self, offset: [f64; 2]) -> [f64; 2] {
        let (c, s) = self.axes();
        let (a, b) = (c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]);
        let b = b * self.ellipse_ratio;
        [self.centre_px[0] + c * a - s * b, self.centre_px[1] + s * a + c * b]
    }

    /// The viewing ray of a frame pixel, if it falls on the mirror outside the robot's body.
    pub fn ray(&self, px: [f64; 2]) -> Option<PixelRay> {
        let o = self.mirror_offset(px);
        let (forward, left, r) = coords::robot_direction_from_image(o[0], o[1]);
        if r < self.body_radius_px || r >= self.radius_px {
            return None;
        }
        Some(PixelRay { forward, left, radius_px: r, floor_cm: self.profile.distance_cm(r) })
    }

    /// Frame pixel where a robot-relative point `[forward, left, height]` (cm) is seen, if the
    /// mirror shows it (below the viewpoint, within the mirror, outside the body).
    pub fn project(&self, robot_xyz_cm: [f64; 3]) -> Option<[f64; 2]> {
        let [f, l, z] = robot_xyz_cm;
        let h = self.height_cm;
        if z >= h {
            return None;
        }
        let s = f.hypot(l);
        let d = s * h / (h - z);
        let r = self.profile.radius_px(d, self.radius_px)?;
        if r < self.body_radius_px {
            return None;
        }
        let (dx, dy) = coords::image_from_robot_direction(f, l, r);
        Some(self.frame_px([dx, dy]))
    }

    /// Robot-relative floor point `[forward, left]` (cm) seen at a frame pixel.
    pub fn unproject_floor(&self, px: [f64; 2]) -> Option<[f64; 2]> {
        self.ray(px).map(|r| [r.forward * r.floor_cm, r.left * r.floor_cm])
    }

    /// Sets a vision config's mirror centre, radius, dewarp model and viewpoint height to this
    /// camera's exact values (the crop is kept), so frames it renders are measured with the
    /// world's own model.
    pub fn apply_to(&self, vision: &mut omicam_core::config::VisionConfig) {
        vision.mirror_centre_px =
            [self.centre_px[0] - f64::from(vision.crop.x), self.centre_px[1] - f64::from(vision.crop.y)];
        vision.mirror_radius_px = self.radius_px;
        vision.dewarp = self.profile.clone();
        vision.camera_height_cm = Some(self.height_cm);
    }

    /// The floor distance range the mirror covers, `[at the body edge, at the mirror edge]`.
    pub fn floor_range_cm(&self) -> [f64; 2] {
        [self.profile.distance_cm(self.body_radius_px), self.profile.distance_cm(self.radius_px)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_round_trip_within_a_tenth_of_a_millimetre() {
        let mut cam = MirrorCamera::default();
        for (ratio, angle, offset) in [(1.0, 0.0, [0.0, 0.0]), (0.96, 30.0, [6.0, -4.0])] {
            cam.ellipse_ratio = ratio;
            cam.ellipse_angle_deg = angle;
            cam.centre_px = [643.0 + offset[0], 361.0 + offset[1]];
            let [near, far] = cam.floor_range_cm();
            for i in 0..200 {
                let bearing = f64::from(i) * 1.7;
                let d = near + (far - near) * (f64::from(i) + 0.5) / 200.0;
                let p = [d * bearing.to_radians().cos(), d * bearing.to_radians().sin()];
                let px = cam.project([p[0], p[1], 0.0]).unwrap();
                let back = cam.unproject_floor(px).unwrap();
                assert!((back[0] - p[0]).hypot(back[1] - p[1]) < 0.01, "{p:?} -> {px:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn raised_points_appear_farther_out_than_their_footprint() {
        let cam = MirrorCamera::default();
        let floor = cam.project([50.0, 0.0, 0.0]).unwrap();
        let raised = cam.project([50.0, 0.0, 10.0]).unwrap();
        // Forward is image up: a raised point is seen at a larger radius, higher in the image.
        assert!(raised[1] < floor[1] && (raised[0] - floor[0]).abs() < 1e-9);
        assert!(cam.project([50.0, 0.0, 25.0]).is_none());
    }

    #[test]
    fn invalid_cameras_name_the_key() {
        let cam = MirrorCamera { profile: DewarpModel::Exp { a: 1.7, b: -0.01 }, ..MirrorCamera::default() };
        assert!(cam.validate().unwrap_err().contains("profile"));
        let cam = MirrorCamera { ellipse_ratio: 0.2, ..MirrorCamera::default() };
        assert!(cam.validate().unwrap_err().contains("ellipse_ratio"));
        MirrorCamera::default().validate().unwrap();
    }
}

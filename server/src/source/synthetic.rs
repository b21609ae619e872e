//! The built-in synthetic camera: a moving robot on an international RoboCup Junior field, seen
//! through a rotationally symmetric mirror, rendered from the same mirror model the vision uses.
//!
//! Each pixel's ground ray is precomputed once (pixel radius -> ground distance by the mirror
//! model, direction by the project's image convention), so a frame costs one rotation and one
//! texture lookup per mirror pixel. This first renderer treats everything as floor texture
//! (goal interiors and the ball are painted where they stand); ground truth is exact for it.

use super::{FrameSource, SourceError};
use crate::coords::{self, Pose};
use crate::frame::RgbImage;
use crate::vision::DewarpModel;

/// Frame size of the synthetic camera (the 2020 robot's capture size).
pub const FRAME_WIDTH: u32 = 1280;
/// Frame height.
pub const FRAME_HEIGHT: u32 = 720;
/// Mirror centre in frame pixels: the default crop (248, 6) plus the default config's centre.
pub const MIRROR_CENTRE: [f64; 2] = [248.0 + 395.0, 6.0 + 355.0];
/// Mirror radius in pixels.
pub const MIRROR_RADIUS_PX: f64 = 384.0;
/// The robot's own body radius as seen in the mirror.
pub const BODY_RADIUS_PX: f64 = 55.0;
/// RoboCup Junior ball radius (74 mm ball).
pub const BALL_RADIUS_CM: f64 = 3.7;

// International field: line rectangle 193 x 132 cm between centres on a 243 x 182 cm board.
const BOARD: [f64; 2] = [243.0, 182.0];
const LINES_HALF: [f64; 2] = [96.5, 66.0];
const LINE_HALF_WIDTH_CM: f64 = 1.0;
const GOAL_HALF_WIDTH_CM: f64 = 30.0;
const GOAL_DEPTH_CM: f64 = 10.0;
const PENALTY_DEPTH_CM: f64 = 25.0;
const PENALTY_HALF_WIDTH_CM: f64 = 35.0;
const TEXELS_PER_CM: f64 = 2.0;

#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Material {
    Grass = 0,
    Line = 1,
    YellowGoal = 2,
    BlueGoal = 3,
    Wall = 4,
}

const PALETTE: [[f32; 3]; 5] = [
    [38.0, 135.0, 62.0],   // grass
    [236.0, 236.0, 230.0], // line
    [232.0, 205.0, 40.0],  // yellow goal
    [35.0, 85.0, 215.0],   // blue goal
    [28.0, 28.0, 32.0],    // wall / outside the board
];
const BALL_RGB: [f32; 3] = [255.0, 105.0, 20.0];
const BODY_RGB: [u8; 3] = [48, 48, 54];

/// What the synthetic camera knows about a frame it rendered.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SyntheticTruth {
    /// Robot pose on the field.
    pub pose: Pose,
    /// Ball centre on the field, cm.
    pub ball_field_xy_cm: [f64; 2],
    /// Ball centre robot-relative, cm.
    pub ball_robot_xy_cm: [f64; 2],
    /// Ball centre in frame pixels, where it lies inside the mirror.
    pub ball_centroid_px: Option<[f64; 2]>,
}

/// The synthetic camera source.
pub struct SyntheticCamera {
    model: DewarpModel,
    fps: f64,
    frame: u64,
    texture: Vec<u8>,
    tex_size: [usize; 2],
    /// (pixel index, ground x ahead cm, ground y left cm, light 0-1)
    rays: Vec<(u32, f32, f32, f32)>,
    base: RgbImage,
}

impl SyntheticCamera {
    /// A camera at `fps` with the default (2020-like) mirror.
    pub fn new(fps: f64) -> Self {
        Self::with_model(fps, DewarpModel::default())
    }

    /// A camera whose mirror follows `model`.
    pub fn with_model(fps: f64, model: DewarpModel) -> Self {
        let (texture, tex_size) = build_texture();
        let mut base = RgbImage::new(FRAME_WIDTH, FRAME_HEIGHT);
        let mut rays = Vec::new();
        for y in 0..FRAME_HEIGHT {
            for x in 0..FRAME_WIDTH {
                let dx = f64::from(x) - MIRROR_CENTRE[0];
                let dy = f64::from(y) - MIRROR_CENTRE[1];
                let (fwd, left, r) = coords::robot_direction_from_image(dx, dy);
                let idx = y * FRAME_WIDTH + x;
                if r < BODY_RADIUS_PX {
                    let shade = if (r as u32 / 12).is_multiple_of(2) { 0 } else { 14 };
                    let i = idx as usize * 3;
                    base.data[i..i + 3].copy_from_slice(&BODY_RGB.map(|c| c + shade));
                } else if r < MIRROR_RADIUS_PX {
                    let d = model.distance_cm(r);
                    // Vignette toward the mirror edge, as a real mirror dims there.
                    let light = 1.0 - 0.25 * (r / MIRROR_RADIUS_PX).powi(2);
                    rays.push((idx, (fwd * d) as f32, (left * d) as f32, light as f32));
                }
            }
        }
        Self { model, fps, frame: 0, texture, tex_size, rays, base }
    }

    /// The mirror model the camera renders with (the ground truth for calibration).
    pub fn model(&self) -> &DewarpModel {
        &self.model
    }

    /// Robot pose and ball position at frame `n` (a slow figure of eight with turning).
    pub fn truth(&self, n: u64) -> SyntheticTruth {
        let t = n as f64 / self.fps.max(1.0);
        let pose =
            Pose { x_cm: 45.0 * (0.25 * t).sin(), y_cm: 25.0 * (0.5 * t).sin(), heading_deg: 25.0 * (0.2 * t).sin() };
        let ball = [70.0 * (0.31 * t + 0.5).sin(), 45.0 * (0.47 * t).sin()];
        let rel = pose.robot_from_field(ball);
        let dist = rel[0].hypot(rel[1]);
        let centroid = self.model.radius_px(dist, MIRROR_RADIUS_PX).filter(|&r| r > BODY_RADIUS_PX).map(|r| {
            let (dx, dy) = coords::image_from_robot_direction(rel[0], rel[1], r);
            [MIRROR_CENTRE[0] + dx, MIRROR_CENTRE[1] + dy]
        });
        SyntheticTruth { pose, ball_field_xy_cm: ball, ball_robot_xy_cm: rel, ball_centroid_px: centroid }
    }

    /// Renders frame `n` without advancing the camera.
    pub fn render(&self, n: u64) -> RgbImage {
        let truth = self.truth(n);
        let mut img = self.base.clone();
        let (s, c) = truth.pose.heading_deg.to_radians().sin_cos();
        let (s, c) = (s as f32, c as f32);
        let (px, py) = (truth.pose.x_cm as f32, truth.pose.y_cm as f32);
        let (bx, by) = (truth.ball_field_xy_cm[0] as f32, truth.ball_field_xy_cm[1] as f32);
        let ball_r2 = (BALL_RADIUS_CM * BALL_RADIUS_CM) as f32;
        let [tw, th] = self.tex_size;
        let k = TEXELS_PER_CM as f32;
        let mut seed = (n.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1) as u32;
        for &(idx, rx, ry, light) in &self.rays {
            let fx = px + c * rx - s * ry;
            let fy = py + s * rx + c * ry;
            let colour = if (fx - bx) * (fx - bx) + (fy - by) * (fy - by) <= ball_r2 {
                BALL_RGB
            } else {
                let tx = ((fx + BOARD[0] as f32 / 2.0) * k) as isize;
                let ty = ((BOARD[1] as f32 / 2.0 - fy) * k) as isize;
                let m = if tx >= 0 && ty >= 0 && (tx as usize) < tw && (ty as usize) < th {
                    self.texture[ty as usize * tw + tx as usize]
                } else {
                    Material::Wall as u8
                };
                PALETTE[m as usize]
            };
            // xorshift32: cheap deterministic sensor noise of +-3 levels.
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            let noise = (seed >> 29) as f32 - 3.5;
            let i = idx as usize * 3;
            for (out, c) in img.data[i..i + 3].iter_mut().zip(colour) {
                *out = (c * light + noise).clamp(0.0, 255.0) as u8;
            }
        }
        img
    }
}

/// Rasterises the field into material texels (row 0 = field y max, column 0 = field x min).
fn build_texture() -> (Vec<u8>, [usize; 2]) {
    let tw = (BOARD[0] * TEXELS_PER_CM) as usize;
    let th = (BOARD[1] * TEXELS_PER_CM) as usize;
    let mut tex = vec![Material::Grass as u8; tw * th];
    let near = |v: f64, c: f64| (v - c).abs() <= LINE_HALF_WIDTH_CM;
    for ty in 0..th {
        for tx in 0..tw {
            let x = (tx as f64 + 0.5) / TEXELS_PER_CM - BOARD[0] / 2.0;
            let y = BOARD[1] / 2.0 - (ty as f64 + 0.5) / TEXELS_PER_CM;
            let (ax, ay) = (x.abs(), y.abs());
            let in_x = ax <= LINES_HALF[0] + LINE_HALF_WIDTH_CM;
            let in_y = ay <= LINES_HALF[1] + LINE_HALF_WIDTH_CM;
            let mut m = Material::Grass;
            // Outer rectangle.
            if (near(ax, LINES_HALF[0]) && in_y) || (near(ay, LINES_HALF[1]) && in_x) {
                m = Material::Line;
            }
            // Penalty areas: a box in front of each goal.
            let pen_x = LINES_HALF[0] - PENALTY_DEPTH_CM;
            if (near(ax, pen_x) && ay <= PENALTY_HALF_WIDTH_CM + LINE_HALF_WIDTH_CM)
                || (near(ay, PENALTY_HALF_WIDTH_CM) && ax >= pen_x - LINE_HALF_WIDTH_CM && ax <= LINES_HALF[0])
            {
                m = Material::Line;
            }
            // Goal interiors behind the goal lines: blue at +x, yellow at -x.
            if ax > LINES_HALF[0] + LINE_HALF_WIDTH_CM
                && ax <= LINES_HALF[0] + GOAL_DEPTH_CM
                && ay <= GOAL_HALF_WIDTH_CM
            {
                m = if x > 0.0 { Material::BlueGoal } else { Material::YellowGoal };
            }
            tex[ty * tw + tx] = m as u8;
        }
    }
    (tex, [tw, th])
}

impl FrameSource for SyntheticCamera {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let img = self.render(self.frame);
        self.frame += 1;
        Ok(img)
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn describe(&self) -> String {
        format!("synthetic camera {FRAME_WIDTH}x{FRAME_HEIGHT} at {} fps", self.fps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::vision::Vision;

    #[test]
    fn renders_are_deterministic() {
        let cam = SyntheticCamera::new(30.0);
        assert!(cam.render(17) == cam.render(17));
        assert!(cam.render(17) != cam.render(18));
    }

    #[test]
    fn vision_finds_the_ball_where_the_truth_says() {
        let cam = SyntheticCamera::new(30.0);
        let cfg = Config::default();
        let mut vision = Vision::new(&cfg).unwrap();
        let mut checked = 0;
        for n in (0..600).step_by(37) {
            let truth = cam.truth(n);
            let Some(px) = truth.ball_centroid_px else {
                continue;
            };
            let true_d = truth.ball_robot_xy_cm[0].hypot(truth.ball_robot_xy_cm[1]);
            // Closer than this the flat disc spans a large range of mirror radii and its pixel
            // centroid is pulled toward the robot (the near side is magnified most).
            if true_d < 25.0 {
                continue;
            }
            let out = vision.process(&cam.render(n));
            let ball = out.detections.iter().find(|d| d.class == "ball" && d.rank == 0).expect("ball detected");
            let crop = cfg.vision.crop;
            let got = [ball.centroid_px[0] + f64::from(crop.x), ball.centroid_px[1] + f64::from(crop.y)];
            assert!((got[0] - px[0]).hypot(got[1] - px[1]) < 2.0, "frame {n}: {got:?} vs {px:?}");
            // A flat disc's pixel centroid sits slightly outward of its centre (the mirror
            // magnifies the near side), so allow 3 %.
            assert!(
                (ball.distance_cm - true_d).abs() < 0.03 * true_d + 0.5,
                "frame {n}: {} vs {true_d}",
                ball.distance_cm
            );
            checked += 1;
        }
        assert!(checked >= 8, "only {checked} frames had a visible ball");
    }

    #[test]
    fn both_goals_and_lines_are_classified() {
        let cam = SyntheticCamera::new(30.0);
        let cfg = Config::default();
        let mut vision = Vision::new(&cfg).unwrap();
        let out = vision.process(&cam.render(0));
        for goal in ["yellow_goal", "blue_goal"] {
            assert!(out.detections.iter().any(|d| d.class == goal), "{goal} not found");
        }
        let line = cfg.class_id("line").unwrap() as usize;
        assert!(out.masks[line].data.iter().filter(|&&v| v != 0).count() > 1000);
    }
}

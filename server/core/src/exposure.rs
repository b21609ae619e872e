//! Automatic exposure: keep the carpet's brightness where the colour thresholds were tuned. The
//! measure is the mean luminance of the floor near the robot (inside the mirror, where the
//! carpet is), not the whole image, so a bright hall or a window beyond the walls does not
//! darken the field. NUbots won the 2005 variable lighting challenge setting the shutter from
//! the image's mean brightness; this adds a deadband and a rate limit so it does not hunt.

use crate::frame::RgbImage;

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExposureConfig {
    /// The floor's mean luma (0-255, BT.601) to hold.
    pub target_y: f64,
    /// Exposure limits, relative to the nominal exposure.
    pub min: f64,
    /// Upper limit.
    pub max: f64,
    /// No change while the measure is within this share of the target.
    pub deadband: f64,
    /// Largest change per frame, as a ratio (1.25: at most 25 % brighter or 20 % darker).
    pub max_step: f64,
    /// Share of the needed correction applied per frame (1: all of it; less damps overshoot
    /// when the camera applies a change a frame late).
    pub gain: f64,
}

impl Default for ExposureConfig {
    fn default() -> Self {
        ExposureConfig { target_y: 110.0, min: 0.25, max: 8.0, deadband: 0.04, max_step: 1.35, gain: 0.8 }
    }
}

/// What the controller did this frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ExposureState {
    /// The measured floor luma.
    pub mean_y: f64,
    /// The exposure now asked of the camera.
    pub exposure: f64,
    /// Within the deadband: no change asked.
    pub settled: bool,
    /// At a limit and still off target (too dark at `max`, too bright at `min`).
    pub saturated: bool,
}

/// The controller: one exposure, stepped once per frame.
#[derive(Debug, Clone)]
pub struct AutoExposure {
    /// Settings.
    pub cfg: ExposureConfig,
    exposure: f64,
}

impl AutoExposure {
    /// A controller starting at `exposure`.
    pub fn new(cfg: ExposureConfig, exposure: f64) -> Self {
        AutoExposure { cfg, exposure: exposure.clamp(cfg.min, cfg.max) }
    }

    /// The exposure asked of the camera.
    pub fn exposure(&self) -> f64 {
        self.exposure
    }

    /// Takes one frame's measure (taken at the current exposure) and returns the next exposure.
    /// A measure that is not a positive finite number changes nothing.
    pub fn step(&mut self, mean_y: f64) -> ExposureState {
        let c = self.cfg;
        let error = mean_y / c.target_y - 1.0;
        let settled = !(mean_y.is_finite() && mean_y > 0.0) || error.abs() <= c.deadband;
        if !settled {
            // Luma is roughly proportional to exposure below saturation: the ratio that would
            // land on the target, damped and rate-limited, in log space so up and down are
            // symmetric.
            let wanted = (c.target_y / mean_y).ln() * c.gain;
            let limit = c.max_step.ln();
            self.exposure = (self.exposure * wanted.clamp(-limit, limit).exp()).clamp(c.min, c.max);
        }
        let saturated =
            (error < -c.deadband && self.exposure >= c.max) || (error > c.deadband && self.exposure <= c.min);
        ExposureState { mean_y, exposure: self.exposure, settled, saturated }
    }
}

/// The floor's ring for [`mean_floor_y`] under `v`: the mirror centre, and radii from just past
/// the robot's body out to 100 cm on the floor, short of the walls and the hall.
pub fn floor_ring(v: &crate::config::VisionConfig) -> ([f64; 2], f64, f64) {
    let r_out = v.dewarp.radius_px(100.0, v.mirror_radius_px).unwrap_or(0.6 * v.mirror_radius_px);
    (v.mirror_centre_px, v.robot_mask_radius_px + 4.0, r_out)
}

/// Mean luma (BT.601) of the pixels between radii `r_in` and `r_out` around `centre` in `img`,
/// every `step`-th pixel each way: the floor around the robot, not the hall beyond it.
pub fn mean_floor_y(img: &RgbImage, centre: [f64; 2], r_in: f64, r_out: f64, step: usize) -> f64 {
    let step = step.max(1);
    let (w, h) = (img.width as usize, img.height as usize);
    let (r_in2, r_out2) = (r_in * r_in, r_out * r_out);
    let y0 = (centre[1] - r_out).floor().max(0.0) as usize;
    let y1 = ((centre[1] + r_out).ceil().max(0.0) as usize).min(h);
    let x0 = (centre[0] - r_out).floor().max(0.0) as usize;
    let x1 = ((centre[0] + r_out).ceil().max(0.0) as usize).min(w);
    let (mut sum, mut n) = (0u64, 0u64);
    for y in (y0..y1).step_by(step) {
        let dy = y as f64 - centre[1];
        for x in (x0..x1).step_by(step) {
            let dx = x as f64 - centre[0];
            let d2 = dx * dx + dy * dy;
            if d2 >= r_in2 && d2 <= r_out2 {
                let i = (y * w + x) * 3;
                let [r, g, b] = [img.data[i], img.data[i + 1], img.data[i + 2]].map(u64::from);
                // BT.601 luma in fixed point: 0.299 R + 0.587 G + 0.114 B.
                sum += (306 * r + 601 * g + 117 * b) >> 10;
                n += 1;
            }
        }
    }
    if n == 0 { f64::NAN } else { sum as f64 / n as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_halved_light_is_brought_back_within_a_few_frames_without_overshoot() {
        let cfg = ExposureConfig { target_y: 100.0, ..ExposureConfig::default() };
        let mut ae = AutoExposure::new(cfg, 1.0);
        // The scene at exposure 1 gives 50: the camera's luma follows exposure linearly.
        let scene = 50.0;
        let mut frames = 0;
        let mut peak: f64 = 0.0;
        loop {
            let y = (scene * ae.exposure()).min(255.0);
            peak = peak.max(y);
            let s = ae.step(y);
            frames += 1;
            if s.settled {
                break;
            }
            assert!(frames < 30, "not settled: {s:?}");
        }
        assert!(frames <= 8, "{frames} frames");
        assert!(peak <= 100.0 * (1.0 + cfg.deadband) + 1e-9, "overshoot to {peak}");
        assert!((ae.exposure() - 2.0).abs() < 0.1, "{}", ae.exposure());
    }

    #[test]
    fn limits_hold_and_garbage_changes_nothing() {
        let mut ae = AutoExposure::new(ExposureConfig::default(), 1.0);
        for _ in 0..50 {
            ae.step(1.0);
        }
        let s = ae.step(1.0);
        assert_eq!(ae.exposure(), 8.0);
        assert!(s.saturated);
        let before = ae.exposure();
        for bad in [f64::NAN, 0.0, -5.0, f64::INFINITY] {
            ae.step(bad);
            assert_eq!(ae.exposure(), before, "{bad}");
        }
    }

    #[test]
    fn the_floor_mean_ignores_what_is_outside_the_ring() {
        let mut img = RgbImage::new(100, 100);
        // A ring of grey 80 inside a frame of white (the hall).
        for y in 0..100 {
            for x in 0..100 {
                let d = ((x as f64 - 50.0).powi(2) + (y as f64 - 50.0).powi(2)).sqrt();
                let v = if (10.0..=30.0).contains(&d) { 80 } else { 255 };
                let i = (y * 100 + x) * 3;
                img.data[i..i + 3].copy_from_slice(&[v, v, v]);
            }
        }
        let y = mean_floor_y(&img, [50.0, 50.0], 10.0, 30.0, 1);
        assert!((y - 80.0).abs() < 1.0, "{y}");
        assert!(mean_floor_y(&img, [50.0, 50.0], 40.0, 30.0, 1).is_nan());
    }
}

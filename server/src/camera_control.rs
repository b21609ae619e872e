//! The frame loop's side of the camera's controls: `[camera]` put on the source when the
//! config changes, and the automatic exposure stepped on every new frame.

use omicam_protocol::pb;

use crate::config::Config;
use crate::exposure::{AutoExposure, ExposureConfig, floor_ring, mean_floor_y};
use crate::frame::RgbImage;
use crate::source::{CameraControls, FrameSource};

/// Controls applied to one source, and the controller when it runs.
#[derive(Default)]
pub struct CameraDriver {
    generation: u64,
    controls: CameraControls,
    auto: Option<AutoExposure>,
    /// 0 until the first frame sets it (a `target_y` of 0).
    target_y: f64,
    /// Where the floor is measured, for the config in force (its mirror model's inverse is not
    /// solved per frame).
    ring: ([f64; 2], f64, f64),
    error: String,
}

impl CameraDriver {
    /// Puts the config's controls on `source` when `generation` is new. The controller keeps its
    /// exposure across an unrelated config change rather than jumping back to the start value.
    pub fn follow(&mut self, cfg: &Config, generation: u64, source: &mut dyn FrameSource) {
        if generation == self.generation {
            return;
        }
        self.generation = generation;
        self.ring = floor_ring(&cfg.vision);
        let c = &cfg.camera;
        let ecfg = ExposureConfig {
            target_y: c.target_y,
            min: c.exposure_min,
            max: c.exposure_max,
            ..ExposureConfig::default()
        };
        self.auto = match (c.auto_exposure, self.auto.take()) {
            (true, Some(mut running)) if running.cfg.min == ecfg.min && running.cfg.max == ecfg.max => {
                running.cfg.target_y = if c.target_y > 0.0 { c.target_y } else { self.target_y };
                Some(running)
            }
            (true, _) => {
                self.target_y = c.target_y;
                Some(AutoExposure::new(ExposureConfig { target_y: c.target_y.max(1.0), ..ecfg }, c.exposure))
            }
            (false, _) => None,
        };
        if c.target_y > 0.0 {
            self.target_y = c.target_y;
        }
        let exposure = self.auto.as_ref().map_or(c.exposure, AutoExposure::exposure);
        self.controls = CameraControls {
            exposure,
            manual_exposure: self.auto.is_some(),
            gain: c.gain,
            white_balance_k: c.white_balance_k,
            named: c.controls.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        };
        self.apply(source, cfg);
    }

    /// Puts the controls in force on a source that replaced the one they were set on (a camera
    /// that was not there at start).
    pub fn reapply(&mut self, source: &mut dyn FrameSource, cfg: &Config) {
        self.apply(source, cfg);
    }

    fn apply(&mut self, source: &mut dyn FrameSource, cfg: &Config) {
        match source.set_controls(&self.controls) {
            Ok(()) => self.error.clear(),
            Err(e) => {
                // Only worth saying when something other than the defaults was asked for.
                let asked = cfg.camera.auto_exposure || self.controls != CameraControls::default();
                if asked && self.error != e {
                    tracing::warn!("camera controls not applied: {e}");
                }
                self.error = e;
            }
        }
    }

    /// Measures a new frame's floor and, with the controller on, sets the next exposure; a
    /// repeated (held) frame is measured but does not step the controller.
    pub fn after_frame(
        &mut self,
        view: &RgbImage,
        cfg: &Config,
        repeat: bool,
        source: &mut dyn FrameSource,
    ) -> pb::CameraState {
        let (centre, r_in, r_out) = self.ring;
        let mean_y = mean_floor_y(view, centre, r_in, r_out, 4);
        let mut state = pb::CameraState {
            exposure: self.controls.exposure as f32,
            gain: self.controls.gain as f32,
            white_balance_k: self.controls.white_balance_k as f32,
            auto_exposure: self.auto.is_some(),
            mean_y: mean_y as f32,
            target_y: self.target_y as f32,
            error: self.error.clone(),
            source: source.describe(),
            controls: source.device_controls(),
            ..Default::default()
        };
        let Some(ae) = self.auto.as_mut() else { return state };
        if repeat || !mean_y.is_finite() {
            return state;
        }
        if self.target_y <= 0.0 {
            // Hold the floor as it is now: the light the thresholds were tuned in.
            self.target_y = mean_y.clamp(20.0, 235.0);
            ae.cfg.target_y = self.target_y;
        }
        let s = ae.step(mean_y);
        state.target_y = self.target_y as f32;
        state.settled = s.settled;
        state.saturated = s.saturated;
        if s.exposure != self.controls.exposure {
            self.controls.exposure = s.exposure;
            self.apply(source, cfg);
        }
        state
    }
}

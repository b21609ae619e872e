//! The built-in synthetic camera: plays a scene of the synthetic world (see [`crate::world`]),
//! frame after frame, looping at its end.

use super::{FrameSource, SourceError};
use crate::frame::RgbImage;
use crate::world::{self, FrameTruth, Renderer, Scene, Scratch};

/// The synthetic camera source.
pub struct SyntheticCamera {
    scene: Scene,
    renderer: Renderer,
    scratch: Scratch,
    fps: f64,
    frame: u64,
    last_truth: Option<FrameTruth>,
    controls: super::CameraControls,
}

impl SyntheticCamera {
    /// The default scene (`match-like`) paced at `fps`.
    pub fn new(fps: f64) -> Self {
        match Scene::load(world::DEFAULT_SCENE) {
            Ok(scene) => Self::from_scene(scene, Some(fps)),
            // The built-in scenes are parsed by the test suite; this cannot fail at run time.
            Err(e) => unreachable!("built-in scene {}: {e}", world::DEFAULT_SCENE),
        }
    }

    /// A scene by name or path, paced at `fps` or else at the scene's own rate.
    pub fn open(scene: &str, fps: Option<f64>) -> Result<Self, SourceError> {
        let scene = Scene::load(scene).map_err(|e| SourceError::Scene(e.to_string()))?;
        Ok(Self::from_scene(scene, fps))
    }

    /// Plays an already loaded scene.
    pub fn from_scene(scene: Scene, fps: Option<f64>) -> Self {
        let renderer = Renderer::new(&scene, world::default_render_threads());
        let fps = fps.unwrap_or(scene.spec.fps);
        SyntheticCamera {
            scene,
            renderer,
            scratch: Scratch::default(),
            fps,
            frame: 0,
            last_truth: None,
            controls: super::CameraControls::default(),
        }
    }

    /// The scene being played.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The renderer (camera model, field).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Renders scene frame `n` and its ground truth without advancing the camera, through the
    /// camera's controls: exposure and gain scale the light (clipping at white, as a sensor
    /// does; the gain's noise is not modelled), and a white balance away from the scene's
    /// 5500 K light tints it (a lower setting blues the image, a higher one warms it).
    pub fn render(&mut self, n: u64) -> (RgbImage, FrameTruth) {
        let mut state = self.scene.state(n).clone();
        let c = &self.controls;
        state.light *= c.exposure * c.gain;
        if c.white_balance_k > 0.0 {
            let k = c.white_balance_k / 5500.0;
            state.colour_gain = [k.powf(0.8), 1.0, k.powf(-0.8)];
        }
        self.renderer.render(&state, &mut self.scratch)
    }

    /// Ground truth of the frame most recently returned by `next_frame`.
    pub fn last_truth(&self) -> Option<&FrameTruth> {
        self.last_truth.as_ref()
    }
}

impl FrameSource for SyntheticCamera {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let (img, truth) = self.render(self.frame);
        self.last_truth = Some(truth);
        self.frame += 1;
        Ok(img)
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn motion(&self) -> Option<crate::localise::Motion> {
        self.last_truth
            .as_ref()
            .map(|t| crate::localise::Motion { odometry: Some(t.odometry), imu_heading_deg: Some(t.imu_heading_deg) })
    }
    fn set_controls(&mut self, controls: &super::CameraControls) -> Result<(), String> {
        self.controls = controls.clone();
        match controls.named.first() {
            // The rendered light follows exposure, gain and white balance; nothing else is modelled.
            Some((key, _)) => {
                Err(format!("the synthetic camera models exposure, gain and white balance only: no control `{key}`"))
            }
            None => Ok(()),
        }
    }
    fn describe(&self) -> String {
        let [w, h] = self.renderer.camera().frame_size;
        format!("synthetic scene `{}` ({} frames, {w}x{h}) at {} fps", self.scene.spec.name, self.scene.len(), self.fps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn renders_are_byte_identical_for_a_seed() {
        let mut a = SyntheticCamera::open("match-like", None).unwrap();
        let mut b = SyntheticCamera::from_scene(Scene::load("match-like").unwrap(), None);
        assert!(a.render(17).0 == b.render(17).0);
        assert!(a.render(17).0 != a.render(18).0);
    }

    #[test]
    fn vision_sees_ball_and_goals_in_the_default_scene() {
        let mut cam = SyntheticCamera::new(30.0);
        let cfg = Config::default();
        let input = cam.next_input(1).unwrap();
        let out = crate::core::Pipeline::new(std::sync::Arc::new(cfg), 1).unwrap().step(&input).vision;
        let truth = cam.last_truth().unwrap();
        for class in ["ball", "yellow_goal", "blue_goal"] {
            if truth.object(class).is_some_and(|t| t.pixels > 100) {
                assert!(out.detections.iter().any(|d| d.class == class), "{class} in view but not detected");
            }
        }
        assert!(out.detections.iter().any(|d| d.class == "ball"));
    }
}

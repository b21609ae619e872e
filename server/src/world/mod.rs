//! The synthetic world: scenes on field models, seen through a catadioptric camera model, with
//! ground truth for every frame. Every accuracy figure of the project is measured against it.

mod camera;
mod objects;
mod render;
mod rng;
mod scene;
mod texture;
mod truth;

pub use camera::{MirrorCamera, PixelRay};
pub use render::{BALL_RADIUS_CM, Renderer, Scratch};
pub use rng::Rng;
pub use scene::{
    DEFAULT_SCENE, HandSpec, HeadingSpec, ImuNoise, Kidnap, Lighting, Noise, OdometryDelta, OdometryNoise, OtherRobot,
    PathSpec, RobotSpec, SCENE_NAMES, Scene, SceneError, SceneSpec, SceneState, TapeSpec, Wear,
};
pub use texture::FloorTexture;
pub use truth::{FrameTruth, LinePoint, ObjectTruth, line_points};

/// Threads the renderer uses by default: the machine's cores, at most 4.
pub fn default_render_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(4))
}

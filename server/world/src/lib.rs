//! The synthetic world: scenes on field models, seen through a catadioptric camera model, with
//! ground truth for every frame. Every accuracy figure of the project is measured against it.
//!
//! It depends on the vision core ([`omicam_core`]) for the field models, camera profiles and
//! config it renders for, never the other way: the localiser does not know the renderer.

mod basin;
mod camera;
mod exposure_bench;
mod objects;
mod render;
mod scene;
mod survey;
mod texture;
mod track;
mod truth;
mod venue;

pub use basin::{BasinMethod, BasinReport, Offsets, basin_scene, offset};
pub use camera::{MirrorCamera, PixelRay};
pub use exposure_bench::{ExposureBench, ExposureRun, LightChange, bench_exposure};
pub use omicam_core::rng::Rng;
pub use render::{BALL_RADIUS_CM, Renderer, Scratch};
pub use scene::{
    DEFAULT_SCENE, HandSpec, HeadingSpec, ImuNoise, Kidnap, Lighting, Noise, OdometryDelta, OdometryNoise, OtherRobot,
    PathSpec, RobotSpec, SCENE_NAMES, Scene, SceneError, SceneSpec, SceneState, TapeSpec, Wear,
};
pub use survey::{SurveyMethod, SurveyReport, WITHIN_CM, WorstPose, grid_poses, survey_scene};
pub use texture::FloorTexture;
pub use track::{Method, TrackReport, track_scene};
pub use truth::{FrameTruth, LinePoint, ObjectTruth, line_points};
pub use venue::{HallKind, Venue, VenueLayer};

/// Threads the renderer uses by default: the machine's cores, at most 4.
pub fn default_render_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(4))
}

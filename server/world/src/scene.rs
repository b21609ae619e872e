//! Scenes: a field, a camera, how the robot, ball and others move, lighting and noise, and the
//! odometry and IMU a real robot would report alongside its frames.
//!
//! A scene is simulated once when loaded into one state per frame, so any frame can be
//! rendered on its own (`omicam render --frame N`) and every run is identical for a seed.

use super::camera::MirrorCamera;
use crate::Rng;
use omicam_core::coords::Pose;
use omicam_core::field::{FieldError, FieldModel};
use serde::{Deserialize, Serialize};

/// Names of the built-in scenes (files in `assets/scenes/`).
pub const SCENE_NAMES: &[&str] =
    &["centre-still", "lap", "match-like", "realistic-match", "kidnap", "hidden-goals", "lights", "tape"];

/// The scene the plain `synthetic` source loops.
pub const DEFAULT_SCENE: &str = "match-like";

fn builtin(name: &str) -> Option<&'static str> {
    Some(match name {
        "centre-still" => include_str!("../../../assets/scenes/centre-still.toml"),
        "lap" => include_str!("../../../assets/scenes/lap.toml"),
        "match-like" => include_str!("../../../assets/scenes/match-like.toml"),
        "realistic-match" => include_str!("../../../assets/scenes/realistic-match.toml"),
        "kidnap" => include_str!("../../../assets/scenes/kidnap.toml"),
        "hidden-goals" => include_str!("../../../assets/scenes/hidden-goals.toml"),
        "lights" => include_str!("../../../assets/scenes/lights.toml"),
        "tape" => include_str!("../../../assets/scenes/tape.toml"),
        _ => return None,
    })
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// Not valid scene TOML.
    #[error("scene {source_name}: {message}")]
    Parse {
        /// File or scene name.
        source_name: String,
        /// Parser message with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("scene {source_name}: `{key}` {problem}")]
    Invalid {
        /// File or scene name.
        source_name: String,
        /// Offending key.
        key: String,
        /// What was expected.
        problem: String,
    },
    /// Neither a built-in scene nor a readable file.
    #[error("no scene `{0}`: expected one of {list} or a path to a scene TOML", list = SCENE_NAMES.join(", "))]
    Unknown(String),
    /// The scene file could not be read.
    #[error("cannot read scene {path}: {error}")]
    Read {
        /// File path.
        path: String,
        /// OS error.
        error: std::io::Error,
    },
    /// The scene's field is bad.
    #[error("scene {source_name}: {error}")]
    Field {
        /// File or scene name.
        source_name: String,
        /// The field's error.
        error: FieldError,
    },
}

/// Something that moves along waypoints at a constant speed.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// Field points, cm; one point means standing still.
    pub waypoints: Vec<[f64; 2]>,
    /// Speed along the path.
    #[serde(default)]
    pub speed_cm_s: f64,
    /// After the last waypoint: go back to the first (true) or reverse along the path (false).
    #[serde(default = "yes", rename = "loop")]
    pub looped: bool,
}

fn yes() -> bool {
    true
}

/// How the robot's heading changes.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadingSpec {
    /// A constant heading.
    Fixed {
        /// Heading, degrees counter-clockwise from +x.
        deg: f64,
    },
    /// Turning at a constant rate from a start heading.
    Spin {
        /// Start heading.
        start_deg: f64,
        /// Degrees per second, counter-clockwise positive.
        rate_deg_s: f64,
    },
    /// Swinging about a centre heading.
    Oscillate {
        /// Centre heading.
        centre_deg: f64,
        /// Half the swing.
        amplitude_deg: f64,
        /// Seconds per full swing.
        period_s: f64,
    },
    /// Always facing the ball (a striker).
    FaceBall,
}

/// The robot carrying the camera.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Where it drives.
    pub path: PathSpec,
    /// How it turns.
    pub heading: HeadingSpec,
}

/// Another robot on the field (an obstacle and an occluder).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OtherRobot {
    /// Where it drives.
    pub path: PathSpec,
    /// Body radius (RoboCupJunior robots fit a 22 cm circle).
    #[serde(default = "default_robot_radius")]
    pub radius_cm: f64,
    /// Body height.
    #[serde(default = "default_robot_height")]
    pub height_cm: f64,
    /// Body colour.
    #[serde(default = "default_robot_rgb")]
    pub rgb: [u8; 3],
}

fn default_robot_radius() -> f64 {
    11.0
}
fn default_robot_height() -> f64 {
    18.0
}
fn default_robot_rgb() -> [u8; 3] {
    [40, 40, 46]
}

/// A person's hand and arm reaching into the field for a while (a vertical cylinder from
/// `bottom_cm` up, above the camera).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// Field position.
    pub at: [f64; 2],
    /// First second it is there.
    pub from_s: f64,
    /// Last second it is there.
    pub to_s: f64,
    /// Arm radius.
    #[serde(default = "default_hand_radius")]
    pub radius_cm: f64,
    /// Height of the fingertips above the floor.
    #[serde(default = "default_hand_bottom")]
    pub bottom_cm: f64,
    /// Skin or sleeve colour.
    #[serde(default = "default_hand_rgb")]
    pub rgb: [u8; 3],
}

fn default_hand_radius() -> f64 {
    4.5
}
fn default_hand_bottom() -> f64 {
    2.0
}
fn default_hand_rgb() -> [u8; 3] {
    [214, 160, 128]
}

/// Light across the field over time.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lighting {
    /// Overall level (1 = as designed).
    pub level: f64,
    /// `[[time_s, level], ...]`, linear between keys, overriding `level` when present.
    pub keyframes: Vec<[f64; 2]>,
    /// Direction (degrees from field +x) in which the light gets brighter.
    pub gradient_deg: f64,
    /// Relative change of light from the field centre to the board edge along that direction.
    pub gradient: f64,
    /// Per-channel gain (a colour cast), `[r, g, b]`.
    pub cast: [f64; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { level: 1.0, keyframes: Vec::new(), gradient_deg: 0.0, gradient: 0.0, cast: [1.0, 1.0, 1.0] }
    }
}

impl Lighting {
    /// Light level at time `t`.
    pub fn level_at(&self, t: f64) -> f64 {
        let k = &self.keyframes;
        match k.len() {
            0 => self.level,
            _ if t <= k[0][0] => k[0][1],
            _ => {
                for w in k.windows(2) {
                    if t <= w[1][0] {
                        let f = (t - w[0][0]) / (w[1][0] - w[0][0]).max(1e-9);
                        return w[0][1] + f * (w[1][1] - w[0][1]);
                    }
                }
                k[k.len() - 1][1]
            }
        }
    }
}

/// Sensor and optics imperfections.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Standard deviation of per-channel sensor noise, in 8-bit levels.
    pub sensor_sigma: f64,
    /// Box blur radius in pixels (0 = sharp).
    pub blur_px: u32,
    /// Darkening toward the mirror edge: light falls by this fraction at the edge.
    pub vignette: f64,
    /// Re-compress each frame as JPEG at this quality (0 = off).
    pub jpeg_quality: u8,
}

impl Default for Noise {
    fn default() -> Self {
        Noise { sensor_sigma: 2.0, blur_px: 0, vignette: 0.2, jpeg_quality: 0 }
    }
}

/// Wear and dirt on the field.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Wear {
    /// Fraction of line paint worn away, in patches (0 = new field).
    pub line_wear: f64,
    /// Number of dark marks (tape, scuffs) laid over lines, like the 2020 "obnoxious" renders.
    pub marks: u32,
    /// Colour of the marks.
    pub mark_rgb: [u8; 3],
}

impl Default for Wear {
    fn default() -> Self {
        Wear { line_wear: 0.0, marks: 0, mark_rgb: [16, 16, 16] }
    }
}

/// Calibration tape: strips across one direction at regular distances from a point (where the
/// robot stands), as a team lays them out to calibrate the mirror.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TapeSpec {
    /// Field point the distances are measured from (the robot's centre), cm.
    pub origin: [f64; 2],
    /// Direction the strips go out in, degrees counter-clockwise from field +x.
    pub direction_deg: f64,
    /// Distance of the first strip's centre, cm.
    #[serde(default = "default_tape_spacing")]
    pub first_cm: f64,
    /// Distance between strip centres, cm.
    #[serde(default = "default_tape_spacing")]
    pub spacing_cm: f64,
    /// Number of strips.
    pub count: u32,
    /// Strip width along the direction, cm.
    #[serde(default = "default_tape_width")]
    pub width_cm: f64,
    /// Strip length across the direction, cm.
    #[serde(default = "default_tape_length")]
    pub length_cm: f64,
    /// Tape colour.
    #[serde(default = "default_tape_rgb")]
    pub rgb: [u8; 3],
}

fn default_tape_spacing() -> f64 {
    5.0
}
fn default_tape_width() -> f64 {
    1.5
}
fn default_tape_length() -> f64 {
    8.0
}
fn default_tape_rgb() -> [u8; 3] {
    [235, 235, 228]
}

impl TapeSpec {
    /// Distance of each strip's centre from the origin, cm, outward.
    pub fn distances_cm(&self) -> Vec<f64> {
        (0..self.count).map(|i| self.first_cm + self.spacing_cm * f64::from(i)).collect()
    }

    /// Field point of each strip's centre, outward.
    pub fn centres(&self) -> Vec<[f64; 2]> {
        let (s, c) = self.direction_deg.to_radians().sin_cos();
        self.distances_cm().iter().map(|d| [self.origin[0] + c * d, self.origin[1] + s * d]).collect()
    }
}

/// The robot is picked up and put down elsewhere (odometry does not see it).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Kidnap {
    /// Frame at which the robot is somewhere else.
    pub frame: u64,
    /// New pose `[x_cm, y_cm, heading_deg]`; it then drives on toward its next waypoint.
    pub to: [f64; 3],
}

/// Odometry errors (a mouse sensor or wheel encoders).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Systematic scale error (0.02 = reads 2 % long).
    pub scale_error: f64,
    /// Random error, standard deviation as a fraction of the distance moved.
    pub noise_fraction: f64,
    /// Random heading error per frame, degrees.
    pub heading_noise_deg: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise { scale_error: 0.02, noise_fraction: 0.05, heading_noise_deg: 0.05 }
    }
}

/// IMU heading errors.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuNoise {
    /// Constant offset, degrees.
    pub bias_deg: f64,
    /// Drift, degrees per minute.
    pub drift_deg_per_min: f64,
    /// Per-reading noise, degrees.
    pub noise_deg: f64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        ImuNoise { bias_deg: 1.5, drift_deg_per_min: 0.5, noise_deg: 0.2 }
    }
}

/// A scene as written in `assets/scenes/*.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Short name.
    pub name: String,
    /// What the scene exercises.
    #[serde(default)]
    pub description: String,
    /// Field preset name or path to a field TOML.
    pub field: String,
    /// Frames per second.
    pub fps: f64,
    /// Length in frames (a looping source starts again after the last).
    pub frames: u64,
    /// Seed of every random choice.
    #[serde(default)]
    pub seed: u64,
    /// Camera and mirror.
    #[serde(default)]
    pub camera: MirrorCamera,
    /// The robot carrying the camera.
    pub robot: RobotSpec,
    /// The ball; absent = no ball on the field.
    pub ball: Option<PathSpec>,
    /// Other robots.
    #[serde(default)]
    pub robots: Vec<OtherRobot>,
    /// Hands reaching in.
    #[serde(default)]
    pub hands: Vec<HandSpec>,
    /// Lighting.
    #[serde(default)]
    pub lighting: Lighting,
    /// Sensor noise.
    #[serde(default)]
    pub noise: Noise,
    /// Field wear.
    #[serde(default)]
    pub wear: Wear,
    /// Calibration tape on the floor; absent = none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tape: Option<TapeSpec>,
    /// Kidnap events.
    #[serde(default)]
    pub kidnap: Vec<Kidnap>,
    /// Time windows `[from_s, to_s]` in which both goals are covered (robots, a referee or a
    /// crowd in front of them): what the localiser must cope with on lines alone.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goals_hidden: Vec<[f64; 2]>,
    /// Odometry errors.
    #[serde(default)]
    pub odometry: OdometryNoise,
    /// IMU errors.
    #[serde(default)]
    pub imu: ImuNoise,
    /// A venue's hall in the mirror's rim and the mirror's glare (off by default).
    #[serde(default)]
    pub venue: crate::Venue,
}

pub use omicam_core::coords::OdometryDelta;

/// Everything true about one frame of a scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneState {
    /// Frame number within the scene.
    pub frame: u64,
    /// Seconds since the scene start.
    pub time_s: f64,
    /// The robot's true pose.
    pub pose: Pose,
    /// Ball centre on the field.
    pub ball: Option<[f64; 2]>,
    /// Other robots' centres.
    pub robots: Vec<[f64; 2]>,
    /// Hands present this frame (index into the scene's hands, field position).
    pub hands: Vec<(usize, [f64; 2])>,
    /// Light level.
    pub light: f64,
    /// What odometry reported for the motion into this frame.
    pub odometry: OdometryDelta,
    /// What the IMU reported as heading.
    pub imu_heading_deg: f64,
    /// The robot was kidnapped into this frame.
    pub kidnapped: bool,
    /// The goals are covered in this frame.
    pub goals_hidden: bool,
    /// Per-channel gain the camera applies on top of the scene's light (its white balance).
    pub colour_gain: [f64; 3],
}

/// A loaded scene: its definition, field and every frame's state.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The definition.
    pub spec: SceneSpec,
    /// The field it plays on.
    pub field: FieldModel,
    states: Vec<SceneState>,
}

struct Mover {
    path: PathSpec,
    pos: [f64; 2],
    next: usize,
    dir: isize,
}

impl Mover {
    fn new(path: &PathSpec) -> Self {
        Mover { pos: path.waypoints[0], next: 1.min(path.waypoints.len() - 1), dir: 1, path: path.clone() }
    }

    fn step(&mut self, dt: f64) {
        let n = self.path.waypoints.len();
        let mut left = self.path.speed_cm_s * dt;
        // Bounded: a tiny path at high speed cannot spin here forever.
        for _ in 0..64 {
            if n < 2 || left <= 0.0 {
                return;
            }
            let t = self.path.waypoints[self.next];
            let (dx, dy) = (t[0] - self.pos[0], t[1] - self.pos[1]);
            let d = dx.hypot(dy);
            if d > left {
                self.pos = [self.pos[0] + dx / d * left, self.pos[1] + dy / d * left];
                return;
            }
            self.pos = t;
            left -= d;
            if self.path.looped {
                self.next = (self.next + 1) % n;
            } else {
                if (self.dir > 0 && self.next + 1 == n) || (self.dir < 0 && self.next == 0) {
                    self.dir = -self.dir;
                }
                self.next = (self.next as isize + self.dir) as usize;
            }
        }
    }
}

impl Scene {
    /// Loads a built-in scene by name or a scene TOML file by path.
    pub fn load(name_or_path: &str) -> Result<Self, SceneError> {
        if let Some(text) = builtin(name_or_path) {
            return Self::from_toml(text, name_or_path);
        }
        let path = std::path::Path::new(name_or_path);
        if !path.exists() {
            return Err(SceneError::Unknown(name_or_path.to_string()));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|error| SceneError::Read { path: name_or_path.to_string(), error })?;
        Self::from_toml(&text, name_or_path)
    }

    /// Parses, checks and simulates a scene.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, SceneError> {
        let spec: SceneSpec = toml::from_str(text)
            .map_err(|e| SceneError::Parse { source_name: source_name.to_string(), message: e.to_string() })?;
        Self::from_spec(spec, source_name)
    }

    /// Checks and simulates a parsed scene.
    pub fn from_spec(spec: SceneSpec, source_name: &str) -> Result<Self, SceneError> {
        let bad = |key: &str, problem: &str| SceneError::Invalid {
            source_name: source_name.to_string(),
            key: key.to_string(),
            problem: problem.to_string(),
        };
        if !(spec.fps > 0.0 && spec.fps <= 1000.0) {
            return Err(bad("fps", "expected a rate in (0, 1000]"));
        }
        if spec.frames == 0 || spec.frames > 1_000_000 {
            return Err(bad("frames", "expected 1 to 1000000 frames"));
        }
        spec.camera.validate().map_err(|e| bad("camera", &e))?;
        spec.venue.validate().map_err(|e| bad("venue", &e))?;
        if let Some(k) = spec.goals_hidden.iter().position(|w| !(w[0].is_finite() && w[1].is_finite() && w[0] <= w[1]))
        {
            return Err(bad(&format!("goals_hidden[{k}]"), "expected [from_s, to_s] with from_s <= to_s"));
        }
        let field = FieldModel::preset_or_file(&spec.field)
            .map_err(|error| SceneError::Field { source_name: source_name.to_string(), error })?;
        let [hx, hy] = field.half_board();
        let check_path = |key: &str, p: &PathSpec| {
            if p.waypoints.is_empty() {
                return Err(bad(key, "needs at least one waypoint"));
            }
            if !(p.speed_cm_s >= 0.0 && p.speed_cm_s <= 2000.0) {
                return Err(bad(key, "speed_cm_s: expected 0 to 2000"));
            }
            if p.waypoints.iter().any(|w| w[0].abs() > hx || w[1].abs() > hy) {
                return Err(bad(key, "has a waypoint outside the board"));
            }
            Ok(())
        };
        check_path("robot.path", &spec.robot.path)?;
        if let Some(b) = &spec.ball {
            check_path("ball", b)?;
        }
        for (i, r) in spec.robots.iter().enumerate() {
            check_path(&format!("robots[{i}].path"), &r.path)?;
        }
        if let HeadingSpec::Oscillate { period_s, .. } = spec.robot.heading
            && period_s <= 0.0
        {
            return Err(bad("robot.heading.period_s", "expected a positive period"));
        }
        if spec.robots.len() + spec.hands.len() > 100 {
            return Err(bad("robots", "at most 100 robots and hands together"));
        }
        if spec.noise.blur_px > 4 {
            return Err(bad("noise.blur_px", "expected 0 to 4"));
        }
        if let Some(t) = &spec.tape {
            let ok = t.origin.iter().all(|v| v.is_finite())
                && t.direction_deg.is_finite()
                && t.first_cm >= 0.0
                && t.spacing_cm > 0.0
                && (1..=200).contains(&t.count)
                && t.width_cm > 0.0
                && t.width_cm < t.spacing_cm
                && t.length_cm > 0.0;
            if !ok {
                return Err(bad(
                    "tape",
                    "expected a finite origin and direction, first_cm >= 0, 1 to 200 strips, \
                     0 < width_cm < spacing_cm and a positive length_cm",
                ));
            }
        }
        if !(0.0..=1.0).contains(&spec.wear.line_wear) {
            return Err(bad("wear.line_wear", "expected a fraction 0 to 1"));
        }
        for (i, k) in spec.kidnap.iter().enumerate() {
            if k.frame >= spec.frames || k.to[0].abs() > hx || k.to[1].abs() > hy {
                return Err(bad(&format!("kidnap[{i}]"), "needs a frame inside the scene and a pose on the board"));
            }
        }
        let states = simulate(&spec);
        Ok(Scene { spec, field, states })
    }

    /// Number of frames before the scene repeats.
    pub fn len(&self) -> u64 {
        self.spec.frames
    }

    /// Whether the scene has no frames (never true for a loaded scene).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The state of frame `n` (wrapping around the scene's length).
    pub fn state(&self, n: u64) -> &SceneState {
        &self.states[(n % self.spec.frames) as usize]
    }

    /// A state at frame 0 of the scene with the robot placed at `pose` (for `render --pose`).
    pub fn state_at_pose(&self, pose: Pose) -> SceneState {
        let mut s = self.states[0].clone();
        s.pose = pose;
        s.imu_heading_deg = pose.heading_deg;
        s.odometry = OdometryDelta::default();
        s
    }
}

fn heading_at(spec: &HeadingSpec, t: f64, pos: [f64; 2], ball: Option<[f64; 2]>, prev: f64) -> f64 {
    match *spec {
        HeadingSpec::Fixed { deg } => deg,
        HeadingSpec::Spin { start_deg, rate_deg_s } => start_deg + rate_deg_s * t,
        HeadingSpec::Oscillate { centre_deg, amplitude_deg, period_s } => {
            centre_deg + amplitude_deg * (std::f64::consts::TAU * t / period_s).sin()
        }
        HeadingSpec::FaceBall => match ball {
            Some(b) if (b[0] - pos[0]).hypot(b[1] - pos[1]) > 1.0 => (b[1] - pos[1]).atan2(b[0] - pos[0]).to_degrees(),
            _ => prev,
        },
    }
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn simulate(spec: &SceneSpec) -> Vec<SceneState> {
    let dt = 1.0 / spec.fps;
    let mut robot = Mover::new(&spec.robot.path);
    let mut ball = spec.ball.as_ref().map(Mover::new);
    let mut others: Vec<Mover> = spec.robots.iter().map(|r| Mover::new(&r.path)).collect();
    let mut odo_rng = Rng::new(spec.seed, 0x0D0);
    let mut imu_rng = Rng::new(spec.seed, 0x1A0);
    // Heading offset added by kidnaps, so heading profiles continue from the new heading.
    let mut heading_offset = 0.0;
    let mut prev_heading = heading_at(&spec.robot.heading, 0.0, robot.pos, ball.as_ref().map(|b| b.pos), 0.0);
    let mut prev_pose: Option<Pose> = None;
    let mut out = Vec::with_capacity(spec.frames as usize);
    for n in 0..spec.frames {
        let t = n as f64 * dt;
        if n > 0 {
            robot.step(dt);
            if let Some(b) = ball.as_mut() {
                b.step(dt);
            }
            others.iter_mut().for_each(|o| o.step(dt));
        }
        let ball_pos = ball.as_ref().map(|b| b.pos);
        let kidnap = spec.kidnap.iter().find(|k| k.frame == n);
        let mut heading = heading_at(&spec.robot.heading, t, robot.pos, ball_pos, prev_heading) + heading_offset;
        if let Some(k) = kidnap {
            robot.pos = [k.to[0], k.to[1]];
            let base = heading_at(&spec.robot.heading, t, robot.pos, ball_pos, prev_heading);
            heading_offset = k.to[2] - base;
            heading = k.to[2];
        }
        prev_heading = heading - heading_offset;
        let pose = Pose { x_cm: robot.pos[0], y_cm: robot.pos[1], heading_deg: wrap_deg(heading) };
        let odometry = match (prev_pose, kidnap) {
            (Some(p), None) => {
                let rel = p.robot_from_field([pose.x_cm, pose.y_cm]);
                let dist = rel[0].hypot(rel[1]);
                let o = &spec.odometry;
                let k = 1.0 + o.scale_error;
                OdometryDelta {
                    forward_cm: rel[0] * k + odo_rng.gauss() * o.noise_fraction * dist,
                    left_cm: rel[1] * k + odo_rng.gauss() * o.noise_fraction * dist,
                    heading_deg: wrap_deg(pose.heading_deg - p.heading_deg) + odo_rng.gauss() * o.heading_noise_deg,
                }
            }
            _ => OdometryDelta::default(),
        };
        let imu = &spec.imu;
        let imu_heading_deg = wrap_deg(
            pose.heading_deg + imu.bias_deg + imu.drift_deg_per_min * t / 60.0 + imu_rng.gauss() * imu.noise_deg,
        );
        let hands = spec
            .hands
            .iter()
            .enumerate()
            .filter(|(_, h)| t >= h.from_s && t <= h.to_s)
            .map(|(i, h)| (i, h.at))
            .collect();
        out.push(SceneState {
            frame: n,
            time_s: t,
            pose,
            ball: ball_pos,
            robots: others.iter().map(|o| o.pos).collect(),
            hands,
            light: spec.lighting.level_at(t),
            odometry,
            imu_heading_deg,
            kidnapped: kidnap.is_some(),
            goals_hidden: spec.goals_hidden.iter().any(|w| t >= w[0] && t <= w[1]),
            colour_gain: [1.0; 3],
        });
        prev_pose = Some(pose);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scene_loads() {
        for name in SCENE_NAMES {
            let s = Scene::load(name).unwrap();
            assert_eq!(&s.spec.name, name);
            assert_eq!(s.states.len() as u64, s.len());
        }
    }

    #[test]
    fn lap_drives_at_its_speed_and_odometry_follows() {
        let s = Scene::load("lap").unwrap();
        let speed = s.spec.robot.path.speed_cm_s;
        let (a, b) = (s.state(10), s.state(11));
        let moved = (b.pose.x_cm - a.pose.x_cm).hypot(b.pose.y_cm - a.pose.y_cm);
        assert!((moved - speed / s.spec.fps).abs() < 1e-6, "{moved}");
        let odo = b.odometry;
        let odo_dist = odo.forward_cm.hypot(odo.left_cm);
        assert!((odo_dist - moved).abs() < 0.3 * moved, "{odo_dist} vs {moved}");
    }

    #[test]
    fn kidnap_teleports_and_odometry_does_not_see_it() {
        let s = Scene::load("kidnap").unwrap();
        let k = &s.spec.kidnap[0];
        let st = s.state(k.frame);
        assert!(st.kidnapped);
        assert_eq!([st.pose.x_cm, st.pose.y_cm, st.pose.heading_deg], k.to);
        assert_eq!(st.odometry, OdometryDelta::default());
        let before = s.state(k.frame - 1);
        assert!((before.pose.x_cm - st.pose.x_cm).hypot(before.pose.y_cm - st.pose.y_cm) > 20.0);
    }

    #[test]
    fn imu_reads_heading_with_its_bias() {
        let s = Scene::load("centre-still").unwrap();
        let st = s.state(0);
        assert!((wrap_deg(st.imu_heading_deg - st.pose.heading_deg) - s.spec.imu.bias_deg).abs() < 1.5);
    }

    #[test]
    fn bad_scenes_name_the_key() {
        let text = builtin("lap").unwrap().replace("fps = 30.0", "fps = -3.0");
        let e = Scene::from_toml(&text, "my.toml").unwrap_err().to_string();
        assert!(e.contains("my.toml") && e.contains("fps"), "{e}");
        let text = builtin("lap").unwrap().replace("field = \"international\"", "field = \"moon\"");
        let e = Scene::from_toml(&text, "my.toml").unwrap_err().to_string();
        assert!(e.contains("moon") && e.contains("international"), "{e}");
        let e = Scene::load("no-such-scene").unwrap_err().to_string();
        assert!(e.contains("match-like"), "{e}");
    }
}

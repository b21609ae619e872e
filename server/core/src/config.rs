//! Server configuration: the TOML a user writes, parsed once and validated into typed values.
//!
//! Every problem names its key; TOML syntax and unknown keys also name the line. A config that
//! fails validation is never applied, so the last good one keeps running.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::frame::CropRect;
pub use crate::vision::ClassRole;
use crate::vision::{ClassParams, ColourBox, ColourSpace, DewarpModel, VisionParams};

/// The default config file shipped in `assets/`, with every key commented.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../assets/omicam.toml");

/// Whole server configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Network and identity.
    pub server: ServerConfig,
    /// Default stream settings for new clients.
    pub stream: StreamConfig,
    /// Vision pipeline.
    pub vision: VisionConfig,
    /// Self-localisation, fusion and obstacles. Optional section; every key has a default.
    #[serde(default)]
    pub localisation: LocalisationConfig,
    /// The camera's controls and the automatic exposure. Optional section; every key has a
    /// default.
    #[serde(default)]
    pub camera: CameraConfig,
    /// The directory of the file this config was read from: relative paths in it (a
    /// `localisation.field` file) are resolved against it, not the working directory.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

/// The camera's controls (for the synthetic camera: what it models) and the automatic exposure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Exposure relative to the camera's nominal one, 0.05 to 20 (with `auto_exposure`: where
    /// the controller starts).
    pub exposure: f64,
    /// Sensor gain, 1 to 16: brightens like exposure, and the noise with it.
    pub gain: f64,
    /// White balance, kelvin (2000 to 10000); 0 = the camera's automatic white balance.
    pub white_balance_k: f64,
    /// Set the exposure every frame from the floor's mean luma.
    pub auto_exposure: bool,
    /// The floor's mean luma (BT.601, 20 to 235) to hold; 0 = what it is on the first frame
    /// after the controller starts (the light the thresholds were tuned in).
    pub target_y: f64,
    /// The controller's exposure range, within 0.05 to 20.
    pub exposure_min: f64,
    /// Upper limit.
    pub exposure_max: f64,
    /// Any other control of a V4L2 camera by the key `omicam cameras` lists
    /// (`power_line_frequency = 1`, `brightness = 128`), set after the ones above.
    pub controls: std::collections::BTreeMap<String, i64>,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            exposure: 1.0,
            gain: 1.0,
            white_balance_k: 0.0,
            auto_exposure: false,
            target_y: 0.0,
            exposure_min: 0.25,
            exposure_max: 8.0,
            controls: Default::default(),
        }
    }
}

/// Most named camera controls a config may set.
pub const MAX_CAMERA_CONTROLS: usize = 32;

/// Self-localisation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// Run the localiser on every frame.
    pub enabled: bool,
    /// Field: a preset (`international`, `australian`, `superteam`, `msl`) or a field TOML path.
    pub field: String,
    /// Rays cast from the mirror centre for line points.
    pub rays: u32,
    /// Line points farther than this are dropped (the mirror model is least reliable far out), cm.
    pub max_distance_cm: f64,
    /// A run of line pixels longer than this along a ray is a white robot or wall, not a line, cm.
    pub max_run_cm: f64,
    /// Keep a line point only with carpet on both sides (NUbots' green-white-green test).
    pub green_white_green: bool,
    /// The carpet's colour for that test: `learnt` from each frame, or the `hsv` box below.
    pub floor: crate::localise::FloorSource,
    /// When a fix is lost, correct the mirror model's scale, aspect and centre from the lines
    /// and take the corrected fix if it is trusted (reported as `mirror_correction`). Off by
    /// default: from one frame the correction trades against the pose on many views.
    pub mirror_fit: bool,
    /// Carpet colour, HSV lower corner (hue deg, saturation %, value %).
    pub floor_hsv_min: [f64; 3],
    /// Carpet colour, HSV upper corner.
    pub floor_hsv_max: [f64; 3],
    /// Take the heading from the robot's IMU (sent in Odometry) and solve only x, y.
    pub use_imu_heading: bool,
    /// Fusion: `kalman`, `average` (moving average carried by odometry) or `none`.
    pub filter: crate::localise::FilterKind,
    /// Fixes averaged by the `average` filter.
    pub average_window: u32,
    /// Odometry translation noise as a share of the distance moved (Kalman prediction).
    pub odometry_noise: f64,
    /// Disagreeing fixes that agree with each other this many frames in a row reset the filter.
    pub persistence_frames: u32,
    /// Least share of line points within 4 cm of a line for a fix to be trusted.
    pub min_inlier_share: f64,
    /// Frames without a trusted fix before the status turns lost (dead reckoning until then).
    pub coast_frames: u32,
    /// Find obstacles from rays whose free floor ends short.
    pub obstacles: bool,
    /// Rays cast for obstacles.
    pub obstacle_rays: u32,
    /// A ray must end at least this much short of the empty field to be suspicious, cm.
    pub obstacle_min_shortfall_cm: f64,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        let o = crate::localise::ObstacleConfig::default();
        LocalisationConfig {
            enabled: true,
            field: "international".into(),
            rays: 64,
            max_distance_cm: 200.0,
            max_run_cm: 8.0,
            green_white_green: true,
            floor: crate::localise::FloorSource::Learnt,
            mirror_fit: false,
            floor_hsv_min: o.floor_hsv_min,
            floor_hsv_max: o.floor_hsv_max,
            use_imu_heading: false,
            filter: crate::localise::FilterKind::Kalman,
            average_window: 8,
            odometry_noise: 0.1,
            persistence_frames: 4,
            min_inlier_share: 0.75,
            coast_frames: 15,
            obstacles: true,
            obstacle_rays: 96,
            obstacle_min_shortfall_cm: o.min_shortfall_cm,
        }
    }
}

/// Network and identity settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// Name shown by clients.
    pub robot_name: String,
    /// Address to listen on unless `--listen` overrides it.
    pub listen: String,
    /// Most clients served at once; more are refused with an error.
    pub max_clients: u32,
    /// Of those, slots only a client with the token may take, so the team can always connect.
    #[serde(default = "default_reserved_slots")]
    pub reserved_control_slots: u32,
    /// Most connections from one address at once (handshaking or connected).
    #[serde(default = "default_per_address")]
    pub max_connections_per_address: u32,
    /// Refuse every change, even with the token (set for a match).
    #[serde(default)]
    pub read_only: bool,
}

fn default_reserved_slots() -> u32 {
    4
}

fn default_per_address() -> u32 {
    8
}

/// Longest robot name, class name or other free-text value, in characters.
pub const MAX_NAME_CHARS: usize = 64;
/// Most boxes (or exclusion boxes) one class may have.
pub const MAX_BOXES_PER_LIST: usize = 64;
/// Most colour samples one class may keep.
pub const MAX_SAMPLES: usize = 4096;

/// Default per-client stream settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamConfig {
    /// JPEG quality 1-100.
    pub jpeg_quality: u8,
    /// Scale of the streamed image relative to the crop, (0, 1].
    pub scale: f32,
    /// Upper bound on frames per second per client; 0 = every processed frame.
    pub max_fps: f32,
    /// Class names whose masks are streamed by default.
    pub masks: Vec<String>,
}

/// Vision pipeline settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionConfig {
    /// Region of the camera frame processed and streamed.
    pub crop: CropRect,
    /// Mirror the cropped view left-right (a camera mounted mirrored). Optional, default false;
    /// the mirror centre and everything downstream are in the flipped view's pixels.
    #[serde(default)]
    pub flip_horizontal: bool,
    /// Mirror the cropped view top-bottom. Optional, default false.
    #[serde(default)]
    pub flip_vertical: bool,
    /// Mirror centre in crop pixels (need not be the crop centre).
    pub mirror_centre_px: [f64; 2],
    /// Mirror radius in pixels; pixels beyond it are ignored.
    pub mirror_radius_px: f64,
    /// Radius of the robot's own body around the mirror centre, ignored by every class.
    pub robot_mask_radius_px: f64,
    /// Pixel radius to ground distance.
    pub dewarp: DewarpModel,
    /// Height of the mirror's effective viewpoint above the floor, cm. Optional: with a class's
    /// `height_cm` it places a raised object (the ball's centre) where it stands rather than
    /// where its viewing ray meets the floor (the 2020 system had no such correction, and put a
    /// ball seen from a 20 cm viewpoint about 23 % too far away).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_height_cm: Option<f64>,
    /// Colour classes, in id order.
    pub classes: Vec<ClassConfig>,
    /// Ball and goal candidates checked against the objects' sizes and the floor around them
    /// (`[vision.checks]`: `enabled`, `ball_diameter_cm`, `goal_width_cm`). Optional section.
    #[serde(default)]
    pub checks: crate::vision::CandidateChecks,
}

/// One colour class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassConfig {
    /// Unique name (`ball`, `yellow_goal`, ...).
    pub name: String,
    /// What the class is to the rest of the pipeline: `ball`, `yellow_goal`, `blue_goal`,
    /// `line` (localisation and line calibration read it) or `other`. Optional: without it a
    /// class named `ball`, `yellow_goal`, `blue_goal` or `line` has that role, any other
    /// `other`, so renaming a class keeps its role only when the role is written out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub role: Option<ClassRole>,
    /// Height above the floor of the point a blob's centroid shows (the ball's centre: its
    /// radius), cm. Optional, default 0; used when `vision.camera_height_cm` is set.
    #[serde(default)]
    pub height_cm: f64,
    /// Display colour `#rrggbb` for overlays.
    pub colour: String,
    /// Whether to find blobs (objects) of this class; lines only stream their mask.
    pub blobs: bool,
    /// Smallest component that counts as an object.
    #[serde(default = "default_min_area")]
    pub min_area_px: u32,
    /// Drop components whose moment-ellipse axis ratio is below this (1 = disc, 0 = off).
    /// Optional, default 0. A ball seen near the mirror edge stretches, so keep it modest.
    #[serde(default)]
    pub min_roundness: f64,
    /// Merge components whose boxes are within this many crop pixels (a keeper splits a goal
    /// in two). Optional, default 0 = off.
    #[serde(default)]
    pub merge_within_px: f64,
    /// How many ranked candidates to report.
    #[serde(default = "default_candidates")]
    pub max_candidates: u32,
    /// Classify on the crop downscaled by this factor, nearest-neighbour (the 2020 system ran
    /// goals at 0.3); blob statistics are scaled back to crop pixels. Optional, default 1.
    #[serde(default = "default_downscale")]
    pub downscale: f64,
    /// Ignore the robot's own body for this class. Optional, default true (the 2020 system
    /// masked the robot for lines only).
    #[serde(default = "default_true")]
    pub robot_mask: bool,
    /// Colour space of `boxes` and `exclude`: `rgb` (default), `hsv`, `yuv` or `lab`.
    #[serde(default)]
    pub space: ColourSpace,
    /// Union of inclusive boxes in `space` (HSV hue may wrap: min 340, max 20).
    pub boxes: Vec<ColourBox>,
    /// Boxes removed from the class (tight regions instead of one loose box). Optional.
    #[serde(default)]
    pub exclude: Vec<ColourBox>,
    /// Painted colour samples `[r, g, b]`: colours within `sample_radius` of one, in the class's
    /// space, are in the class too. Optional.
    #[serde(default)]
    pub samples: Vec<[u8; 3]>,
    /// Radius around each sample in the class space's units (hue in degrees). Optional, default 0.
    #[serde(default)]
    pub sample_radius: f64,
}

impl ClassConfig {
    /// The class's role: as written, else implied by its name.
    pub fn role(&self) -> ClassRole {
        self.role.unwrap_or_else(|| ClassRole::implied_by(&self.name))
    }

    /// The class as the classifier takes it.
    pub fn def(&self) -> crate::vision::ClassDef {
        crate::vision::ClassDef {
            name: self.name.clone(),
            space: self.space,
            boxes: self.boxes.clone(),
            exclude: self.exclude.clone(),
            samples: self.samples.clone(),
            sample_radius: self.sample_radius,
        }
    }
}

fn default_downscale() -> f64 {
    1.0
}
fn default_true() -> bool {
    true
}

fn default_min_area() -> u32 {
    20
}
fn default_candidates() -> u32 {
    3
}

/// One problem with one key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldProblem {
    /// Dotted key path, e.g. `vision.classes[1].colour`.
    pub field: String,
    /// What is wrong and what was expected.
    pub reason: String,
}

/// Why a config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {error}")]
    Read {
        /// File path.
        path: PathBuf,
        /// OS error.
        error: std::io::Error,
    },
    /// TOML syntax, a type mismatch or an unknown key; the message carries the line.
    #[error("{origin}: {message}")]
    Parse {
        /// File path or `<string>`.
        origin: String,
        /// toml's message, with line, column and key.
        message: String,
    },
    /// Values that parse but make no sense.
    #[error("{origin}: invalid config:\n{}", .problems.iter().map(|p| format!("  {}: {}", p.field, p.reason)).collect::<Vec<_>>().join("\n"))]
    Invalid {
        /// File path or `<string>`.
        origin: String,
        /// Every problem found, not only the first.
        problems: Vec<FieldProblem>,
    },
}

impl Default for Config {
    fn default() -> Self {
        // The shipped default is tested to parse; a failure here is a build defect.
        #[allow(clippy::expect_used)]
        Config::from_toml_str(DEFAULT_CONFIG_TOML, "assets/omicam.toml").expect("shipped default config is valid")
    }
}

impl Config {
    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        let problems = cfg.validate();
        if problems.is_empty() { Ok(cfg) } else { Err(ConfigError::Invalid { origin: origin.to_string(), problems }) }
    }

    /// Reads, parses and validates a file; its relative paths resolve against its directory.
    /// Then checks that the files it names load ([`Config::check_files`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|error| ConfigError::Read { path: path.to_path_buf(), error })?;
        let origin = path.display().to_string();
        let mut cfg = Self::from_toml_str(&text, &origin)?;
        cfg.dir = Some(path.parent().map_or_else(PathBuf::new, Path::to_path_buf));
        let problems = cfg.check_files();
        if problems.is_empty() { Ok(cfg) } else { Err(ConfigError::Invalid { origin, problems }) }
    }

    /// Where `localisation.field` is: a preset's name as is, a file resolved against [`Config::dir`].
    pub fn field_source(&self) -> String {
        let f = &self.localisation.field;
        match &self.dir {
            Some(dir) if crate::field::preset_toml(f).is_none() && Path::new(f).is_relative() => {
                dir.join(f).display().to_string()
            }
            _ => f.clone(),
        }
    }

    /// The field model `localisation.field` names (reads the file, if it names one).
    pub fn load_field(&self) -> Result<crate::field::FieldModel, crate::field::FieldError> {
        crate::field::FieldModel::preset_or_file(&self.field_source())
    }

    /// Problems with the files the config names, by key: what [`Config::validate`] cannot see,
    /// since it reads no files (so a client validating a robot's config without its files
    /// still can). The server checks these on every load and edit.
    pub fn check_files(&self) -> Vec<FieldProblem> {
        let mut p = Vec::new();
        if self.localisation.enabled
            && let Err(e) = self.load_field()
        {
            p.push(FieldProblem {
                field: "localisation.field".into(),
                reason: format!("expected a field preset or a readable field TOML file: {e}"),
            });
        }
        p
    }

    /// Serialises to TOML (comments are not kept by this path).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The crop checked against the camera's frame size (known once a frame has arrived): a
    /// crop that runs off the frame would be clamped to what fits, silently.
    pub fn crop_problem(&self, frame: [u32; 2]) -> Option<FieldProblem> {
        let c = self.vision.crop;
        let [w, h] = frame;
        let (right, bottom) = (u64::from(c.x) + u64::from(c.width), u64::from(c.y) + u64::from(c.height));
        (w > 0 && h > 0 && (right > u64::from(w) || bottom > u64::from(h))).then(|| FieldProblem {
            field: "vision.crop".into(),
            reason: format!(
                "runs off the camera's {w}x{h} frame (x + width = {right}, y + height = {bottom}): expected x + width \
                 <= {w} and y + height <= {h}"
            ),
        })
    }

    /// Id of the class with this role (the first, if validation was skipped).
    pub fn class_with_role(&self, role: ClassRole) -> Option<usize> {
        self.vision.classes.iter().position(|c| c.role() == role)
    }

    /// Id of the class with this name.
    pub fn class_id(&self, name: &str) -> Option<u32> {
        self.vision.classes.iter().position(|c| c.name == name).map(|i| i as u32)
    }

    /// Every semantic problem, each naming its key.
    pub fn validate(&self) -> Vec<FieldProblem> {
        let mut p = Vec::new();
        let mut bad = |field: String, reason: String| p.push(FieldProblem { field, reason });
        self.validate_server(&mut bad);
        self.validate_stream(&mut bad);
        self.validate_vision(&mut bad);
        self.validate_localisation(&mut bad);
        self.validate_camera(&mut bad);
        self.validate_classes(&mut bad);
        p
    }

    /// The crop's diagonal, px: radii and distances in pixels are bounded by it, since nothing
    /// beyond the crop is seen.
    fn crop_diagonal_px(&self) -> f64 {
        f64::from(self.vision.crop.width).hypot(f64::from(self.vision.crop.height)).max(1.0)
    }

    fn validate_server(&self, bad: &mut impl FnMut(String, String)) {
        let srv = &self.server;
        if !(1..=256).contains(&srv.max_clients) {
            bad("server.max_clients".into(), format!("expected 1 to 256, got {}", srv.max_clients));
        }
        if srv.reserved_control_slots >= srv.max_clients.max(1) {
            bad(
                "server.reserved_control_slots".into(),
                format!(
                    "expected fewer than server.max_clients ({}), got {}",
                    srv.max_clients, srv.reserved_control_slots
                ),
            );
        }
        if !(1..=256).contains(&srv.max_connections_per_address) {
            bad(
                "server.max_connections_per_address".into(),
                format!("expected 1 to 256, got {}", srv.max_connections_per_address),
            );
        }
        if srv.robot_name.chars().count() > MAX_NAME_CHARS || srv.robot_name.chars().any(char::is_control) {
            bad(
                "server.robot_name".into(),
                format!(
                    "expected at most {MAX_NAME_CHARS} characters and no control characters, got {} characters",
                    srv.robot_name.chars().count()
                ),
            );
        }
        if srv.listen.parse::<std::net::SocketAddr>().is_err() {
            let shown: String = srv.listen.chars().take(MAX_NAME_CHARS).collect();
            bad("server.listen".into(), format!("expected an address such as 0.0.0.0:42708, got `{shown}`"));
        }
    }

    fn validate_stream(&self, bad: &mut impl FnMut(String, String)) {
        if !(1..=100).contains(&self.stream.jpeg_quality) {
            bad("stream.jpeg_quality".into(), format!("expected 1 to 100, got {}", self.stream.jpeg_quality));
        }
        if !(self.stream.scale > 0.0 && self.stream.scale <= 1.0) {
            bad("stream.scale".into(), format!("expected a value in (0, 1], got {}", self.stream.scale));
        }
        if !(self.stream.max_fps >= 0.0 && self.stream.max_fps.is_finite()) {
            bad("stream.max_fps".into(), format!("expected 0 or a positive number, got {}", self.stream.max_fps));
        }
        for (i, m) in self.stream.masks.iter().enumerate() {
            if self.class_id(m).is_none() {
                bad(format!("stream.masks[{i}]"), format!("no class named `{m}` in vision.classes"));
            }
        }
    }

    fn validate_vision(&self, bad: &mut impl FnMut(String, String)) {
        let v = &self.vision;
        if v.crop.width == 0 || v.crop.height == 0 {
            bad("vision.crop".into(), "width and height must be at least 1".into());
        }
        if v.crop.width > 8192 || v.crop.height > 8192 || v.crop.x > 8192 || v.crop.y > 8192 {
            bad("vision.crop".into(), "expected x, y, width and height of at most 8192 pixels".into());
        }
        let diagonal = self.crop_diagonal_px();
        if !(v.mirror_radius_px > 0.0 && v.mirror_radius_px <= diagonal) {
            bad(
                "vision.mirror_radius_px".into(),
                format!("expected a radius in (0, {diagonal:.0}] (the crop's diagonal), got {}", v.mirror_radius_px),
            );
        }
        if !(v.robot_mask_radius_px >= 0.0 && v.robot_mask_radius_px < v.mirror_radius_px) {
            bad(
                "vision.robot_mask_radius_px".into(),
                format!("expected 0 to mirror_radius_px ({}), got {}", v.mirror_radius_px, v.robot_mask_radius_px),
            );
        }
        let [w, h] = [f64::from(v.crop.width), f64::from(v.crop.height)];
        let [cx, cy] = v.mirror_centre_px;
        if !(cx.is_finite() && cy.is_finite() && (0.0..=w).contains(&cx) && (0.0..=h).contains(&cy)) {
            bad(
                "vision.mirror_centre_px".into(),
                format!("expected a point inside the crop (0 to {w}, 0 to {h}), got [{cx}, {cy}]"),
            );
        }
        if let Err(e) = v.dewarp.validate() {
            bad("vision.dewarp".into(), e);
        }
        if let Some(h) = v.camera_height_cm
            && !(h > 0.0 && h <= 500.0)
        {
            bad("vision.camera_height_cm".into(), format!("expected a height in (0, 500] cm, got {h}"));
        }
        let ch = &v.checks;
        if !(ch.ball_diameter_cm > 0.0 && ch.ball_diameter_cm <= 100.0) {
            bad("vision.checks.ball_diameter_cm".into(), format!("expected (0, 100] cm, got {}", ch.ball_diameter_cm));
        }
        if !(ch.goal_width_cm > 0.0 && ch.goal_width_cm <= 1000.0) {
            bad("vision.checks.goal_width_cm".into(), format!("expected (0, 1000] cm, got {}", ch.goal_width_cm));
        }
    }

    fn validate_camera(&self, bad: &mut impl FnMut(String, String)) {
        let c = &self.camera;
        let range = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        for (k, v, lo, hi) in [
            ("exposure", c.exposure, 0.05, 20.0),
            ("gain", c.gain, 1.0, 16.0),
            ("exposure_min", c.exposure_min, 0.05, 20.0),
            ("exposure_max", c.exposure_max, 0.05, 20.0),
        ] {
            if !range(v, lo, hi) {
                bad(format!("camera.{k}"), format!("expected {lo} to {hi}, got {v}"));
            }
        }
        if !(c.white_balance_k == 0.0 || range(c.white_balance_k, 2000.0, 10000.0)) {
            bad(
                "camera.white_balance_k".into(),
                format!("expected 0 (automatic) or 2000 to 10000 K, got {}", c.white_balance_k),
            );
        }
        if !(c.target_y == 0.0 || range(c.target_y, 20.0, 235.0)) {
            bad("camera.target_y".into(), format!("expected 0 (the first frame's) or 20 to 235, got {}", c.target_y));
        }
        if c.exposure_min > c.exposure_max {
            bad(
                "camera.exposure_min".into(),
                format!("expected at most camera.exposure_max ({}), got {}", c.exposure_max, c.exposure_min),
            );
        }
        if c.controls.len() > MAX_CAMERA_CONTROLS {
            bad(
                "camera.controls".into(),
                format!("expected at most {MAX_CAMERA_CONTROLS} controls, got {}", c.controls.len()),
            );
        }
        for (key, value) in c.controls.iter().take(MAX_CAMERA_CONTROLS + 1) {
            let shown: String = key.chars().take(64).collect::<String>().escape_debug().to_string();
            if key.is_empty()
                || key.len() > 64
                || !key.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
            {
                bad(
                    format!("camera.controls.{shown}"),
                    "expected a control key as `omicam cameras` lists it: 1 to 64 of a-z, 0-9 and _".into(),
                );
            } else if i32::try_from(*value).is_err() {
                bad(format!("camera.controls.{key}"), format!("expected a 32-bit value, got {value}"));
            }
        }
    }

    fn validate_classes(&self, bad: &mut impl FnMut(String, String)) {
        let v = &self.vision;
        let mut seen = std::collections::HashSet::new();
        let mut total_boxes = 0;
        for (i, c) in v.classes.iter().enumerate() {
            if c.name.is_empty() || !seen.insert(c.name.as_str()) {
                bad(format!("vision.classes[{i}].name"), format!("expected a unique non-empty name, got `{}`", c.name));
            }
            self.validate_class(i, c, bad);
            validate_boxes(i, c, bad);
            if c.space == ColourSpace::Rgb {
                total_boxes += c.boxes.len() + c.exclude.len();
            }
        }
        if v.classes.len() > 16 {
            bad("vision.classes".into(), format!("at most 16 classes, got {}", v.classes.len()));
        }
        if total_boxes > crate::vision::MAX_BOXES {
            bad(
                "vision.classes".into(),
                format!("at most {} RGB boxes over all classes, got {total_boxes}", crate::vision::MAX_BOXES),
            );
        }
    }

    /// One class's own keys (its boxes apart).
    fn validate_class(&self, i: usize, c: &ClassConfig, bad: &mut impl FnMut(String, String)) {
        let v = &self.vision;
        let diagonal = self.crop_diagonal_px();
        if parse_hex_colour(&c.colour).is_none() {
            bad(format!("vision.classes[{i}].colour"), format!("expected `#rrggbb`, got `{}`", c.colour));
        }
        if !(c.merge_within_px >= 0.0 && c.merge_within_px <= diagonal) {
            bad(
                format!("vision.classes[{i}].merge_within_px"),
                format!("expected 0 to {diagonal:.0} px (the crop's diagonal), got {}", c.merge_within_px),
            );
        }
        if c.name.chars().count() > MAX_NAME_CHARS {
            bad(format!("vision.classes[{i}].name"), format!("expected at most {MAX_NAME_CHARS} characters"));
        }
        if !(1..=64).contains(&c.max_candidates) {
            bad(format!("vision.classes[{i}].max_candidates"), format!("expected 1 to 64, got {}", c.max_candidates));
        }
        for (list, n) in [("boxes", c.boxes.len()), ("exclude", c.exclude.len())] {
            if n > MAX_BOXES_PER_LIST {
                bad(
                    format!("vision.classes[{i}].{list}"),
                    format!("expected at most {MAX_BOXES_PER_LIST} boxes, got {n}"),
                );
            }
        }
        if c.samples.len() > MAX_SAMPLES {
            bad(
                format!("vision.classes[{i}].samples"),
                format!("expected at most {MAX_SAMPLES} samples, got {}", c.samples.len()),
            );
        }
        let max_height = v.camera_height_cm.unwrap_or(f64::INFINITY);
        if !(c.height_cm >= 0.0 && c.height_cm < max_height) {
            bad(
                format!("vision.classes[{i}].height_cm"),
                format!("expected 0 or more and below vision.camera_height_cm, got {}", c.height_cm),
            );
        }
        if !(c.sample_radius >= 0.0 && c.sample_radius.is_finite()) || (!c.samples.is_empty() && c.sample_radius == 0.0)
        {
            bad(
                format!("vision.classes[{i}].sample_radius"),
                format!("expected a positive radius when samples are given, got {}", c.sample_radius),
            );
        }
        if !(0.0..=1.0).contains(&c.min_roundness) {
            bad(format!("vision.classes[{i}].min_roundness"), format!("expected 0 to 1, got {}", c.min_roundness));
        }
        if !(c.downscale >= 0.05 && c.downscale <= 1.0) {
            bad(
                format!("vision.classes[{i}].downscale"),
                format!("expected a value in [0.05, 1], got {}", c.downscale),
            );
        }
    }
}

/// A class's boxes and exclusion boxes: ordered, and within its colour space's ranges.
fn validate_boxes(i: usize, c: &ClassConfig, bad: &mut impl FnMut(String, String)) {
    let ranges = c.space.ranges();
    for (list, boxes) in [("boxes", &c.boxes), ("exclude", &c.exclude)] {
        for (j, b) in boxes.iter().enumerate() {
            let wraps = c.space == ColourSpace::Hsv;
            if (0..3).any(|k| b.min[k] > b.max[k] && !(wraps && k == 0)) {
                bad(
                    format!("vision.classes[{i}].{list}[{j}]"),
                    format!("min {:?} is above max {:?} on a channel", b.min, b.max),
                );
            }
            for (k, &(lo, hi)) in ranges.iter().enumerate() {
                for v in [b.min[k], b.max[k]] {
                    if !(v.is_finite() && v >= lo && v <= hi) {
                        bad(
                            format!("vision.classes[{i}].{list}[{j}]"),
                            format!(
                                "channel {} value {v} is outside {lo} to {hi} for {:?}",
                                c.space.channels()[k],
                                c.space
                            ),
                        );
                    }
                }
            }
        }
    }
}

impl Config {
    fn validate_roles(&self, bad: &mut impl FnMut(String, String)) {
        for role in [ClassRole::Ball, ClassRole::YellowGoal, ClassRole::BlueGoal, ClassRole::Line] {
            let with: Vec<&str> =
                self.vision.classes.iter().filter(|c| c.role() == role).map(|c| c.name.as_str()).collect();
            if with.len() > 1 {
                bad(
                    "vision.classes".into(),
                    format!(
                        "at most one class may have role = \"{}\", got {}: {}",
                        role.name(),
                        with.len(),
                        with.join(", ")
                    ),
                );
            }
        }
        if self.localisation.enabled && self.class_with_role(ClassRole::Line).is_none() {
            bad(
                "localisation.enabled".into(),
                "localisation reads the class with role = \"line\", and no class has it: set `role = \"line\"` on the \
                 field-line class, or localisation.enabled = false"
                    .into(),
            );
        }
    }

    fn validate_localisation(&self, bad: &mut impl FnMut(String, String)) {
        self.validate_roles(bad);
        let l = &self.localisation;
        let key = |k: &str| format!("localisation.{k}");
        // The form only: whether a named file loads is the server's to check (check_files).
        if crate::field::preset_toml(&l.field).is_none() && !l.field.ends_with(".toml") {
            bad(
                key("field"),
                format!(
                    "expected a field preset ({}) or a path to a field TOML file, got `{}`",
                    crate::field::PRESET_NAMES.join(", "),
                    l.field
                ),
            );
        }
        if !(4..=1024).contains(&l.rays) {
            bad(key("rays"), format!("expected 4 to 1024, got {}", l.rays));
        }
        if !(4..=1024).contains(&l.obstacle_rays) {
            bad(key("obstacle_rays"), format!("expected 4 to 1024, got {}", l.obstacle_rays));
        }
        for (k, v) in [
            ("max_distance_cm", l.max_distance_cm),
            ("max_run_cm", l.max_run_cm),
            ("obstacle_min_shortfall_cm", l.obstacle_min_shortfall_cm),
        ] {
            // No field is larger than 25 m; a ray longer than that reads nothing more.
            if !(v > 0.0 && v <= 2500.0) {
                bad(key(k), format!("expected a distance in (0, 2500] cm, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&l.min_inlier_share) {
            bad(key("min_inlier_share"), format!("expected 0 to 1, got {}", l.min_inlier_share));
        }
        if !(l.odometry_noise >= 0.0 && l.odometry_noise.is_finite()) {
            bad(key("odometry_noise"), format!("expected 0 or more, got {}", l.odometry_noise));
        }
        if l.average_window == 0 || l.persistence_frames == 0 {
            bad(key("average_window / persistence_frames"), "expected at least 1".into());
        }
        let ranges = ColourSpace::Hsv.ranges();
        for k in 0..3 {
            let (lo, hi) = (l.floor_hsv_min[k], l.floor_hsv_max[k]);
            if !(lo <= hi && lo >= ranges[k].0 && hi <= ranges[k].1) {
                bad(
                    key("floor_hsv_min / floor_hsv_max"),
                    format!(
                        "channel {} range {lo} to {hi} must lie within {} to {}",
                        ["H", "S", "V"][k],
                        ranges[k].0,
                        ranges[k].1
                    ),
                );
            }
        }
    }
}

/// Parses `#rrggbb` into `0xRRGGBB`.
pub fn parse_hex_colour(s: &str) -> Option<u32> {
    let hex = s.strip_prefix('#')?;
    (hex.len() == 6).then(|| u32::from_str_radix(hex, 16).ok()).flatten()
}

impl From<&LocalisationConfig> for crate::localise::TrackerParams {
    fn from(l: &LocalisationConfig) -> Self {
        crate::localise::TrackerParams {
            rays: l.rays,
            max_distance_cm: l.max_distance_cm,
            max_run_cm: l.max_run_cm,
            green_white_green: l.green_white_green,
            floor: l.floor,
            mirror_fit: l.mirror_fit,
            floor_hsv_min: l.floor_hsv_min,
            floor_hsv_max: l.floor_hsv_max,
            use_imu_heading: l.use_imu_heading,
            filter: l.filter,
            average_window: l.average_window,
            odometry_noise: l.odometry_noise,
            persistence_frames: l.persistence_frames,
            min_inlier_share: l.min_inlier_share,
            coast_frames: l.coast_frames,
            obstacles: l.obstacles,
            obstacle_rays: l.obstacle_rays,
            obstacle_min_shortfall_cm: l.obstacle_min_shortfall_cm,
        }
    }
}

/// The tracker's parameters of the default `[localisation]`.
impl Default for crate::localise::TrackerParams {
    fn default() -> Self {
        (&LocalisationConfig::default()).into()
    }
}

impl From<&ClassConfig> for ClassParams {
    fn from(c: &ClassConfig) -> Self {
        ClassParams {
            name: c.name.clone(),
            role: c.role(),
            def: c.def(),
            blobs: c.blobs,
            min_area_px: c.min_area_px,
            min_roundness: c.min_roundness,
            merge_within_px: c.merge_within_px,
            max_candidates: c.max_candidates,
            downscale: c.downscale,
            robot_mask: c.robot_mask,
            height_cm: c.height_cm,
        }
    }
}

impl From<&VisionConfig> for VisionParams {
    fn from(v: &VisionConfig) -> Self {
        VisionParams {
            crop: v.crop,
            flip_horizontal: v.flip_horizontal,
            flip_vertical: v.flip_vertical,
            mirror_centre_px: v.mirror_centre_px,
            mirror_radius_px: v.mirror_radius_px,
            robot_mask_radius_px: v.robot_mask_radius_px,
            dewarp: v.dewarp.clone(),
            camera_height_cm: v.camera_height_cm,
            classes: v.classes.iter().map(ClassParams::from).collect(),
            checks: v.checks.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_localisation_section_shows_the_defaults_and_bad_values_are_named() {
        assert_eq!(Config::default().localisation, LocalisationConfig::default());
        let text = DEFAULT_CONFIG_TOML
            .replace("rays = 64", "rays = 2")
            .replace("field = \"international\"", "field = \"moon\"");
        let err = Config::from_toml_str(&text, "t.toml").unwrap_err().to_string();
        assert!(err.contains("localisation.rays") && err.contains("localisation.field"), "{err}");
        let without = DEFAULT_CONFIG_TOML.split("\n[localisation]").next().unwrap_or_default();
        assert_eq!(Config::from_toml_str(without, "t.toml").unwrap().localisation, LocalisationConfig::default());
    }

    #[test]
    fn shipped_default_parses_and_validates() {
        let cfg = Config::default();
        assert_eq!(cfg.vision.classes.len(), 4);
        assert_eq!(cfg.class_id("ball"), Some(0));
    }

    #[test]
    fn serialised_config_reads_back_identically() {
        let cfg = Config::default();
        let back = Config::from_toml_str(&cfg.to_toml(), "round-trip").unwrap();
        assert_eq!(back, cfg);
    }

    #[test]
    fn unknown_key_names_key_and_line() {
        let text = DEFAULT_CONFIG_TOML.replace("max_clients = 16", "max_clients = 16\nmax_clinets = 3");
        let err = Config::from_toml_str(&text, "robot.toml").unwrap_err().to_string();
        assert!(err.contains("robot.toml"), "{err}");
        assert!(err.contains("max_clinets"), "{err}");
        assert!(err.contains("line"), "{err}");
    }

    #[test]
    fn invalid_values_are_all_reported_by_key() {
        let mut cfg = Config::default();
        cfg.stream.jpeg_quality = 0;
        cfg.vision.classes[1].colour = "orange".into();
        cfg.stream.masks.push("nope".into());
        let problems = cfg.validate();
        let fields: Vec<_> = problems.iter().map(|p| p.field.as_str()).collect();
        assert!(fields.contains(&"stream.jpeg_quality"), "{fields:?}");
        assert!(fields.contains(&"vision.classes[1].colour"), "{fields:?}");
        assert!(fields.iter().any(|f| f.starts_with("stream.masks[")), "{fields:?}");
    }

    #[test]
    fn classes_in_other_spaces_parse_and_out_of_range_values_are_named() {
        let hsv = r##"
[[vision.classes]]
name = "red_ball"
colour = "#ff0000"
blobs = true
space = "hsv"
boxes = [{ min = [340, 50, 30], max = [20, 100, 100] }]
exclude = [{ min = [0, 50, 90], max = [10, 60, 100] }]
"##;
        let text = format!("{DEFAULT_CONFIG_TOML}{hsv}");
        let cfg = Config::from_toml_str(&text, "hsv.toml").unwrap();
        let c = cfg.vision.classes.last().unwrap();
        assert_eq!((c.space, c.exclude.len()), (ColourSpace::Hsv, 1));
        let bad = text.replace("max = [20, 100, 100]", "max = [20, 100, 140]");
        let err = Config::from_toml_str(&bad, "hsv.toml").unwrap_err().to_string();
        assert!(err.contains("vision.classes[4].boxes[0]") && err.contains("value 140 is outside 0 to 100"), "{err}");
    }

    #[test]
    fn roles_are_read_written_or_implied_and_localisation_needs_one_line_class() {
        let cfg = Config::default();
        assert_eq!(cfg.class_with_role(ClassRole::Line), Some(3));
        assert_eq!(cfg.class_with_role(ClassRole::BlueGoal), Some(2));
        // Renamed with its role written out: still the line class.
        let renamed =
            DEFAULT_CONFIG_TOML.replacen("name = \"line\"", "name = \"white\"", 1).replace("\"line\"]", "\"white\"]");
        let cfg = Config::from_toml_str(&renamed, "renamed.toml").expect("valid");
        assert_eq!(cfg.class_with_role(ClassRole::Line), Some(3));
        // Renamed without a role: `white` is `other`, and localisation says what it needs.
        let roleless = renamed.replacen("role = \"line\"\n", "", 1);
        let err = Config::from_toml_str(&roleless, "roleless.toml").unwrap_err().to_string();
        assert!(err.contains("localisation.enabled") && err.contains("role = \"line\""), "{err}");
        let off = roleless.replacen("[localisation]\nenabled = true", "[localisation]\nenabled = false", 1);
        assert_ne!(off, roleless);
        assert!(Config::from_toml_str(&off, "off.toml").is_ok(), "without localisation no line class is needed");
        // Two line classes are refused by name.
        let two = DEFAULT_CONFIG_TOML.replacen("role = \"blue_goal\"", "role = \"line\"", 1);
        let err = Config::from_toml_str(&two, "two.toml").unwrap_err().to_string();
        assert!(err.contains("at most one class") && err.contains("blue_goal, line"), "{err}");
    }

    #[test]
    fn validation_reads_no_files_and_a_field_file_resolves_next_to_its_config() {
        let text = DEFAULT_CONFIG_TOML.replacen("field = \"international\"", "field = \"venue.toml\"", 1);
        // A client validating a robot's config does not have the robot's files.
        let cfg = Config::from_toml_str(&text, "robot").expect("the form is valid");
        assert!(cfg.dir.is_none());
        assert!(!cfg.check_files().is_empty(), "the file is not here");
        let bad = DEFAULT_CONFIG_TOML.replacen("field = \"international\"", "field = \"nowhere\"", 1);
        let err = Config::from_toml_str(&bad, "robot").unwrap_err().to_string();
        assert!(err.contains("localisation.field") && err.contains("international"), "{err}");
        // Loaded from its file, the field is read next to it, whatever the working directory.
        let dir = std::env::temp_dir().join(format!("omicam-core-fieldfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("robot.toml");
        std::fs::write(&path, &text).expect("config");
        let err = Config::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("robot.toml") && err.contains("localisation.field") && err.contains("venue.toml"),
            "{err}"
        );
        std::fs::write(dir.join("venue.toml"), crate::field::preset_toml("australian").expect("preset"))
            .expect("field");
        let cfg = Config::load(&path).expect("loads with its field file");
        assert_eq!(cfg.field_source(), dir.join("venue.toml").display().to_string());
        assert!(cfg.load_field().is_ok());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn missing_file_names_the_path() {
        let err = Config::load(Path::new("/nonexistent/omicam.toml")).unwrap_err().to_string();
        assert!(err.contains("/nonexistent/omicam.toml"), "{err}");
    }
}

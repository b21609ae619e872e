//! Frame sources: where camera frames come from (synthetic camera, still images, MJPEG files).

mod ahead;
mod mjpeg;
mod pictures;
mod replay;
mod still;
mod synthetic;
pub mod v4l2;
mod waiting;

use std::path::PathBuf;
use std::str::FromStr;

pub use ahead::DecodeAhead;
pub use mjpeg::{MjpegFileSource, split_jpegs};
pub use pictures::PictureLoop;
pub use replay::{ReplaySource, SPEEDS, decode as decode_recorded};
pub use still::{DirSource, ImageSource, decode_image_file};
pub use synthetic::SyntheticCamera;
pub use waiting::{RETRY, open_or_wait};

use crate::frame::RgbImage;
pub use v4l2::V4l2Spec;

/// Why a source could not be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The `--source` text is not one of the known forms.
    #[error(
        "unknown source `{0}`: expected synthetic, synthetic:SCENE, image:PATH, dir:PATH, mjpeg:PATH replay:FILE.mcap or v4l2:/dev/videoN[?width=W&height=H&fps=F&format=mjpeg|yuyv]"
    )]
    BadSpec(String),
    /// A file could not be read.
    #[error("cannot read {path}: {error}")]
    Read {
        /// File path.
        path: PathBuf,
        /// OS error.
        error: std::io::Error,
    },
    /// A file is not a decodable image.
    #[error("cannot decode {path}: {reason}")]
    Decode {
        /// File path.
        path: PathBuf,
        /// What the decoder said.
        reason: String,
    },
    /// A synthetic scene could not be loaded.
    #[error("{0}")]
    Scene(String),
    /// A directory or stream holds no frames.
    #[error("{0} holds no frames")]
    Empty(PathBuf),
    /// A recording holds no pictures to play through the pipeline.
    #[error(
        "{0} holds no pictures (recorded with --record-images off), so it cannot be played through the pipeline: \
         `omicam recording info` and `export-rrd` read its poses and detections; record pictures (even \
         `--record-images 2`) to replay and review it"
    )]
    NoPictures(PathBuf),
    /// What the source names is not there yet (the server waits for it).
    #[error("{0}")]
    Unavailable(String),
    /// A camera device refused or failed (with what it said and what to do).
    #[error("{0}")]
    Camera(String),
    /// A source that does not loop has played its last frame.
    #[error("the source has played its last frame")]
    Ended,
}

/// A parsed `--source` argument.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// The synthetic camera playing a built-in scene or a scene file (default `match-like`).
    Synthetic(Option<String>),
    /// One image file, looped.
    Image(PathBuf),
    /// A sorted sequence of image files in a directory, looped.
    Dir(PathBuf),
    /// Concatenated JPEGs (a USB camera's MJPEG stream), looped.
    Mjpeg(PathBuf),
    /// A recording played back at its recorded pace.
    Replay(PathBuf),
    /// A Video4Linux2 camera (the robot's).
    V4l2(V4l2Spec),
}

impl FromStr for SourceSpec {
    type Err = SourceError;

    fn from_str(s: &str) -> Result<Self, SourceError> {
        let (kind, rest) = s.split_once(':').unwrap_or((s, ""));
        match (kind, rest) {
            ("synthetic", "") => Ok(SourceSpec::Synthetic(None)),
            ("synthetic", scene) => Ok(SourceSpec::Synthetic(Some(scene.to_string()))),
            ("image", p) if !p.is_empty() => Ok(SourceSpec::Image(p.into())),
            ("dir", p) if !p.is_empty() => Ok(SourceSpec::Dir(p.into())),
            ("mjpeg", p) if !p.is_empty() => Ok(SourceSpec::Mjpeg(p.into())),
            ("replay", p) if !p.is_empty() => Ok(SourceSpec::Replay(p.into())),
            ("v4l2", rest) => {
                rest.parse().map(SourceSpec::V4l2).map_err(|why| SourceError::Camera(format!("`{s}`: {why}")))
            }
            _ => Err(SourceError::BadSpec(s.to_string())),
        }
    }
}

impl std::fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::Synthetic(None) => write!(f, "synthetic"),
            SourceSpec::Synthetic(Some(scene)) => write!(f, "synthetic:{scene}"),
            SourceSpec::Image(p) => write!(f, "image:{}", p.display()),
            SourceSpec::Dir(p) => write!(f, "dir:{}", p.display()),
            SourceSpec::Mjpeg(p) => write!(f, "mjpeg:{}", p.display()),
            SourceSpec::Replay(p) => write!(f, "replay:{}", p.display()),
            SourceSpec::V4l2(spec) => write!(f, "v4l2:{spec}"),
        }
    }
}

/// A camera's controls as the frame loop sets them (from `[camera]` and the automatic exposure).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraControls {
    /// Exposure relative to nominal.
    pub exposure: f64,
    /// The exposure is held where it is set (the controller runs), even at nominal.
    pub manual_exposure: bool,
    /// Sensor gain.
    pub gain: f64,
    /// White balance, kelvin; 0 = automatic.
    pub white_balance_k: f64,
    /// Other controls by key (`[camera] controls`), for a camera that has them.
    pub named: Vec<(String, i64)>,
}

impl Default for CameraControls {
    fn default() -> Self {
        CameraControls { exposure: 1.0, manual_exposure: false, gain: 1.0, white_balance_k: 0.0, named: Vec::new() }
    }
}

/// A frame's compressed bytes, handed out before they are decoded.
#[derive(Debug, Clone)]
pub struct Undecoded {
    /// The bytes.
    pub picture: crate::frame::EncodedImage,
    /// The file they came from, for errors.
    pub origin: PathBuf,
}

impl Undecoded {
    /// The picture, decoded; an error names the file.
    pub fn decode(&self) -> Result<RgbImage, SourceError> {
        self.decode_for(None)
    }

    /// The picture decoded for `region` alone when it is a JPEG (the rest black), else whole.
    pub fn decode_for(&self, region: Option<crate::frame::CropRect>) -> Result<RgbImage, SourceError> {
        let decoded = match self.part_decoded(region) {
            Some(r) => crate::jpeg::decode_region(&self.picture.bytes, r).map_err(|e| e.to_string()),
            None => decode_recorded(&self.picture),
        };
        decoded.map_err(|reason| SourceError::Decode { path: self.origin.clone(), reason })
    }

    /// The part [`Undecoded::decode_for`] decodes for `region`: the region for a JPEG; `None`
    /// (all of it) for another format.
    pub fn part_decoded(&self, region: Option<crate::frame::CropRect>) -> Option<crate::frame::CropRect> {
        region.filter(|_| self.picture.format == crate::frame::ImageFormat::Jpeg)
    }
}

/// A camera: yields frames, paced by the frame loop at [`FrameSource::fps`].
pub trait FrameSource: Send {
    /// The next frame (a looped source wraps around).
    fn next_frame(&mut self) -> Result<RgbImage, SourceError>;
    /// Nominal frame rate the loop paces to.
    fn fps(&self) -> f64;
    /// Human-readable description for logs.
    fn describe(&self) -> String;
    /// Odometry and IMU reported with the frame last returned, when the source has them (the
    /// synthetic world does; a camera does not, its robot sends them over the protocol).
    fn motion(&self) -> Option<crate::localise::Motion> {
        None
    }
    /// How long after the frame last returned the next is due, when the source keeps its own
    /// pace (a replay plays at the recorded pace); `None` paces at [`FrameSource::fps`].
    fn period(&self) -> Option<std::time::Duration> {
        None
    }
    /// Where a replay is; `None` for a live source.
    fn replay_state(&self) -> Option<omicam_protocol::pb::ReplayState> {
        None
    }
    /// Sets the camera's controls for the frames that follow; a source without controls (a
    /// file, a replay) refuses with the reason.
    fn set_controls(&mut self, controls: &CameraControls) -> Result<(), String> {
        let _ = controls;
        Err(format!("the source is {}: it has no exposure, gain or white balance to set", self.describe()))
    }
    /// Moves a replay (seek, step, speed); a live source refuses.
    fn control(&mut self, op: &omicam_protocol::pb::replay_control::Op) -> Result<(), String> {
        let _ = op;
        Err(format!("the source is {}, not a replay: only a `replay:FILE.mcap` source can seek", self.describe()))
    }
    /// The camera device's own controls with their ranges and values (a V4L2 camera's); none
    /// for other sources, whose controls are the config's `[camera]` keys.
    fn device_controls(&self) -> Vec<omicam_protocol::pb::CameraControl> {
        Vec::new()
    }
    /// Decodes only `region` of its JPEG frames from now on (the crop: the pipeline reads nothing
    /// else), for a source that decodes its frames itself (a camera); its inputs name the part
    /// in `decoded`. Sources whose bytes are decoded by [`DecodeAhead`] need nothing.
    fn set_decode_region(&mut self, region: Option<crate::frame::CropRect>) {
        let _ = region;
    }
    /// The camera's own compressed bytes of the frame last returned, when it delivers them.
    fn encoded(&self) -> Option<crate::frame::EncodedImage> {
        None
    }
    /// The next frame's compressed bytes, not decoded, when the source holds them ready (a file
    /// in memory) so that they may be decoded ahead of their turn ([`DecodeAhead`]); `None` for
    /// a source whose next frame has to be waited for (a camera) or needs no decode.
    fn next_encoded(&mut self) -> Option<Undecoded> {
        None
    }
    /// The source to use from now on in place of this one, when this one stands in for a
    /// source that was not there (see [`open_or_wait`]) and it has now opened.
    fn replacement(&mut self) -> Option<Box<dyn FrameSource>> {
        None
    }
    /// The next frame as a pipeline input numbered `frame_number`, stamped with the time it was
    /// asked for and carrying what the source reported with it.
    fn next_input(&mut self, frame_number: u64) -> Result<crate::core::FrameInput, SourceError> {
        let capture_us = crate::core::now_us();
        let image = self.next_frame()?;
        let motion = self.motion().unwrap_or_default();
        Ok(crate::core::FrameInput {
            encoded: self.encoded(),
            odometry: motion.odometry,
            imu_heading_deg: motion.imu_heading_deg,
            ..crate::core::FrameInput::new(image, frame_number, capture_us)
        })
    }
}

/// Opens a source; `fps` sets the pace of file sources and, when given, of synthetic scenes
/// (which otherwise play at their own rate).
pub fn open(spec: &SourceSpec, fps: Option<f64>) -> Result<Box<dyn FrameSource>, SourceError> {
    let file_fps = fps.unwrap_or(30.0);
    Ok(match spec {
        SourceSpec::Synthetic(scene) => {
            Box::new(SyntheticCamera::open(scene.as_deref().unwrap_or(crate::world::DEFAULT_SCENE), fps)?)
        }
        SourceSpec::Image(p) => Box::new(ImageSource::open(p, file_fps)?),
        SourceSpec::Dir(p) => Box::new(DirSource::open(p, file_fps)?),
        SourceSpec::Mjpeg(p) => Box::new(MjpegFileSource::open(p, file_fps)?),
        SourceSpec::Replay(p) => Box::new(ReplaySource::open(p)?),
        SourceSpec::V4l2(spec) => Box::new(v4l2::V4l2Source::open(spec)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_rejects_others() {
        assert_eq!("synthetic".parse::<SourceSpec>().unwrap(), SourceSpec::Synthetic(None));
        assert_eq!("synthetic:lap".parse::<SourceSpec>().unwrap(), SourceSpec::Synthetic(Some("lap".into())));
        assert_eq!("image:a.jpg".parse::<SourceSpec>().unwrap(), SourceSpec::Image("a.jpg".into()));
        assert_eq!("dir:/x".parse::<SourceSpec>().unwrap(), SourceSpec::Dir("/x".into()));
        assert_eq!("mjpeg:c.mjpg".parse::<SourceSpec>().unwrap(), SourceSpec::Mjpeg("c.mjpg".into()));
        assert_eq!("replay:g.mcap".parse::<SourceSpec>().unwrap(), SourceSpec::Replay("g.mcap".into()));
        let err = "webcam".parse::<SourceSpec>().unwrap_err().to_string();
        assert!(err.contains("webcam") && err.contains("image:PATH"), "{err}");
        assert!("image:".parse::<SourceSpec>().is_err());
    }
}

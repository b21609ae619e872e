//! A source that is not there yet: a robot's camera that enumerates after the server started,
//! a file not yet copied to the robot. The server serves without it, tries again every second,
//! and plays it from the moment it opens. (A file is read when it opens: one copied in place
//! rather than renamed into place may be caught half written.)

use std::time::{Duration, Instant};

use super::{FrameSource, SourceError, SourceSpec};
use crate::frame::RgbImage;

/// How often a missing source is tried again.
pub const RETRY: Duration = Duration::from_secs(1);

/// Opens `spec`; when what it names does not exist (a missing file, device or directory, an
/// empty directory), a source that waits for it instead. A source that is there but wrong (a
/// corrupt or unreadable file, an unknown scene) is still an error: waiting would not mend it.
pub fn open_or_wait(spec: &SourceSpec, fps: Option<f64>) -> Result<Box<dyn FrameSource>, SourceError> {
    let missing = |e: &SourceError| match e {
        SourceError::Read { error, .. } => error.kind() == std::io::ErrorKind::NotFound,
        SourceError::Empty(_) => true,
        _ => false,
    };
    match super::open(spec, fps) {
        Ok(source) => Ok(source),
        Err(e) if missing(&e) => {
            tracing::warn!("{spec}: {e}; serving without it and trying again every second");
            Ok(Box::new(Waiting { spec: spec.clone(), fps, reason: e.to_string(), tried: Instant::now() }))
        }
        Err(e) => Err(e),
    }
}

/// Stands in for a source until it opens; the frame loop then puts the opened one in its place
/// ([`FrameSource::replacement`]).
struct Waiting {
    spec: SourceSpec,
    fps: Option<f64>,
    reason: String,
    tried: Instant,
}

impl FrameSource for Waiting {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        Err(SourceError::Unavailable(format!("{} is not there yet: {}", self.spec, self.reason)))
    }

    fn fps(&self) -> f64 {
        // Paces the retries: one failed read a second, not thirty.
        1.0 / RETRY.as_secs_f64()
    }

    fn describe(&self) -> String {
        format!("{} (waiting for it: {})", self.spec, self.reason)
    }

    fn set_controls(&mut self, _: &super::CameraControls) -> Result<(), String> {
        Err(format!("{} is not there yet: its controls are set when it opens", self.spec))
    }

    fn replacement(&mut self) -> Option<Box<dyn FrameSource>> {
        if self.tried.elapsed() < RETRY {
            return None;
        }
        self.tried = Instant::now();
        match super::open(&self.spec, self.fps) {
            Ok(source) => {
                tracing::info!("{} is here: playing {}", self.spec, source.describe());
                Some(source)
            }
            Err(e) => {
                // Said once per change: a device that appears but is the wrong thing is news.
                let reason = e.to_string();
                if reason != self.reason {
                    tracing::warn!("{}: {reason}; trying again every second", self.spec);
                    self.reason = reason;
                }
                None
            }
        }
    }
}

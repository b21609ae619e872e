//! Compressed pictures held in memory, looped: the camera's bytes of a benchmark, replayed as a
//! camera would deliver them.

use std::path::PathBuf;

use super::{FrameSource, SourceError, Undecoded};
use crate::frame::{EncodedImage, RgbImage};

/// JPEG or PNG pictures played in turn, decoded one per frame (or ahead, by [`super::DecodeAhead`]).
pub struct PictureLoop {
    pictures: Vec<EncodedImage>,
    origin: PathBuf,
    next: usize,
    last: Option<EncodedImage>,
}

impl PictureLoop {
    /// Plays `pictures`, which came from `origin` (named in errors); none is an error.
    pub fn new(pictures: Vec<EncodedImage>, origin: impl Into<PathBuf>) -> Result<Self, SourceError> {
        let origin = origin.into();
        if pictures.is_empty() {
            return Err(SourceError::Empty(origin));
        }
        Ok(Self { pictures, origin, next: 0, last: None })
    }
}

impl FrameSource for PictureLoop {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let Some(next) = self.next_encoded() else { return Err(SourceError::Empty(self.origin.clone())) };
        next.decode()
    }
    fn next_encoded(&mut self) -> Option<Undecoded> {
        let picture = self.pictures[self.next].clone();
        self.next = (self.next + 1) % self.pictures.len();
        self.last = Some(picture.clone());
        Some(Undecoded { picture, origin: self.origin.clone() })
    }
    fn encoded(&self) -> Option<EncodedImage> {
        self.last.clone()
    }
    fn fps(&self) -> f64 {
        // As fast as the frame loop paces anything: a benchmark takes frames when it is ready.
        1000.0
    }
    fn describe(&self) -> String {
        format!("{} pictures of {}", self.pictures.len(), self.origin.display())
    }
}

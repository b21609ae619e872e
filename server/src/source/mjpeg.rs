//! A file of concatenated JPEGs (what a USB camera's MJPEG mode delivers), looped.

use std::path::{Path, PathBuf};

use super::{FrameSource, SourceError};
use crate::frame::RgbImage;

/// Frames of an MJPEG file, split at JPEG start/end markers and decoded one per call.
pub struct MjpegFileSource {
    path: PathBuf,
    data: Vec<u8>,
    frames: Vec<(usize, usize)>,
    next: usize,
    last: Option<crate::frame::EncodedImage>,
    fps: f64,
}

/// Byte ranges of each JPEG in a concatenation: from an SOI (`FF D8 FF`) to the next EOI
/// (`FF D9`). Entropy-coded data never holds `FF D9` (byte stuffing), so the split is exact for
/// camera streams, which carry no embedded thumbnails.
pub fn split_jpegs(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 3 <= data.len() {
        if data[i] == 0xFF && data[i + 1] == 0xD8 && data[i + 2] == 0xFF {
            let start = i;
            let mut j = i + 2;
            while j + 1 < data.len() && !(data[j] == 0xFF && data[j + 1] == 0xD9) {
                j += 1;
            }
            if j + 1 >= data.len() {
                break; // truncated last frame
            }
            out.push((start, j + 2));
            i = j + 2;
        } else {
            i += 1;
        }
    }
    out
}

impl MjpegFileSource {
    /// Reads the whole file and indexes its frames.
    pub fn open(path: &Path, fps: f64) -> Result<Self, SourceError> {
        let data = std::fs::read(path).map_err(|error| SourceError::Read { path: path.to_path_buf(), error })?;
        let frames = split_jpegs(&data);
        if frames.is_empty() {
            return Err(SourceError::Empty(path.to_path_buf()));
        }
        Ok(Self { path: path.to_path_buf(), data, frames, next: 0, last: None, fps })
    }

    /// Number of complete JPEG frames found.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }
}

impl FrameSource for MjpegFileSource {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let next = self.next_encoded().ok_or_else(|| SourceError::Decode {
            path: self.path.clone(),
            reason: "a frame that does not start as a JPEG".into(),
        })?;
        next.decode()
    }
    fn encoded(&self) -> Option<crate::frame::EncodedImage> {
        self.last.clone()
    }
    fn next_encoded(&mut self) -> Option<super::Undecoded> {
        let (a, b) = self.frames[self.next];
        self.next = (self.next + 1) % self.frames.len();
        let picture = crate::frame::EncodedImage::sniff(self.data[a..b].to_vec().into())?;
        self.last = Some(picture.clone());
        Some(super::Undecoded { picture, origin: self.path.clone() })
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn describe(&self) -> String {
        format!("{} MJPEG frames from {} at {} fps", self.frames.len(), self.path.display(), self.fps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jpeg::default_codec;

    #[test]
    fn splits_and_decodes_concatenated_jpegs() {
        let codec = default_codec();
        let mut data = b"junk".to_vec();
        for shade in [10u8, 120, 240] {
            let mut img = RgbImage::new(32, 16);
            img.data.fill(shade);
            data.extend(codec.encode(&img, 90).unwrap());
        }
        data.extend_from_slice(&[0xFF, 0xD8, 0xFF, 0x00]); // truncated tail frame is ignored
        let dir = std::env::temp_dir().join(format!("omicam-mjpeg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cam.mjpg");
        std::fs::write(&path, &data).unwrap();
        let mut src = MjpegFileSource::open(&path, 30.0).unwrap();
        assert_eq!(src.frame_count(), 3);
        let shades: Vec<u8> = (0..4).map(|_| src.next_frame().unwrap().data[0]).collect();
        assert!((shades[0] as i32 - 10).abs() < 4 && (shades[2] as i32 - 240).abs() < 4, "{shades:?}");
        assert_eq!(shades[3], shades[0], "source loops");
        std::fs::remove_dir_all(&dir).ok();
    }
}

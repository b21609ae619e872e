//! Still images as a camera: one file looped, or a sorted directory of files.

use std::path::{Path, PathBuf};

use super::{FrameSource, SourceError};
use crate::frame::{EncodedImage, RgbImage};
use crate::jpeg::default_codec;

/// Decodes a JPEG (with the project's JPEG backend) or any PNG/other image the `image` crate reads.
pub fn decode_image_file(path: &Path) -> Result<RgbImage, SourceError> {
    Ok(read_image_file(path)?.0)
}

/// Reads and decodes an image file, keeping its bytes when they are JPEG or PNG.
fn read_image_file(path: &Path) -> Result<(RgbImage, Option<EncodedImage>), SourceError> {
    let bytes = std::fs::read(path).map_err(|error| SourceError::Read { path: path.to_path_buf(), error })?;
    let image = decode_image_bytes(&bytes, path)?;
    Ok((image, EncodedImage::sniff(bytes.into())))
}

pub(super) fn decode_image_bytes(bytes: &[u8], path: &Path) -> Result<RgbImage, SourceError> {
    if bytes.starts_with(&[0xFF, 0xD8]) {
        return default_codec()
            .decode(bytes)
            .map_err(|e| SourceError::Decode { path: path.to_path_buf(), reason: e.to_string() });
    }
    let img = image::load_from_memory(bytes)
        .map_err(|e| SourceError::Decode { path: path.to_path_buf(), reason: e.to_string() })?
        .into_rgb8();
    let (w, h) = img.dimensions();
    RgbImage::from_raw(w, h, img.into_raw())
        .ok_or_else(|| SourceError::Decode { path: path.to_path_buf(), reason: "bad buffer size".into() })
}

/// One image, returned every frame.
pub struct ImageSource {
    path: PathBuf,
    image: RgbImage,
    encoded: Option<EncodedImage>,
    fps: f64,
}

impl ImageSource {
    /// Reads and decodes the image once.
    pub fn open(path: &Path, fps: f64) -> Result<Self, SourceError> {
        let (image, encoded) = read_image_file(path)?;
        Ok(Self { path: path.to_path_buf(), image, encoded, fps })
    }
}

impl FrameSource for ImageSource {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        Ok(self.image.clone())
    }
    fn encoded(&self) -> Option<EncodedImage> {
        self.encoded.clone()
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn describe(&self) -> String {
        format!("image {} ({}x{}) at {} fps", self.path.display(), self.image.width, self.image.height, self.fps)
    }
}

/// Image files of a directory in name order, looped; a file that fails to decode is skipped
/// with a warning, so one bad frame does not stop a replay.
pub struct DirSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    last: Option<EncodedImage>,
    fps: f64,
}

impl DirSource {
    /// Lists `*.jpg`, `*.jpeg` and `*.png` files, sorted by name.
    pub fn open(dir: &Path, fps: f64) -> Result<Self, SourceError> {
        let entries = std::fs::read_dir(dir).map_err(|error| SourceError::Read { path: dir.to_path_buf(), error })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png"))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(SourceError::Empty(dir.to_path_buf()));
        }
        Ok(Self { dir: dir.to_path_buf(), files, next: 0, last: None, fps })
    }
}

impl FrameSource for DirSource {
    fn next_frame(&mut self) -> Result<RgbImage, SourceError> {
        let mut last_err = None;
        for _ in 0..self.files.len() {
            let path = &self.files[self.next];
            self.next = (self.next + 1) % self.files.len();
            match read_image_file(path) {
                Ok((img, encoded)) => {
                    self.last = encoded;
                    return Ok(img);
                }
                Err(e) => {
                    tracing::warn!("skipping frame: {e}");
                    last_err = Some(e);
                }
            }
        }
        Err(last_err.unwrap_or_else(|| SourceError::Empty(self.dir.clone())))
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn encoded(&self) -> Option<EncodedImage> {
        self.last.clone()
    }
    fn describe(&self) -> String {
        format!("{} images in {} at {} fps", self.files.len(), self.dir.display(), self.fps)
    }
}

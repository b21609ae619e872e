//! Turning a processed frame into a protocol `Frame` for one client's stream settings.
//!
//! JPEG and zlib work is cached per (frame, settings), so any number of clients with the same
//! settings cost one encode; a client with other settings pays for its own.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use bytes::Bytes;
use omicam_protocol::pb;

use crate::config::{Config, FieldProblem};
use crate::core::PublishedFrame;
use crate::jpeg::default_codec;

/// A client's effective stream settings.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamParams {
    /// JPEG quality 1-100.
    pub jpeg_quality: u8,
    /// Scale of the streamed image, (0, 1].
    pub scale: f32,
    /// Most frames per second to send; 0 = all.
    pub max_fps: f32,
    /// Class ids whose masks are sent.
    pub mask_classes: Vec<u32>,
    /// Whether the JPEG is sent at all.
    pub send_jpeg: bool,
}

impl StreamParams {
    /// The config's defaults.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            jpeg_quality: cfg.stream.jpeg_quality,
            scale: cfg.stream.scale,
            max_fps: cfg.stream.max_fps,
            mask_classes: cfg.stream.masks.iter().filter_map(|m| cfg.class_id(m)).collect(),
            send_jpeg: true,
        }
    }

    /// Applies the non-zero fields of a request, validating each; nothing changes on error.
    pub fn merged(&self, req: &pb::StreamSettings, class_count: usize) -> Result<Self, Vec<FieldProblem>> {
        let mut next = self.clone();
        let mut problems = Vec::new();
        if req.jpeg_quality != 0 {
            if req.jpeg_quality > 100 {
                problems.push(FieldProblem {
                    field: "jpeg_quality".into(),
                    reason: format!("expected 1 to 100, got {}", req.jpeg_quality),
                });
            } else {
                next.jpeg_quality = req.jpeg_quality as u8;
            }
        }
        if req.scale != 0.0 {
            if req.scale > 0.0 && req.scale <= 1.0 {
                next.scale = req.scale;
            } else {
                problems.push(FieldProblem {
                    field: "scale".into(),
                    reason: format!("expected (0, 1], got {}", req.scale),
                });
            }
        }
        if req.max_fps != 0.0 {
            if req.max_fps > 0.0 && req.max_fps.is_finite() {
                next.max_fps = req.max_fps;
            } else {
                problems.push(FieldProblem {
                    field: "max_fps".into(),
                    reason: format!("expected > 0, got {}", req.max_fps),
                });
            }
        }
        if !req.mask_classes.is_empty() {
            // u32::MAX alone means "no masks", since an empty list means "unchanged".
            if req.mask_classes == [u32::MAX] {
                next.mask_classes.clear();
            } else if let Some(bad) = req.mask_classes.iter().find(|&&c| c as usize >= class_count) {
                problems.push(FieldProblem {
                    field: "mask_classes".into(),
                    reason: format!("class id {bad} does not exist (there are {class_count} classes)"),
                });
            } else {
                next.mask_classes = req.mask_classes.clone();
            }
        }
        if req.send_jpeg_set {
            next.send_jpeg = req.send_jpeg;
        }
        if problems.is_empty() { Ok(next) } else { Err(problems) }
    }

    /// As protocol settings.
    pub fn to_pb(&self) -> pb::StreamSettings {
        pb::StreamSettings {
            jpeg_quality: u32::from(self.jpeg_quality),
            scale: self.scale,
            max_fps: self.max_fps,
            mask_classes: self.mask_classes.clone(),
            send_jpeg: self.send_jpeg,
            send_jpeg_set: true,
        }
    }

    fn scaled_size(&self, w: u32, h: u32) -> (u32, u32) {
        let s = f64::from(self.scale);
        (((f64::from(w) * s).round() as u32).max(1), ((f64::from(h) * s).round() as u32).max(1))
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Jpeg { frame: u64, quality: u8, w: u32, h: u32 },
    Mask { frame: u64, class: u32, w: u32, h: u32 },
}

impl Key {
    fn frame(&self) -> u64 {
        match *self {
            Key::Jpeg { frame, .. } | Key::Mask { frame, .. } => frame,
        }
    }
}

/// Encoded payloads shared across clients; keeps only the last few frames.
#[derive(Default)]
pub struct EncodeCache {
    entries: Mutex<HashMap<Key, Arc<OnceLock<Bytes>>>>,
}

impl EncodeCache {
    fn get_or_encode(&self, key: Key, encode: impl FnOnce() -> Bytes) -> Bytes {
        let cell = {
            let mut map = self.entries.lock().unwrap_or_else(|p| p.into_inner());
            let newest = key.frame();
            map.retain(|k, _| k.frame() + 3 > newest);
            map.entry(key).or_default().clone()
        };
        cell.get_or_init(encode).clone()
    }
}

/// Builds the protocol frame for one client (the caller fills in per-client stats).
pub fn encode_frame(frame: &PublishedFrame, params: &StreamParams, cache: &EncodeCache) -> pb::Frame {
    let view = &frame.vision.view;
    let (w, h) = params.scaled_size(view.width, view.height);
    let n = frame.frame_number;
    let jpeg = if params.send_jpeg {
        cache.get_or_encode(Key::Jpeg { frame: n, quality: params.jpeg_quality, w, h }, || {
            // At scale 1 (the default) encode the view itself: no copy on the per-client path.
            let img = if (w, h) == (view.width, view.height) {
                std::borrow::Cow::Borrowed(view)
            } else {
                std::borrow::Cow::Owned(view.resize_nearest(w, h))
            };
            match default_codec().encode(&img, params.jpeg_quality) {
                Ok(b) => b.into(),
                Err(e) => {
                    tracing::error!("frame {n}: {e}");
                    Bytes::new()
                }
            }
        })
    } else {
        Bytes::new()
    };
    let masks = params
        .mask_classes
        .iter()
        .filter_map(|&class| {
            let m = frame.vision.masks.get(class as usize)?;
            let zlib = cache.get_or_encode(Key::Mask { frame: n, class, w, h }, || {
                let pixels = if (w, h) == (m.width, m.height) {
                    std::borrow::Cow::Borrowed(&m.data)
                } else {
                    std::borrow::Cow::Owned(m.resize_nearest(w, h).data)
                };
                omicam_protocol::mask::encode_mask(&pixels, w, h).into()
            });
            Some(pb::Mask { class_id: class, zlib, width: w, height: h })
        })
        .collect();
    pb::Frame { jpeg, width: w, height: h, masks, ..crate::frame_message::frame_message(frame) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_validates_every_field_and_changes_nothing_on_error() {
        let p = StreamParams::from_config(&Config::default());
        let bad = pb::StreamSettings { jpeg_quality: 101, scale: 2.0, mask_classes: vec![9], ..Default::default() };
        let problems = p.merged(&bad, 4).unwrap_err();
        let fields: Vec<_> = problems.iter().map(|f| f.field.as_str()).collect();
        assert_eq!(fields, ["jpeg_quality", "scale", "mask_classes"]);
        let good =
            pb::StreamSettings { jpeg_quality: 30, scale: 0.5, mask_classes: vec![u32::MAX], ..Default::default() };
        let next = p.merged(&good, 4).unwrap();
        assert_eq!((next.jpeg_quality, next.scale, next.mask_classes.len()), (30, 0.5, 0));
        assert_eq!(next.max_fps, p.max_fps, "unset fields keep their value");
    }
}

//! `omicam watch`: a headless client that receives, decodes and measures a stream.

use std::time::{Duration, Instant};

use omicam_protocol::pb;

use crate::client::{Client, ClientError};
use crate::core::now_us;
use crate::jpeg::default_codec;

/// What a watch run measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WatchSummary {
    /// Frames received and decoded.
    pub frames: u64,
    /// Frames per second between the first and last frame.
    pub fps: f64,
    /// Bytes received per second (framing included).
    pub bytes_per_s: f64,
    /// Decoded JPEG width of the last frame.
    pub width: u32,
    /// Decoded JPEG height of the last frame.
    pub height: u32,
    /// Median capture-to-decoded latency, ms (server and client clocks must agree: same host or NTP).
    pub latency_ms_median: f64,
    /// Frames the server skipped for this client (it was slower than the camera).
    pub dropped_frames: u64,
    /// Masks received and inflated.
    pub masks: u64,
    /// Detections received (all classes and ranks).
    pub detections: u64,
    /// What the server's camera is, as the last frame said (a device, a file, a scene).
    pub source: String,
}

/// Why a watched frame is unusable.
#[derive(Debug, thiserror::Error)]
pub enum WatchError {
    /// Talking to the server failed.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// The stream stopped: no frame arrived for this long.
    #[error("no frame for {0:?}: the server stopped streaming (is its camera delivering?)")]
    Stalled(std::time::Duration),
    /// A frame's JPEG or mask did not decode to its announced size.
    #[error("frame {frame}: {reason}")]
    BadFrame {
        /// Frame number.
        frame: u64,
        /// What was wrong.
        reason: String,
    },
}

/// Checks a frame's payload: decodes the JPEG and inflates every mask, comparing sizes.
pub fn verify_frame(f: &pb::Frame) -> Result<(), WatchError> {
    let bad = |reason: String| WatchError::BadFrame { frame: f.frame_number, reason };
    if !f.jpeg.is_empty() {
        let img = default_codec().decode(&f.jpeg).map_err(|e| bad(e.to_string()))?;
        if (img.width, img.height) != (f.width, f.height) {
            return Err(bad(format!("JPEG is {}x{}, frame says {}x{}", img.width, img.height, f.width, f.height)));
        }
    }
    for m in &f.masks {
        omicam_protocol::mask::decode_mask(&m.zlib, m.width, m.height)
            .map_err(|e| bad(format!("mask {}: {e}", m.class_id)))?;
    }
    Ok(())
}

/// Receives `frames` frames (after one warm-up frame), calling `each` per frame and `on_event`
/// per server event, and summarises.
pub async fn watch(
    client: &mut Client,
    frames: u64,
    gap: std::time::Duration,
    mut each: impl FnMut(&pb::Frame, f64),
    mut on_event: impl FnMut(&pb::EventRecord),
) -> Result<WatchSummary, WatchError> {
    let mut next =
        async |client: &mut Client| match tokio::time::timeout(gap, client.next_frame_with_events(|e| on_event(&e)))
            .await
        {
            Ok(f) => f.map_err(WatchError::from),
            Err(_) => Err(WatchError::Stalled(gap)),
        };
    // The first frame may have waited in the socket since the handshake; do not time it.
    let first = next(client).await?;
    verify_frame(&first)?;
    let mut latencies = Vec::new();
    let mut bytes = 0usize;
    let (mut width, mut height, mut dropped, mut masks, mut detections) = (0, 0, 0, 0, 0);
    let mut source = first.stats.as_ref().and_then(|s| s.camera.as_ref()).map(|c| c.source.clone()).unwrap_or_default();
    let start = Instant::now();
    let mut last = start;
    for _ in 0..frames {
        let f = next(client).await?;
        verify_frame(&f)?;
        last = Instant::now();
        let latency_ms = now_us().saturating_sub(f.capture_timestamp_us) as f64 / 1000.0;
        latencies.push(latency_ms);
        bytes += prost::Message::encoded_len(&f) + 8;
        (width, height) = (f.width, f.height);
        dropped = f.stats.as_ref().map_or(0, |s| s.dropped_frames);
        masks += f.masks.len() as u64;
        detections += f.detections.len() as u64;
        if let Some(camera) = f.stats.as_ref().and_then(|s| s.camera.as_ref()) {
            source.clone_from(&camera.source);
        }
        each(&f, latency_ms);
    }
    let secs = last.duration_since(start).max(Duration::from_micros(1)).as_secs_f64();
    latencies.sort_by(f64::total_cmp);
    let median = latencies.get(latencies.len() / 2).copied().unwrap_or(0.0);
    Ok(WatchSummary {
        frames,
        // Timing starts at the warm-up frame's arrival, so `frames` arrivals span `frames` intervals.
        fps: if frames > 0 { frames as f64 / secs } else { 0.0 },
        bytes_per_s: bytes as f64 / secs,
        width,
        height,
        latency_ms_median: median,
        dropped_frames: dropped,
        masks,
        detections,
        source,
    })
}

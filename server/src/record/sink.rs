//! Writing one recording: MCAP with protobuf messages whose schemas (the protocol's descriptors)
//! are embedded, chunked and zstd-compressed, made durable every second.
//!
//! The `mcap` writer finishes a chunk on every flush, so after [`McapSink::sync`] every message
//! written so far sits in a complete chunk on disk: a writer killed later loses at most what came
//! after, and the reader ([`super::reader`]) recovers everything before it.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use omicam_protocol::{DESCRIPTORS, foxglove, pb};
use prost::Message;

use super::{RecordError, topic};
use crate::frame::EncodedImage;

/// Channel ids of the six topics.
struct Channels {
    image: u16,
    frame: u16,
    input: u16,
    config: u16,
    event: u16,
    track: u16,
}

/// A track batch is written at every sync, and at the latest after this many frames (an
/// offline re-run never syncs).
const TRACK_BATCH_FRAMES: usize = 256;

/// How hard chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effort {
    /// zstd's default: pictures (already compressed) pass through at hundreds of MB/s.
    Fast,
    /// zstd level 19: for recordings without pictures, a few kB a second, where it costs
    /// the writer thread a millisecond or two a second and saves a fifth of the file.
    Small,
}

impl Effort {
    fn zstd_level(self) -> u32 {
        match self {
            Effort::Fast => 0,
            Effort::Small => 19,
        }
    }
}

/// An open recording file.
pub struct McapSink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    file: File,
    channels: Channels,
    bytes: u64,
    track: super::TrackWriter,
}

/// MCAP's `sequence` is 32 bits; frame numbers wrap there after 2.2 years at 60 fps.
fn sequence(frame_number: u64) -> u32 {
    frame_number as u32
}

impl McapSink {
    /// Creates `path` (refusing to overwrite a file) and writes the header, schemas and channels.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Self::create_with(path, Effort::Fast)
    }

    /// As [`McapSink::create`], compressing with `effort`.
    pub fn create_with(path: &Path, effort: Effort) -> Result<Self, RecordError> {
        let io = |error: std::io::Error| RecordError::Io { path: path.to_path_buf(), error };
        let mcap = |error: mcap::McapError| RecordError::Mcap { path: path.to_path_buf(), error };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(path).map_err(io)?;
        let sync_handle = file.try_clone().map_err(io)?;
        let options = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("omicam ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(effort.zstd_level())
            .compression_threads(0)
            .chunk_size(Some(1 << 20))
            // 16 bytes per message outside the compressed chunks, a third of a pose-only
            // recording; readers (ours, mcap's, Foxglove's) find messages by chunk without them.
            .emit_message_indexes(false);
        let mut writer = options.create(BufWriter::with_capacity(1 << 16, file)).map_err(mcap)?;
        let no_metadata = BTreeMap::new();
        let mut channel = |schema: &str, name: &str| -> Result<u16, mcap::McapError> {
            let id = writer.add_schema(schema, "protobuf", DESCRIPTORS)?;
            writer.add_channel(id, name, "protobuf", &no_metadata)
        };
        let channels = Channels {
            image: channel("foxglove.CompressedImage", topic::IMAGE).map_err(mcap)?,
            frame: channel("omicam.v1.Frame", topic::FRAME).map_err(mcap)?,
            input: channel("omicam.v1.FrameInputRecord", topic::INPUT).map_err(mcap)?,
            config: channel("omicam.v1.ConfigRecord", topic::CONFIG).map_err(mcap)?,
            event: channel("omicam.v1.EventRecord", topic::EVENT).map_err(mcap)?,
            track: channel("omicam.v1.TrackBatch", topic::TRACK).map_err(mcap)?,
        };
        let mut sink =
            Self { path: path.to_path_buf(), writer, file: sync_handle, channels, bytes: 0, track: Default::default() };
        sink.sync()?;
        Ok(sink)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes on disk as of the last [`McapSink::sync`].
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    fn write(&mut self, channel: u16, frame_number: u64, time_us: u64, data: &[u8]) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: sequence(frame_number),
            log_time: time_us.saturating_mul(1000),
            publish_time: crate::core::now_us().saturating_mul(1000),
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|error| RecordError::Mcap { path: self.path.clone(), error })
    }

    /// The camera's picture of frame `frame_number`, captured at `time_us`.
    pub fn image(&mut self, frame_number: u64, time_us: u64, image: &EncodedImage) -> Result<(), RecordError> {
        let secs = time_us / 1_000_000;
        let msg = foxglove::CompressedImage {
            timestamp: Some(prost_types::Timestamp {
                seconds: secs as i64,
                nanos: ((time_us % 1_000_000) * 1000) as i32,
            }),
            frame_id: "camera".into(),
            data: image.bytes.to_vec(),
            format: image.format.name().into(),
        };
        self.write(self.channels.image, frame_number, time_us, &msg.encode_to_vec())
    }

    /// What the pipeline made of a frame.
    pub fn frame(&mut self, frame: &pb::Frame) -> Result<(), RecordError> {
        self.write(self.channels.frame, frame.frame_number, frame.capture_timestamp_us, &frame.encode_to_vec())
    }

    /// A frame's pose and detections for `/omicam/track` (every frame, whether or not its whole
    /// message is written with [`McapSink::frame`]); batched until the next sync.
    pub fn track(&mut self, frame: pb::Frame, input: &pb::FrameInputRecord) -> Result<(), RecordError> {
        self.track.push(frame, input);
        if self.track.len() >= TRACK_BATCH_FRAMES {
            self.write_track()?;
        }
        Ok(())
    }

    fn write_track(&mut self) -> Result<(), RecordError> {
        let Some(batch) = self.track.take() else { return Ok(()) };
        let (n, t) = read_first(&batch);
        self.write(self.channels.track, n, t, &batch.encode_to_vec())
    }

    /// What else the step took.
    pub fn input(&mut self, input: &pb::FrameInputRecord) -> Result<(), RecordError> {
        self.write(self.channels.input, input.frame_number, input.capture_timestamp_us, &input.encode_to_vec())
    }

    /// A config put in force at a frame captured at `time_us`.
    pub fn config(&mut self, record: &pb::ConfigRecord, time_us: u64) -> Result<(), RecordError> {
        self.write(self.channels.config, record.effective_frame, time_us, &record.encode_to_vec())
    }

    /// Something to jump to.
    pub fn event(&mut self, event: &pb::EventRecord) -> Result<(), RecordError> {
        self.write(self.channels.event, event.frame_number, event.time_us, &event.encode_to_vec())
    }

    /// Closes the current chunk, hands it to the OS and fsyncs: everything written so far
    /// survives the process (and, on most filesystems, the machine) dying.
    pub fn sync(&mut self) -> Result<(), RecordError> {
        self.write_track()?;
        self.writer.flush().map_err(|error| RecordError::Mcap { path: self.path.clone(), error })?;
        let io = |error| RecordError::Io { path: self.path.clone(), error };
        self.file.sync_data().map_err(io)?;
        self.bytes = self.file.metadata().map_err(io)?.len();
        Ok(())
    }

    /// Writes the summary (index, statistics) and footer, and syncs; returns the file's size.
    pub fn finish(mut self) -> Result<u64, RecordError> {
        self.write_track()?;
        let Self { path, mut writer, file, .. } = self;
        writer.finish().map_err(|error| RecordError::Mcap { path: path.clone(), error })?;
        let io = |error| RecordError::Io { path: path.clone(), error };
        writer.into_inner().into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(file.metadata().map_err(io)?.len())
    }
}

/// A batch's first frame number and capture time (its message's sequence and log time).
fn read_first(batch: &pb::TrackBatch) -> (u64, u64) {
    let first = |name: &str| {
        batch.frames.iter().find(|c| c.name == name).and_then(|c| c.values.first()).map_or(0, |&v| v.max(0) as u64)
    };
    (first("frame_number"), first("capture_us"))
}

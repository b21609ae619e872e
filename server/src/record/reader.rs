//! Reading a recording back: one scan of the file builds the index, whether or not its summary
//! is there, so a recording whose writer died opens up to its last complete chunk and says how
//! much of the tail was cut.
//!
//! Everything but the pictures is small (a 45-minute game's poses fit in a few MB) and is held
//! in memory, decoded; a picture is found again by its chunk when asked for, so seeking to any
//! frame costs one chunk read.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use mcap::records::Record;
use omicam_protocol::{foxglove, pb};
use prost::Message;

use super::{RecordError, topic};
use crate::frame::{EncodedImage, ImageFormat};

/// MCAP's magic number, at both ends of a complete file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// MCAP's attachment op code. mcap's parser slices an attachment's body before checking its
/// length, so a short one panics (found by fuzzing); recordings of ours hold none, and another
/// tool's are not ours to read, so they are skipped unread.
const OP_ATTACHMENT: u8 = 0x09;

/// A record longer than this is not one the writer makes: the file is damaged there.
const MAX_RECORD_BYTES: u64 = 1 << 30;

/// A chunk that inflates to more than this is not one a writer makes (ours aim at 1 MiB; one
/// picture larger than that makes one chunk of its own): the header is damaged or hostile, and
/// is refused before anything is allocated for it.
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The records of a chunk, decompressed within [`MAX_CHUNK_BYTES`] and split by lengths checked
/// against what is there. mcap's own chunk reader trusts both sizes, and allocates what they
/// claim.
fn chunk_records<'a>(
    header: &mcap::records::ChunkHeader,
    data: &[u8],
    inflated: &'a mut Vec<u8>,
) -> Result<Vec<Record<'a>>, String> {
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "its header claims {} bytes uncompressed, more than the {MAX_CHUNK_BYTES} a chunk may hold",
            header.uncompressed_size
        ));
    }
    let want = header.uncompressed_size as usize;
    *inflated = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => {
            // Grown as it inflates (zstd reaches about 1000:1 at most on real data), so a short
            // chunk claiming the limit does not reserve it.
            let mut out = Vec::with_capacity(want.min(data.len().saturating_mul(64)));
            let decoder = zstd::stream::read::Decoder::new(data).map_err(|e| format!("its zstd data: {e}"))?;
            decoder
                .take(want as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("its zstd data does not inflate: {e}"))?;
            out
        }
        other => return Err(format!("compression `{other}`: expected zstd or none")),
    };
    if inflated.len() != want {
        return Err(format!("it inflates to {} bytes, its header says {want}", inflated.len()));
    }
    // MCAP's checksum of the uncompressed records (0 when the writer left it out).
    if header.uncompressed_crc != 0 && crc32fast::hash(inflated) != header.uncompressed_crc {
        return Err("its records fail their CRC (the file is damaged there)".into());
    }
    let mut records = Vec::new();
    let mut rest: &'a [u8] = inflated;
    while !rest.is_empty() {
        let Some((head, body)) = rest.split_first_chunk::<9>() else {
            return Err("a record's header is cut".into());
        };
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
        let Some(len) = usize::try_from(len).ok().filter(|&l| l <= body.len()) else {
            return Err(format!("a record of {len} bytes runs past the chunk's end"));
        };
        let (record, next) = body.split_at(len);
        if head[0] != OP_ATTACHMENT {
            records.push(super::parse::record(head[0], record)?);
        }
        rest = next;
    }
    Ok(records)
}

/// Messages and bytes on one topic.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TopicStats {
    /// Messages.
    pub messages: u64,
    /// Bytes of message data.
    pub bytes: u64,
}

/// How a file ended short of its summary: its writer died or the disk filled.
#[derive(Debug, Clone, PartialEq)]
pub struct TailCut {
    /// Bytes after the last complete record, which were dropped.
    pub bytes_dropped: u64,
    /// Why reading stopped there.
    pub reason: String,
}

/// Where a picture is: the `ordinal`-th record of the `chunk`-th chunk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageRef {
    chunk: usize,
    ordinal: usize,
}

/// One recorded pipeline step.
#[derive(Debug, Clone, Default)]
pub struct RecordedFrame {
    /// Its frame number on the robot.
    pub frame_number: u64,
    /// Capture time, µs since the epoch.
    pub capture_us: u64,
    /// What else the step took.
    pub input: Option<pb::FrameInputRecord>,
    /// What the step produced.
    pub frame: Option<pb::Frame>,
    /// Where its picture is, when it was kept.
    pub image: Option<ImageRef>,
    /// Its frame was read from `/omicam/track`: figures rounded to the track's steps, no
    /// localiser evidence (the whole `/omicam/frame` was not recorded for it).
    pub compact: bool,
}

/// Where a chunk sits in the file.
#[derive(Debug, Clone, Copy)]
struct ChunkLoc {
    offset: u64,
    len: u64,
}

/// An open recording, indexed.
pub struct Recording {
    path: PathBuf,
    file: Mutex<BufReader<File>>,
    chunks: Vec<ChunkLoc>,
    /// The recorded steps in frame order.
    pub frames: Vec<RecordedFrame>,
    /// Every config put in force, in order.
    pub configs: Vec<pb::ConfigRecord>,
    /// Every event, in order.
    pub events: Vec<pb::EventRecord>,
    /// Messages per topic.
    pub topics: BTreeMap<String, TopicStats>,
    /// Whether the summary and footer were there (the writer closed the file).
    pub summary_intact: bool,
    /// What was dropped from the end, when the file ended short.
    pub tail: Option<TailCut>,
    /// The file's size.
    pub file_bytes: u64,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Recording({}, {} frames)", self.path.display(), self.frames.len())
    }
}

impl Recording {
    /// Opens and indexes a recording.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let io = |error| RecordError::Io { path: path.to_path_buf(), error };
        let file = File::open(path).map_err(io)?;
        let file_bytes = file.metadata().map_err(io)?.len();
        let mut r = BufReader::with_capacity(1 << 20, file);
        let mut magic = [0u8; 8];
        if r.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(RecordError::Format {
                path: path.to_path_buf(),
                reason: "not an MCAP file (it does not start with the MCAP magic number)".into(),
            });
        }
        let mut index = Indexer::default();
        let mut pos = 8u64;
        let mut tail = None;
        let mut summary_intact = false;
        loop {
            let mut head = [0u8; 9];
            match read_full(&mut r, &mut head).map_err(io)? {
                0 => {
                    tail = Some(TailCut { bytes_dropped: 0, reason: "the file ends without its summary".into() });
                    break;
                }
                9 => {}
                n => {
                    tail = Some(TailCut { bytes_dropped: n as u64, reason: "the last record's header is cut".into() });
                    break;
                }
            }
            let op = head[0];
            let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
            let cut = |reason: String| Some(TailCut { bytes_dropped: file_bytes - pos, reason });
            if len > MAX_RECORD_BYTES || pos + 9 + len > file_bytes {
                tail = cut(format!("a record of {len} bytes at byte {pos} runs past the end"));
                break;
            }
            let mut body = vec![0u8; len as usize];
            r.read_exact(&mut body).map_err(io)?;
            if op == OP_ATTACHMENT {
                pos += 9 + len;
                continue;
            }
            let record = match super::parse::record(op, &body) {
                Ok(rec) => rec,
                Err(e) => {
                    tail = cut(format!("the record at byte {pos} is damaged: {e}"));
                    break;
                }
            };
            match record {
                Record::Chunk { header, data } => {
                    let chunk = index.chunks.len();
                    if let Err(e) = index.chunk(chunk, header, &data) {
                        tail = cut(format!("the chunk at byte {pos} is damaged: {e}"));
                        break;
                    }
                    index.chunks.push(ChunkLoc { offset: pos + 9, len });
                }
                Record::Footer(_) => {
                    summary_intact = true;
                    break;
                }
                other => {
                    if let Err(e) = index.record(other, None) {
                        tail = cut(format!("the record at byte {pos} is damaged: {e}"));
                        break;
                    }
                }
            }
            pos += 9 + len;
        }
        let Indexer { chunks, mut frames, configs, events, topics, .. } = index;
        if tail.is_some() {
            // A picture whose step's messages were cut is not a recorded step.
            while frames.last_key_value().is_some_and(|(_, f)| f.frame.is_none()) {
                frames.pop_last();
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            file: Mutex::new(r),
            chunks,
            frames: frames.into_values().collect(),
            configs,
            events,
            topics,
            summary_intact,
            tail,
            file_bytes,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Index in [`Recording::frames`] of frame `n`, or of the first frame after it.
    pub fn position_of_frame(&self, n: u64) -> usize {
        self.frames.partition_point(|f| f.frame_number < n)
    }

    /// Index of the first frame captured at or after `time_us`.
    pub fn position_of_time(&self, time_us: u64) -> usize {
        self.frames.partition_point(|f| f.capture_us < time_us)
    }

    /// The picture of a frame, read from its chunk.
    pub fn image(&self, at: ImageRef) -> Result<EncodedImage, RecordError> {
        let path = &self.path;
        let format = |reason: String| RecordError::Format { path: path.clone(), reason };
        let loc = self.chunks.get(at.chunk).ok_or_else(|| format(format!("no chunk {}", at.chunk)))?;
        let mut body = vec![0u8; loc.len as usize];
        {
            let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
            let io = |error| RecordError::Io { path: path.clone(), error };
            f.seek(SeekFrom::Start(loc.offset)).map_err(io)?;
            f.read_exact(&mut body).map_err(io)?;
        }
        let chunk_format = |e: String| format(format!("chunk {}: {e}", at.chunk));
        let Record::Chunk { header, data } =
            super::parse::record(mcap::records::op::CHUNK, &body).map_err(chunk_format)?
        else {
            return Err(format(format!("chunk {} is not a chunk", at.chunk)));
        };
        let mut inflated = Vec::new();
        let record = chunk_records(&header, &data, &mut inflated)
            .map_err(|e| format(format!("chunk {}: {e}", at.chunk)))?
            .into_iter()
            .nth(at.ordinal)
            .ok_or_else(|| format(format!("chunk {} has no record {}", at.chunk, at.ordinal)))?;
        let Record::Message { data, .. } = record else {
            return Err(format(format!("record {} of chunk {} is not a message", at.ordinal, at.chunk)));
        };
        let msg = foxglove::CompressedImage::decode(&*data)
            .map_err(|e| format(format!("a /camera/image message does not decode: {e}")))?;
        let format_name = msg.format.clone();
        let bytes: std::sync::Arc<[u8]> = msg.data.into();
        let format = match format_name.as_str() {
            "jpeg" => ImageFormat::Jpeg,
            "png" => ImageFormat::Png,
            other => return Err(format(format!("image format `{other}`: expected jpeg or png"))),
        };
        Ok(EncodedImage { format, bytes })
    }

    /// Time from the first to the last frame, µs.
    pub fn duration_us(&self) -> u64 {
        match (self.frames.first(), self.frames.last()) {
            (Some(a), Some(b)) => b.capture_us.saturating_sub(a.capture_us),
            _ => 0,
        }
    }

    /// The config in force at frame `n` (the last recorded at or before it).
    pub fn config_at(&self, n: u64) -> Option<&pb::ConfigRecord> {
        self.configs.iter().rev().find(|c| c.effective_frame <= n).or(self.configs.first())
    }
}

/// Reads until `buf` is full or the file ends; returns how much was read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// The index as the scan builds it.
#[derive(Default)]
struct Indexer {
    channels: BTreeMap<u16, String>,
    chunks: Vec<ChunkLoc>,
    frames: BTreeMap<u64, RecordedFrame>,
    configs: Vec<pb::ConfigRecord>,
    events: Vec<pb::EventRecord>,
    topics: BTreeMap<String, TopicStats>,
}

impl Indexer {
    fn chunk(&mut self, chunk: usize, header: mcap::records::ChunkHeader, data: &[u8]) -> Result<(), String> {
        // Decoded first and kept only if the whole chunk is sound: a damaged chunk adds nothing.
        let mut inflated = Vec::new();
        let records = chunk_records(&header, data, &mut inflated)?;
        for (ordinal, rec) in records.into_iter().enumerate() {
            self.record(rec, Some(ImageRef { chunk, ordinal }))?;
        }
        Ok(())
    }

    fn record(&mut self, record: Record<'_>, at: Option<ImageRef>) -> Result<(), String> {
        match record {
            Record::Channel(c) => {
                self.channels.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let Some(topic) = self.channels.get(&header.channel_id).cloned() else {
                    return Err(format!("a message on channel {} that was never declared", header.channel_id));
                };
                let stats = self.topics.entry(topic.clone()).or_default();
                stats.messages += 1;
                stats.bytes += data.len() as u64;
                let bad = |e: prost::DecodeError| format!("a {topic} message does not decode: {e}");
                let time_us = header.log_time / 1000;
                match topic.as_str() {
                    topic::IMAGE => {
                        let f = self.frame_at_sequence(header.sequence, time_us);
                        f.image = at;
                    }
                    topic::FRAME => {
                        let msg = pb::Frame::decode(&*data).map_err(bad)?;
                        let f = self.frame(msg.frame_number, msg.capture_timestamp_us);
                        f.frame = Some(msg);
                        f.compact = false;
                    }
                    topic::TRACK => {
                        let batch = pb::TrackBatch::decode(&*data).map_err(bad)?;
                        let rows = super::read_batch(&batch).map_err(|e| format!("a {topic} message: {e}"))?;
                        for row in rows {
                            let f = self.frame(row.frame.frame_number, row.frame.capture_timestamp_us);
                            // The whole frame and its own input record, where recorded, win.
                            if f.frame.is_none() {
                                f.frame = Some(row.frame);
                                f.compact = true;
                            }
                            if f.input.is_none() && super::carries_more(&row.input) {
                                f.input = Some(row.input);
                            }
                        }
                    }
                    topic::INPUT => {
                        let msg = pb::FrameInputRecord::decode(&*data).map_err(bad)?;
                        let f = self.frame(msg.frame_number, msg.capture_timestamp_us);
                        f.input = Some(msg);
                    }
                    topic::CONFIG => self.configs.push(pb::ConfigRecord::decode(&*data).map_err(bad)?),
                    topic::EVENT => self.events.push(pb::EventRecord::decode(&*data).map_err(bad)?),
                    _ => {}
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn frame(&mut self, n: u64, capture_us: u64) -> &mut RecordedFrame {
        let f = self.frames.entry(n).or_insert_with(|| RecordedFrame { frame_number: n, ..Default::default() });
        f.capture_us = capture_us;
        f
    }

    /// The image comes before its frame's other messages and carries only the 32-bit MCAP
    /// sequence: the full number is the next one with those low bits after the last frame seen.
    fn frame_at_sequence(&mut self, sequence: u32, time_us: u64) -> &mut RecordedFrame {
        let last = self.frames.keys().next_back().copied().unwrap_or(0);
        let high = last & !u64::from(u32::MAX);
        let mut n = high | u64::from(sequence);
        if n < last {
            n += 1 << 32;
        }
        self.frame(n, time_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(uncompressed_size: u64, compression: &str) -> mcap::records::ChunkHeader {
        mcap::records::ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size,
            uncompressed_crc: 0,
            compression: compression.into(),
            compressed_size: 0,
        }
    }

    #[test]
    fn a_short_attachment_is_skipped_not_a_panic() {
        // Found by the `recording` fuzz target: magic, then an attachment record whose body is
        // shorter than its own header says, which mcap's parser sliced past.
        let bytes: [u8; 56] = [
            0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a, 0x09, 0x26, 0, 0, 0, 0, 0, 0, 0, 0x73, 0x73, 0x73, 0x73,
            0x73, 0, 0, 0, 0x1a, 0x4e, 0xea, 0xbe, 0x3c, 0x01, 0, 0, 0, 0, 0, 0, 0x06, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x73,
            0x69, 0x65, 0x72, 0x72, 0x5e, 0x14, 0, 0,
        ];
        let path = std::env::temp_dir().join(format!("omicam-attachment-{}.mcap", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let opened = Recording::open(&path);
        std::fs::remove_file(&path).ok();
        let index = opened.expect("a recording with no frames, cut short, opens");
        assert!(index.frames.is_empty());
    }

    #[test]
    fn a_header_claiming_a_4_gib_string_opens_as_a_cut_file() {
        // Found by the `recording` fuzz target once its heap refused requests over 1 GiB: mcap's
        // parser reserved the 4 GiB this 20-byte header record's profile string claims.
        let mut bytes = MAGIC.to_vec();
        bytes.extend([0x01, 0x14, 0, 0, 0, 0, 0, 0, 0, 0xfe, 0xff, 0xff, 0xff]);
        bytes.extend(b"0.1\0\0\0\xff\xff\xff\x16\0\xba\xdb\xf5\x5c\x7e");
        let path = std::env::temp_dir().join(format!("omicam-long-string-{}.mcap", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let opened = Recording::open(&path);
        std::fs::remove_file(&path).ok();
        let index = opened.expect("a damaged recording opens up to the damage");
        let tail = index.tail.expect("the damage is reported");
        assert!(
            tail.reason.contains("byte 8 is damaged: a string at byte 0 claims 4294967294 bytes"),
            "{}",
            tail.reason
        );
        assert!(index.frames.is_empty());
    }

    #[test]
    fn a_chunk_claiming_more_than_a_chunk_may_hold_is_refused_before_allocating() {
        // Found by the `recording` fuzz target: mcap's chunk reader allocated what this claimed.
        let mut inflated = Vec::new();
        let err = chunk_records(&header(1 << 40, "zstd"), b"tiny", &mut inflated).unwrap_err();
        assert!(err.contains("more than the"), "{err}");
        assert!(inflated.capacity() < 1 << 20);
    }

    #[test]
    fn a_record_longer_than_its_chunk_is_refused() {
        // A channel record's header saying it is 2^60 bytes long, in an uncompressed chunk.
        let mut bytes = vec![mcap::records::op::CHANNEL];
        bytes.extend((1u64 << 60).to_le_bytes());
        bytes.extend([0u8; 16]);
        let mut inflated = Vec::new();
        let err = chunk_records(&header(bytes.len() as u64, ""), &bytes, &mut inflated).unwrap_err();
        assert!(err.contains("runs past the chunk's end"), "{err}");
    }

    #[test]
    fn a_chunk_that_inflates_to_other_than_its_header_says_is_refused() {
        let data = zstd::bulk::compress(&[0u8; 100], 1).expect("compresses");
        let err = chunk_records(&header(50, "zstd"), &data, &mut Vec::new()).unwrap_err();
        assert!(err.contains("inflate"), "{err}");
        let mut damaged = header(100, "zstd");
        damaged.uncompressed_crc = crc32fast::hash(&[0u8; 100]) ^ 1;
        assert!(chunk_records(&damaged, &data, &mut Vec::new()).unwrap_err().contains("CRC"));
        assert!(chunk_records(&header(100, "lz4"), &data, &mut Vec::new()).unwrap_err().contains("lz4"));
    }
}

//! A part of a recording as a recording of its own: the frames between two frame numbers with
//! their pictures, inputs and events, and the config in force at the first of them, so the part
//! replays, re-runs and converts to Rerun as the whole would.

use std::path::Path;

use omicam_protocol::pb;

use super::{McapSink, RecordError, Recording};

/// What a cut kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct CutSummary {
    /// Recorded steps kept.
    pub frames: u64,
    /// Of those, steps with a picture.
    pub images: u64,
    /// Configs written: the one in force at the start and every change inside.
    pub configs: u64,
    /// Events inside the range.
    pub events: u64,
    /// The new file's size.
    pub bytes: u64,
}

/// Writes frames `from..=to` of `recording` to a new recording at `out` (never overwritten).
pub fn cut(recording: &Recording, from: u64, to: u64, out: &Path) -> Result<CutSummary, RecordError> {
    let format = |reason: String| RecordError::Format { path: recording.path().to_path_buf(), reason };
    if from > to {
        return Err(format(format!("the range starts at frame {from}, after its end at frame {to}")));
    }
    let start = recording.position_of_frame(from);
    let end = recording.frames.partition_point(|f| f.frame_number <= to);
    let frames = recording.frames.get(start..end).unwrap_or_default();
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        let (a, b) = (recording.frames.first(), recording.frames.last());
        let span =
            a.zip(b).map_or("no frames".into(), |(a, b)| format!("frames {} to {}", a.frame_number, b.frame_number));
        return Err(format(format!("no recorded frame between {from} and {to} (the recording holds {span})")));
    };
    let mut sink = McapSink::create(out)?;
    let mut summary = CutSummary { frames: 0, images: 0, configs: 0, events: 0, bytes: 0 };
    let in_force = recording.config_at(first.frame_number).cloned();
    if let Some(mut c) = in_force.clone() {
        // In the cut it is in force from its first frame, whenever it was put in force.
        c.effective_frame = c.effective_frame.max(first.frame_number);
        sink.config(&c, first.capture_us)?;
        summary.configs += 1;
    }
    let mut changes = recording
        .configs
        .iter()
        .filter(|c| c.effective_frame > first.frame_number && c.effective_frame <= last.frame_number)
        .filter(|c| in_force.as_ref().is_none_or(|f| f.generation != c.generation))
        .peekable();
    let mut events = recording
        .events
        .iter()
        .filter(|e| e.frame_number >= first.frame_number && e.frame_number <= last.frame_number)
        .peekable();
    for f in frames {
        while let Some(c) = changes.next_if(|c| c.effective_frame <= f.frame_number) {
            sink.config(c, f.capture_us)?;
            summary.configs += 1;
        }
        if let Some(at) = f.image {
            sink.image(f.frame_number, f.capture_us, &recording.image(at)?)?;
            summary.images += 1;
        }
        // A compact frame (read from the track) goes back to the track only, as it came.
        if let Some(input) = f.input.as_ref().filter(|_| !f.compact || f.image.is_some()) {
            sink.input(input)?;
        }
        if let Some(frame) = &f.frame {
            if !f.compact {
                sink.frame(frame)?;
            }
            let bare = pb::FrameInputRecord {
                frame_number: f.frame_number,
                capture_timestamp_us: f.capture_us,
                has_image: f.image.is_some(),
                ..Default::default()
            };
            sink.track(frame.clone(), f.input.as_ref().unwrap_or(&bare))?;
        }
        while let Some(e) = events.next_if(|e| e.frame_number <= f.frame_number) {
            sink.event(e)?;
            summary.events += 1;
        }
        summary.frames += 1;
    }
    summary.bytes = sink.finish()?;
    Ok(summary)
}

/// Runs `f` on frames `from..=to` of `recording` as a recording of their own (an export of a
/// part): cut to a temporary file, opened, and the file removed afterwards.
pub fn with_part<T>(
    recording: &Recording,
    from: u64,
    to: u64,
    f: impl FnOnce(&Recording) -> Result<T, String>,
) -> Result<T, String> {
    static PARTS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let k = PARTS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = std::env::temp_dir().join(format!("omicam-part-{}-{k}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let done = cut(recording, from, to, &tmp)
        .and_then(|_| Recording::open(&tmp))
        .map_err(|e| e.to_string())
        .and_then(|part| f(&part));
    let _ = std::fs::remove_file(&tmp);
    done
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::record_scene;

    #[test]
    fn a_cut_holds_the_range_its_config_and_its_events_and_reruns_identically() {
        let dir = std::env::temp_dir().join(format!("omicam-cut-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let whole = dir.join("whole.mcap");
        let options = crate::record::RecordOptions::default();
        record_scene("kidnap", 130..190, crate::config::Config::default(), &whole, options, |_, _| {})
            .expect("record kidnap");
        let rec = Recording::open(&whole).expect("open");
        let (a, b) = (rec.frames[20].frame_number, rec.frames[49].frame_number);
        let part = dir.join("part.mcap");
        let s = cut(&rec, a, b, &part).expect("cut");
        assert_eq!((s.frames, s.images), (30, 30));
        let p = Recording::open(&part).expect("open the cut");
        assert!(p.summary_intact);
        assert_eq!(p.frames.first().map(|f| f.frame_number), Some(a));
        assert_eq!(p.frames.last().map(|f| f.frame_number), Some(b));
        assert_eq!(p.configs.first().map(|c| c.toml.clone()), rec.config_at(a).map(|c| c.toml.clone()));
        let inside = rec.events.iter().filter(|e| (a..=b).contains(&e.frame_number)).count();
        assert_eq!(p.events.len(), inside);
        assert_eq!(s.events as usize, inside);
        // The part re-runs on its own: its pictures and config are all there, and each frame's
        // detections (a pure function of picture and config) come out as recorded. The pose
        // may not: the tracker starts afresh at the cut.
        let again = crate::record::rerun(&p, None, None, |_, _| {}).expect("re-run the cut");
        assert_eq!(again.frames, 30);
        assert!(again.differing_by_class.is_empty(), "{:?}", again.differing_by_class);
        assert!(cut(&rec, b, a, &dir.join("backwards.mcap")).is_err());
        let err = cut(&rec, 10_000, 20_000, &dir.join("empty.mcap")).expect_err("an empty range");
        assert!(err.to_string().contains("no recorded frame between 10000 and 20000"), "{err}");
        assert!(cut(&rec, a, b, &part).is_err(), "never overwrites");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

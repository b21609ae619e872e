//! Decoding the next frames of a source that holds them ready (a file's JPEGs in memory) on the
//! pool while the frame loop steps this one. The decode is most of a frame's time; with two
//! threads it runs beside the vision instead of before it, and the thread that would wait for it
//! decodes a later frame meanwhile. Frames still come out in order, each exactly as a decode in
//! turn would give it.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::{FrameSource, SourceError, Undecoded};
use crate::core::FrameInput;
use crate::frame::{CropRect, RgbImage};
use crate::parallel::Parallel;

/// One frame being decoded on the pool.
struct Decoding {
    picture: Undecoded,
    /// The part decoded (a JPEG's crop); `None`: all of it.
    region: Option<CropRect>,
    result: Mutex<Option<(Result<RgbImage, SourceError>, Duration)>>,
    done: Condvar,
}

impl Decoding {
    fn run(&self) {
        let started = Instant::now();
        // A decoder panic is this frame's error: on the pool it would abort the process.
        let decoded = std::panic::catch_unwind(|| self.picture.decode_for(self.region)).unwrap_or_else(|_| {
            Err(SourceError::Decode { path: self.picture.origin.clone(), reason: "the decoder panicked".into() })
        });
        *self.result.lock().unwrap_or_else(PoisonError::into_inner) = Some((decoded, started.elapsed()));
        self.done.notify_all();
    }
}

/// The frames in flight between a source and the frame loop.
pub struct DecodeAhead {
    parallel: Arc<dyn Parallel>,
    depth: usize,
    queue: VecDeque<Arc<Decoding>>,
    last_decode: Duration,
    region: Option<CropRect>,
}

impl DecodeAhead {
    /// Decodes up to one frame ahead per thread of `parallel` beyond the one due; on one thread,
    /// none: each frame is decoded when it is due, as the source gives it.
    pub fn new(parallel: Arc<dyn Parallel>) -> Self {
        let threads = parallel.threads();
        let depth = if threads >= 2 { threads } else { 0 };
        Self { parallel, depth, queue: VecDeque::new(), last_decode: Duration::ZERO, region: None }
    }

    /// Decodes only `region` of the JPEGs from now on (the crop: the pipeline reads nothing
    /// else); `None`, the whole picture. A frame decoded before a change still carries the
    /// region it was decoded for, and the pipeline decodes it again if its crop needs more.
    pub fn set_region(&mut self, region: Option<CropRect>) {
        self.region = region;
    }

    /// Frames decoded ahead of their turn at most.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// The next frame of `source`, numbered `frame_number` and stamped now.
    pub fn next_input(&mut self, source: &mut dyn FrameSource, frame_number: u64) -> Result<FrameInput, SourceError> {
        let capture_us = crate::core::now_us();
        if self.depth > 0 {
            while self.queue.len() <= self.depth {
                let Some(picture) = source.next_encoded() else { break };
                let job =
                    Arc::new(Decoding { picture, region: self.region, result: Mutex::new(None), done: Condvar::new() });
                self.queue.push_back(job.clone());
                self.parallel.spawn(Box::new(move || job.run()));
            }
        }
        let job = match self.queue.pop_front() {
            Some(job) => job,
            // On one thread: decoded here, now, when the source holds its bytes.
            None => match source.next_encoded() {
                Some(picture) => {
                    let job = Decoding { picture, region: self.region, result: Mutex::new(None), done: Condvar::new() };
                    job.run();
                    Arc::new(job)
                }
                None => {
                    let started = Instant::now();
                    let input = source.next_input(frame_number);
                    self.last_decode = started.elapsed();
                    return input;
                }
            },
        };
        let (decoded, took) = self.wait(&job);
        self.last_decode = took;
        Ok(FrameInput {
            encoded: Some(job.picture.picture.clone()),
            decoded: job.picture.part_decoded(job.region),
            ..FrameInput::new(decoded?, frame_number, capture_us)
        })
    }

    /// How long the decode of the frame last returned took (on whichever thread ran it).
    pub fn last_decode(&self) -> Duration {
        self.last_decode
    }

    /// Drops the frames decoded ahead (the source was replaced or moved): the next comes from
    /// where the source is now.
    pub fn clear(&mut self) {
        self.queue.clear();
    }

    /// Waits for `job`, running the pool's waiting decodes meanwhile.
    fn wait(&self, job: &Decoding) -> (Result<RgbImage, SourceError>, Duration) {
        loop {
            let mut slot = job.result.lock().unwrap_or_else(PoisonError::into_inner);
            if let Some(done) = slot.take() {
                return done;
            }
            drop(slot);
            if !self.parallel.help() {
                break;
            }
        }
        // Nothing left to run here: sleep until the decoder sets the result (checked under the
        // lock it sets it under, so no wake-up is missed).
        let mut slot = job.result.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            if let Some(done) = slot.take() {
                return done;
            }
            slot = job.done.wait(slot).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{EncodedImage, ImageFormat};
    use crate::source::PictureLoop;

    /// Six different pictures and one that is not a JPEG past its header.
    fn pictures() -> Vec<EncodedImage> {
        let codec = crate::jpeg::default_codec();
        let mut v: Vec<EncodedImage> = (0..6u8)
            .map(|k| {
                let mut img = RgbImage::new(64, 48);
                for (i, px) in img.data.iter_mut().enumerate() {
                    *px = (i as u8).wrapping_mul(k + 1).wrapping_add(k * 40);
                }
                EncodedImage { format: ImageFormat::Jpeg, bytes: codec.encode(&img, 90).unwrap().into() }
            })
            .collect();
        v.insert(3, EncodedImage { format: ImageFormat::Jpeg, bytes: vec![0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3].into() });
        v
    }

    #[test]
    fn frames_decoded_ahead_come_in_order_and_equal_a_decode_in_turn() {
        let pictures = pictures();
        let expected: Vec<Option<RgbImage>> = pictures.iter().map(|p| super::super::decode_recorded(p).ok()).collect();
        assert!(expected[3].is_none() && expected.iter().filter(|e| e.is_some()).count() == 6);
        for threads in [1, 2, 3] {
            let parallel = crate::workers::lend(threads).unwrap();
            let mut ahead = DecodeAhead::new(parallel.clone());
            assert_eq!(ahead.depth(), if threads == 1 { 0 } else { threads });
            let mut source = PictureLoop::new(pictures.clone(), "test pictures").unwrap();
            let mut got = Vec::new();
            parallel.install(&mut || {
                for n in 1..=3 * pictures.len() as u64 {
                    got.push(ahead.next_input(&mut source, n).map(|i| (i.frame_number, i.image, i.encoded)));
                }
            });
            for (k, frame) in got.into_iter().enumerate() {
                let want = &expected[k % pictures.len()];
                match (frame, want) {
                    (Ok((n, image, encoded)), Some(want)) => {
                        assert_eq!(n, k as u64 + 1);
                        assert!(*image == *want, "{threads} threads: frame {n} differs from its decode in turn");
                        assert_eq!(encoded.map(|e| e.bytes), Some(pictures[k % pictures.len()].bytes.clone()));
                    }
                    (Err(e), None) => assert!(e.to_string().contains("test pictures"), "{e}"),
                    (frame, _) => panic!("{threads} threads: frame {k} was {:?}", frame.map(|f| f.0)),
                }
            }
        }
    }

    #[test]
    fn clearing_drops_what_was_decoded_ahead() {
        let parallel = crate::workers::lend(2).unwrap();
        let mut ahead = DecodeAhead::new(parallel.clone());
        let pictures = pictures();
        let mut source = PictureLoop::new(pictures.clone(), "test pictures").unwrap();
        let mut first = None;
        parallel.install(&mut || {
            first = Some(ahead.next_input(&mut source, 1).unwrap().encoded.unwrap().bytes);
            ahead.clear();
            // Two were handed out ahead and dropped: the next is the fourth, the broken one,
            // whose error comes in its turn, and then the fifth.
            assert!(ahead.next_input(&mut source, 2).is_err());
            let next = ahead.next_input(&mut source, 3).unwrap().encoded.unwrap().bytes;
            assert_eq!(next, pictures[4].bytes);
        });
        assert_eq!(first, Some(pictures[0].bytes.clone()));
    }
}

//! The crop's rows through every per-pixel stage a chunk of rows at a time, while its rows are
//! still in cache: the crop's rows copied (and mirrored), each downscaled group's rows sampled
//! from them, the masks' rows zeroed and every group classified into them, the robot's disc
//! cleared from the classes that mask it, and each blob class's rows labelled.
//!
//! A frame's chunks are shared out as the threads take them ([`Chunks`]): each thread starts
//! down its own segment of the rows, and one that runs out takes chunks from the bottom of the
//! segment with the most left, going up. A thread slowed by other work on its core so costs the
//! frame at most a chunk's time, not a band's. The rows each thread takes in a row form a band,
//! labelled as it goes; what joins the bands, components that cross a cut, comes after.

use std::mem::MaybeUninit;
use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use super::blobs::{Band, Labeller};
use super::{Group, RowSpans, VisionParams};
use crate::frame::{CropRect, Mask, RgbImage, RgbRows};
use crate::parallel::Parallel;

/// Rows of the crop a chunk has: few enough that the downscale and the classify read them, and
/// the labelling reads the masks' rows, in the cache the crop and the classify left them in;
/// many enough that taking one costs little beside its work.
pub(super) const CHUNK_ROWS: usize = 16;

/// The frame's view and masks, allocated for the chunks to write, each its own rows, once; not
/// zeroed first, since every byte is written once by a chunk.
pub(super) struct Outputs {
    crop: CropRect,
    /// Chunks the split made.
    chunks: usize,
    view: Vec<u8>,
    /// Per class: its mask and the mask's width and height.
    masks: Vec<(Vec<u8>, u32, u32)>,
}

/// What one chunk writes: its rows of the view and of each class's mask.
pub(super) struct ChunkOut<'a> {
    index: usize,
    rows: Range<usize>,
    view: &'a mut [MaybeUninit<u8>],
    masks: Vec<&'a mut [MaybeUninit<u8>]>,
}

/// The rows of a group's images (and masks) that sample the crop's rows `rows`.
fn group_rows(g: &Group, rows: &Range<usize>) -> Range<usize> {
    match &g.sampling {
        Some(d) if g.scale != 1.0 => d.sampled_by(rows.clone()),
        _ => rows.clone(),
    }
}

/// Each chunk's work: its rows' copy and the classify of their pixels inside the mirror (of the
/// full-size groups; a downscaled group's are a few percent of them), so that segments of equal
/// work about the mirror's middle are the shorter.
pub(super) fn chunk_work(groups: &[Group], width: u32, height: u32) -> Vec<u64> {
    let spans: Vec<&RowSpans> =
        groups.iter().filter(|g| g.scale == 1.0).filter_map(|g| g.spans.as_ref().map(|(_, s, _)| s)).collect();
    // A row's copy costs about what the classify of a quarter of its pixels does.
    let weight = |y: usize| {
        let classified: u64 = spans.iter().flat_map(|s| s.row(y)).map(|&(a, b)| u64::from(b - a)).sum();
        u64::from(width) / 4 + classified
    };
    let h = height as usize;
    (0..h).step_by(CHUNK_ROWS).map(|start| (start..(start + CHUNK_ROWS).min(h)).map(weight).sum()).collect()
}

/// The group class `id` is classified in.
fn group_of(groups: &[Group], id: usize) -> Option<&Group> {
    groups.iter().find(|g| g.class_ids.contains(&id))
}

/// A group's image width (that of its masks).
fn group_width(g: &Group) -> usize {
    g.spans.as_ref().map_or(0, |(_, s, _)| s.width() as usize)
}

/// `part` zeroed, as bytes.
fn zeroed(part: &mut [MaybeUninit<u8>]) -> &mut [u8] {
    part.fill(MaybeUninit::new(0));
    // SAFETY: every element of `part` was just initialised, and `MaybeUninit<u8>` has the
    // layout of `u8`.
    #[allow(unsafe_code)]
    unsafe {
        &mut *(part as *mut [MaybeUninit<u8>] as *mut [u8])
    }
}

impl Outputs {
    /// Room for the view of `crop` and each class's mask at its group's size.
    pub fn new(groups: &[Group], classes: usize, crop: CropRect) -> Self {
        let masks = (0..classes)
            .map(|id| {
                let size = group_of(groups, id).and_then(|g| g.spans.as_ref());
                let (w, h) = size.map_or((0, 0), |(_, s, _)| (s.width(), s.height()));
                (Vec::with_capacity(w as usize * h as usize), w, h)
            })
            .collect();
        let view = Vec::with_capacity(crop.width as usize * crop.height as usize * 3);
        Self { crop, chunks: 0, view, masks }
    }

    /// Every chunk's part of every output, [`CHUNK_ROWS`] of the crop's rows a chunk.
    pub fn split(&mut self, groups: &[Group]) -> Vec<ChunkOut<'_>> {
        let (w, h) = (self.crop.width as usize, self.crop.height as usize);
        let widths: Vec<usize> = self.masks.iter().map(|(_, mw, _)| *mw as usize).collect();
        let group_of: Vec<Option<&Group>> = (0..self.masks.len()).map(|id| group_of(groups, id)).collect();
        self.chunks = h.div_ceil(CHUNK_ROWS);
        let mut view_rest = &mut self.view.spare_capacity_mut()[..w * h * 3];
        let mut mask_rest: Vec<&mut [MaybeUninit<u8>]> = self
            .masks
            .iter_mut()
            .map(|(m, mw, mh)| &mut m.spare_capacity_mut()[..*mw as usize * *mh as usize])
            .collect();
        let mut parts = Vec::with_capacity(self.chunks);
        for index in 0..self.chunks {
            let rows = index * CHUNK_ROWS..((index + 1) * CHUNK_ROWS).min(h);
            let (view, later) = std::mem::take(&mut view_rest).split_at_mut(rows.len() * w * 3);
            view_rest = later;
            let mut masks = Vec::with_capacity(mask_rest.len());
            for (id, rest) in mask_rest.iter_mut().enumerate() {
                let taken = group_of[id].map_or(0, |g| group_rows(g, &rows).len());
                let (part, later) = std::mem::take(rest).split_at_mut(taken * widths[id]);
                *rest = later;
                masks.push(part);
            }
            parts.push(ChunkOut { index, rows, view, masks });
        }
        parts
    }

    /// The view and the masks, once every chunk of [`Outputs::split`] has been written
    /// (`written`: the chunks each worker wrote, in all).
    pub fn finish(mut self, written: usize) -> (RgbImage, Vec<Mask>) {
        assert_eq!(written, self.chunks, "chunks of the frame's outputs left unwritten");
        let len = self.crop.width as usize * self.crop.height as usize * 3;
        // SAFETY: the parts of `split` cover the view's and each mask's first `len` bytes, and
        // each part was written whole by the one worker that took it ([`Chunks::take`] hands
        // each out once; `run_chunk` writes the view's part by `crop_rows_into`, every byte of
        // a chunk's rows, and each mask's by `zeroed`), as the count of the chunks written, all
        // of them, says.
        #[allow(unsafe_code)]
        unsafe {
            self.view.set_len(len);
            for (mask, w, h) in &mut self.masks {
                mask.set_len(*w as usize * *h as usize);
            }
        }
        let view = RgbImage::from_raw(self.crop.width, self.crop.height, self.view);
        let masks = self.masks.into_iter().map(|(data, width, height)| Mask { width, height, data }).collect();
        (view.unwrap_or_else(|| RgbImage::new(0, 0)), masks)
    }
}

/// A frame's chunks, handed out once each: a segment's from its top to its owner, from its
/// bottom to any worker that has run out of its own.
pub(super) struct Chunks<'a> {
    slots: Vec<Mutex<Option<ChunkOut<'a>>>>,
    /// Per segment, the chunks not yet taken, `first << 32 | end`.
    segments: Vec<AtomicU64>,
}

/// Which way a worker goes through a segment.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Way {
    Down,
    Up,
}

impl<'a> Chunks<'a> {
    /// The chunks of `parts`, in segments that start at 0 and at each of `cuts` (ascending).
    pub fn new(parts: Vec<ChunkOut<'a>>, cuts: &[usize]) -> Self {
        let n = parts.len();
        let starts: Vec<usize> = std::iter::once(0).chain(cuts.iter().map(|&c| c.min(n))).collect();
        let ends: Vec<usize> = starts[1..].iter().copied().chain(std::iter::once(n)).collect();
        let segments =
            starts.iter().zip(&ends).map(|(&a, &b)| AtomicU64::new((a as u64) << 32 | b.max(a) as u64)).collect();
        Self { slots: parts.into_iter().map(|p| Mutex::new(Some(p))).collect(), segments }
    }

    /// Segments, one a worker.
    pub fn segments(&self) -> usize {
        self.segments.len()
    }

    /// Takes the next chunk of segment `s` from its top (`Down`) or its bottom.
    fn take(&self, s: usize, way: Way) -> Option<ChunkOut<'a>> {
        let seg = &self.segments[s];
        let mut now = seg.load(Ordering::Acquire);
        loop {
            let (first, end) = (now >> 32, now & 0xffff_ffff);
            if first >= end {
                return None;
            }
            let (next, index) = match way {
                Way::Down => ((first + 1) << 32 | end, first),
                Way::Up => (first << 32 | (end - 1), end - 1),
            };
            match seg.compare_exchange_weak(now, next, Ordering::AcqRel, Ordering::Acquire) {
                // The claim makes this worker the slot's only taker; a poisoned lock (a worker
                // that panicked while holding it) still holds its chunk.
                Ok(_) => return self.slots[index as usize].lock().unwrap_or_else(|e| e.into_inner()).take(),
                Err(seen) => now = seen,
            }
        }
    }

    /// Worker `me`'s next chunk: down its own segment, then up the fullest of the others, each
    /// to its end (`robbing`: the segment it is taking from, once its own is done), so that its
    /// chunks form few bands; none once every chunk has been taken.
    fn next(&self, me: usize, robbing: &mut Option<usize>) -> Option<(ChunkOut<'a>, Way)> {
        if robbing.is_none()
            && let Some(c) = self.take(me, Way::Down)
        {
            return Some((c, Way::Down));
        }
        loop {
            if let Some(c) = robbing.and_then(|s| self.take(s, Way::Up)) {
                return Some((c, Way::Up));
            }
            *robbing = Some(self.fullest()?);
        }
    }

    /// The segment with the most chunks left, if any has one.
    fn fullest(&self) -> Option<usize> {
        let left = |s: &AtomicU64| {
            let v = s.load(Ordering::Acquire);
            (v & 0xffff_ffff).saturating_sub(v >> 32)
        };
        let (s, n) =
            self.segments.iter().enumerate().map(|(i, s)| (i, left(s))).max_by_key(|&(i, n)| (n, usize::MAX - i))?;
        (n > 0).then_some(s)
    }
}

/// What one worker found, and how long its stages took.
pub(super) struct WorkerResult {
    /// Per class, the bands it labelled (for a class that finds blobs).
    pub labels: Vec<Vec<Band>>,
    /// Time in the crop, the classify (with downscales and zeroing) and the labelling.
    pub elapsed: [Duration; 3],
    /// Chunks it wrote every byte of, of their rows of the view and the masks.
    pub written: usize,
}

/// The band a worker is labelling: the chunk it took last and which way it went.
struct Current {
    last: usize,
    way: Way,
    labellers: Vec<Option<Labeller>>,
}

/// What a worker reads: the frame, its crop and the compiled groups.
pub(super) struct Frame<'a> {
    pub cfg: &'a VisionParams,
    pub groups: &'a [Group],
    pub image: &'a RgbImage,
    pub crop: CropRect,
}

/// Runs worker `me`: down its own segment, then up the fullest of the others, until no chunk is
/// left.
pub(super) fn work(f: &Frame<'_>, chunks: &Chunks<'_>, me: usize) -> WorkerResult {
    let classes = f.cfg.classes.len();
    let mut out =
        WorkerResult { labels: (0..classes).map(|_| Vec::new()).collect(), elapsed: [Duration::ZERO; 3], written: 0 };
    let mut current: Option<Current> = None;
    let mut robbing = None;
    let mut scratch = Scratch { rows: Vec::with_capacity(CHUNK_ROWS), pixels: Vec::new(), outs: Vec::new() };
    while let Some((chunk, way)) = chunks.next(me, &mut robbing) {
        let next = match way {
            Way::Down => chunk.index.checked_sub(1),
            Way::Up => Some(chunk.index + 1),
        };
        if current.as_ref().is_none_or(|c| c.way != way || Some(c.last) != next) {
            finish_band(f, current.take(), &mut out.labels);
            current = Some(Current { last: chunk.index, way, labellers: (0..classes).map(|_| None).collect() });
        }
        if let Some(c) = current.as_mut() {
            c.last = chunk.index;
            let whole = run_chunk(f, chunk, way, &mut c.labellers, &mut scratch, &mut out.elapsed);
            out.written += usize::from(whole);
        }
    }
    finish_band(f, current, &mut out.labels);
    out
}

/// The band's components, each class's band kept in `labels`.
fn finish_band(f: &Frame<'_>, band: Option<Current>, labels: &mut [Vec<Band>]) {
    let Some(band) = band else { return };
    for (id, l) in band.labellers.into_iter().enumerate() {
        let Some(l) = l else { continue };
        let class = &f.cfg.classes[id];
        let height = group_of(f.groups, id).and_then(|g| g.spans.as_ref());
        let height = height.map_or(0, |(_, s, _)| s.height() as usize);
        labels[id].push(l.finish(u64::from(class.min_area_own_px()), height));
    }
}

/// A worker's buffers, kept from chunk to chunk: the chunk's rows of the view, a downscaled
/// group's rows, and the masks' rows of the group being classified.
struct Scratch<'a> {
    rows: Vec<&'a [u8]>,
    pixels: Vec<u8>,
    outs: Vec<&'a mut [u8]>,
}

/// One chunk through the crop, downscales, classify and labelling (rows fed the way the band
/// grows): whether it wrote every byte of its parts of the outputs.
fn run_chunk<'a>(
    f: &Frame<'_>,
    chunk: ChunkOut<'a>,
    way: Way,
    labellers: &mut [Option<Labeller>],
    scratch: &mut Scratch<'a>,
    elapsed: &mut [Duration; 3],
) -> bool {
    let Scratch { rows, pixels, outs } = scratch;
    let ChunkOut { rows: range, view, mut masks, .. } = chunk;
    let cfg = f.cfg;
    let flips = (cfg.flip_horizontal, cfg.flip_vertical);
    let t0 = Instant::now();
    rows.clear();
    f.image.crop_rows_into(f.crop, flips, range.clone(), view, rows);
    let full = RgbRows { width: f.crop.width as usize, first: range.start, rows };
    let t1 = Instant::now();
    let mut label_time = Duration::ZERO;
    for g in f.groups {
        let Some((_, spans, robot)) = &g.spans else { continue };
        let w = group_width(g);
        let g_rows = group_rows(g, &range);
        let mut small_rows: [&[u8]; CHUNK_ROWS] = [&[]; CHUNK_ROWS];
        let img = match g.sampling.as_ref().filter(|_| g.scale != 1.0) {
            Some(sampling) => {
                pixels.resize(g_rows.len() * w * 3, 0);
                sampling.rows_into(full, g_rows.clone(), pixels);
                for (r, row) in small_rows.iter_mut().zip(pixels.chunks_exact((w * 3).max(1))) {
                    *r = row;
                }
                RgbRows { width: w, first: g_rows.start, rows: &small_rows[..g_rows.len()] }
            }
            None => full,
        };
        // The group's masks' rows of the chunk, zeroed, in class order (a group's ids ascend).
        for &id in &g.class_ids {
            outs.push(zeroed(std::mem::take(&mut masks[id])));
        }
        g.table.classify_rows(img, spans, g_rows.clone(), outs);
        // One pass for the whole group, then the robot disc cleared from the classes that
        // mask it: cheaper than a second pass over the frame.
        for (&id, m) in g.class_ids.iter().zip(outs.drain(..)) {
            if let Some(robot) = robot
                && cfg.classes[id].robot_mask
            {
                for y in g_rows.clone() {
                    let row = (y - g_rows.start) * w;
                    for &(a, b) in robot.row(y) {
                        m[row + a as usize..row + b as usize].fill(0);
                    }
                }
            }
            if cfg.classes[id].blobs && w > 0 {
                let t = Instant::now();
                let l = labellers[id].get_or_insert_with(Labeller::new);
                let mut feed = |(i, row): (usize, &[u8])| l.push_row(g_rows.start + i, row);
                match way {
                    Way::Down => m.chunks_exact(w).enumerate().for_each(&mut feed),
                    Way::Up => m.chunks_exact(w).enumerate().rev().for_each(&mut feed),
                }
                label_time += t.elapsed();
            }
        }
    }
    elapsed[0] += t1 - t0;
    elapsed[1] += t1.elapsed() - label_time;
    elapsed[2] += label_time;
    // The view's part went whole to the crop; each mask's part, once taken, is left empty.
    masks.iter().all(|m| m.is_empty())
}

/// Runs workers `ids` at once, halves of the list through `par`; the results in worker order.
pub(super) fn run_workers(
    ids: Range<usize>,
    work: &(dyn Fn(usize) -> WorkerResult + Sync),
    par: &dyn Parallel,
) -> Vec<WorkerResult> {
    if ids.len() < 2 {
        return ids.map(work).collect();
    }
    let mid = ids.start + ids.len() / 2;
    let (mut upper, mut lower) = (Some(ids.start..mid), Some(mid..ids.end));
    let (mut a, mut b) = (Vec::new(), Vec::new());
    par.join(&mut || a = upper.take().map_or_else(Vec::new, |r| run_workers(r, work, par)), &mut || {
        b = lower.take().map_or_else(Vec::new, |r| run_workers(r, work, par))
    });
    // Should a `Parallel` have skipped a half: on this thread.
    if let Some(r) = upper {
        a = run_workers(r, work, par);
    }
    if let Some(r) = lower {
        b = run_workers(r, work, par);
    }
    a.extend(b);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` chunks of one byte of view each, over `buf`.
    fn parts(buf: &mut [MaybeUninit<u8>]) -> Vec<ChunkOut<'_>> {
        buf.chunks_mut(1)
            .enumerate()
            .map(|(index, view)| ChunkOut { index, rows: index..index + 1, view, masks: Vec::new() })
            .collect()
    }

    #[test]
    fn a_worker_alone_goes_down_its_segment_then_up_the_others() {
        let mut buf = vec![MaybeUninit::new(0u8); 10];
        let chunks = Chunks::new(parts(&mut buf), &[4, 7]);
        let mut taken = Vec::new();
        let mut robbing = None;
        while let Some((c, way)) = chunks.next(1, &mut robbing) {
            taken.push((c.index, way));
        }
        use Way::{Down, Up};
        // Its own 4..7 down, then the fullest (0..4) up, then 7..10 up.
        let want = [(4, Down), (5, Down), (6, Down), (3, Up), (2, Up), (1, Up), (0, Up), (9, Up), (8, Up), (7, Up)];
        assert_eq!(taken, want);
    }

    #[test]
    fn workers_at_once_take_every_chunk_once() {
        for round in 0..200 {
            let n = 1 + round % 57;
            let mut buf = vec![MaybeUninit::new(0u8); n];
            let cuts = [n / 3, n / 2, n - n / 5];
            let chunks = Chunks::new(parts(&mut buf), &cuts);
            let taken: Vec<Vec<(usize, Way)>> = std::thread::scope(|s| {
                let handles: Vec<_> = (0..chunks.segments())
                    .map(|me| {
                        let chunks = &chunks;
                        s.spawn(move || {
                            let mut robbing = None;
                            std::iter::from_fn(|| chunks.next(me, &mut robbing).map(|(c, w)| (c.index, w))).collect()
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect()
            });
            let mut all: Vec<usize> = taken.iter().flatten().map(|&(i, _)| i).collect();
            all.sort_unstable();
            assert_eq!(all, (0..n).collect::<Vec<_>>(), "round {round}");
            // Each worker's own segment goes down from its top, in order.
            for (me, t) in taken.iter().enumerate() {
                let down: Vec<usize> = t.iter().filter(|(_, w)| *w == Way::Down).map(|&(i, _)| i).collect();
                assert!(down.windows(2).all(|p| p[1] == p[0] + 1), "worker {me}: {down:?}");
            }
        }
    }
}

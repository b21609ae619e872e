//! One band of the crop's rows through every per-pixel stage while its rows are still in cache:
//! a few rows at a time, the crop's rows copied (and mirrored), each downscaled group's rows
//! sampled from them, the masks' rows zeroed and every group classified into them, the robot's
//! disc cleared from the classes that mask it; then each blob class's rows of the band labelled.
//! A frame's bands run at once, each writing its own rows of the view and of every mask; what
//! joins them, components that cross a cut, comes after.

use std::mem::MaybeUninit;
use std::ops::Range;
use std::time::{Duration, Instant};

use super::blobs::{Band, label_band_on};
use super::{Group, RowSpans, VisionParams};
use crate::frame::{CropRect, Mask, RgbImage, RgbRows};
use crate::parallel::Parallel;

/// Rows of the crop taken through the crop, downscale and classify at a time: few enough that
/// the downscale and the classify read them, and the classify writes the masks' rows, in the
/// cache the crop and the zeroing left them in.
const CHUNK_ROWS: usize = 16;

/// The frame's view and masks, allocated for the bands to write, each its own rows, once; not
/// zeroed first, since every byte is written once by a band.
pub(super) struct Outputs {
    crop: CropRect,
    /// Parts the last split made.
    parts: usize,
    view: Vec<u8>,
    /// Per class: its mask and the mask's width and height.
    masks: Vec<(Vec<u8>, u32, u32)>,
}

/// What one band writes: its rows of the view and of each class's mask.
pub(super) struct BandOut<'a> {
    /// The outputs it is part of (their view's address) and which part.
    of: usize,
    index: usize,
    rows: Range<usize>,
    view: &'a mut [MaybeUninit<u8>],
    masks: Vec<&'a mut [MaybeUninit<u8>]>,
}

/// What one band found, and how long its stages took; made only by [`run`], once the band's
/// every row of the view and of the masks has been written.
pub(super) struct BandResult {
    /// Per class, the band's components (for a class that finds blobs).
    pub labels: Vec<Option<Band>>,
    /// Microseconds in the crop, the classify (with downscales and zeroing) and the labelling.
    pub elapsed_us: [u32; 3],
    /// The outputs and the part it wrote, and whether it wrote every byte of the part.
    of: usize,
    index: usize,
    complete: bool,
}

/// The rows of a group's images (and masks) that sample the crop's rows `band`.
fn group_rows(g: &Group, band: &Range<usize>) -> Range<usize> {
    match &g.sampling {
        Some(d) if g.scale != 1.0 => d.sampled_by(band.clone()),
        _ => band.clone(),
    }
}

/// Each of the crop's `height` rows' work in a band: its copy and the classify of its pixels
/// inside the mirror (of the full-size groups; a downscaled group's are a few percent of them),
/// so bands of equal work about the mirror's middle are the narrower.
pub(super) fn row_work(groups: &[Group], width: u32, height: u32) -> Vec<u64> {
    let spans: Vec<&RowSpans> =
        groups.iter().filter(|g| g.scale == 1.0).filter_map(|g| g.spans.as_ref().map(|(_, s, _)| s)).collect();
    // A row's copy costs about what the classify of a quarter of its pixels does.
    let weight = |y: usize| {
        let classified: u64 = spans.iter().flat_map(|s| s.row(y)).map(|&(a, b)| u64::from(b - a)).sum();
        u64::from(width) / 4 + classified
    };
    (0..height as usize).map(weight).collect()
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
                let size = groups.iter().find(|g| g.class_ids.contains(&id)).and_then(|g| g.spans.as_ref());
                let (w, h) = size.map_or((0, 0), |(_, s, _)| (s.width(), s.height()));
                (Vec::with_capacity(w as usize * h as usize), w, h)
            })
            .collect();
        let view = Vec::with_capacity(crop.width as usize * crop.height as usize * 3);
        Self { crop, parts: 0, view, masks }
    }

    /// The bands' parts of every output, the crop's rows cut before each of `cuts` (ascending).
    pub fn split(&mut self, groups: &[Group], cuts: &[usize]) -> Vec<BandOut<'_>> {
        let (w, h) = (self.crop.width as usize, self.crop.height as usize);
        let of = self.view.as_ptr() as usize;
        let starts: Vec<usize> = std::iter::once(0).chain(cuts.iter().map(|&c| c.min(h))).collect();
        let ends: Vec<usize> = starts[1..].iter().copied().chain(std::iter::once(h)).collect();
        let widths: Vec<usize> = self.masks.iter().map(|(_, mw, _)| *mw as usize).collect();
        self.parts = starts.len();
        let mut view_rest = &mut self.view.spare_capacity_mut()[..w * h * 3];
        let mut mask_rest: Vec<&mut [MaybeUninit<u8>]> = self
            .masks
            .iter_mut()
            .map(|(m, mw, mh)| &mut m.spare_capacity_mut()[..*mw as usize * *mh as usize])
            .collect();
        let mut parts = Vec::with_capacity(starts.len());
        for (index, (&start, &end)) in starts.iter().zip(&ends).enumerate() {
            let rows = start..end.max(start);
            let (view, later) = std::mem::take(&mut view_rest).split_at_mut(rows.len() * w * 3);
            view_rest = later;
            let mut masks = Vec::with_capacity(mask_rest.len());
            for (id, rest) in mask_rest.iter_mut().enumerate() {
                let taken = groups.iter().find(|g| g.class_ids.contains(&id)).map_or(0, |g| group_rows(g, &rows).len());
                let (part, later) = std::mem::take(rest).split_at_mut(taken * widths[id]);
                *rest = later;
                masks.push(part);
            }
            parts.push(BandOut { of, index, rows, view, masks });
        }
        parts
    }

    /// The view and the masks, once every band of [`Outputs::split`] has written its parts
    /// (`bands`: their results, in any order).
    pub fn finish(mut self, bands: &[BandResult]) -> (RgbImage, Vec<Mask>) {
        let len = self.crop.width as usize * self.crop.height as usize * 3;
        let of = self.view.as_ptr() as usize;
        let mut seen: Vec<usize> = bands.iter().filter(|b| b.of == of && b.complete).map(|b| b.index).collect();
        seen.sort_unstable();
        assert!(
            seen.len() == self.parts && seen.iter().enumerate().all(|(i, &b)| i == b),
            "a band left rows of the frame's outputs unwritten"
        );
        // SAFETY: the parts of `split` cover the view's and each mask's first `len` bytes, and
        // each part was written whole by its band (`complete`: `run` consumed every byte of it,
        // each piece written as it was taken, the view's by `crop_rows_into`, the masks' by
        // `zeroed`), as each part's result, all of them here, says.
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

/// Runs the crop's rows of `out`'s band of `frame` through the per-pixel stages.
pub(super) fn run(
    cfg: &VisionParams,
    groups: &[Group],
    frame: &RgbImage,
    crop: CropRect,
    out: BandOut<'_>,
    par: &dyn Parallel,
) -> BandResult {
    let BandOut { of, index, rows: band, view, masks } = out;
    let stride = crop.width as usize * 3;
    let flips = (cfg.flip_horizontal, cfg.flip_vertical);
    let mut view_rest: &mut [MaybeUninit<u8>] = view;
    let mut mask_rest: Vec<&mut [MaybeUninit<u8>]> = masks;
    // The band's rows, written: the view's for the classify, each class's for the labelling.
    let mut view_rows: Vec<&[u8]> = Vec::with_capacity(band.len());
    let mut mask_rows: Vec<Vec<&[u8]>> = vec![Vec::new(); cfg.classes.len()];
    // A chunk's rows of a downscaled group: read by its classify alone, so never a whole image.
    let mut scratch: Vec<u8> = Vec::new();
    let mut outs: Vec<&mut [u8]> = Vec::with_capacity(cfg.classes.len());
    let (mut crop_time, mut classify_time) = (Duration::ZERO, Duration::ZERO);
    let mut at = band.start;
    while at < band.end {
        let chunk = at..(at + CHUNK_ROWS).min(band.end);
        at = chunk.end;
        let t0 = Instant::now();
        let (now, later) = std::mem::take(&mut view_rest).split_at_mut(chunk.len() * stride);
        view_rest = later;
        frame.crop_rows_into(crop, flips, chunk.clone(), now, &mut view_rows);
        let full = RgbRows { width: crop.width as usize, first: band.start, rows: &view_rows };
        let t1 = Instant::now();
        crop_time += t1 - t0;
        for g in groups {
            let Some((_, spans, robot)) = &g.spans else { continue };
            let w = group_width(g);
            let rows = group_rows(g, &chunk);
            let mut small_rows: [&[u8]; CHUNK_ROWS] = [&[]; CHUNK_ROWS];
            let img = match g.sampling.as_ref().filter(|_| g.scale != 1.0) {
                Some(sampling) => {
                    scratch.resize(rows.len() * w * 3, 0);
                    sampling.rows_into(full, rows.clone(), &mut scratch);
                    for (r, row) in small_rows.iter_mut().zip(scratch.chunks_exact((w * 3).max(1))) {
                        *r = row;
                    }
                    RgbRows { width: w, first: rows.start, rows: &small_rows[..rows.len()] }
                }
                None => full,
            };
            // The group's masks' rows of the chunk, zeroed, in class order (a group's ids ascend).
            for &id in &g.class_ids {
                let (now, later) = std::mem::take(&mut mask_rest[id]).split_at_mut(rows.len() * w);
                mask_rest[id] = later;
                outs.push(zeroed(now));
            }
            g.table.classify_rows(img, spans, rows.clone(), &mut outs);
            // One pass for the whole group, then the robot disc cleared from the classes that
            // mask it: cheaper than a second pass over the frame.
            for (&id, m) in g.class_ids.iter().zip(outs.drain(..)) {
                if let Some(robot) = robot
                    && cfg.classes[id].robot_mask
                {
                    for y in rows.clone() {
                        let row = (y - rows.start) * w;
                        for &(a, b) in robot.row(y) {
                            m[row + a as usize..row + b as usize].fill(0);
                        }
                    }
                }
                let m: &[u8] = m;
                mask_rows[id].extend(m.chunks_exact(w.max(1)));
            }
        }
        classify_time += t1.elapsed();
    }
    let complete = view_rest.is_empty() && mask_rest.iter().all(|m| m.is_empty());
    let t2 = Instant::now();
    let mut labels: Vec<Option<Band>> = (0..cfg.classes.len()).map(|_| None).collect();
    for g in groups {
        let first = group_rows(g, &band).start;
        for &id in g.class_ids.iter().filter(|&&id| cfg.classes[id].blobs) {
            labels[id] = Some(label_band_on(&mask_rows[id], first, par));
        }
    }
    let us = |d: Duration| d.as_micros() as u32;
    BandResult { labels, elapsed_us: [us(crop_time), us(classify_time), us(t2.elapsed())], of, index, complete }
}

/// Runs every band, halves of the list at once through `par`; the results in band order.
pub(super) fn run_all<'a>(
    mut outs: Vec<BandOut<'a>>,
    run: &(dyn Fn(BandOut<'a>) -> BandResult + Sync),
    par: &dyn Parallel,
) -> Vec<BandResult> {
    if outs.len() < 2 {
        return outs.into_iter().map(run).collect();
    }
    let upper: Vec<BandOut<'a>> = outs.drain(..outs.len() / 2).collect();
    let (mut upper, mut lower) = (Some(upper), Some(outs));
    let (mut a, mut b) = (Vec::new(), Vec::new());
    par.join(&mut || a = upper.take().map_or_else(Vec::new, |o| run_all(o, run, par)), &mut || {
        b = lower.take().map_or_else(Vec::new, |o| run_all(o, run, par))
    });
    // Should a `Parallel` have skipped a half: on this thread.
    if let Some(o) = upper {
        a = run_all(o, run, par);
    }
    if let Some(o) = lower {
        b = run_all(o, run, par);
    }
    a.extend(b);
    a
}

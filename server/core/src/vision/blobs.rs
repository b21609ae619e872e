//! Connected components (8-connected) of a mask with area, bounding box, centroid and second
//! moments, by run-length labelling with union-find.
//!
//! Runs of set pixels are found per row and joined to the runs of the previous row they touch
//! (overlap widened by one pixel for 8-connectivity). Statistics of a run have closed forms, so
//! each run is visited once for labelling and once for accumulation; no label image is written.
//! A mask's rows can be labelled in bands, each on its own thread and fed down or up the mask
//! a row at a time ([`Labeller`]), and the bands joined along the cuts ([`join`]): the result
//! is that of the whole mask, bit for bit, since each component's sums are integers and the
//! components are listed in an order of their own (size, box, first pixel), not in labelling
//! order.

use std::ops::Range;

use crate::frame::Mask;

/// One connected component.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Number of pixels.
    pub area_px: u32,
    /// Bounding box `[x, y, width, height]`.
    pub bbox: [u32; 4],
    /// Centroid `[x, y]` in pixel coordinates (pixel centres at integer + 0.5 are not used:
    /// pixel (x, y) counts at (x, y), as OpenCV does).
    pub centroid: [f64; 2],
    /// Central second moments `[mu20, mu11, mu02]` divided by the area.
    pub moments: [f64; 3],
}

impl Blob {
    /// Ratio of minor to major axis of the moment ellipse, 1 for a disc, near 0 for a line.
    pub fn roundness(&self) -> f64 {
        let [a, b, c] = self.moments;
        let t = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
        let l1 = 0.5 * (a + c + t);
        let l2 = 0.5 * (a + c - t);
        if l1 <= 0.0 { 1.0 } else { (l2.max(0.0) / l1).sqrt() }
    }
}

#[derive(Clone, Copy)]
struct Run {
    y: u32,
    x0: u32,
    x1: u32, // exclusive
    label: u32,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Index of the first non-zero byte at or after `from`. Masks are mostly empty, so zero bytes
/// are skipped 32 at a time (an OR of the run, which the compiler vectorises), then eight.
#[inline]
fn next_set(row: &[u8], from: usize) -> Option<usize> {
    let mut x = from;
    while let Some(chunk) = row.get(x..x + 32) {
        if chunk.iter().fold(0u8, |a, &b| a | b) != 0 {
            break;
        }
        x += 32;
    }
    while x + 8 <= row.len() {
        let word = u64::from_le_bytes([
            row[x],
            row[x + 1],
            row[x + 2],
            row[x + 3],
            row[x + 4],
            row[x + 5],
            row[x + 6],
            row[x + 7],
        ]);
        if word != 0 {
            return Some(x + (word.trailing_zeros() / 8) as usize);
        }
        x += 8;
    }
    row[x..].iter().position(|&v| v != 0).map(|off| x + off)
}

/// Index of the first zero byte at or after `from`, or the row length.
#[inline]
fn next_clear(row: &[u8], from: usize) -> usize {
    row[from..].iter().position(|&v| v == 0).map_or(row.len(), |off| from + off)
}

/// One component's sums over its pixels. All are integers, so two parts' sums add up to the
/// whole's exactly, in any order: a mask labelled in bands gives the same statistics as whole.
#[derive(Clone, Copy)]
pub(super) struct Acc {
    n: u64,
    sx: u64,
    sy: u64,
    sxx: u64,
    sxy: u64,
    syy: u64,
    min: [u32; 2],
    max: [u32; 2],
    /// Its first pixel in raster order, `y << 32 | x`: the order components are listed in,
    /// whichever way and in whatever pieces the rows were labelled.
    first: u64,
}

impl Acc {
    const EMPTY: Acc =
        Acc { n: 0, sx: 0, sy: 0, sxx: 0, sxy: 0, syy: 0, min: [u32::MAX; 2], max: [0; 2], first: u64::MAX };

    /// Adds the run of pixels `x0..x1` of row `y`, by the closed forms of its sums.
    fn add_run(&mut self, y: u32, x0: u32, x1: u32) {
        let (yy, a, b) = (u64::from(y), u64::from(x0), u64::from(x1));
        let n = b - a;
        let sum_x = (a + b - 1) * n / 2;
        // Sum of k^2 for k in 0..=m.
        let squares = |m: u64| m * (m + 1) * (2 * m + 1) / 6;
        let sum_xx = squares(b - 1) - if a > 0 { squares(a - 1) } else { 0 };
        self.n += n;
        self.sx += sum_x;
        self.sy += yy * n;
        self.sxx += sum_xx;
        self.sxy += yy * sum_x;
        self.syy += yy * yy * n;
        self.min = [self.min[0].min(x0), self.min[1].min(y)];
        self.max = [self.max[0].max(x1 - 1), self.max[1].max(y)];
        self.first = self.first.min(yy << 32 | a);
    }

    /// Adds another part of the same component.
    fn absorb(&mut self, o: &Acc) {
        self.n += o.n;
        self.sx += o.sx;
        self.sy += o.sy;
        self.sxx += o.sxx;
        self.sxy += o.sxy;
        self.syy += o.syy;
        self.min = [self.min[0].min(o.min[0]), self.min[1].min(o.min[1])];
        self.max = [self.max[0].max(o.max[0]), self.max[1].max(o.max[1])];
        self.first = self.first.min(o.first);
    }

    fn blob(&self) -> Blob {
        let n = self.n as f64;
        let (cx, cy) = (self.sx as f64 / n, self.sy as f64 / n);
        Blob {
            area_px: self.n as u32,
            bbox: [self.min[0], self.min[1], self.max[0] - self.min[0] + 1, self.max[1] - self.min[1] + 1],
            centroid: [cx, cy],
            moments: [self.sxx as f64 / n - cx * cx, self.sxy as f64 / n - cx * cy, self.syy as f64 / n - cy * cy],
        }
    }
}

/// A run of a band's first or last row and the band's component it belongs to.
#[derive(Clone, Copy)]
struct Edge {
    x0: u32,
    x1: u32,
    comp: u32,
}

/// A band of rows labelled on its own: each component's sums, and the runs of the band's top
/// and bottom rows, to join it to the bands above and below it.
pub(super) struct Band {
    pub(super) accs: Vec<Acc>,
    top: Vec<Edge>,
    bottom: Vec<Edge>,
    rows: Range<usize>,
}

/// A band of a mask's rows being labelled, fed one row at a time, each row next to the one
/// before, going down or up the mask (connectivity is the same both ways): each run is joined
/// to the touching runs of the row fed before it.
pub(super) struct Labeller {
    runs: Vec<Run>,
    parent: Vec<u32>,
    /// The runs of the row fed last, and of the row fed first.
    prev: Range<usize>,
    first: Range<usize>,
    /// The rows fed so far, and the first.
    rows: Range<usize>,
    first_y: usize,
}

impl Labeller {
    /// A band with no rows yet.
    pub fn new() -> Self {
        Self { runs: Vec::new(), parent: Vec::new(), prev: 0..0, first: 0..0, rows: 0..0, first_y: 0 }
    }

    /// Labels row `y` of the mask, `row`, which is the row just above or below the rows fed
    /// before, on the side the band grows.
    pub fn push_row(&mut self, y: usize, row: &[u8]) {
        debug_assert!(self.rows.is_empty() || y + 1 == self.rows.start || y == self.rows.end, "row {y} not next");
        let w = row.len();
        let row_start = self.runs.len();
        let mut x = 0usize;
        // The previous row's runs, scanned with a moving cursor since both rows are sorted by x.
        let mut cursor = 0;
        while x < w {
            match next_set(row, x) {
                None => break,
                Some(at) => x = at,
            }
            let x0 = x;
            x = next_clear(row, x);
            let label = self.parent.len() as u32;
            self.parent.push(label);
            let above = &self.runs[self.prev.clone()];
            cursor =
                join_touching(&mut self.parent, above, cursor, label, x0 as u32, x as u32, |r| (r.x0, r.x1, r.label));
            self.runs.push(Run { y: y as u32, x0: x0 as u32, x1: x as u32, label });
        }
        self.prev = row_start..self.runs.len();
        if self.rows.is_empty() {
            self.first = self.prev.clone();
            self.rows = y..y + 1;
            self.first_y = y;
        } else {
            self.rows = self.rows.start.min(y)..self.rows.end.max(y + 1);
        }
    }

    /// The band's components, each summed; of those that touch neither of its edge rows that
    /// another band could join (a row other than the mask's first or last of its `height`),
    /// only those of at least `min_area` pixels, since nothing can make them larger.
    pub fn finish(mut self, min_area: u64, height: usize) -> Band {
        let mut comp_of_root = vec![u32::MAX; self.parent.len()];
        let mut accs: Vec<Acc> = Vec::new();
        let mut comp_of_run = Vec::with_capacity(self.runs.len());
        for run in &self.runs {
            let r = find(&mut self.parent, run.label) as usize;
            if comp_of_root[r] == u32::MAX {
                comp_of_root[r] = accs.len() as u32;
                accs.push(Acc::EMPTY);
            }
            let comp = comp_of_root[r];
            accs[comp as usize].add_run(run.y, run.x0, run.x1);
            comp_of_run.push(comp);
        }
        let (top_row, bottom_row) = (self.rows.start, self.rows.end.saturating_sub(1));
        // Fed downwards, the first row fed is the top; upwards, the bottom.
        let (top, bottom) = if self.first_y == top_row {
            (self.first.clone(), self.prev.clone())
        } else {
            (self.prev.clone(), self.first.clone())
        };
        let edge = |i: usize| Edge { x0: self.runs[i].x0, x1: self.runs[i].x1, comp: comp_of_run[i] };
        let mut top: Vec<Edge> = if top_row > 0 { top.map(edge).collect() } else { Vec::new() };
        let mut bottom: Vec<Edge> = if bottom_row + 1 < height { bottom.map(edge).collect() } else { Vec::new() };
        // Keep what may grow or is large enough, renumbered.
        let mut keep: Vec<bool> = accs.iter().map(|a| a.n >= min_area).collect();
        for e in top.iter().chain(&bottom) {
            keep[e.comp as usize] = true;
        }
        let mut renumber = vec![u32::MAX; accs.len()];
        let mut kept = Vec::with_capacity(accs.len());
        for (i, a) in accs.iter().enumerate() {
            if keep[i] {
                renumber[i] = kept.len() as u32;
                kept.push(*a);
            }
        }
        for e in top.iter_mut().chain(bottom.iter_mut()) {
            e.comp = renumber[e.comp as usize];
        }
        Band { accs: kept, top, bottom, rows: self.rows }
    }
}

/// Unions `label` (a run `[x0, x1)`) with the runs of `above` (sorted by x) from `cursor` on
/// that touch it, 8-connected: a run `[a, b)` touches it if `a <= x1` and `b >= x0`. Returns
/// where the next run of the row, further right, starts looking.
fn join_touching<T>(
    parent: &mut [u32],
    above: &[T],
    mut cursor: usize,
    label: u32,
    x0: u32,
    x1: u32,
    of: impl Fn(&T) -> (u32, u32, u32),
) -> usize {
    while cursor < above.len() && of(&above[cursor]).1 < x0 {
        cursor += 1;
    }
    let mut k = cursor;
    while k < above.len() {
        let (a, _, other) = of(&above[k]);
        if a > x1 {
            break;
        }
        union(parent, label, other);
        k += 1;
    }
    cursor
}

/// The components of bands that together tile a mask's rows (in any order; bands without
/// rows are skipped), those touching across each cut joined.
pub(super) fn join(mut bands: Vec<Band>) -> Vec<Acc> {
    bands.retain(|b| !b.rows.is_empty());
    if bands.len() < 2 {
        return bands.pop().map_or_else(Vec::new, |b| b.accs);
    }
    bands.sort_unstable_by_key(|b| b.rows.start);
    let offsets: Vec<u32> = bands
        .iter()
        .scan(0u32, |at, b| {
            let o = *at;
            *at += b.accs.len() as u32;
            Some(o)
        })
        .collect();
    let total = offsets.last().copied().unwrap_or(0) + bands.last().map_or(0, |b| b.accs.len() as u32);
    let mut parent: Vec<u32> = (0..total).collect();
    for i in 1..bands.len() {
        debug_assert_eq!(bands[i - 1].rows.end, bands[i].rows.start, "bands must tile the rows");
        let (above, off_above, off) = (&bands[i - 1].bottom, offsets[i - 1], offsets[i]);
        let mut cursor = 0;
        for e in &bands[i].top {
            cursor = join_touching(&mut parent, above, cursor, off + e.comp, e.x0, e.x1, |a| {
                (a.x0, a.x1, off_above + a.comp)
            });
        }
    }
    let mut slot = vec![u32::MAX; parent.len()];
    let mut accs: Vec<Acc> = Vec::with_capacity(parent.len());
    for (i, part) in bands.iter().flat_map(|b| &b.accs).enumerate() {
        let root = find(&mut parent, i as u32) as usize;
        if slot[root] == u32::MAX {
            slot[root] = accs.len() as u32;
            accs.push(*part);
        } else {
            accs[slot[root] as usize].absorb(part);
        }
    }
    accs
}

/// All components of `mask` with at least `min_area_px` pixels, largest first.
pub fn find_blobs(mask: &Mask, min_area_px: u32) -> Vec<Blob> {
    blobs_of(&label_rows(mask, 0..mask.height as usize, false, min_area_px).accs, min_area_px)
}

/// `rows` of `mask` labelled as one band, fed top down or, if `upwards`, bottom up.
fn label_rows(mask: &Mask, rows: Range<usize>, upwards: bool, min_area: u32) -> Band {
    let mut l = Labeller::new();
    let w = mask.width as usize;
    let mut feed = |y: usize| l.push_row(y, &mask.data[y * w..(y + 1) * w]);
    if upwards {
        rows.rev().for_each(&mut feed);
    } else {
        rows.for_each(&mut feed);
    }
    l.finish(u64::from(min_area), mask.height as usize)
}

/// The components of at least `min_area_px` pixels, largest first, then top to bottom, left
/// to right, then by their first pixel: a total order, whatever order `accs` come in.
pub(super) fn blobs_of(accs: &[Acc], min_area_px: u32) -> Vec<Blob> {
    let mut big: Vec<&Acc> = accs.iter().filter(|a| a.n >= u64::from(min_area_px)).collect();
    big.sort_unstable_by_key(|a| (std::cmp::Reverse(a.n), a.min[1], a.min[0], a.first));
    big.into_iter().map(Acc::blob).collect()
}

/// Gap in pixels between two bounding boxes (0 when they touch or overlap).
fn bbox_gap(a: &[u32; 4], b: &[u32; 4]) -> f64 {
    let axis = |a0: u32, al: u32, b0: u32, bl: u32| -> f64 {
        let (a1, b1) = (i64::from(a0) + i64::from(al), i64::from(b0) + i64::from(bl));
        (i64::from(b0) - a1).max(i64::from(a0) - b1).max(0) as f64
    };
    axis(a[0], a[2], b[0], b[2]).hypot(axis(a[1], a[3], b[1], b[3]))
}

/// Merges components whose boxes are within `gap_px` of each other (a goalkeeper in front of
/// a goal splits it in two), combining area, box, centroid and moments exactly; largest first.
pub fn merge_nearby(mut blobs: Vec<Blob>, gap_px: f64) -> Vec<Blob> {
    if gap_px <= 0.0 {
        return blobs;
    }
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for i in 0..blobs.len() {
            for j in i + 1..blobs.len() {
                if bbox_gap(&blobs[i].bbox, &blobs[j].bbox) <= gap_px {
                    let b = blobs.swap_remove(j);
                    let a = &mut blobs[i];
                    *a = combine(a, &b);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    blobs.sort_by_key(|b| std::cmp::Reverse(b.area_px));
    blobs
}

fn combine(a: &Blob, b: &Blob) -> Blob {
    let (na, nb) = (f64::from(a.area_px), f64::from(b.area_px));
    let n = na + nb;
    let c = [(a.centroid[0] * na + b.centroid[0] * nb) / n, (a.centroid[1] * na + b.centroid[1] * nb) / n];
    // Parallel-axis theorem: each part's moments about the combined centroid.
    let part = |blob: &Blob, w: f64| {
        let (dx, dy) = (blob.centroid[0] - c[0], blob.centroid[1] - c[1]);
        [w * (blob.moments[0] + dx * dx), w * (blob.moments[1] + dx * dy), w * (blob.moments[2] + dy * dy)]
    };
    let (pa, pb) = (part(a, na), part(b, nb));
    let x0 = a.bbox[0].min(b.bbox[0]);
    let y0 = a.bbox[1].min(b.bbox[1]);
    let x1 = (a.bbox[0] + a.bbox[2]).max(b.bbox[0] + b.bbox[2]);
    let y1 = (a.bbox[1] + a.bbox[3]).max(b.bbox[1] + b.bbox[3]);
    Blob {
        area_px: a.area_px + b.area_px,
        bbox: [x0, y0, x1 - x0, y1 - y0],
        centroid: c,
        moments: [(pa[0] + pb[0]) / n, (pa[1] + pb[1]) / n, (pa[2] + pb[2]) / n],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Reference: flood fill with an explicit stack, 8-connected.
    fn flood_fill_blobs(mask: &Mask) -> Vec<(u32, [u32; 4], [f64; 2])> {
        let (w, h) = (mask.width as i64, mask.height as i64);
        let mut seen = vec![false; mask.data.len()];
        let mut out = Vec::new();
        for start in 0..mask.data.len() {
            if mask.data[start] == 0 || seen[start] {
                continue;
            }
            let mut stack = vec![start];
            seen[start] = true;
            let (mut n, mut sx, mut sy) = (0u32, 0.0, 0.0);
            let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, 0, 0);
            while let Some(i) = stack.pop() {
                let (x, y) = (i as i64 % w, i as i64 / w);
                n += 1;
                sx += x as f64;
                sy += y as f64;
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx >= 0 && ny >= 0 && nx < w && ny < h {
                            let j = (ny * w + nx) as usize;
                            if mask.data[j] != 0 && !seen[j] {
                                seen[j] = true;
                                stack.push(j);
                            }
                        }
                    }
                }
            }
            out.push((
                n,
                [x0 as u32, y0 as u32, (x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32],
                [sx / n as f64, sy / n as f64],
            ));
        }
        out
    }

    fn arb_mask() -> impl Strategy<Value = Mask> {
        (1u32..40, 1u32..30, 0.05f64..0.7, any::<u64>()).prop_map(|(w, h, p, seed)| {
            let mut s = seed | 1;
            let data = (0..w * h)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    if ((s >> 11) as f64 / (1u64 << 53) as f64) < p { 255 } else { 0 }
                })
                .collect();
            Mask { width: w, height: h, data }
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn matches_flood_fill_reference(mask in arb_mask()) {
            let mut got: Vec<_> = find_blobs(&mask, 1).into_iter().map(|b| (b.area_px, b.bbox, b.centroid)).collect();
            let mut want = flood_fill_blobs(&mask);
            let key = |t: &(u32, [u32; 4], [f64; 2])| (t.1[1], t.1[0], t.0, t.1[2], t.1[3]);
            got.sort_by_key(key);
            want.sort_by_key(key);
            prop_assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                prop_assert_eq!(g.0, w.0);
                prop_assert_eq!(g.1, w.1);
                prop_assert!((g.2[0] - w.2[0]).abs() < 1e-9 && (g.2[1] - w.2[1]).abs() < 1e-9);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Bands labelled apart, each down or up the mask, small components that cannot grow
        /// dropped, and joined, at every cut and at two cuts, give the components labelling the
        /// mask whole gives, in its order, bit for bit.
        #[test]
        fn bands_joined_at_any_cut_equal_the_whole(mask in arb_mask(), min_area in 1u32..6) {
            let h = mask.height as usize;
            let band = |rows: Range<usize>, up: bool| label_rows(&mask, rows, up, min_area);
            let blobs = |bands: Vec<Band>| blobs_of(&join(bands), min_area);
            let whole = find_blobs(&mask, min_area);
            prop_assert_eq!(&blobs(vec![band(0..h, true)]), &whole, "labelled upwards");
            for cut in 0..=h {
                for (a, b) in [(false, false), (true, false), (false, true), (true, true)] {
                    let got = blobs(vec![band(0..cut, a), band(cut..h, b)]);
                    prop_assert_eq!(&got, &whole, "cut at {} ({}, {})", cut, a, b);
                }
            }
            for (a, b) in [(h / 3, 2 * h / 3), (0, h / 2), (h / 2, h)] {
                let got = blobs(vec![band(b..h, false), band(0..a, true), band(a..b, true)]);
                prop_assert_eq!(&got, &whole, "cuts at {} and {}", a, b);
            }
        }
    }

    #[test]
    fn merging_two_halves_equals_the_whole() {
        // A 20x10 bar split by a 4-pixel gap (a keeper), merged, equals the bar minus the gap.
        let mut split = Mask::new(30, 12);
        for y in 1..11 {
            for x in 2..24 {
                if !(10..14).contains(&x) {
                    split.data[y * 30 + x] = 255;
                }
            }
        }
        let parts = find_blobs(&split, 1);
        assert_eq!(parts.len(), 2);
        assert_eq!(merge_nearby(parts.clone(), 3.0).len(), 2, "a 4 px gap is not within 3 px");
        let merged = merge_nearby(parts, 4.0);
        assert_eq!(merged.len(), 1);
        // Same statistics as labelling both halves as one component.
        let mut reference = 0u32;
        let (mut sx, mut sy, mut sxx) = (0.0, 0.0, 0.0);
        for (i, &v) in split.data.iter().enumerate() {
            if v != 0 {
                let (x, y) = ((i % 30) as f64, (i / 30) as f64);
                reference += 1;
                sx += x;
                sy += y;
                sxx += x * x;
            }
        }
        let m = &merged[0];
        let n = f64::from(reference);
        assert_eq!(m.area_px, reference);
        assert_eq!(m.bbox, [2, 1, 22, 10]);
        assert!((m.centroid[0] - sx / n).abs() < 1e-9 && (m.centroid[1] - sy / n).abs() < 1e-9);
        assert!((m.moments[0] - (sxx / n - (sx / n).powi(2))).abs() < 1e-9);
    }

    #[test]
    fn diagonal_pixels_join_and_min_area_filters() {
        let mut m = Mask::new(5, 5);
        for i in 0..4 {
            m.data[i * 5 + i] = 255;
        }
        m.data[4] = 255; // a lone pixel at (4, 0)
        let all = find_blobs(&m, 1);
        assert_eq!(all.len(), 2);
        assert_eq!(all[0].area_px, 4);
        assert_eq!(all[0].bbox, [0, 0, 4, 4]);
        assert_eq!(find_blobs(&m, 2).len(), 1);
    }

    #[test]
    fn disc_is_round_and_line_is_not() {
        let mut disc = Mask::new(41, 41);
        let mut line = Mask::new(41, 41);
        for y in 0..41 {
            for x in 0..41 {
                if (x as f64 - 20.0).hypot(y as f64 - 20.0) < 15.0 {
                    disc.data[y * 41 + x] = 255;
                }
                if y == 20 {
                    line.data[y * 41 + x] = 255;
                }
            }
        }
        assert!(find_blobs(&disc, 1)[0].roundness() > 0.95);
        assert!(find_blobs(&line, 1)[0].roundness() < 0.1);
    }
}

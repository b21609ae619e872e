//! Colour classification: every class compiled into one table set, one pass per frame.
//!
//! RGB boxes are separable (`rmin <= r <= rmax && ...`), so each channel value maps to the set
//! of boxes that admit it and a pixel's boxes are the AND of three lookups: exact, 3 KiB of
//! tables. Boxes in other spaces (HSV, YUV, Lab) are not separable in RGB, so those classes are
//! evaluated once per cell of a 7-bit-per-channel RGB cube (2 MiB cells) by the direct
//! definition; a pixel then costs one more lookup. A class is its include boxes minus its
//! exclude boxes.

use std::ops::Range;
use std::sync::OnceLock;

use super::colour::ColourSpace;
use crate::frame::{Mask, RgbImage, RgbRows};
use crate::vision::preprocess::RowSpans;

/// A box in a class's colour space, inclusive; for HSV a hue `min` above `max` wraps through 0.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourBox {
    /// Lower corner per channel.
    pub min: [f64; 3],
    /// Upper corner per channel.
    pub max: [f64; 3],
}

impl ColourBox {
    /// An RGB box from 8-bit corners.
    pub fn rgb(min: [u8; 3], max: [u8; 3]) -> Self {
        Self { min: min.map(f64::from), max: max.map(f64::from) }
    }

    /// Whether a colour (already in the box's space) lies in it.
    pub fn contains(&self, space: ColourSpace, v: [f64; 3]) -> bool {
        (0..3).all(|c| {
            if space == ColourSpace::Hsv && c == 0 && self.min[0] > self.max[0] {
                v[0] >= self.min[0] || v[0] <= self.max[0]
            } else {
                self.min[c] <= v[c] && v[c] <= self.max[c]
            }
        })
    }
}

/// One class as the classifier sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassDef {
    /// Name, for errors.
    pub name: String,
    /// Space the boxes are in.
    pub space: ColourSpace,
    /// Colours in the class.
    pub boxes: Vec<ColourBox>,
    /// Colours removed from it.
    pub exclude: Vec<ColourBox>,
    /// Painted colour samples: colours within `sample_radius` of one (in the class's space) are
    /// in the class, the ssl-vision way of growing a class from clicks on the image.
    pub samples: Vec<[u8; 3]>,
    /// Radius around each sample, in the class space's units (hue in degrees).
    pub sample_radius: f64,
}

/// Distance between two colours in a space (hue wraps at 360 degrees).
fn space_distance(space: ColourSpace, a: [f64; 3], b: [f64; 3]) -> f64 {
    let mut d0 = (a[0] - b[0]).abs();
    if space == ColourSpace::Hsv {
        d0 = d0.min(360.0 - d0);
    }
    (d0 * d0 + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl ClassDef {
    /// The direct definition the compiled tables must reproduce.
    ///
    /// The colour is converted at f32 precision, as the cube stores it: otherwise a colour
    /// within 1e-5 of a box edge (Y = 75.744 against a max of 75.744003) could fall on
    /// different sides in the table and here, a difference no user could see or set.
    pub fn contains(&self, rgb: [u8; 3]) -> bool {
        self.contains_value(self.space.from_rgb(rgb).map(|x| f64::from(x as f32)))
    }

    fn contains_value(&self, v: [f64; 3]) -> bool {
        let sampled = || {
            self.samples.iter().any(|s| space_distance(self.space, self.space.from_rgb(*s), v) <= self.sample_radius)
        };
        (self.boxes.iter().any(|b| b.contains(self.space, v)) || sampled())
            && !self.exclude.iter().any(|b| b.contains(self.space, v))
    }

    /// Whether the class is decided by the colour cube rather than separable RGB tables.
    fn needs_cube(&self) -> bool {
        self.space != ColourSpace::Rgb || !self.samples.is_empty()
    }
}

/// Most separable (RGB) boxes all classes together may use (bits of the table words).
pub const MAX_BOXES: usize = 32;
/// Most classes one table handles.
pub const MAX_CLASSES: usize = 16;
/// Bits per channel of the cube used for non-RGB classes.
pub const CUBE_BITS: u32 = 7;

/// Why class definitions could not be compiled.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClassifyError {
    /// More RGB boxes than the table has bits.
    #[error("RGB classes use {0} boxes in total (includes and excludes); at most {MAX_BOXES} are supported")]
    TooManyBoxes(usize),
    /// More classes than the table has bits.
    #[error("{0} classes; at most {MAX_CLASSES} are supported")]
    TooManyClasses(usize),
    /// A box with min above max on some channel.
    #[error("class `{class}` box {index}: min {min:?} is above max {max:?} on a channel")]
    InvertedBox {
        /// Class name.
        class: String,
        /// Box index within the class.
        index: usize,
        /// Lower corner.
        min: [f64; 3],
        /// Upper corner.
        max: [f64; 3],
    },
}

/// Compiled lookup tables for a list of classes.
#[derive(Debug, Clone)]
pub struct ClassTable {
    channel: [[u32; 256]; 3],
    class_in: Vec<u32>,
    class_ex: Vec<u32>,
    /// Classes decided by the cube (non-RGB), bit k = class k.
    cube_classes: u32,
    cube: Option<std::sync::Arc<Vec<u16>>>,
    small: Option<SmallTables>,
}

/// The RGB cube cell of a colour, and the colour a cell stands for (its lowest member).
#[inline]
fn cube_index(r: u8, g: u8, b: u8) -> usize {
    let s = 8 - CUBE_BITS;
    ((r as usize >> s) << (2 * CUBE_BITS)) | ((g as usize >> s) << CUBE_BITS) | (b as usize >> s)
}

/// The cube converted to a space, built once per process and space (24 MiB for 7 bits).
fn converted_cube(space: ColourSpace) -> &'static [[f32; 3]] {
    static CUBES: [OnceLock<Vec<[f32; 3]>>; 4] = [OnceLock::new(), OnceLock::new(), OnceLock::new(), OnceLock::new()];
    let i = ColourSpace::ALL.iter().position(|&s| s == space).unwrap_or(0);
    CUBES[i].get_or_init(|| {
        let n = 1usize << CUBE_BITS;
        let s = 8 - CUBE_BITS;
        let mut v = Vec::with_capacity(n * n * n);
        for r in 0..n {
            for g in 0..n {
                for b in 0..n {
                    v.push(space.from_rgb([(r << s) as u8, (g << s) as u8, (b << s) as u8]).map(|x| x as f32));
                }
            }
        }
        v
    })
}

impl ClassTable {
    /// Compiles classes in order (class k gets bit k).
    pub fn compile(classes: &[ClassDef]) -> Result<Self, ClassifyError> {
        Self::compile_reusing(classes, None)
    }

    /// As [`ClassTable::compile`], taking the cube cells of every class whose definition is
    /// unchanged from `previous` (a table and the classes it was compiled from) instead of
    /// testing them again: a threshold edit recomputes only the edited class's share of the cube.
    pub fn compile_reusing(
        classes: &[ClassDef],
        previous: Option<(&ClassTable, &[ClassDef])>,
    ) -> Result<Self, ClassifyError> {
        if classes.len() > MAX_CLASSES {
            return Err(ClassifyError::TooManyClasses(classes.len()));
        }
        let mut channel = [[0u32; 256]; 3];
        let mut class_in = Vec::new();
        let mut class_ex = Vec::new();
        let mut next = 0usize;
        let mut cube_classes = 0u32;
        for (k, class) in classes.iter().enumerate() {
            for (index, b) in class.boxes.iter().chain(&class.exclude).enumerate() {
                let wraps = class.space == ColourSpace::Hsv;
                if (0..3).any(|c| b.min[c] > b.max[c] && !(wraps && c == 0)) {
                    return Err(ClassifyError::InvertedBox {
                        class: class.name.clone(),
                        index,
                        min: b.min,
                        max: b.max,
                    });
                }
            }
            let (mut inc, mut exc) = (0u32, 0u32);
            if !class.needs_cube() {
                for (is_exclude, b) in
                    class.boxes.iter().map(|b| (false, b)).chain(class.exclude.iter().map(|b| (true, b)))
                {
                    if next >= MAX_BOXES {
                        return Err(ClassifyError::TooManyBoxes(next + 1));
                    }
                    let bit = 1u32 << next;
                    next += 1;
                    for (c, table) in channel.iter_mut().enumerate() {
                        let lo = b.min[c].ceil().max(0.0);
                        let hi = b.max[c].floor().min(255.0);
                        if lo > hi {
                            continue;
                        }
                        for entry in &mut table[lo as usize..=hi as usize] {
                            *entry |= bit;
                        }
                    }
                    if is_exclude {
                        exc |= bit;
                    } else {
                        inc |= bit;
                    }
                }
            } else {
                cube_classes |= 1 << k;
            }
            class_in.push(inc);
            class_ex.push(exc);
        }
        let cube = (cube_classes != 0).then(|| {
            let n = 1usize << (3 * CUBE_BITS);
            let mut cube = vec![0u16; n];
            for (k, class) in classes.iter().enumerate().filter(|(k, _)| cube_classes >> k & 1 == 1) {
                let unchanged = previous.and_then(|(table, defs)| {
                    table.cube.as_ref().filter(|_| table.cube_classes >> k & 1 == 1 && defs.get(k) == Some(class))
                });
                if let Some(old) = unchanged {
                    for (cell, &o) in cube.iter_mut().zip(old.iter()) {
                        *cell |= o & (1 << k);
                    }
                    continue;
                }
                let values = converted_cube(class.space);
                let samples: Vec<[f64; 3]> = class.samples.iter().map(|&c| class.space.from_rgb(c)).collect();
                for (cell, v) in cube.iter_mut().zip(values) {
                    let v = v.map(f64::from);
                    let sampled = samples.iter().any(|&q| space_distance(class.space, q, v) <= class.sample_radius);
                    if (sampled || class.boxes.iter().any(|b| b.contains(class.space, v)))
                        && !class.exclude.iter().any(|b| b.contains(class.space, v))
                    {
                        *cell |= 1 << k;
                    }
                }
            }
            std::sync::Arc::new(cube)
        });
        // Each cube class also gets a box bit for its RGB bounding box: a separable pre-test, so
        // the many pixels far from every class (grass) never touch the 4 MiB cube.
        let cube_count = cube_classes.count_ones() as usize;
        let mut cube_pre = 0u8;
        if let Some(cube) = cube.as_ref().filter(|_| next + cube_count <= 8) {
            let s = 8 - CUBE_BITS;
            let cells = 1usize << CUBE_BITS;
            for k in (0..classes.len()).filter(|k| cube_classes >> k & 1 == 1) {
                let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
                for (i, &cell) in cube.iter().enumerate() {
                    if cell >> k & 1 == 1 {
                        let idx = [i >> (2 * CUBE_BITS), (i >> CUBE_BITS) & (cells - 1), i & (cells - 1)];
                        for c in 0..3 {
                            lo[c] = lo[c].min(idx[c]);
                            hi[c] = hi[c].max(idx[c]);
                        }
                    }
                }
                let bit = 1u32 << next;
                cube_pre |= bit as u8;
                next += 1;
                if lo[0] == usize::MAX {
                    continue;
                }
                for (c, table) in channel.iter_mut().enumerate() {
                    for entry in &mut table[lo[c] << s..=((hi[c] << s) + (1 << s) - 1).min(255)] {
                        *entry |= bit;
                    }
                }
            }
        }
        let small = (next <= 8 && (cube.is_none() || cube_pre != 0)).then(|| {
            let mut t = SmallTables::new(&channel, &class_in, &class_ex);
            t.cube = cube.clone().filter(|_| cube_pre != 0);
            t.cube_pre = cube_pre;
            if t.cube.is_some() {
                t.ranges = None;
            }
            t
        });
        Ok(Self { channel, class_in, class_ex, cube_classes, cube, small })
    }

    /// Number of classes compiled.
    pub fn class_count(&self) -> usize {
        self.class_in.len()
    }

    /// Class membership bits of one colour (bit k = class k).
    #[inline]
    pub fn classes_of(&self, rgb: [u8; 3]) -> u32 {
        let m = self.channel[0][rgb[0] as usize] & self.channel[1][rgb[1] as usize] & self.channel[2][rgb[2] as usize];
        let mut out = 0;
        for (k, (&inc, &exc)) in self.class_in.iter().zip(&self.class_ex).enumerate() {
            out |= u32::from(m & inc != 0 && m & exc == 0) << k;
        }
        if let Some(cube) = &self.cube {
            out = (out & !self.cube_classes) | u32::from(cube[cube_index(rgb[0], rgb[1], rgb[2])]);
        }
        out
    }

    /// Classifies the pixels inside `spans` into one mask per class, sized like the image.
    pub fn classify(&self, image: &RgbImage, spans: &RowSpans, out: &mut Vec<Mask>) {
        out.clear();
        out.resize_with(self.class_in.len(), || Mask::new(image.width, image.height));
        let rows = image.row_refs();
        let mut masks: Vec<&mut [u8]> = out.iter_mut().map(|m| m.data.as_mut_slice()).collect();
        let image = RgbRows { width: image.width as usize, first: 0, rows: &rows };
        self.classify_rows(image, spans, 0..rows.len(), &mut masks);
    }

    /// Sets the masks' bytes of the pixels of `spans` in `rows` that are in each class (255) and
    /// leaves the others: `out` holds each class's mask from `rows.start`, cleared beforehand,
    /// and `image` holds at least those rows.
    pub fn classify_rows(&self, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
        match &self.small {
            Some(SmallTables { ranges: Some(ranges), .. }) => ranges.classify(image, spans, rows, out),
            Some(small) => classify_small(small, image, spans, rows, out),
            None => self.classify_general(image, spans, rows, out),
        }
    }

    fn classify_general(&self, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
        let w = image.width;
        for y in rows.clone() {
            let row = image.row(y);
            let base = (y - rows.start) * w;
            for &(x0, x1) in spans.row(y) {
                let (x0, x1) = (x0 as usize, x1 as usize);
                for (i, p) in row[x0 * 3..x1 * 3].chunks_exact(3).enumerate() {
                    let mut rest = self.classes_of([p[0], p[1], p[2]]);
                    while rest != 0 {
                        let k = rest.trailing_zeros() as usize;
                        out[k][base + x0 + i] = 255;
                        rest &= rest - 1;
                    }
                }
            }
        }
    }
}

/// The common case, at most 8 boxes (RGB boxes plus one bounding box per cube class): byte
/// tables, and one lookup from the set of boxes a pixel is in to its classes (includes and
/// excludes resolved in advance); cube classes are then read from the cube.
#[derive(Debug, Clone)]
struct SmallTables {
    channel: [[u8; 256]; 3],
    classes_of_boxes: [u16; 256],
    cube: Option<std::sync::Arc<Vec<u16>>>,
    /// Box bits that stand for cube classes' bounding boxes.
    cube_pre: u8,
    /// The boxes as byte ranges when every class is RGB boxes: the vectorised path.
    ranges: Option<super::box_ranges::BoxRanges>,
}

impl SmallTables {
    fn new(channel: &[[u32; 256]; 3], class_in: &[u32], class_ex: &[u32]) -> Self {
        let mut small = [[0u8; 256]; 3];
        for (s, c) in small.iter_mut().zip(channel) {
            for (d, &v) in s.iter_mut().zip(c) {
                *d = v as u8;
            }
        }
        let mut classes_of_boxes = [0u16; 256];
        for (boxes, classes) in classes_of_boxes.iter_mut().enumerate() {
            for (k, (&inc, &exc)) in class_in.iter().zip(class_ex).enumerate() {
                let b = boxes as u32;
                if b & inc != 0 && b & exc == 0 {
                    *classes |= 1 << k;
                }
            }
        }
        let ranges = super::box_ranges::BoxRanges::from_tables(&small, class_in, class_ex);
        Self { channel: small, classes_of_boxes, cube: None, cube_pre: 0, ranges }
    }
}

fn classify_small(t: &SmallTables, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
    let [tr, tg, tb] = &t.channel;
    let w = image.width;
    for y in rows.clone() {
        let row = image.row(y);
        for &(x0, x1) in spans.row(y) {
            let (x0, x1) = (x0 as usize, x1 as usize);
            let base = (y - rows.start) * w + x0;
            for (i, p) in row[x0 * 3..x1 * 3].chunks_exact(3).enumerate() {
                let boxes = tr[p[0] as usize] & tg[p[1] as usize] & tb[p[2] as usize];
                // Most pixels (grass) are in no box: one test and on.
                if boxes == 0 {
                    continue;
                }
                let mut rest = t.classes_of_boxes[boxes as usize];
                if boxes & t.cube_pre != 0
                    && let Some(cube) = &t.cube
                {
                    rest |= cube[cube_index(p[0], p[1], p[2])];
                }
                while rest != 0 {
                    let k = rest.trailing_zeros() as usize;
                    if let Some(px) = out.get_mut(k).and_then(|m| m.get_mut(base + i)) {
                        *px = 255;
                    }
                    rest &= rest - 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_box(space: ColourSpace) -> impl Strategy<Value = ColourBox> {
        let [r0, r1, r2] = space.ranges();
        let ch = |(lo, hi): (f64, f64)| (lo..hi, lo..hi).prop_map(|(a, b)| (a.min(b), a.max(b)));
        (ch(r0), ch(r1), ch(r2)).prop_map(|(a, b, c)| ColourBox { min: [a.0, b.0, c.0], max: [a.1, b.1, c.1] })
    }

    fn arb_class() -> impl Strategy<Value = ClassDef> {
        prop_oneof![Just(ColourSpace::Rgb), Just(ColourSpace::Hsv), Just(ColourSpace::Yuv), Just(ColourSpace::Lab)]
            .prop_flat_map(|space| {
                (
                    proptest::collection::vec(arb_box(space), 1..4),
                    proptest::collection::vec(arb_box(space), 0..2),
                    proptest::collection::vec(any::<[u8; 3]>(), 0..3),
                    1.0f64..60.0,
                )
                    .prop_map(move |(boxes, exclude, samples, sample_radius)| ClassDef {
                        name: "c".into(),
                        space,
                        boxes,
                        exclude,
                        samples,
                        sample_radius,
                    })
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The compiled table equals the direct definition at the cube's cell corners (colours
        /// whose channels are multiples of 2), in all spaces: each case checks one of the 27
        /// interleaved thirds-per-channel of the corners, chosen by `phase`, so the cases
        /// together cover all of them.
        #[test]
        fn table_equals_direct_definition_at_the_cubes_cell_corners(
            classes in proptest::collection::vec(arb_class(), 1..5),
            phase in [0u8..3, 0u8..3, 0u8..3],
        ) {
            let table = ClassTable::compile(&classes).unwrap();
            let corners = |c: usize| (2 * phase[c]..=254u8).step_by(6);
            for r in corners(0) {
                for g in corners(1) {
                    for b in corners(2) {
                        let got = table.classes_of([r, g, b]);
                        for (k, c) in classes.iter().enumerate() {
                            prop_assert_eq!(got >> k & 1 == 1, c.contains([r, g, b]), "class {} ({:?}) at {:?}", k, c.space, [r, g, b]);
                        }
                    }
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// A table compiled reusing a previous one's unchanged classes equals a fresh compile,
        /// whichever class was edited, removed, inserted or moved.
        #[test]
        fn reusing_unchanged_classes_equals_a_fresh_compile(
            before in proptest::collection::vec(arb_class(), 1..4),
            edited in arb_class(),
            at in 0usize..4,
            op in 0u8..4,
        ) {
            let old = ClassTable::compile(&before).unwrap();
            let mut after = before.clone();
            let at = at % after.len();
            match op {
                0 => after[at] = edited,
                1 => { after.remove(at); }
                2 => after.insert(at, edited),
                _ => {
                    let last = after.len() - 1;
                    after.swap(at, last);
                }
            }
            let reused = ClassTable::compile_reusing(&after, Some((&old, &before))).unwrap();
            let fresh = ClassTable::compile(&after).unwrap();
            for r in (0..=255u8).step_by(5) {
                for g in (0..=255u8).step_by(5) {
                    for b in (0..=255u8).step_by(5) {
                        prop_assert_eq!(reused.classes_of([r, g, b]), fresh.classes_of([r, g, b]), "at {:?}", [r, g, b]);
                    }
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// `classify` (byte-table fast path or general path) writes exactly the pixels whose
        /// colour `classes_of` puts in each class.
        #[test]
        fn classify_matches_classes_of(classes in proptest::collection::vec(arb_class(), 1..4), seed in any::<u32>()) {
            let table = ClassTable::compile(&classes).unwrap();
            let (w, h) = (37u32, 23u32);
            let mut s = seed | 1;
            let data = (0..w * h * 3).map(|_| { s ^= s << 13; s ^= s >> 17; s ^= s << 5; (s >> 24) as u8 }).collect();
            let img = RgbImage::from_raw(w, h, data).unwrap();
            let spans = RowSpans::annulus(w, h, [18.0, 11.0], 14.0, 3.0);
            let out = classified_as_classes_of(&table, &img, &spans)?;
            // In two bands of rows, each written from its first row: the same masks, byte for byte.
            let rows = img.row_refs();
            for cut in [0, 1, 11, 22, 23] {
                let mut split: Vec<Mask> = out.iter().map(|_| Mask::new(w, h)).collect();
                let mut tops = Vec::new();
                let mut bottoms = Vec::new();
                for m in &mut split {
                    let (t, b) = m.data.split_at_mut(cut * w as usize);
                    tops.push(t);
                    bottoms.push(b);
                }
                let image = RgbRows { width: w as usize, first: 0, rows: &rows };
                table.classify_rows(image, &spans, 0..cut, &mut tops);
                let lower = RgbRows { width: w as usize, first: cut, rows: &rows[cut..] };
                table.classify_rows(lower, &spans, cut..h as usize, &mut bottoms);
                prop_assert_eq!(&split, &out, "cut at {}", cut);
            }
        }
    }

    /// RGB classes are exact on every colour, not only the cube: exhaustive over all 16.7 M.
    /// Classifies `img` with `table` and checks every mask byte against `classes_of` (nothing
    /// outside the spans); returns the masks.
    fn classified_as_classes_of(
        table: &ClassTable,
        img: &RgbImage,
        spans: &RowSpans,
    ) -> Result<Vec<Mask>, TestCaseError> {
        let mut out = Vec::new();
        table.classify(img, spans, &mut out);
        for y in 0..img.height {
            for x in 0..img.width {
                let inside = spans.row(y as usize).iter().any(|&(a, b)| x >= a && x < b);
                let bits = if inside { table.classes_of(img.pixel(x, y)) } else { 0 };
                for (k, m) in out.iter().enumerate() {
                    let at = (y * img.width + x) as usize;
                    prop_assert_eq!(m.data[at] != 0, bits >> k & 1 == 1, "class {} at {},{}", k, x, y);
                }
            }
        }
        Ok(out)
    }

    fn arb_rgb_class() -> impl Strategy<Value = ClassDef> {
        (
            proptest::collection::vec(arb_box(ColourSpace::Rgb), 1..4),
            proptest::collection::vec(arb_box(ColourSpace::Rgb), 0..2),
        )
            .prop_map(|(boxes, exclude)| ClassDef {
                name: "c".into(),
                space: ColourSpace::Rgb,
                boxes,
                exclude,
                samples: Vec::new(),
                sample_radius: 0.0,
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// RGB classes take the vectorised box ranges, which write exactly the pixels the byte
        /// tables (`classes_of`) put in each class: 32-pixel runs and the ragged ends of spans
        /// (two classes of at most four boxes each: the 8 box bits of the fast path).
        #[test]
        fn box_ranges_match_the_byte_tables(classes in proptest::collection::vec(arb_rgb_class(), 1..3), seed in any::<u32>()) {
            let table = ClassTable::compile(&classes).unwrap();
            prop_assert!(table.small.as_ref().is_some_and(|s| s.ranges.is_some()), "RGB boxes take the ranges");
            let (w, h) = (203u32, 29u32);
            let mut s = seed | 1;
            // Colours near the boxes' corners as well as anywhere, so both sides of each edge are seen.
            let corners: Vec<u8> = classes.iter().flat_map(|c| c.boxes.iter().chain(&c.exclude)).flat_map(|b| {
                b.min.iter().chain(&b.max).flat_map(|&v| [v.floor() as u8, v.ceil().min(255.0) as u8, (v as u8).saturating_add(1)])
            }).collect();
            let data = (0..w * h * 3).map(|_| {
                s ^= s << 13; s ^= s >> 17; s ^= s << 5;
                if s % 3 == 0 { corners[(s as usize >> 8) % corners.len()] } else { (s >> 24) as u8 }
            }).collect();
            let img = RgbImage::from_raw(w, h, data).unwrap();
            let spans = RowSpans::annulus(w, h, [101.0, 14.0], 140.0, 9.0);
            classified_as_classes_of(&table, &img, &spans)?;
        }
    }

    #[test]
    fn rgb_classes_are_exact_everywhere() {
        let classes = vec![
            ClassDef {
                name: "a".into(),
                space: ColourSpace::Rgb,
                boxes: vec![ColourBox::rgb([10, 20, 30], [200, 100, 255])],
                exclude: vec![ColourBox::rgb([50, 50, 50], [60, 60, 60])],
                samples: vec![],
                sample_radius: 0.0,
            },
            ClassDef {
                name: "b".into(),
                space: ColourSpace::Rgb,
                boxes: vec![ColourBox::rgb([0, 0, 0], [0, 0, 0]), ColourBox::rgb([254, 254, 254], [255, 255, 255])],
                exclude: vec![],
                samples: vec![],
                sample_radius: 0.0,
            },
        ];
        let table = ClassTable::compile(&classes).unwrap();
        for r in 0..=255u8 {
            for g in 0..=255u8 {
                for b in 0..=255u8 {
                    let got = table.classes_of([r, g, b]);
                    assert_eq!(got & 1 == 1, classes[0].contains([r, g, b]));
                    assert_eq!(got >> 1 & 1 == 1, classes[1].contains([r, g, b]));
                }
            }
        }
    }

    #[test]
    fn hsv_hue_wraps_through_red() {
        let red = ClassDef {
            name: "red".into(),
            space: ColourSpace::Hsv,
            boxes: vec![ColourBox { min: [340.0, 50.0, 30.0], max: [20.0, 100.0, 100.0] }],
            exclude: vec![],
            samples: vec![],
            sample_radius: 0.0,
        };
        let table = ClassTable::compile(std::slice::from_ref(&red)).unwrap();
        assert_eq!(table.classes_of([250, 20, 30]), 1, "hue ~357");
        assert_eq!(table.classes_of([250, 60, 20]), 1, "hue ~9");
        assert_eq!(table.classes_of([20, 250, 30]), 0, "green");
    }

    #[test]
    fn inverted_box_names_the_class() {
        let bad = ClassDef {
            name: "ball".into(),
            space: ColourSpace::Rgb,
            boxes: vec![ColourBox::rgb([10, 0, 0], [5, 255, 255])],
            exclude: vec![],
            samples: vec![],
            sample_radius: 0.0,
        };
        let err = ClassTable::compile(&[bad]).unwrap_err();
        assert!(err.to_string().contains("class `ball` box 0"), "{err}");
    }

    #[test]
    fn too_many_boxes_is_an_error() {
        let c = ClassDef {
            name: "x".into(),
            space: ColourSpace::Rgb,
            boxes: vec![ColourBox::rgb([0; 3], [1; 3]); 33],
            exclude: vec![],
            samples: vec![],
            sample_radius: 0.0,
        };
        assert_eq!(ClassTable::compile(&[c]).unwrap_err(), ClassifyError::TooManyBoxes(33));
    }

    #[test]
    fn classify_respects_spans() {
        let mut img = RgbImage::new(4, 2);
        img.data.fill(200);
        let c = ClassDef {
            name: "white".into(),
            space: ColourSpace::Rgb,
            boxes: vec![ColourBox::rgb([100; 3], [255; 3])],
            exclude: vec![],
            samples: vec![],
            sample_radius: 0.0,
        };
        let table = ClassTable::compile(&[c]).unwrap();
        let spans = RowSpans::from_fn(4, 2, |_, y| if y == 0 { vec![(1, 3)] } else { vec![] });
        let mut out = Vec::new();
        table.classify(&img, &spans, &mut out);
        assert_eq!(out[0].data, vec![0, 255, 255, 0, 0, 0, 0, 0]);
    }
}

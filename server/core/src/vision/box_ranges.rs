//! The vectorised classifier for the usual config: classes made of RGB boxes only. Each box is a
//! byte range per channel, so 32 pixels at a time are tested against every box with byte
//! compares, and each class's mask bytes are written from the boxes' bits with no branch and
//! no table lookup. The byte tables stay the oracle: the ranges are read off them, and a table
//! that is not an interval per channel (a cube class's) keeps the table path.

use std::ops::Range;

use crate::frame::RgbRows;
use crate::vision::preprocess::RowSpans;

const LANES: usize = 32;

/// Every box as an inclusive byte range per channel, and each class as the boxes it includes and
/// excludes: a pixel is in class `k` when it is in one of `include` and none of `exclude`.
#[derive(Debug, Clone)]
pub struct BoxRanges {
    /// Per box bit: `[lo, hi]` of R, G and B (`lo > hi`: the box holds nothing).
    boxes: Vec<[[u8; 2]; 3]>,
    /// Per class: (include bits, exclude bits).
    classes: Vec<(u8, u8)>,
}

impl BoxRanges {
    /// The ranges of `channel`'s box bits (8 at most) when each is an interval of every channel;
    /// `None` otherwise.
    pub fn from_tables(channel: &[[u8; 256]; 3], class_in: &[u32], class_ex: &[u32]) -> Option<Self> {
        let used = class_in.iter().chain(class_ex).fold(0u32, |a, &b| a | b);
        if used > 0xFF || class_in.len() > 16 {
            return None;
        }
        let count = 32 - used.leading_zeros() as usize;
        let mut boxes = Vec::with_capacity(count);
        for bit in 0..count {
            let mut ranges = [[1u8, 0u8]; 3];
            for (c, table) in channel.iter().enumerate() {
                let inside: Vec<usize> = (0..256).filter(|&v| table[v] >> bit & 1 == 1).collect();
                if let (Some(&lo), Some(&hi)) = (inside.first(), inside.last()) {
                    if hi - lo + 1 != inside.len() {
                        return None;
                    }
                    ranges[c] = [lo as u8, hi as u8];
                } else {
                    // A channel with no value in the box: the box holds nothing.
                    ranges = [[1, 0]; 3];
                    break;
                }
            }
            boxes.push(ranges);
        }
        let classes = class_in.iter().zip(class_ex).map(|(&i, &e)| (i as u8, e as u8)).collect();
        Some(BoxRanges { boxes, classes })
    }

    /// Writes the masks' bytes (255 in a class, 0 not) for the pixels of `spans` in `rows`; `out`
    /// holds each class's mask from `rows.start`.
    pub fn classify(&self, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            #[allow(unsafe_code)]
            // SAFETY: `classify_avx2` needs only AVX2, which this CPU was just seen to have.
            return unsafe { self.classify_avx2(image, spans, rows, out) };
        }
        self.classify_body(image, spans, rows, out);
    }

    /// Compiled for AVX2: 32 byte lanes an instruction instead of SSE2's 16.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn classify_avx2(&self, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
        self.classify_body(image, spans, rows, out);
    }

    #[inline(always)]
    fn classify_body(&self, image: RgbRows<'_>, spans: &RowSpans, rows: Range<usize>, out: &mut [&mut [u8]]) {
        let w = image.width;
        for y in rows.clone() {
            let row = image.row(y);
            for &(x0, x1) in spans.row(y) {
                let (x0, x1) = (x0 as usize, x1 as usize);
                let base = (y - rows.start) * w + x0;
                let pixels = &row[x0 * 3..x1 * 3];
                let n = x1 - x0;
                if n < LANES {
                    for i in 0..n {
                        self.lanes::<1>(&pixels[i * 3..i * 3 + 3], out, base + i);
                    }
                    continue;
                }
                let mut at = 0;
                while at + LANES <= n {
                    self.lanes::<LANES>(&pixels[at * 3..(at + LANES) * 3], out, base + at);
                    at += LANES;
                }
                // The ragged end as one more run, overlapping the last: its pixels come out the
                // same twice.
                if at < n {
                    let last = n - LANES;
                    self.lanes::<LANES>(&pixels[last * 3..n * 3], out, base + last);
                }
            }
        }
    }

    /// `N` pixels from `pixels` (RGB) into every class's mask at `at`.
    #[inline(always)]
    fn lanes<const N: usize>(&self, pixels: &[u8], out: &mut [&mut [u8]], at: usize) {
        let (mut r, mut g, mut b) = ([0u8; N], [0u8; N], [0u8; N]);
        for j in 0..N {
            r[j] = pixels[3 * j];
            g[j] = pixels[3 * j + 1];
            b[j] = pixels[3 * j + 2];
        }
        let mut bits = [0u8; N];
        for (bit, [rr, gg, bb]) in self.boxes.iter().enumerate() {
            for j in 0..N {
                let inside = (r[j] >= rr[0])
                    & (r[j] <= rr[1])
                    & (g[j] >= gg[0])
                    & (g[j] <= gg[1])
                    & (b[j] >= bb[0])
                    & (b[j] <= bb[1]);
                bits[j] |= u8::from(inside).wrapping_neg() & (1 << bit);
            }
        }
        for (mask, &(include, exclude)) in out.iter_mut().zip(&self.classes) {
            let Some(dst) = mask.get_mut(at..at + N) else { continue };
            for j in 0..N {
                let yes = (bits[j] & include != 0) & (bits[j] & exclude == 0);
                dst[j] = u8::from(yes).wrapping_neg();
            }
        }
    }
}

//! The floor as a mip-mapped colour texture: grass, anti-aliased lines, wear and marks.
//!
//! Near the robot one centimetre spans about 8 pixels, at the mirror edge one pixel spans 3-4 cm,
//! so each pixel's ray picks the mip level matching its footprint (precomputed once): thin far
//! lines fade as a camera's optics would blur them instead of flickering.

use super::scene::{TapeSpec, Wear};
use crate::Rng;
use omicam_core::field::{FieldModel, Primitive};

struct Level {
    w: usize,
    h: usize,
    k: f32,
    /// Row-major texels (for building and downsampling).
    data: Vec<[u8; 4]>,
    /// The same texels in 4x4 tiles of one cache line each: a ray's walk across the texture
    /// in any direction then reuses each line it loads (row-major, a walk down a column
    /// missed the cache on every pixel and cost 3x the whole floor pass).
    tiles: Vec<[u8; 4]>,
    tiles_w: usize,
}

impl Level {
    fn new(w: usize, h: usize, k: f32, data: Vec<[u8; 4]>) -> Self {
        let tiles_w = w.div_ceil(4);
        let tiles_h = h.div_ceil(4);
        let mut tiles = vec![[0u8; 4]; tiles_w * tiles_h * 16];
        for j in 0..h {
            for i in 0..w {
                tiles[tile_index(tiles_w, i, j)] = data[j * w + i];
            }
        }
        Level { w, h, k, data, tiles, tiles_w }
    }
}

#[inline]
fn tile_index(tiles_w: usize, i: usize, j: usize) -> usize {
    (((j >> 2) * tiles_w + (i >> 2)) << 4) + ((j & 3) << 2) + (i & 3)
}

/// The floor texture of a field.
pub struct FloorTexture {
    levels: Vec<Level>,
    half: [f32; 2],
    k0: f64,
}

/// Texels per cm for a board: 4 on RoboCupJunior boards, fewer on large fields to bound memory.
fn texels_per_cm(board: [f64; 2]) -> f64 {
    let area = board[0] * board[1];
    let mut k = 4.0;
    while k > 0.125 && area * k * k > 3.0e6 {
        k /= 2.0;
    }
    k
}

impl FloorTexture {
    /// Rasterises a field's floor with the given wear and calibration tape; `seed` places wear
    /// and marks.
    pub fn build(field: &FieldModel, wear: &Wear, tape: Option<&TapeSpec>, seed: u64) -> Self {
        let k = texels_per_cm(field.board_cm);
        let [hx, hy] = field.half_board();
        let w = (field.board_cm[0] * k).ceil() as usize;
        let h = (field.board_cm[1] * k).ceil() as usize;
        // Paint coverage per texel, 0..1.
        let mut cover = vec![0f32; w * h];
        let prims = field.primitives();
        let texel_half_diag = std::f64::consts::SQRT_2 / (2.0 * k);
        for p in &prims {
            let hw = p.half_width(field.line_width_cm);
            rasterise(&mut cover, w, h, k, [hx, hy], p.bounds(), hw + texel_half_diag, |q| {
                let d = p.nearest(q).0;
                if d <= hw - texel_half_diag {
                    1.0
                } else if d >= hw + texel_half_diag {
                    0.0
                } else {
                    // Edge texel: 4x4 supersampling.
                    let mut n = 0;
                    for sy in 0..4 {
                        for sx in 0..4 {
                            let o = [(f64::from(sx) - 1.5) / (4.0 * k), (f64::from(sy) - 1.5) / (4.0 * k)];
                            if p.nearest([q[0] + o[0], q[1] + o[1]]).0 <= hw {
                                n += 1;
                            }
                        }
                    }
                    n as f32 / 16.0
                }
            });
        }
        if wear.line_wear > 0.0 {
            apply_wear(&mut cover, w, h, k, wear.line_wear, seed);
        }
        let grass = field.colours.grass.map(f32::from);
        let line = field.colours.line.map(f32::from);
        let mut data: Vec<[u8; 4]> = cover
            .iter()
            .map(|&c| {
                let m = |i: usize| (grass[i] + (line[i] - grass[i]) * c).round() as u8;
                [m(0), m(1), m(2), 255]
            })
            .collect();
        if wear.marks > 0 {
            paint_marks(&mut data, w, h, k, [hx, hy], &prims, field.line_width_cm, wear, seed);
        }
        if let Some(t) = tape {
            paint_tape(&mut data, w, h, k, [hx, hy], t);
        }
        let mut levels = vec![Level::new(w, h, k as f32, data)];
        while levels.len() < 8 {
            let prev = &levels[levels.len() - 1];
            if prev.w < 32 || prev.h < 32 {
                break;
            }
            levels.push(downsample(prev));
        }
        FloorTexture { levels, half: [hx as f32, hy as f32], k0: k }
    }

    /// Texels per cm at full resolution.
    pub fn texels_per_cm(&self) -> f64 {
        self.k0
    }

    /// Number of mip levels.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// One mip level, for loops that sample it many times.
    pub fn level(&self, level: u8) -> LevelView<'_> {
        let l = &self.levels[(level as usize).min(self.levels.len() - 1)];
        LevelView { tiles: &l.tiles, tiles_w: l.tiles_w, w1: l.w - 1, h1: l.h - 1, k: l.k, half: self.half }
    }

    /// Colour at a field point (which must lie on the board) from mip `level`.
    #[inline]
    pub fn sample(&self, level: u8, x: f32, y: f32) -> [u8; 4] {
        let l = &self.levels[(level as usize).min(self.levels.len() - 1)];
        let i = (((x + self.half[0]) * l.k) as usize).min(l.w - 1);
        let j = (((self.half[1] - y) * l.k) as usize).min(l.h - 1);
        l.tiles[tile_index(l.tiles_w, i, j)]
    }
}

/// A borrowed mip level with its parameters at hand.
pub struct LevelView<'a> {
    tiles: &'a [[u8; 4]],
    tiles_w: usize,
    w1: usize,
    h1: usize,
    k: f32,
    half: [f32; 2],
}

impl LevelView<'_> {
    /// Texels per cm, tiles per row, largest column and row (as f32), board half size.
    pub fn params(&self) -> (f32, u32, f32, f32, [f32; 2]) {
        (self.k, self.tiles_w as u32, self.w1 as f32, self.h1 as f32, self.half)
    }

    /// The texel at a tiled index (as the floor loop computes it).
    #[inline]
    pub fn texel(&self, index: u32) -> [u8; 4] {
        self.tiles[index as usize]
    }

    /// Colour at a field point on the board.
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> [u8; 4] {
        let i = (((x + self.half[0]) * self.k) as usize).min(self.w1);
        let j = (((self.half[1] - y) * self.k) as usize).min(self.h1);
        self.tiles[tile_index(self.tiles_w, i, j)]
    }
}

#[allow(clippy::too_many_arguments)]
fn rasterise(
    cover: &mut [f32],
    w: usize,
    h: usize,
    k: f64,
    half: [f64; 2],
    bounds: [f64; 4],
    pad: f64,
    mut f: impl FnMut([f64; 2]) -> f32,
) {
    let i0 = (((bounds[0] - pad + half[0]) * k).floor().max(0.0)) as usize;
    let i1 = ((((bounds[2] + pad + half[0]) * k).ceil()).max(0.0) as usize).min(w);
    let j0 = (((half[1] - bounds[3] - pad) * k).floor().max(0.0)) as usize;
    let j1 = ((((half[1] - bounds[1] + pad) * k).ceil()).max(0.0) as usize).min(h);
    for j in j0..j1 {
        let y = half[1] - (j as f64 + 0.5) / k;
        for i in i0..i1 {
            let x = (i as f64 + 0.5) / k - half[0];
            let c = f([x, y]);
            let v = &mut cover[j * w + i];
            *v = v.max(c);
        }
    }
}

/// Worn patches: smooth value noise on a 4 cm lattice, thresholded so about `fraction` of the
/// paint is gone (partly: worn paint keeps a trace).
fn apply_wear(cover: &mut [f32], w: usize, h: usize, k: f64, fraction: f64, seed: u64) {
    let cell = 4.0 * k;
    let gw = (w as f64 / cell).ceil() as usize + 2;
    let gh = (h as f64 / cell).ceil() as usize + 2;
    let mut rng = Rng::new(seed, 0x3EA2);
    let lattice: Vec<f32> = (0..gw * gh).map(|_| rng.uniform() as f32).collect();
    let threshold = fraction as f32;
    for j in 0..h {
        let gy = j as f64 / cell;
        let (y0, ty) = (gy as usize, (gy.fract()) as f32);
        for i in 0..w {
            let c = &mut cover[j * w + i];
            if *c == 0.0 {
                continue;
            }
            let gx = i as f64 / cell;
            let (x0, tx) = (gx as usize, (gx.fract()) as f32);
            let v = |x: usize, y: usize| lattice[y * gw + x];
            let a = v(x0, y0) + (v(x0 + 1, y0) - v(x0, y0)) * tx;
            let b = v(x0, y0 + 1) + (v(x0 + 1, y0 + 1) - v(x0, y0 + 1)) * tx;
            let n = a + (b - a) * ty;
            if n < threshold {
                *c *= 0.25;
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn paint_marks(
    data: &mut [[u8; 4]],
    w: usize,
    h: usize,
    k: f64,
    half: [f64; 2],
    prims: &[Primitive],
    line_width: f64,
    wear: &Wear,
    seed: u64,
) {
    let lines: Vec<&Primitive> = prims.iter().filter(|p| !matches!(p, Primitive::Point { .. })).collect();
    if lines.is_empty() {
        return;
    }
    let mut rng = Rng::new(seed, 0x3A2C);
    let rgb = wear.mark_rgb;
    for _ in 0..wear.marks {
        let p = lines[(rng.uniform() * lines.len() as f64) as usize % lines.len()];
        let t = rng.uniform();
        // A point on the line and its tangent.
        let (q, tangent) = match *p {
            Primitive::Segment { a, b } => {
                let d = [b[0] - a[0], b[1] - a[1]];
                let n = d[0].hypot(d[1]).max(1e-9);
                ([a[0] + t * d[0], a[1] + t * d[1]], [d[0] / n, d[1] / n])
            }
            Primitive::Arc { c, r, start, sweep } => {
                let ang = start + t * sweep;
                ([c[0] + r * ang.cos(), c[1] + r * ang.sin()], [-ang.sin(), ang.cos()])
            }
            Primitive::Point { .. } => continue,
        };
        let len = rng.range(8.0, 25.0);
        let width = rng.range(1.5, 3.0).max(line_width);
        // Marker strokes wander a little off the line.
        let off = rng.range(-1.0, 1.0);
        let centre = [q[0] - tangent[1] * off, q[1] + tangent[0] * off];
        let (hl, hw) = (len / 2.0, width / 2.0);
        let r = hl + hw;
        let i0 = (((centre[0] - r + half[0]) * k).floor().max(0.0)) as usize;
        let i1 = ((((centre[0] + r + half[0]) * k).ceil()).max(0.0) as usize).min(w);
        let j0 = (((half[1] - centre[1] - r) * k).floor().max(0.0)) as usize;
        let j1 = ((((half[1] - centre[1] + r) * k).ceil()).max(0.0) as usize).min(h);
        for j in j0..j1 {
            let y = half[1] - (j as f64 + 0.5) / k;
            for i in i0..i1 {
                let x = (i as f64 + 0.5) / k - half[0];
                let (dx, dy) = (x - centre[0], y - centre[1]);
                let along = dx * tangent[0] + dy * tangent[1];
                let across = -dx * tangent[1] + dy * tangent[0];
                if along.abs() <= hl && across.abs() <= hw {
                    data[j * w + i] = [rgb[0], rgb[1], rgb[2], 255];
                }
            }
        }
    }
}

/// Tape strips with anti-aliased edges (4x4 supersampled coverage), over whatever is below.
fn paint_tape(data: &mut [[u8; 4]], w: usize, h: usize, k: f64, half: [f64; 2], tape: &TapeSpec) {
    let (s, c) = tape.direction_deg.to_radians().sin_cos();
    let (hw, hl) = (tape.width_cm / 2.0, tape.length_cm / 2.0);
    let inside = |x: f64, y: f64, centre: [f64; 2]| {
        let (dx, dy) = (x - centre[0], y - centre[1]);
        (dx * c + dy * s).abs() <= hw && (-dx * s + dy * c).abs() <= hl
    };
    let rgb = tape.rgb.map(f32::from);
    for centre in tape.centres() {
        let r = hw.hypot(hl) + 1.0 / k;
        let i0 = (((centre[0] - r + half[0]) * k).floor().max(0.0)) as usize;
        let i1 = ((((centre[0] + r + half[0]) * k).ceil()).max(0.0) as usize).min(w);
        let j0 = (((half[1] - centre[1] - r) * k).floor().max(0.0)) as usize;
        let j1 = ((((half[1] - centre[1] + r) * k).ceil()).max(0.0) as usize).min(h);
        for j in j0..j1 {
            for i in i0..i1 {
                let mut n = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let x = (i as f64 + (f64::from(sx) + 0.5) / 4.0) / k - half[0];
                        let y = half[1] - (j as f64 + (f64::from(sy) + 0.5) / 4.0) / k;
                        if inside(x, y, centre) {
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    let a = n as f32 / 16.0;
                    let t = &mut data[j * w + i];
                    for ch in 0..3 {
                        t[ch] = (f32::from(t[ch]) * (1.0 - a) + rgb[ch] * a).round() as u8;
                    }
                }
            }
        }
    }
}

fn downsample(l: &Level) -> Level {
    let (w, h) = (l.w / 2, l.h / 2);
    let mut data = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let mut acc = [0u32; 4];
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let t = l.data[(2 * j + dy) * l.w + 2 * i + dx];
                for c in 0..4 {
                    acc[c] += u32::from(t[c]);
                }
            }
            data.push(acc.map(|v| ((v + 2) / 4) as u8));
        }
    }
    Level::new(w, h, l.k / 2.0, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_painted_where_the_field_says() {
        let f = FieldModel::preset("international").unwrap();
        let t = FloorTexture::build(&f, &Wear::default(), None, 0);
        assert_eq!(t.texels_per_cm(), 4.0);
        let line = t.sample(0, 96.5, 0.0);
        let grass = t.sample(0, 90.0, 0.0);
        assert_eq!(&line[..3], &f.colours.line[..]);
        assert_eq!(&grass[..3], &f.colours.grass[..]);
        assert!(t.levels() >= 5);
        // Large fields use coarser texels instead of gigabytes.
        let msl = FieldModel::preset("msl").unwrap();
        assert!(texels_per_cm(msl.board_cm) <= 0.5);
    }

    #[test]
    fn wear_and_marks_change_the_lines_only() {
        let f = FieldModel::preset("international").unwrap();
        let clean = FloorTexture::build(&f, &Wear::default(), None, 5);
        let worn = FloorTexture::build(&f, &Wear { line_wear: 0.3, ..Wear::default() }, None, 5);
        let marked = FloorTexture::build(&f, &Wear { marks: 10, ..Wear::default() }, None, 5);
        let dark = marked.levels[0].data.iter().filter(|t| t[0] < 30 && t[1] < 30).count();
        assert!(dark > 500, "{dark} mark texels");
        let (mut changed, mut changed_off_line) = (0, 0);
        let l0 = (&clean.levels[0], &worn.levels[0]);
        for (idx, (a, b)) in l0.0.data.iter().zip(&l0.1.data).enumerate() {
            if a != b {
                changed += 1;
                let (i, j) = (idx % l0.0.w, idx / l0.0.w);
                let p = [(i as f64 + 0.5) / 4.0 - 121.5, 91.0 - (j as f64 + 0.5) / 4.0];
                if f.nearest_line(p).0 > 10.0 {
                    changed_off_line += 1;
                }
            }
        }
        assert!(changed > 1000, "{changed}");
        assert_eq!(changed_off_line, 0, "wear only takes paint off lines");
    }
}

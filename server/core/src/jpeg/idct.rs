//! The inverse DCT of one 8x8 block to samples: the integer algorithm of libjpeg's `jidctint`
//! as stb_image and zune-jpeg write it (12-bit constants). Each pass is a loop over the eight
//! columns (then rows) doing the same scalar steps, the form the compiler vectorises (checked in
//! the assembly: eight-lane multiplies under AVX2). Arithmetic wraps, so a crafted stream
//! decodes to noise, never to a panic.

const fn f2f(x: f64) -> i32 {
    (x * 4096.0 + 0.5) as i32
}

/// One pass: the 1-D transform down each of the 8 lanes (columns of `input`), written as a
/// loop over lanes so it vectorises. `LOW`: inputs 4 to 7 are known zero, and their terms fold
/// away.
#[inline(always)]
fn pass<const LOW: bool>(input: &[[i32; 8]; 8], output: &mut [[i32; 8]; 8], bias: i32, shift: u32) {
    for i in 0..8 {
        let s = |k: usize| if LOW && k >= 4 { 0 } else { input[k][i] };
        let p1 = (s(2).wrapping_add(s(6))).wrapping_mul(f2f(0.541_196_1));
        let t2 = p1.wrapping_add(s(6).wrapping_mul(f2f(-1.847_759_065)));
        let t3 = p1.wrapping_add(s(2).wrapping_mul(f2f(0.765_366_865)));
        let t0 = (s(0).wrapping_add(s(4))).wrapping_mul(4096);
        let t1 = (s(0).wrapping_sub(s(4))).wrapping_mul(4096);
        let x0 = t0.wrapping_add(t3).wrapping_add(bias);
        let x3 = t0.wrapping_sub(t3).wrapping_add(bias);
        let x1 = t1.wrapping_add(t2).wrapping_add(bias);
        let x2 = t1.wrapping_sub(t2).wrapping_add(bias);
        let (o0, o1, o2, o3) = (s(7), s(5), s(3), s(1));
        let p3 = o0.wrapping_add(o2);
        let p4 = o1.wrapping_add(o3);
        let p1 = o0.wrapping_add(o3);
        let p2 = o1.wrapping_add(o2);
        let p5 = p3.wrapping_add(p4).wrapping_mul(f2f(1.175_875_602));
        let t0 = o0.wrapping_mul(f2f(0.298_631_336));
        let t1 = o1.wrapping_mul(f2f(2.053_119_869));
        let t2 = o2.wrapping_mul(f2f(3.072_711_026));
        let t3 = o3.wrapping_mul(f2f(1.501_321_110));
        let p1 = p5.wrapping_add(p1.wrapping_mul(f2f(-0.899_976_223)));
        let p2 = p5.wrapping_add(p2.wrapping_mul(f2f(-2.562_915_447)));
        let p3 = p3.wrapping_mul(f2f(-1.961_570_560));
        let p4 = p4.wrapping_mul(f2f(-0.390_180_644));
        let t3 = t3.wrapping_add(p1).wrapping_add(p4);
        let t2 = t2.wrapping_add(p2).wrapping_add(p3);
        let t1 = t1.wrapping_add(p2).wrapping_add(p4);
        let t0 = t0.wrapping_add(p1).wrapping_add(p3);
        output[0][i] = x0.wrapping_add(t3) >> shift;
        output[7][i] = x0.wrapping_sub(t3) >> shift;
        output[1][i] = x1.wrapping_add(t2) >> shift;
        output[6][i] = x1.wrapping_sub(t2) >> shift;
        output[2][i] = x2.wrapping_add(t1) >> shift;
        output[5][i] = x2.wrapping_sub(t1) >> shift;
        output[3][i] = x3.wrapping_add(t0) >> shift;
        output[4][i] = x3.wrapping_sub(t0) >> shift;
    }
}

#[inline(always)]
fn transpose(m: &[[i32; 8]; 8]) -> [[i32; 8]; 8] {
    let mut out = [[0; 8]; 8];
    for r in 0..8 {
        for c in 0..8 {
            out[c][r] = m[r][c];
        }
    }
    out
}

/// The samples of a block whose only coefficient is its DC (dequantised): the full transform
/// gives this exactly (tested), for a fraction of the work.
#[inline(always)]
pub fn dc_only(dc: i32) -> u8 {
    (dc.wrapping_add(4) >> 3).wrapping_add(128).clamp(0, 255) as u8
}

/// Transforms `coefficients` (natural order, dequantised) to 8 rows of 8 samples at `out`,
/// rows `stride` bytes apart. `low`: only the top-left 4x4 coefficients may be non-zero (the
/// first ten in zig-zag order), the common case, which takes half the arithmetic.
#[inline(always)]
pub fn idct(coefficients: &[i32; 64], out: &mut [u8], stride: usize, low: bool) {
    if low { idct_with::<true>(coefficients, out, stride) } else { idct_with::<false>(coefficients, out, stride) }
}

#[inline(always)]
fn idct_with<const LOW: bool>(coefficients: &[i32; 64], out: &mut [u8], stride: usize) {
    let mut rows = [[0; 8]; 8];
    for (r, row) in rows.iter_mut().enumerate() {
        row.copy_from_slice(&coefficients[r * 8..r * 8 + 8]);
    }
    // Columns first (a pass runs along the outer index), keeping two extra bits; then rows,
    // transposed, with the rounding and the +128 level shift added before the last shift.
    let mut columns = [[0; 8]; 8];
    pass::<LOW>(&rows, &mut columns, 512, 10);
    let mut samples = [[0; 8]; 8];
    // Columns 4 to 7 of a low block transform to zero, so its rows' inputs 4 to 7 are zero too.
    pass::<LOW>(&transpose(&columns), &mut samples, 65536 + (128 << 17), 17);
    let samples = transpose(&samples);
    for (r, row) in samples.iter().enumerate() {
        let o = &mut out[r * stride..r * stride + 8];
        for (dst, &v) in o.iter_mut().zip(row) {
            *dst = v.clamp(0, 255) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The separable transform straight from its definition, in floating point.
    fn reference(c: &[i32; 64]) -> [f64; 64] {
        let mut out = [0.0; 64];
        for y in 0..8 {
            for x in 0..8 {
                let mut sum = 0.0;
                for v in 0..8 {
                    for u in 0..8 {
                        let cu = if u == 0 { std::f64::consts::FRAC_1_SQRT_2 } else { 1.0 };
                        let cv = if v == 0 { std::f64::consts::FRAC_1_SQRT_2 } else { 1.0 };
                        sum += cu
                            * cv
                            * f64::from(c[v * 8 + u])
                            * (((2 * x + 1) as f64 * u as f64 * std::f64::consts::PI) / 16.0).cos()
                            * (((2 * y + 1) as f64 * v as f64 * std::f64::consts::PI) / 16.0).cos();
                    }
                }
                out[y * 8 + x] = sum / 4.0 + 128.0;
            }
        }
        out
    }

    #[test]
    fn the_integer_transform_is_within_one_level_of_the_exact_one() {
        let mut rng = crate::rng::Rng::new(19, 1);
        let mut int = |lo: i32, hi: i32| rng.range(f64::from(lo), f64::from(hi)).floor() as i32;
        for _ in 0..2000 {
            let mut c = [0i32; 64];
            // Camera-like blocks: a DC and a few small AC terms, most of them low frequency.
            c[0] = int(-1000, 1000);
            for _ in 0..int(0, 12) {
                let k = int(1, 64) as usize;
                c[k] = int(-200, 200) / (1 + k as i32 / 8);
            }
            let mut out = [0u8; 64];
            idct(&c, &mut out, 8, false);
            let exact = reference(&c);
            for i in 0..64 {
                let want = exact[i].clamp(0.0, 255.0);
                assert!((f64::from(out[i]) - want).abs() <= 1.0, "sample {i}: {} against {want:.2} for {c:?}", out[i]);
            }
        }
    }

    #[test]
    fn the_low_frequency_transform_is_the_full_one_on_its_blocks() {
        let mut rng = crate::rng::Rng::new(23, 2);
        for _ in 0..5000 {
            let mut c = [0i32; 64];
            for &k in &super::super::header::ZIGZAG[..10] {
                c[k] = (rng.range(-600.0, 600.0) as i32) >> rng.range(0.0, 6.0) as u32;
            }
            let (mut full, mut low) = ([0u8; 64], [0u8; 64]);
            idct(&c, &mut full, 8, false);
            idct(&c, &mut low, 8, true);
            assert_eq!(full, low, "{c:?}");
        }
    }

    #[test]
    fn a_dc_only_block_takes_the_same_value_as_the_full_transform() {
        for dc in -9000..9000 {
            let mut c = [0i32; 64];
            c[0] = dc;
            let mut out = [0u8; 64];
            idct(&c, &mut out, 8, false);
            assert!(out.iter().all(|&v| v == dc_only(dc)), "dc {dc}: {} against {out:?}", dc_only(dc));
        }
    }

    #[test]
    fn extreme_coefficients_wrap_without_panicking() {
        let c = [i32::MAX; 64];
        let mut out = [0u8; 64];
        idct(&c, &mut out, 8, false);
        idct(&c, &mut out, 8, true);
        let c = [i32::MIN; 64];
        idct(&c, &mut out, 8, false);
    }
}

//! Small dense least squares: Householder QR for linear fits and Levenberg-Marquardt for the
//! non-linear ones. Calibration problems have at most a dozen unknowns, so plain `Vec`s do.

/// Least-squares solution of `a x = b` (`a` row-major, `rows` x `cols`, rows >= cols) by
/// Householder QR; `None` if `a` is rank deficient.
///
/// QR works on `a` itself rather than on `a^T a`, so the condition number is not squared: a
/// degree-7 fit on a basis scaled to [-1, 1] keeps about 12 significant digits.
pub fn least_squares(a: &[f64], b: &[f64], rows: usize, cols: usize) -> Option<Vec<f64>> {
    householder(a, b, rows, cols).map(|(x, _)| x)
}

/// Each row's leave-one-out residual of [`least_squares`]: `b_i` less the fit to every other row
/// at row `i`. For a linear fit that is `r_i / (1 - h_ii)`, `h` the hat matrix (its
/// diagonal read off `R`), so one factorisation serves every row instead of one refit each.
/// `None` for a row the others barely determine (`1 - h_ii` below [`LOO_MIN_LEVERAGE_GAP`]):
/// there both `r_i` and `1 - h_ii` are mostly rounding, and the caller refits without it.
pub fn least_squares_loo(a: &[f64], b: &[f64], rows: usize, cols: usize) -> Option<Vec<Option<f64>>> {
    let (x, r) = householder(a, b, rows, cols)?;
    let mut z = vec![0.0; cols];
    let loo = (0..rows)
        .map(|i| {
            let row = &a[i * cols..(i + 1) * cols];
            // R^T z = a_i, then h_ii = |z|^2.
            for k in 0..cols {
                let s: f64 = (0..k).map(|j| r[j * cols + k] * z[j]).sum();
                z[k] = (row[k] - s) / r[k * cols + k];
            }
            let h: f64 = z.iter().map(|v| v * v).sum();
            let residual = b[i] - row.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>();
            let e = residual / (1.0 - h);
            (1.0 - h > LOO_MIN_LEVERAGE_GAP && e.is_finite()).then_some(e)
        })
        .collect();
    Some(loo)
}

/// Smallest `1 - h_ii` for which [`least_squares_loo`] divides rather than leaving the row to a refit.
pub const LOO_MIN_LEVERAGE_GAP: f64 = 1e-6;

/// Householder QR of `a`, solved for `b`: the solution and `R` (in the upper triangle of a
/// `rows` x `cols` row-major matrix).
fn householder(a: &[f64], b: &[f64], rows: usize, cols: usize) -> Option<(Vec<f64>, Vec<f64>)> {
    if rows < cols || a.len() != rows * cols || b.len() != rows {
        return None;
    }
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for k in 0..cols {
        let norm = (k..rows).map(|i| a[i * cols + k].powi(2)).sum::<f64>().sqrt();
        if norm <= 1e-13 * scale.max(1e-300) {
            return None;
        }
        let alpha = if a[k * cols + k] > 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (k..rows).map(|i| a[i * cols + k]).collect();
        v[0] -= alpha;
        let vv: f64 = v.iter().map(|x| x * x).sum();
        if vv == 0.0 {
            continue;
        }
        for j in k..cols {
            let dot: f64 = (k..rows).map(|i| v[i - k] * a[i * cols + j]).sum();
            let f = 2.0 * dot / vv;
            for i in k..rows {
                a[i * cols + j] -= f * v[i - k];
            }
        }
        let dot: f64 = (k..rows).map(|i| v[i - k] * b[i]).sum();
        let f = 2.0 * dot / vv;
        for i in k..rows {
            b[i] -= f * v[i - k];
        }
    }
    let mut x = vec![0.0; cols];
    for k in (0..cols).rev() {
        let s: f64 = (k + 1..cols).map(|j| a[k * cols + j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k * cols + k];
    }
    x.iter().all(|v| v.is_finite()).then_some((x, a))
}

/// Solves the square system `m x = v` by Gaussian elimination with partial pivoting.
pub fn solve_square(m: &[f64], v: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut a = m.to_vec();
    let mut b = v.to_vec();
    for k in 0..n {
        let p = (k..n).max_by(|&i, &j| a[i * n + k].abs().total_cmp(&a[j * n + k].abs()))?;
        if a[p * n + k].abs() < 1e-300 {
            return None;
        }
        if p != k {
            for j in 0..n {
                a.swap(k * n + j, p * n + j);
            }
            b.swap(k, p);
        }
        for i in k + 1..n {
            let f = a[i * n + k] / a[k * n + k];
            for j in k..n {
                a[i * n + j] -= f * a[k * n + j];
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|j| a[k * n + j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k * n + k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Steps over which [`levenberg_marquardt`] measures progress.
pub const STALL_ITERATIONS: usize = 10;
/// Fraction of the cost that [`STALL_ITERATIONS`] steps must take off to go on.
pub const STALL_REDUCTION: f64 = 1e-9;

/// What Levenberg-Marquardt ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct LmResult {
    /// Final parameters.
    pub params: Vec<f64>,
    /// Sum of squared residuals at `params`.
    pub cost: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// Minimises `sum r_i(p)^2` from `start` by Levenberg-Marquardt with Marquardt's diagonal
/// scaling (parameters of very different sizes, like `a` and `b` of `a exp(b r)`, then step
/// alike). `eval(p, r, j)` fills the residuals `r` and, row-major, their Jacobian `j`
/// (`residuals` x `p.len()`), and returns false where `p` is not allowed (a step there is
/// refused as if it made things worse). It stops when a step no longer changes the parameters
/// or the cost, or when [`STALL_ITERATIONS`] steps together took less than [`STALL_REDUCTION`]
/// of the cost: in a valley with no floor (`tan` on points a line fits best) it would otherwise
/// creep on until `max_iterations`.
pub fn levenberg_marquardt(
    start: &[f64],
    residuals: usize,
    max_iterations: usize,
    mut eval: impl FnMut(&[f64], &mut [f64], &mut [f64]) -> bool,
) -> Option<LmResult> {
    let n = start.len();
    let mut p = start.to_vec();
    let mut r = vec![0.0; residuals];
    let mut j = vec![0.0; residuals * n];
    if !eval(&p, &mut r, &mut j) {
        return None;
    }
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    if !cost.is_finite() {
        return None;
    }
    let mut lambda = 1e-3;
    let (mut r_try, mut j_try) = (vec![0.0; residuals], vec![0.0; residuals * n]);
    let mut iterations = 0;
    // The cost before each of the last STALL_ITERATIONS steps, oldest first.
    let mut recent = std::collections::VecDeque::with_capacity(STALL_ITERATIONS);
    while iterations < max_iterations {
        iterations += 1;
        if recent.len() == STALL_ITERATIONS {
            let before: f64 = recent.pop_front().unwrap_or(cost);
            if before - cost <= STALL_REDUCTION * before {
                break;
            }
        }
        recent.push_back(cost);
        let mut jtj = vec![0.0; n * n];
        let mut jtr = vec![0.0; n];
        for i in 0..residuals {
            let row = &j[i * n..(i + 1) * n];
            for a in 0..n {
                jtr[a] += row[a] * r[i];
                for b in a..n {
                    jtj[a * n + b] += row[a] * row[b];
                }
            }
        }
        for a in 0..n {
            for b in 0..a {
                jtj[a * n + b] = jtj[b * n + a];
            }
        }
        let grad = jtr.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if grad < 1e-15 * (1.0 + cost) {
            break;
        }
        let mut improved = false;
        for _ in 0..30 {
            let mut m = jtj.clone();
            for a in 0..n {
                m[a * n + a] += lambda * jtj[a * n + a].max(1e-12);
            }
            let neg: Vec<f64> = jtr.iter().map(|v| -v).collect();
            let Some(step) = solve_square(&m, &neg, n) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = p.iter().zip(&step).map(|(a, b)| a + b).collect();
            if eval(&trial, &mut r_try, &mut j_try) {
                let c: f64 = r_try.iter().map(|v| v * v).sum();
                if c.is_finite() && c < cost {
                    let small = step.iter().zip(&p).all(|(s, v)| s.abs() <= 1e-12 * (v.abs() + 1e-12));
                    let rel = (cost - c) / cost.max(1e-300);
                    p = trial;
                    std::mem::swap(&mut r, &mut r_try);
                    std::mem::swap(&mut j, &mut j_try);
                    cost = c;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    if small || rel < 1e-14 {
                        return Some(LmResult { params: p, cost, iterations });
                    }
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Some(LmResult { params: p, cost, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qr_solves_an_overdetermined_line_fit_exactly() {
        // y = 2 + 3x through four exact points.
        let xs = [0.0, 1.0, 2.0, 3.0];
        let a: Vec<f64> = xs.iter().flat_map(|&x| [1.0, x]).collect();
        let b: Vec<f64> = xs.iter().map(|x| 2.0 + 3.0 * x).collect();
        let x = least_squares(&a, &b, 4, 2).unwrap();
        assert!((x[0] - 2.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12, "{x:?}");
        assert!(least_squares(&[1.0, 1.0, 2.0, 2.0], &[1.0, 2.0], 2, 2).is_none(), "rank deficient");
    }

    #[test]
    fn lm_stops_where_steps_no_longer_take_anything_off() {
        // A curved valley with no floor: r = [10 (p1 - p0^2), 1 + exp(-10 p0)]. Along p1 = p0^2
        // the cost falls towards 1 for ever, by less each step.
        let res = levenberg_marquardt(&[1.0, 1.0], 2, 5000, |p, r, j| {
            r[0] = 10.0 * (p[1] - p[0] * p[0]);
            r[1] = 1.0 + (-10.0 * p[0]).exp();
            j.copy_from_slice(&[-20.0 * p[0], 10.0, -10.0 * (-10.0 * p[0]).exp(), 0.0]);
            true
        })
        .unwrap();
        // Without the stall test it creeps on for 1,751 steps to take off the last 2e-8.
        assert!(res.iterations < 1000, "{res:?}");
        assert!(res.cost < 1.0 + 1e-7, "{res:?}");
    }

    #[test]
    fn lm_fits_a_rosenbrock_like_problem() {
        // r = [10 (p1 - p0^2), 1 - p0]: minimum at (1, 1).
        let res = levenberg_marquardt(&[-1.2, 1.0], 2, 200, |p, r, j| {
            r[0] = 10.0 * (p[1] - p[0] * p[0]);
            r[1] = 1.0 - p[0];
            j.copy_from_slice(&[-20.0 * p[0], 10.0, -1.0, 0.0]);
            true
        })
        .unwrap();
        assert!((res.params[0] - 1.0).abs() < 1e-6 && (res.params[1] - 1.0).abs() < 1e-6, "{res:?}");
    }
}

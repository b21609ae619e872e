//! How a stage splits its work over threads it does not own: the caller lends a [`Parallel`]
//! (the server's pool, made once at start), and the core, which has no threads of its own,
//! runs independent halves through it. [`Serial`] runs them one after the other; results are
//! the same bit for bit either way, since every split is into parts that write disjoint output.

/// Runs independent pieces of work, at once where it can.
pub trait Parallel: Send + Sync {
    /// How many pieces are worth making (1: no split).
    fn threads(&self) -> usize;
    /// Runs `a` and `b`, returning when both have.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send));
    /// Runs `f` where [`Parallel::join`] is cheapest (on the pool, for a pool).
    fn install(&self, f: &mut (dyn FnMut() + Send)) {
        f()
    }
    /// Runs `f` (on the pool) with the pool's other threads kept awake until it returns, taking
    /// work as it comes: for a short stretch with several splits, whose halves would otherwise
    /// wait for a sleeping thread to wake.
    fn awake(&self, f: &mut (dyn FnMut() + Send)) {
        self.install(f)
    }
    /// Starts `job` on a thread of the pool and returns at once; without a pool it runs here,
    /// before this returns.
    fn spawn(&self, job: Box<dyn FnOnce() + Send + 'static>) {
        job()
    }
    /// Runs one job started with [`Parallel::spawn`] that no thread has taken yet, on this
    /// thread (called from the pool while waiting for a result): whether there was one.
    fn help(&self) -> bool {
        false
    }
}

/// No threads: both halves on the caller's, in order.
#[derive(Debug, Clone, Copy, Default)]
pub struct Serial;

impl Parallel for Serial {
    fn threads(&self) -> usize {
        1
    }
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        a();
        b();
    }
}

/// Claims `n` threads so that every split is made, and runs the halves in turn, the second
/// first: a split's logic tested without threads.
#[cfg(test)]
pub(crate) struct InTurn(pub usize);

#[cfg(test)]
impl Parallel for InTurn {
    fn threads(&self) -> usize {
        self.0
    }
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        b();
        a();
    }
}

/// Where to cut a list of items of these weights into two parts of about equal weight: the
/// first part is `..cut`. Both parts are non-empty for two items or more; ties go to the middle.
pub fn balanced_split(weights: &[u64]) -> usize {
    if weights.len() < 2 {
        return weights.len();
    }
    let total: u64 = weights.iter().sum();
    let prefix = |i: usize| weights[..i].iter().sum::<u64>();
    let mid = weights.len() / 2;
    let mut best = ((2 * prefix(mid)).abs_diff(total), mid);
    let mut acc = 0;
    for i in 1..weights.len() {
        acc += weights[i - 1];
        let diff = (2 * acc).abs_diff(total);
        if diff < best.0 {
            best = (diff, i);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_at_half_the_weight() {
        assert_eq!(balanced_split(&[1, 1, 1, 1]), 2);
        assert_eq!(balanced_split(&[1, 1, 1, 5]), 3);
        assert_eq!(balanced_split(&[5, 1, 1, 1]), 1);
        assert_eq!(balanced_split(&[0, 0, 0, 0]), 2);
        let mut order = Vec::new();
        let (mut x, mut y) = (0, 0);
        Serial.join(&mut || x += 1, &mut || y += 2);
        order.push((x, y));
        assert_eq!(order, [(1, 2)]);
    }
}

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

/// Claims `n` threads and runs the second half of each split on a thread of its own, spawned
/// for it: a split's logic tested with real races, without a pool.
#[cfg(test)]
pub(crate) struct Spawned(pub usize);

#[cfg(test)]
impl Parallel for Spawned {
    fn threads(&self) -> usize {
        self.0
    }
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        std::thread::scope(|s| {
            s.spawn(b);
            a();
        });
    }
}

/// Where to cut a list of items of these weights into `n` parts of about equal weight: part `i`
/// ends before the `i`-th cut (the last part runs to the end); fewer cuts when there are fewer
/// items than parts.
pub fn balanced_cuts(weights: &[u64], n: usize) -> Vec<usize> {
    let total: u64 = weights.iter().sum();
    let mut cuts = Vec::with_capacity(n.saturating_sub(1));
    let mut acc = 0u64;
    for (i, w) in weights.iter().enumerate() {
        if cuts.len() + 1 >= n {
            break;
        }
        acc += w;
        if acc * n as u64 >= total * (cuts.len() as u64 + 1) {
            cuts.push(i + 1);
        }
    }
    cuts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_in_parts_of_equal_weight() {
        assert_eq!(balanced_cuts(&[1; 8], 4), [2, 4, 6]);
        assert_eq!(balanced_cuts(&[1, 1, 6, 1, 1, 6], 2), [3]);
        assert_eq!(balanced_cuts(&[1; 8], 1), [] as [usize; 0]);
        assert_eq!(balanced_cuts(&[1, 1], 4).len(), 2);
    }

    #[test]
    fn serial_runs_both_halves_in_order() {
        let mut order = Vec::new();
        let (mut x, mut y) = (0, 0);
        Serial.join(&mut || x += 1, &mut || y += 2);
        order.push((x, y));
        assert_eq!(order, [(1, 2)]);
    }
}

//! The threads the vision is split over: one pool, made at start and lent to the pipeline
//! (the core has no threads of its own), never threads per frame.

use std::sync::Arc;

use crate::parallel::{Parallel, Serial};

/// Most threads `--threads` takes.
pub const MAX_THREADS: usize = 16;

/// A pool of worker threads.
pub struct Workers {
    pool: rayon::ThreadPool,
    threads: usize,
}

/// What to lend the pipeline for `threads` threads: nothing for one, else a pool of that many.
pub fn lend(threads: usize) -> Result<Arc<dyn Parallel>, String> {
    if !(1..=MAX_THREADS).contains(&threads) {
        return Err(format!("--threads {threads}: expected 1 to {MAX_THREADS}"));
    }
    if threads == 1 {
        return Ok(Arc::new(Serial));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("omicam-vision-{i}"))
        .build()
        .map_err(|e| format!("cannot start {threads} vision threads: {e}"))?;
    Ok(Arc::new(Workers { pool, threads }))
}

impl Parallel for Workers {
    fn threads(&self) -> usize {
        self.threads
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        self.pool.join(a, b);
    }

    fn install(&self, f: &mut (dyn FnMut() + Send)) {
        self.pool.install(f);
    }

    fn spawn(&self, job: Box<dyn FnOnce() + Send + 'static>) {
        self.pool.spawn(job);
    }

    fn help(&self) -> bool {
        // Runs a job of the pool this thread belongs to; a thread outside every pool has none.
        self.pool.current_thread_index().is_some() && matches!(rayon::yield_now(), Some(rayon::Yield::Executed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pool_runs_both_halves_on_its_threads_and_bad_counts_are_refused() {
        let par = lend(2).unwrap();
        assert_eq!(par.threads(), 2);
        let (mut a, mut b) = (String::new(), String::new());
        par.install(&mut || {
            par.join(&mut || a = std::thread::current().name().unwrap_or("").to_string(), &mut || {
                b = std::thread::current().name().unwrap_or("").to_string()
            })
        });
        assert!(a.starts_with("omicam-vision-") && b.starts_with("omicam-vision-"), "{a} {b}");
        assert_eq!(lend(1).unwrap().threads(), 1);
        assert!(lend(0).err().is_some_and(|e| e.contains("1 to 16")));
        assert!(lend(17).is_err());
    }
}

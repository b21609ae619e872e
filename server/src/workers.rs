//! The threads the vision is split over: one pool, made at start and lent to the pipeline
//! (the core has no threads of its own), never threads per frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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

    fn awake(&self, f: &mut (dyn FnMut() + Send)) {
        self.pool.install(|| {
            let done = Arc::new(AtomicBool::new(false));
            let caller = rayon::current_thread_index();
            for _ in 1..self.threads {
                let done = done.clone();
                self.pool.spawn(move || keep_awake(&done, caller));
            }
            // Set however `f` ends, a panic included, so no thread spins on.
            let _done = SetOnDrop(&done);
            f();
        });
    }

    fn spawn(&self, job: Box<dyn FnOnce() + Send + 'static>) {
        self.pool.spawn(job);
    }

    fn help(&self) -> bool {
        // Runs a job of the pool this thread belongs to; a thread outside every pool has none.
        self.pool.current_thread_index().is_some() && matches!(rayon::yield_now(), Some(rayon::Yield::Executed))
    }
}

/// Longest a thread stays awake for one [`Parallel::awake`]: a bound should its caller never
/// return, far beyond any frame's vision.
const MOST_AWAKE: Duration = Duration::from_millis(100);

/// Takes the pool's work, spinning between, until `done`; at once if the thread is the
/// caller's own (which may pop this job from its queue while it waits in a join).
fn keep_awake(done: &AtomicBool, caller: Option<usize>) {
    if rayon::current_thread_index() == caller {
        return;
    }
    let until = Instant::now() + MOST_AWAKE;
    while !done.load(Ordering::Acquire) && Instant::now() < until {
        if rayon::yield_now() != Some(rayon::Yield::Executed) {
            std::hint::spin_loop();
        }
    }
}

/// Sets its flag when dropped.
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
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

    #[test]
    fn awake_runs_joins_on_both_threads_again_and_again_and_ends_on_a_panic() {
        use std::sync::atomic::AtomicUsize;
        let par = lend(2).unwrap();
        for _ in 0..200 {
            let started = AtomicBool::new(false);
            let (mut a, mut b) = (None, None);
            par.awake(&mut || {
                par.join(
                    &mut || {
                        // Until the other half has started elsewhere: it must be taken by the
                        // other thread, not run after this one on the same.
                        let until = Instant::now() + Duration::from_secs(5);
                        while !started.load(Ordering::Acquire) && Instant::now() < until {
                            std::hint::spin_loop();
                        }
                        a = rayon::current_thread_index();
                    },
                    &mut || {
                        started.store(true, Ordering::Release);
                        b = rayon::current_thread_index();
                    },
                )
            });
            assert!(a.is_some() && b.is_some() && a != b, "{a:?} {b:?}");
        }
        let panicked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| par.awake(&mut || panic!("a frame"))));
        assert!(panicked.is_err());
        let runs = AtomicUsize::new(0);
        par.awake(&mut || {
            par.join(&mut || _ = runs.fetch_add(1, Ordering::Relaxed), &mut || _ = runs.fetch_add(1, Ordering::Relaxed))
        });
        assert_eq!(runs.load(Ordering::Relaxed), 2);
    }
}

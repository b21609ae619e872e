//! The compute that clients without the token may take, shared by all of them: with cost maps a
//! burst now and then and a tenth of a core sustained; with their streams' encodes a quarter of
//! a core. A watcher needs no token, so on a venue network anyone may be one: two clients asking
//! for cost maps back to back took a core and cut the frame loop of a two-core machine by a
//! fifth, and seven watchers each with stream settings of its own (so each frame is encoded
//! seven times) halved it.

use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

/// Compute the watchers together may take sustained, seconds per second.
pub const WATCHER_CORE_SHARE: f64 = 0.1;
/// Compute the watchers may take at once, seconds: a few cost maps in a row.
pub const WATCHER_BURST_S: f64 = 1.0;

/// Compute the watchers' streams together may take in encodes, seconds per second: one stream
/// at the default settings (which all watchers at them share) takes about a tenth of a core.
pub const WATCHER_STREAM_SHARE: f64 = 0.25;
/// Encode time the watchers' streams may take at once, seconds.
pub const WATCHER_STREAM_BURST_S: f64 = 0.5;

/// A token bucket: a balance refilled at `rate` a second up to `burst`, which spending may take
/// below zero; the debt is then waited out.
#[derive(Debug)]
pub struct Bucket {
    rate: f64,
    burst: f64,
    balance: f64,
    at: Instant,
}

impl Bucket {
    /// A full bucket.
    pub fn new(rate: f64, burst: f64) -> Self {
        Self { rate, burst, balance: burst, at: Instant::now() }
    }

    /// The balance at `now`, after the refill since it was last read.
    pub fn balance(&mut self, now: Instant) -> f64 {
        self.balance =
            (self.balance + now.saturating_duration_since(self.at).as_secs_f64() * self.rate).min(self.burst);
        self.at = now.max(self.at);
        self.balance
    }

    /// Takes `amount` at `now`; how long until the balance is back above zero (zero if it is).
    pub fn spend(&mut self, amount: f64, now: Instant) -> Duration {
        let left = self.balance(now) - amount;
        self.balance = left;
        Self::wait_for(left, self.rate)
    }

    /// How long a balance of `balance` takes to refill above zero at `rate`.
    fn wait_for(balance: f64, rate: f64) -> Duration {
        if balance >= 0.0 { Duration::ZERO } else { Duration::from_secs_f64(-balance / rate) }
    }
}

/// A bucket of compute time shared by connections, refilled at a share of one core.
#[derive(Debug)]
pub struct ComputeBudget {
    bucket: Mutex<Bucket>,
}

impl ComputeBudget {
    /// A full bucket of `burst_s` seconds, refilled at `share` seconds a second.
    pub fn new(share: f64, burst_s: f64) -> Self {
        Self { bucket: Mutex::new(Bucket::new(share, burst_s)) }
    }

    /// The watchers' budget for cost maps: [`WATCHER_CORE_SHARE`], [`WATCHER_BURST_S`].
    pub fn for_watcher_cost_maps() -> Self {
        Self::new(WATCHER_CORE_SHARE, WATCHER_BURST_S)
    }

    /// The watchers' budget for their streams' encodes: [`WATCHER_STREAM_SHARE`],
    /// [`WATCHER_STREAM_BURST_S`].
    pub fn for_watcher_streams() -> Self {
        Self::new(WATCHER_STREAM_SHARE, WATCHER_STREAM_BURST_S)
    }

    /// Whether work may start now; if not, how long until it may.
    pub fn admit(&self) -> Result<(), Duration> {
        self.admit_at(Instant::now())
    }

    /// Takes `took` of compute from the bucket (it may go below empty: a job's cost is known
    /// only once it ran, and what it overdrew is waited out).
    pub fn spend(&self, took: Duration) {
        self.spend_at(took, Instant::now());
    }

    fn admit_at(&self, now: Instant) -> Result<(), Duration> {
        let mut bucket = self.bucket.lock().unwrap_or_else(PoisonError::into_inner);
        let balance = bucket.balance(now);
        if balance > 0.0 { Ok(()) } else { Err(Bucket::wait_for(balance, bucket.rate).max(Duration::from_millis(1))) }
    }

    fn spend_at(&self, took: Duration, now: Instant) {
        let _ = self.bucket.lock().unwrap_or_else(PoisonError::into_inner).spend(took.as_secs_f64(), now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_then_the_sustained_share() {
        let start = Instant::now();
        let budget = ComputeBudget::new(0.1, 1.0);
        // Five jobs of 0.3 s: the first four start (the fourth overdraws), the fifth waits.
        for _ in 0..4 {
            assert!(budget.admit_at(start).is_ok());
            budget.spend_at(Duration::from_millis(300), start);
        }
        let wait = budget.admit_at(start).unwrap_err();
        assert!((wait.as_secs_f64() - 2.0).abs() < 1e-9, "{wait:?}");
        // 0.2 s overdrawn refills in 2 s at a tenth of a core; then one job at a time, each paid
        // for by ten times its length.
        assert!(budget.admit_at(start + Duration::from_millis(1999)).is_err());
        let t = start + Duration::from_millis(2001);
        assert!(budget.admit_at(t).is_ok());
        budget.spend_at(Duration::from_millis(100), t);
        assert!(budget.admit_at(t + Duration::from_millis(990)).is_err());
        assert!(budget.admit_at(t + Duration::from_millis(1010)).is_ok());
        // It never holds more than the burst, however long it was idle.
        let later = t + Duration::from_secs(3600);
        budget.spend_at(Duration::from_millis(1000), later);
        assert!(budget.admit_at(later).is_err());
    }
}

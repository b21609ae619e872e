//! A client's frame rate limit.

use std::time::{Duration, Instant};

/// A client's frame rate limit as a virtual schedule (GCRA): a frame may go when the schedule
/// is at most one period ahead, so frames that arrive with jitter at the allowed rate all go,
/// the long-run rate stays under the limit, and a frame that may not go yet is deferred, not
/// dropped.
#[derive(Debug, Default)]
pub(super) struct Pacer {
    /// When the next frame is due on the schedule.
    due: Option<Instant>,
    /// Set while a frame waits for its turn: when it may go.
    waiting: Option<Instant>,
}

impl Pacer {
    /// Whether a frame arriving at `now` may go now (and books its slot); if not, it waits.
    pub(super) fn admit(&mut self, now: Instant, max_fps: f32) -> bool {
        if !(max_fps > 0.0 && max_fps.is_finite()) {
            return true;
        }
        if self.waiting.is_some() {
            return false;
        }
        let period = Duration::from_secs_f64(1.0 / f64::from(max_fps));
        let due = self.due.unwrap_or(now);
        let allowed = due.checked_sub(period).unwrap_or(now);
        if now < allowed {
            self.waiting = Some(allowed);
            return false;
        }
        self.due = Some(due.max(now) + period);
        true
    }

    /// When a waiting frame may go, if one waits.
    pub(super) fn deferred(&self) -> Option<Instant> {
        self.waiting
    }

    /// Holds frames back until `until` (the watchers' encode budget is spent): the newest then
    /// goes, as a frame deferred by the rate.
    pub(super) fn wait_until(&mut self, until: Instant) {
        self.waiting = Some(self.waiting.map_or(until, |w| w.max(until)));
    }

    /// The waiting frame's turn has come.
    pub(super) fn resume(&mut self) {
        self.waiting = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds frames arriving at `arrivals_ms` through a pacer at `max_fps`, sending a deferred
    /// frame at its turn as the connection does; returns the times frames went out.
    fn run(arrivals_ms: &[u64], max_fps: f32) -> Vec<(u64, usize)> {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut pacer = Pacer::default();
        let mut sent = Vec::new();
        let mut newest = None;
        let mut last_sent = None;
        let mut events: Vec<u64> = arrivals_ms.to_vec();
        let horizon = arrivals_ms.last().copied().unwrap_or(0) + 1000;
        let mut now = 0;
        while now <= horizon {
            if let Some(w) = pacer.deferred()
                && w <= at(now)
            {
                pacer.resume();
                if let Some(i) = newest
                    && last_sent != Some(i)
                    && pacer.admit(at(now), max_fps)
                {
                    sent.push((now, i));
                    last_sent = Some(i);
                }
            }
            if let Some(pos) = events.iter().position(|&e| e == now) {
                events[pos] = u64::MAX;
                let i = arrivals_ms.iter().position(|&a| a == now).unwrap_or(0);
                newest = Some(i);
                if pacer.admit(at(now), max_fps) {
                    sent.push((now, i));
                    last_sent = Some(i);
                }
            }
            now += 1;
        }
        sent
    }

    #[test]
    fn frames_with_jitter_at_the_allowed_rate_all_go() {
        // 30 fps with a frame 40 ms late (more than a period) and the next one catching up 10 ms
        // after it: a limiter that counts from the late frame would drop the catching-up one.
        let arrivals = [0, 33, 67, 140, 150, 167, 200, 233, 267, 300];
        let sent = run(&arrivals, 30.0);
        assert_eq!(sent.iter().map(|s| s.1).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>(), "{sent:?}");
    }

    #[test]
    fn a_faster_camera_is_held_to_the_limit_and_the_last_frame_always_goes() {
        // 100 fps for a second into a 10 fps client, then the camera stops (a pause).
        let arrivals: Vec<u64> = (0..100).map(|i| i * 10 + 3).collect();
        let sent = run(&arrivals, 10.0);
        assert!(sent.len() <= 12, "about 10 a second plus one burst: {}", sent.len());
        assert!(sent.len() >= 10, "{}", sent.len());
        for w in sent.windows(3) {
            assert!(w[2].0 - w[0].0 >= 100, "never three within one period: {sent:?}");
        }
        assert_eq!(sent.last().map(|s| s.1), Some(99), "the newest frame reaches the client: {sent:?}");
    }

    #[test]
    fn no_limit_sends_everything() {
        let arrivals: Vec<u64> = (0..50).collect();
        assert_eq!(run(&arrivals, 0.0).len(), 50);
    }
}

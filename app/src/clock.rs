//! The robot's clock relative to ours, from Ping/Pong exchanges, so latency can be measured
//! from the robot's capture timestamps even when the two clocks disagree (a robot without NTP
//! at a venue is seconds or years off).

use std::collections::VecDeque;

/// Exchanges kept; the one with the shortest round trip among them is used.
const SAMPLES: usize = 8;

/// Estimates `server clock - our clock` the way NTP's clock filter does: the exchange with the
/// shortest round trip has the least room for asymmetric delay.
#[derive(Debug, Clone, Default)]
pub struct ClockSync {
    samples: VecDeque<(u64, i64)>,
}

impl ClockSync {
    /// Adds an exchange: our clock when the Ping left and when the Pong arrived, and the
    /// server's clock when it answered (all µs since the epoch).
    pub fn add(&mut self, sent_us: u64, server_us: u64, received_us: u64) {
        let Some(rtt) = received_us.checked_sub(sent_us) else { return };
        let midpoint = sent_us as i128 + i128::from(rtt / 2);
        let offset = (server_us as i128 - midpoint).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
        self.samples.push_back((rtt, offset));
        while self.samples.len() > SAMPLES {
            self.samples.pop_front();
        }
    }

    fn best(&self) -> Option<(u64, i64)> {
        self.samples.iter().copied().min_by_key(|(rtt, _)| *rtt)
    }

    /// Server clock minus ours, µs.
    pub fn offset_us(&self) -> Option<i64> {
        self.best().map(|(_, o)| o)
    }

    /// The shortest recent round trip, µs.
    pub fn rtt_us(&self) -> Option<u64> {
        self.best().map(|(r, _)| r)
    }

    /// Microseconds from `server_us` (a server timestamp) to `now_us` (ours); the raw difference
    /// until an exchange has been made.
    pub fn since_server_time(&self, server_us: u64, now_us: u64) -> i64 {
        let now_on_server = now_us as i128 + i128::from(self.offset_us().unwrap_or(0));
        (now_on_server - server_us as i128).clamp(i64::MIN as i128, i64::MAX as i128) as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_server_clock_an_hour_ahead_is_found_from_the_quickest_exchange() {
        let hour = 3_600_000_000u64;
        let mut c = ClockSync::default();
        assert_eq!(c.offset_us(), None);
        // Symmetric 1 ms each way: the server answers at our t + 1 ms + an hour.
        c.add(10_000, 11_000 + hour, 12_000);
        assert_eq!(c.offset_us(), Some(hour as i64));
        // A slow, lopsided exchange (40 ms out, 2 ms back) is ignored for the quick one.
        c.add(20_000, 60_000 + hour, 62_000);
        assert_eq!(c.offset_us(), Some(hour as i64));
        assert_eq!(c.rtt_us(), Some(2_000));
        // A frame captured 35 ms ago by the server's clock.
        assert_eq!(c.since_server_time(100_000 + hour - 35_000, 100_000), 35_000);
    }

    #[test]
    fn old_exchanges_age_out_and_backwards_times_are_ignored() {
        let mut c = ClockSync::default();
        c.add(0, 500, 1_000);
        for i in 1..=SAMPLES as u64 {
            c.add(i * 10_000, i * 10_000 + 5_000 + 777, i * 10_000 + 10_000);
        }
        assert_eq!(c.offset_us(), Some(777), "the 1 ms exchange fell out of the window");
        c.add(5, 0, 1);
        assert_eq!(c.offset_us(), Some(777));
    }
}

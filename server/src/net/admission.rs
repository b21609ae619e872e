//! Who may hold a connection, and how much they may send: the rules that keep a robot's server
//! reachable for its own team on a venue network shared with dozens of others.
//!
//! - A connection that has not said Hello holds no client slot; it has [`HANDSHAKE_BUDGET`] to
//!   say it, and at most [`MAX_PENDING`] may be handshaking at once.
//! - At most `server.max_connections_per_address` connections from one address, handshaking or
//!   connected.
//! - `server.reserved_control_slots` of the `server.max_clients` slots are kept for clients with
//!   the token: watchers alone can never fill the server.
//! - Before Hello a client may send at most [`PRE_HELLO_BYTES`] per message, a watcher
//!   [`WATCHER_BYTES`], a client with the token [`CONTROL_BYTES`].
//! - Wrong tokens from an address are answered more and more slowly, and logged once per burst.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::config::ServerConfig;

/// How long a new connection may take to say Hello.
pub const HANDSHAKE_BUDGET: Duration = Duration::from_secs(2);
/// Most connections handshaking at once.
pub const MAX_PENDING: u32 = 64;
/// Largest message read before Hello (a Hello is a few hundred bytes).
pub const PRE_HELLO_BYTES: usize = 64 * 1024;
/// Largest message read from a client without the token (requests that only read).
pub const WATCHER_BYTES: usize = 256 * 1024;
/// Largest message read from a client with the token (a whole config edit fits many times).
pub const CONTROL_BYTES: usize = 4 * 1024 * 1024;
/// Wrong tokens within this window count as one burst.
const BURST: Duration = Duration::from_secs(30);

/// Connection counts and per-address state, shared by all connections of one server.
#[derive(Default)]
pub struct Admission {
    /// Clients that completed Hello.
    pub clients: AtomicU32,
    /// Of those, clients without the token.
    pub watchers: AtomicU32,
    /// Connections that have not said Hello yet.
    pub pending: AtomicU32,
    per_address: Mutex<HashMap<IpAddr, u32>>,
    wrong_tokens: Mutex<HashMap<IpAddr, (u32, Instant)>>,
}

/// Holds an address's connection count while the connection lives.
pub struct AddressSlot {
    admission: Arc<Admission>,
    ip: IpAddr,
}

impl Drop for AddressSlot {
    fn drop(&mut self) {
        let mut m = self.admission.per_address.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = m.get_mut(&self.ip) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                m.remove(&self.ip);
            }
        }
    }
}

/// Counts one handshaking connection until dropped.
pub struct PendingSlot(Arc<Admission>);

impl Drop for PendingSlot {
    fn drop(&mut self) {
        self.0.pending.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A client slot, released when dropped.
pub struct ClientSlot {
    admission: Arc<Admission>,
    watcher: bool,
}

impl Drop for ClientSlot {
    fn drop(&mut self) {
        self.admission.clients.fetch_sub(1, Ordering::AcqRel);
        if self.watcher {
            self.admission.watchers.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

impl Admission {
    /// Takes a place for a new connection from `ip`, or says why not.
    pub fn connect(self: &Arc<Self>, ip: IpAddr, cfg: &ServerConfig) -> Result<(AddressSlot, PendingSlot), String> {
        {
            let mut m = self.per_address.lock().unwrap_or_else(|p| p.into_inner());
            let n = m.entry(ip).or_default();
            if *n >= cfg.max_connections_per_address {
                return Err(format!(
                    "too many connections from {ip}: at most {} (server.max_connections_per_address)",
                    cfg.max_connections_per_address
                ));
            }
            *n += 1;
        }
        let address = AddressSlot { admission: self.clone(), ip };
        if self.pending.fetch_add(1, Ordering::AcqRel) >= MAX_PENDING {
            self.pending.fetch_sub(1, Ordering::AcqRel);
            return Err(format!("too many connections are handshaking (at most {MAX_PENDING}): try again"));
        }
        Ok((address, PendingSlot(self.clone())))
    }

    /// Takes a client slot after Hello: a watcher only outside the slots reserved for the token.
    pub fn admit(self: &Arc<Self>, with_token: bool, cfg: &ServerConfig) -> Result<ClientSlot, String> {
        let max = cfg.max_clients;
        let watcher_max = max.saturating_sub(cfg.reserved_control_slots);
        let clients = self.clients.fetch_add(1, Ordering::AcqRel);
        if clients >= max {
            self.clients.fetch_sub(1, Ordering::AcqRel);
            return Err(format!("server is full: it serves at most {max} clients (server.max_clients)"));
        }
        if !with_token {
            let watchers = self.watchers.fetch_add(1, Ordering::AcqRel);
            if watchers >= watcher_max {
                self.watchers.fetch_sub(1, Ordering::AcqRel);
                self.clients.fetch_sub(1, Ordering::AcqRel);
                return Err(format!(
                    "the {watcher_max} watch-only places are taken ({} of {max} are kept for clients with the robot's token)",
                    cfg.reserved_control_slots
                ));
            }
        }
        Ok(ClientSlot { admission: self.clone(), watcher: !with_token })
    }

    /// How long to hold back the answer to a Hello from `ip` given its recent wrong tokens:
    /// nothing for the first two, then doubling from 250 ms to 8 s.
    pub fn token_delay(&self, ip: IpAddr) -> Duration {
        self.token_delay_at(ip, Instant::now())
    }

    /// [`Admission::token_delay`] at `now`.
    fn token_delay_at(&self, ip: IpAddr, now: Instant) -> Duration {
        let m = self.wrong_tokens.lock().unwrap_or_else(|p| p.into_inner());
        match m.get(&ip) {
            Some(&(n, at)) if now.saturating_duration_since(at) < BURST && n >= 2 => {
                Duration::from_millis(250u64 << (n - 2).min(5))
            }
            _ => Duration::ZERO,
        }
    }

    /// Counts a wrong token from `ip`; true when it starts a burst (log it then, not each time).
    pub fn wrong_token(&self, ip: IpAddr) -> bool {
        self.wrong_token_at(ip, Instant::now())
    }

    /// [`Admission::wrong_token`] at `now`.
    fn wrong_token_at(&self, ip: IpAddr, now: Instant) -> bool {
        let mut m = self.wrong_tokens.lock().unwrap_or_else(|p| p.into_inner());
        if m.len() > 4096 {
            m.retain(|_, (_, at)| now.saturating_duration_since(*at) < BURST);
        }
        let e = m.entry(ip).or_insert((0, now));
        if now.saturating_duration_since(e.1) >= BURST {
            *e = (0, now);
        }
        e.0 += 1;
        e.1 = now;
        e.0 == 1
    }
}

/// Requests a connection may make per second, sustained.
pub const REQUESTS_PER_S: f64 = 200.0;
/// Requests it may make in a burst.
pub const REQUEST_BURST: f64 = 400.0;

/// A token bucket per connection: past the burst, requests are read no faster than
/// [`REQUESTS_PER_S`], so a flood slows its sender (its own socket fills) and no one else.
#[derive(Debug)]
pub struct RequestRate(super::compute_budget::Bucket);

impl Default for RequestRate {
    fn default() -> Self {
        Self(super::compute_budget::Bucket::new(REQUESTS_PER_S, REQUEST_BURST))
    }
}

impl RequestRate {
    /// How long to wait before answering the next request (zero while within the budget).
    pub fn take(&mut self) -> Duration {
        self.take_at(Instant::now())
    }

    /// [`RequestRate::take`] at `now`.
    fn take_at(&mut self, now: Instant) -> Duration {
        self.0.spend(1.0, now)
    }
}

/// Lets one log line through per [`QUIET_FOR`]: a flood of the same refusal is one line.
#[derive(Debug, Default)]
pub struct Quiet {
    last: Option<Instant>,
}

/// How long a [`Quiet`] stays quiet after a line.
pub const QUIET_FOR: Duration = Duration::from_secs(10);

impl Quiet {
    /// Whether to log this one.
    pub fn note(&mut self) -> bool {
        self.note_at(Instant::now())
    }

    /// [`Quiet::note`] at `now`.
    fn note_at(&mut self, now: Instant) -> bool {
        if self.last.is_some_and(|t| now.duration_since(t) < QUIET_FOR) {
            return false;
        }
        self.last = Some(now);
        true
    }
}

/// A client-supplied string made safe to log: control characters escaped, at most 64 characters.
pub fn loggable(s: &str) -> String {
    let mut out: String = s.chars().take(64).flat_map(char::escape_default).collect();
    if s.chars().count() > 64 {
        out.push('…');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(max: u32, reserved: u32, per_address: u32) -> ServerConfig {
        ServerConfig {
            robot_name: "r".into(),
            listen: "0.0.0.0:1".into(),
            max_clients: max,
            reserved_control_slots: reserved,
            max_connections_per_address: per_address,
            read_only: false,
        }
    }

    #[test]
    fn watchers_cannot_take_the_reserved_slots_and_slots_come_back() {
        let a = Arc::new(Admission::default());
        let c = cfg(4, 2, 8);
        let w1 = a.admit(false, &c).expect("a watcher");
        let _w2 = a.admit(false, &c).expect("a second watcher");
        assert!(a.admit(false, &c).err().is_some_and(|e| e.contains("watch-only")));
        let _o1 = a.admit(true, &c).expect("the owner still gets in");
        let _o2 = a.admit(true, &c).expect("and a second owner client");
        assert!(a.admit(true, &c).err().is_some_and(|e| e.contains("full")));
        drop(w1);
        let again = a.admit(false, &c);
        assert!(again.is_ok(), "a freed slot is free again");
        assert_eq!(a.clients.load(Ordering::Relaxed), 4);
        drop(again);
        assert_eq!(a.clients.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn one_address_is_capped_and_its_count_falls_when_connections_end() {
        let a = Arc::new(Admission::default());
        let c = cfg(16, 4, 2);
        let ip: IpAddr = "10.0.0.7".parse().unwrap();
        let first = a.connect(ip, &c).expect("one");
        let _second = a.connect(ip, &c).expect("two");
        assert!(a.connect(ip, &c).err().unwrap().contains("max_connections_per_address"));
        assert!(a.connect("10.0.0.8".parse().unwrap(), &c).is_ok(), "another address is not affected");
        drop(first);
        assert!(a.connect(ip, &c).is_ok());
    }

    #[test]
    fn wrong_tokens_slow_down_are_logged_once_per_burst_and_are_forgotten_after_it() {
        let a = Admission::default();
        let ip: IpAddr = "10.0.0.9".parse().unwrap();
        let t0 = Instant::now();
        assert!(a.wrong_token_at(ip, t0), "the first starts a burst");
        assert_eq!(a.token_delay_at(ip, t0), Duration::ZERO);
        assert!(!a.wrong_token_at(ip, t0));
        assert_eq!(a.token_delay_at(ip, t0), Duration::from_millis(250));
        assert!(!a.wrong_token_at(ip, t0));
        assert_eq!(a.token_delay_at(ip, t0), Duration::from_millis(500), "doubling");
        for k in 0..10 {
            a.wrong_token_at(ip, t0 + Duration::from_secs(k));
        }
        let last = t0 + Duration::from_secs(9);
        assert_eq!(a.token_delay_at(ip, last), Duration::from_secs(8), "capped");
        assert_eq!(a.token_delay_at("10.0.0.10".parse().unwrap(), last), Duration::ZERO, "per address");
        // The burst's window runs from its last wrong token.
        assert_eq!(a.token_delay_at(ip, last + BURST - Duration::from_millis(1)), Duration::from_secs(8));
        assert_eq!(a.token_delay_at(ip, last + BURST), Duration::ZERO, "forgotten after the window");
        assert!(a.wrong_token_at(ip, last + BURST), "and the next wrong token starts a new burst");
    }

    #[test]
    fn requests_past_the_burst_wait_for_the_sustained_rate() {
        let mut r = RequestRate::default();
        let t0 = Instant::now();
        for _ in 0..REQUEST_BURST as usize {
            assert_eq!(r.take_at(t0), Duration::ZERO);
        }
        let one = Duration::from_secs_f64(1.0 / REQUESTS_PER_S);
        let close = |a: Duration, b: Duration| a.abs_diff(b) < Duration::from_micros(1);
        let wait = r.take_at(t0);
        assert!(close(wait, one), "the next waits one request's share of a second: {wait:?}");
        assert!(close(r.take_at(t0), 2 * one), "and the one after it two");
        // A second later, a second's worth of requests is back, and no more.
        let later = t0 + Duration::from_secs(1);
        let free = (0..1000).take_while(|_| r.take_at(later) == Duration::ZERO).count();
        assert_eq!(free, REQUESTS_PER_S as usize - 2, "the two that waited were paid from it");
    }

    #[test]
    fn a_repeated_line_is_logged_once_per_quiet_period() {
        let mut q = Quiet::default();
        let t0 = Instant::now();
        assert!(q.note_at(t0));
        assert!(!q.note_at(t0 + QUIET_FOR - Duration::from_millis(1)));
        assert!(q.note_at(t0 + QUIET_FOR));
    }

    #[test]
    fn logged_strings_cannot_forge_lines_or_flood() {
        assert_eq!(loggable("app\nINFO forged"), "app\\nINFO forged");
        let long = "x".repeat(100_000);
        assert_eq!(loggable(&long).chars().count(), 65);
    }
}

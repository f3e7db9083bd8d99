//! How far behind one stream subscriber may fall: the bytes waiting for it (in its
//! queue and in its socket's send buffer) are bounded, a message that cannot be written
//! within the send deadline is dropped, and a subscriber that stays behind longer than
//! the grace period is closed. Plain state and arithmetic; `stream` does the I/O.

use std::time::Duration;
use tokio::time::Instant;

/// The `[server]` limits of one subscriber.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubscriberLimits {
    /// Messages in its queue (`server.subscriber_queue`).
    pub queue: usize,
    /// Bytes in its queue and its socket together (`server.subscriber_max_bytes`).
    pub max_bytes: usize,
    /// Longest a message waits to be written (`server.subscriber_send_timeout_ms`).
    pub send_timeout: Duration,
    /// Longest it may stay behind (`server.subscriber_lag_grace_ms`).
    pub grace: Duration,
}

impl SubscriberLimits {
    /// Whether a message of `len` bytes may join `queued` bytes in the queue and
    /// `in_socket` bytes in the socket. A message alone is never refused for its size:
    /// a scene larger than the bound still goes to a subscriber that keeps up.
    pub fn fits(&self, queued: usize, in_socket: usize, len: usize) -> bool {
        let waiting = queued.saturating_add(in_socket);
        waiting == 0 || waiting.saturating_add(len) <= self.max_bytes
    }

    /// Whether the socket may take a message of `len` bytes now, `in_socket` bytes
    /// still waiting in it.
    pub fn socket_takes(&self, in_socket: usize, len: usize) -> bool {
        self.fits(0, in_socket, len)
    }
}

/// Since when a subscriber has been behind: it missed a message, or its socket would
/// not take one. It is caught up again once its queue is empty and its socket under the
/// bound.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LagClock {
    since: Option<Instant>,
}

impl LagClock {
    /// It is behind at `now` (the clock keeps the first instant).
    pub fn fell_behind(&mut self, now: Instant) {
        self.since.get_or_insert(now);
    }

    /// It has caught up.
    pub fn caught_up(&mut self) {
        self.since = None;
    }

    /// How long it has been behind at `now`.
    pub fn behind_for(&self, now: Instant) -> Option<Duration> {
        self.since.map(|since| now.saturating_duration_since(since))
    }

    /// Whether it has been behind for longer than `grace` at `now`.
    pub fn overdue(&self, now: Instant, grace: Duration) -> bool {
        self.behind_for(now).is_some_and(|behind| behind >= grace)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> SubscriberLimits {
        SubscriberLimits {
            queue: 8,
            max_bytes: 1000,
            send_timeout: Duration::from_millis(100),
            grace: Duration::from_secs(1),
        }
    }

    #[test]
    fn bytes_in_queue_and_socket_count_together() {
        let l = limits();
        assert!(l.fits(0, 0, 5000), "a lone message is never too big");
        assert!(l.fits(400, 500, 100));
        assert!(!l.fits(400, 500, 101));
        assert!(!l.fits(0, 1000, 1));
        assert!(l.socket_takes(0, 5000));
        assert!(l.socket_takes(900, 100));
        assert!(!l.socket_takes(901, 100));
        assert!(!l.fits(usize::MAX, 1, 1));
    }

    #[test]
    fn the_lag_clock_keeps_the_first_instant_until_caught_up() {
        let l = limits();
        let t0 = Instant::now();
        let mut clock = LagClock::default();
        assert!(!clock.overdue(t0 + Duration::from_secs(9), l.grace));
        clock.fell_behind(t0);
        clock.fell_behind(t0 + Duration::from_millis(900));
        assert!(!clock.overdue(t0 + Duration::from_millis(999), l.grace));
        assert!(clock.overdue(t0 + Duration::from_millis(1000), l.grace));
        clock.caught_up();
        assert_eq!(clock.behind_for(t0 + Duration::from_secs(5)), None);
        clock.fell_behind(t0 + Duration::from_secs(5));
        assert!(!clock.overdue(t0 + Duration::from_millis(5500), l.grace));
    }
}

//! The session clock: capture times are seconds since the session started
//! ([`SessionTime`]). Real cameras stamp frames with the kernel's monotonic clock;
//! this module maps such stamps onto session time.

use crate::frame::SessionTime;
use std::time::{Duration, Instant};

/// The instant a session started; every source of one session shares it, so the two
/// eyes' capture times are comparable.
#[derive(Clone, Copy, Debug)]
pub struct SessionClock {
    start: Instant,
}

impl SessionClock {
    /// A session starting now.
    pub fn start_now() -> Self {
        Self {
            start: Instant::now(),
        }
    }

    /// A session that started at `start`.
    pub fn starting_at(start: Instant) -> Self {
        Self { start }
    }

    /// The instant the session started.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Session time now.
    pub fn now(&self) -> SessionTime {
        self.at(Instant::now())
    }

    /// Session time of `instant` (negative before the session started).
    pub fn at(&self, instant: Instant) -> SessionTime {
        match instant.checked_duration_since(self.start) {
            Some(after) => SessionTime(after.as_secs_f64()),
            None => SessionTime(-self.start.duration_since(instant).as_secs_f64()),
        }
    }
}

/// One moment read on two clocks at once: the kernel clock that drivers stamp buffers
/// with, and session time. Any later kernel stamp maps to session time through it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockAnchor {
    /// The kernel clock's reading at the anchor.
    pub kernel: Duration,
    /// Session time at the anchor.
    pub session: SessionTime,
}

impl ClockAnchor {
    /// Session time of a kernel-clock stamp.
    pub fn to_session(&self, kernel_stamp: Duration) -> SessionTime {
        let delta = kernel_stamp.as_secs_f64() - self.kernel.as_secs_f64();
        SessionTime(self.session.seconds() + delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_time_counts_from_the_start() {
        let start = Instant::now();
        let clock = SessionClock::starting_at(start);
        let later = start + Duration::from_millis(1500);
        assert!((clock.at(later).seconds() - 1.5).abs() < 1e-9);
        let earlier = SessionClock::starting_at(later).at(start);
        assert!((earlier.seconds() + 1.5).abs() < 1e-9);
    }

    #[test]
    fn kernel_stamps_map_through_the_anchor() {
        let anchor = ClockAnchor {
            kernel: Duration::from_secs(1000),
            session: SessionTime(2.0),
        };
        let t = anchor.to_session(Duration::from_millis(1_000_250));
        assert!((t.seconds() - 2.25).abs() < 1e-9);
        // A frame exposed just before the anchor was read lands just before it.
        let t = anchor.to_session(Duration::from_millis(999_990));
        assert!((t.seconds() - 1.99).abs() < 1e-9);
    }
}

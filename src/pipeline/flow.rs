//! Flow control between stages: frames are never queued without bound.
//!
//! A stage's input is a [`Slot`]: one place, latest wins. A producer that finds the
//! place still full overwrites it and counts a drop, so a stage that falls behind sees
//! only the freshest input and the drop counter says how far behind it fell. The actor
//! is woken by a message only when the slot goes from empty to full, so its mailbox
//! holds at most one wake-up per input.
//!
//! Headless runs (`ripley simulate`, benches) must be deterministic and lose nothing:
//! there the cameras take a [`Credits`] permit before each frame, and the last stage
//! gives it back when it is done with that frame, so no slot is ever overwritten.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// A latest-wins input place.
pub struct Slot<T> {
    value: Mutex<Option<T>>,
    dropped: AtomicU64,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self {
            value: Mutex::new(None),
            dropped: AtomicU64::new(0),
        }
    }
}

/// What [`Slot::offer`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Offered {
    /// The slot was empty: the consumer must be woken.
    WakeConsumer,
    /// A stale value was replaced (and counted as dropped); a wake-up is already pending.
    ReplacedStale,
}

impl<T> Slot<T> {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    fn lock(&self) -> MutexGuard<'_, Option<T>> {
        // A panic while holding this lock cannot leave the Option half-written.
        self.value
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Puts a value in, replacing (and counting) a stale one.
    pub fn offer(&self, value: T) -> Offered {
        let mut v = self.lock();
        let replaced = v.replace(value).is_some();
        if replaced {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            Offered::ReplacedStale
        } else {
            Offered::WakeConsumer
        }
    }

    /// Takes the value out, if any.
    pub fn take(&self) -> Option<T> {
        self.lock().take()
    }

    /// Values overwritten before the consumer took them.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Permits that bound the frames in flight in lossless (headless) runs.
#[derive(Debug)]
pub struct Credits {
    capacity: usize,
    available: Mutex<usize>,
    changed: Condvar,
    closed: std::sync::atomic::AtomicBool,
}

impl Credits {
    pub fn new(in_flight: usize) -> Arc<Self> {
        Arc::new(Self {
            capacity: in_flight.max(1),
            available: Mutex::new(in_flight.max(1)),
            changed: Condvar::new(),
            closed: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// Blocks until a permit is free; `false` when the credits were closed (shutdown)
    /// or `timeout` passed.
    pub fn acquire(&self, timeout: Duration) -> bool {
        let mut n = self.available.lock().unwrap_or_else(|p| p.into_inner());
        let deadline = std::time::Instant::now() + timeout;
        while *n == 0 {
            if self.closed.load(Ordering::Acquire) {
                return false;
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return false;
            }
            n = self
                .changed
                .wait_timeout(n, left.min(Duration::from_millis(50)))
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        *n -= 1;
        true
    }

    /// Gives a permit back.
    pub fn release(&self) {
        let mut n = self.available.lock().unwrap_or_else(|p| p.into_inner());
        *n += 1;
        self.changed.notify_all();
    }

    /// Whether every permit is back (nothing in flight).
    pub fn all_returned(&self) -> bool {
        *self.available.lock().unwrap_or_else(|p| p.into_inner()) >= self.capacity
    }

    /// Wakes every waiter for good (shutdown).
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
        self.changed.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_keeps_latest_and_counts_drops() {
        let s = Slot::new();
        assert_eq!(s.offer(1), Offered::WakeConsumer);
        assert_eq!(s.offer(2), Offered::ReplacedStale);
        assert_eq!(s.offer(3), Offered::ReplacedStale);
        assert_eq!(s.take(), Some(3));
        assert_eq!(s.take(), None);
        assert_eq!(s.dropped(), 2);
        assert_eq!(s.offer(4), Offered::WakeConsumer);
    }

    #[test]
    fn credits_bound_in_flight() {
        let c = Credits::new(2);
        assert!(c.acquire(Duration::from_millis(1)));
        assert!(c.acquire(Duration::from_millis(1)));
        assert!(!c.acquire(Duration::from_millis(20)));
        c.release();
        assert!(c.acquire(Duration::from_millis(1)));
        let c2 = Arc::clone(&c);
        let t = std::thread::spawn(move || c2.acquire(Duration::from_secs(5)));
        std::thread::sleep(Duration::from_millis(20));
        c.close();
        assert!(!t.join().unwrap());
    }
}

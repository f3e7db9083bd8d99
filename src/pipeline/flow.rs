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
use std::time::{Duration, Instant};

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
    /// An empty slot.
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
    /// `in_flight` permits (at least one).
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

/// Gives a permit back to the cameras when the last piece of data derived from a
/// frame is dropped (processed to the end, or discarded on the way).
pub struct CreditToken {
    credits: Arc<Credits>,
}

impl CreditToken {
    /// Holds one permit of `credits`, given back when dropped.
    pub fn new(credits: Arc<Credits>) -> Self {
        Self { credits }
    }
}

impl Drop for CreditToken {
    fn drop(&mut self) {
        self.credits.release();
    }
}

/// Data on its way through the pipeline, with when its frame entered the pipeline and
/// the credit it holds (lossless runs only).
pub struct Tagged<T> {
    /// The data.
    pub value: T,
    /// When the camera delivered the frame this was derived from.
    pub born: Instant,
    credits: Vec<Arc<CreditToken>>,
}

impl<T> Tagged<T> {
    /// Data born at `born`, holding `credit` (lossless runs) until its last piece is dropped.
    pub fn new(value: T, born: Instant, credit: Option<CreditToken>) -> Self {
        Self {
            value,
            born,
            credits: credit.map(Arc::new).into_iter().collect(),
        }
    }

    /// The same provenance, another value.
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Tagged<U> {
        Tagged {
            value: f(self.value),
            born: self.born,
            credits: self.credits,
        }
    }

    /// Shares provenance with another item (e.g. the right frame of a stereo pair):
    /// the earliest birth counts and both credits travel on.
    pub fn join<U, V>(self, other: Tagged<U>, f: impl FnOnce(T, U) -> V) -> Tagged<V> {
        let mut credits = self.credits;
        credits.extend(other.credits);
        Tagged {
            value: f(self.value, other.value),
            born: self.born.min(other.born),
            credits,
        }
    }

    /// A copy for a second consumer, holding the same credits.
    pub fn fork<U>(&self, value: U) -> Tagged<U> {
        Tagged {
            value,
            born: self.born,
            credits: self.credits.clone(),
        }
    }
}

impl<T, E> Tagged<Result<T, E>> {
    /// `Ok` with the same provenance, or the error (the credits are given back).
    pub fn transpose(self) -> Result<Tagged<T>, E> {
        let Tagged {
            value,
            born,
            credits,
        } = self;
        value.map(|value| Tagged {
            value,
            born,
            credits,
        })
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

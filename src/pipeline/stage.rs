//! The thin actor shell every processing stage runs in.
//!
//! A stage is plain code implementing [`Stage`] (segmenter, objecter, stereo matcher,
//! situation model, memory); the shell owns its inputs ([`Inlet`]s: latest-wins slots),
//! wakes it when an input arrives, times it, and turns an error or a panic into an
//! actor failure that the supervisor answers with a restart. Inputs outlive the actor:
//! a restarted stage finds whatever arrived meanwhile in its slots.

use super::flow::{Offered, Slot};
use super::stats::StageStats;
use ractor::{Actor, ActorProcessingErr, ActorRef};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

/// Gives a permit back to the cameras when the last piece of data derived from a
/// frame is dropped (processed to the end, or discarded on the way).
pub struct CreditToken {
    credits: Arc<super::flow::Credits>,
}

impl CreditToken {
    pub fn new(credits: Arc<super::flow::Credits>) -> Self {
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
    pub value: T,
    /// When the camera delivered the frame this was derived from.
    pub born: Instant,
    credits: Vec<Arc<CreditToken>>,
}

impl<T> Tagged<T> {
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

/// The message that wakes a stage: input `n` has something.
#[derive(Debug, Clone, Copy)]
pub struct Wake(pub usize);

/// One input of a stage: a latest-wins slot plus the (current incarnation of the)
/// actor to wake.
pub struct Inlet<T> {
    slot: Arc<Slot<Tagged<T>>>,
    index: usize,
    waker: Arc<RwLock<Option<ActorRef<Wake>>>>,
}

impl<T> Clone for Inlet<T> {
    fn clone(&self) -> Self {
        Self {
            slot: Arc::clone(&self.slot),
            index: self.index,
            waker: Arc::clone(&self.waker),
        }
    }
}

impl<T: Send + 'static> Inlet<T> {
    /// Offers a value to the stage: latest wins.
    pub fn offer(&self, value: Tagged<T>) {
        if self.slot.offer(value) == Offered::WakeConsumer {
            let waker = self.waker.read().unwrap_or_else(|p| p.into_inner());
            if let Some(actor) = waker.as_ref() {
                // A stopped actor cannot be woken; its successor drains the slot on start.
                let _ = actor.send_message(Wake(self.index));
            }
        }
    }

    pub fn dropped(&self) -> u64 {
        self.slot.dropped()
    }
}

/// The inputs of one stage, all of one type (the stereo matcher has two: left, right).
pub struct Inlets<T> {
    inlets: Vec<Inlet<T>>,
    waker: Arc<RwLock<Option<ActorRef<Wake>>>>,
    /// Drops already reported to the stats.
    reported_drops: Arc<AtomicUsize>,
}

impl<T> Clone for Inlets<T> {
    fn clone(&self) -> Self {
        Self {
            inlets: self.inlets.clone(),
            waker: Arc::clone(&self.waker),
            reported_drops: Arc::clone(&self.reported_drops),
        }
    }
}

impl<T: Send + 'static> Inlets<T> {
    pub fn new(count: usize) -> Self {
        let waker = Arc::new(RwLock::new(None));
        let inlets = (0..count)
            .map(|index| Inlet {
                slot: Slot::new(),
                index,
                waker: Arc::clone(&waker),
            })
            .collect();
        Self {
            inlets,
            waker,
            reported_drops: Arc::new(AtomicUsize::new(0)),
        }
    }

    pub fn inlet(&self, index: usize) -> Inlet<T> {
        self.inlets[index.min(self.inlets.len() - 1)].clone()
    }

    fn dropped(&self) -> u64 {
        self.inlets.iter().map(|i| i.dropped()).sum()
    }
}

/// A processing stage: plain code, no actor machinery.
pub trait Stage: Send + 'static {
    type Input: Send + 'static;

    /// Handles one input that arrived on inlet `index`.
    fn process(&mut self, index: usize, input: Tagged<Self::Input>) -> Result<(), StageError>;
}

/// A stage failure: the supervisor restarts the stage.
#[derive(Debug, thiserror::Error)]
#[error("{stage}: {message}")]
pub struct StageError {
    pub stage: String,
    pub message: String,
}

/// Builds a fresh stage (on first start and on every restart).
pub type StageFactory<S> = Arc<dyn Fn() -> Result<S, StageError> + Send + Sync>;

/// The actor shell around a [`Stage`].
pub struct StageActor<S: Stage> {
    pub name: String,
    pub inlets: Inlets<S::Input>,
    pub factory: StageFactory<S>,
    pub stats: Arc<StageStats>,
}

pub struct StageState<S> {
    stage: S,
}

impl<S: Stage> Actor for StageActor<S> {
    type Msg = Wake;
    type State = StageState<S>;
    type Arguments = ();

    async fn pre_start(
        &self,
        myself: ActorRef<Wake>,
        _: (),
    ) -> Result<Self::State, ActorProcessingErr> {
        let stage = (self.factory)()?;
        *self.inlets.waker.write().unwrap_or_else(|p| p.into_inner()) = Some(myself.clone());
        // Whatever arrived while no incarnation was running.
        for inlet in &self.inlets.inlets {
            let _ = myself.send_message(Wake(inlet.index));
        }
        Ok(StageState { stage })
    }

    async fn handle(
        &self,
        _myself: ActorRef<Wake>,
        Wake(index): Wake,
        state: &mut Self::State,
    ) -> Result<(), ActorProcessingErr> {
        let Some(input) = self.inlets.inlets.get(index).and_then(|i| i.slot.take()) else {
            return Ok(());
        };
        let total = self.inlets.dropped() as usize;
        let before = self.inlets.reported_drops.swap(total, Ordering::Relaxed);
        self.stats.add_dropped(total.saturating_sub(before) as u64);
        let started = Instant::now();
        // A panic in stage code becomes an error here, so the supervisor can restart it.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            state.stage.process(index, input)
        }));
        match outcome {
            Ok(Ok(())) => {
                self.stats.record(started.elapsed());
                Ok(())
            }
            Ok(Err(e)) => {
                self.stats.add_error();
                Err(Box::new(e))
            }
            Err(panic) => {
                self.stats.add_error();
                Err(format!("{} panicked: {}", self.name, panic_message(&panic)).into())
            }
        }
    }
}

/// The text of a panic payload.
pub fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string())
}

/// A latest-value tap for observers that are not stages (dashboard, API).
pub type Tap<T> = Arc<Mutex<Option<Arc<T>>>>;

//! The thin actor shell every processing stage runs in.
//!
//! A stage is plain code implementing [`Stage`] (segmenter, objecter, stereo matcher,
//! situation model, memory); the shell owns its inputs ([`Inlet`]s: latest-wins slots),
//! wakes it when an input arrives, times it, and turns an error or a panic into an
//! actor failure that the supervisor answers with a restart. Inputs outlive the actor:
//! a restarted stage finds whatever arrived meanwhile in its slots.

use super::flow::{Offered, Slot, Tagged};
use super::stats::StageStats;
use ractor::{Actor, ActorProcessingErr, ActorRef};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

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

    /// Values overwritten before the stage took them.
    pub fn dropped(&self) -> u64 {
        self.slot.dropped()
    }

    /// Wakes the stage with nothing new in the slot, so it runs [`Stage::signalled`].
    pub fn wake(&self) {
        let waker = self.waker.read().unwrap_or_else(|p| p.into_inner());
        if let Some(actor) = waker.as_ref() {
            let _ = actor.send_message(Wake(self.index));
        }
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
    /// `count` inputs of one stage.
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

    /// Input `index` (the last one for an index past the end).
    pub fn inlet(&self, index: usize) -> Inlet<T> {
        self.inlets[index.min(self.inlets.len() - 1)].clone()
    }

    fn dropped(&self) -> u64 {
        self.inlets.iter().map(|i| i.dropped()).sum()
    }
}

/// A processing stage: plain code, no actor machinery.
pub trait Stage: Send + 'static {
    /// What arrives on the inlets.
    type Input: Send + 'static;

    /// Handles one input that arrived on inlet `index`.
    fn process(&mut self, index: usize, input: Tagged<Self::Input>) -> Result<(), StageError>;

    /// A wake-up found no input: a stage that also acts on signals outside its inputs
    /// (an eye's stream ending) acts on them here.
    fn signalled(&mut self) -> Result<(), StageError> {
        Ok(())
    }
}

/// A stage failure: the supervisor restarts the stage.
#[derive(Debug, thiserror::Error)]
#[error("{stage}: {source}")]
pub struct StageError {
    /// The stage's name, as in figures and logs.
    pub stage: String,
    /// What went wrong.
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl StageError {
    /// A failure of `stage` caused by `source`.
    pub fn new(
        stage: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self {
            stage: stage.into(),
            source: source.into(),
        }
    }
}

/// Builds a fresh stage (on first start and on every restart).
pub type StageFactory<S> = Arc<dyn Fn() -> Result<S, StageError> + Send + Sync>;

/// The actor shell around a [`Stage`].
pub struct StageActor<S: Stage> {
    /// The stage's name, as in figures and logs.
    pub name: String,
    /// Its inputs, which outlive every incarnation.
    pub inlets: Inlets<S::Input>,
    /// Builds the stage on every (re)start.
    pub factory: StageFactory<S>,
    /// Its figures.
    pub stats: Arc<StageStats>,
}

/// One incarnation's stage.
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
        let input = self.inlets.inlets.get(index).and_then(|i| i.slot.take());
        let total = self.inlets.dropped() as usize;
        let before = self.inlets.reported_drops.swap(total, Ordering::Relaxed);
        self.stats.add_dropped(total.saturating_sub(before) as u64);
        let started = Instant::now();
        // A panic in stage code becomes an error here, so the supervisor can restart it.
        let processing = input.is_some();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match input {
            Some(input) => state.stage.process(index, input),
            None => state.stage.signalled(),
        }));
        match outcome {
            Ok(Ok(())) => {
                if processing {
                    self.stats.record(started.elapsed());
                }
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

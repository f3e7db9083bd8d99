//! What the language part needs from the short-term memory, as a trait the store
//! implements; it asks with the store's own [`EventQuery`], so a question means one
//! thing whoever answers it.
//!
//! Every question is answered from a handful of indexed look-ups: a query always names
//! an order and a limit, and its filters (kinds, subject, object, time range) are the
//! columns a store indexes. Nothing here ever asks for "all events".

use crate::frame::SessionTime;
use crate::memory::event::Event;
use crate::memory::store::{EventQuery, time_then_id};
use crate::situation::moment::Moment;
use std::error::Error as StdError;

/// A failure of the store behind [`Memory`]: the answer cannot be given, but the
/// question was fine (the API maps it to a 5xx, not a 422).
#[derive(Debug, thiserror::Error)]
#[error("memory store: {message}")]
pub struct MemoryError {
    /// What went wrong, for the log and the error reply.
    pub message: String,
    /// The store's own error, when there is one.
    #[source]
    pub source: Option<Box<dyn StdError + Send + Sync>>,
}

impl MemoryError {
    /// An error with a message and the store's underlying error.
    pub fn new(message: impl Into<String>, source: impl StdError + Send + Sync + 'static) -> Self {
        Self {
            message: message.into(),
            source: Some(Box::new(source)),
        }
    }

    /// An error with a message only.
    pub fn message(message: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            source: None,
        }
    }
}

/// The short-term memory as the language part sees it. The event store implements it;
/// [`InMemory`] is a small implementation over vectors for tests and tools.
pub trait Memory {
    /// The situation model's latest moment.
    fn now(&self) -> Result<Moment, MemoryError>;

    /// Events passing `query`'s filters, beyond its cursor, in its (time, id) order,
    /// at most its limit: [`EventQuery::select`] is the meaning every memory keeps.
    fn events(&self, query: &EventQuery) -> Result<Vec<Event>, MemoryError>;

    /// The latest stored moment at or before `t`, if any (to describe an object that
    /// has since gone).
    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError>;

    /// The earliest stored moment at or after `t`, if any ("at the start").
    fn moment_after(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError>;
}

/// A memory held in vectors: the present moment, a history of moments and events.
/// It filters linearly, which is fine for tests and small recordings; the store
/// answers the same queries from its indexes.
#[derive(Clone, Debug, Default)]
pub struct InMemory {
    now: Moment,
    history: Vec<Moment>,
    events: Vec<Event>,
}

impl InMemory {
    /// A memory whose present is `now`, with no history and no events.
    pub fn new(now: Moment) -> Self {
        Self {
            now,
            history: Vec::new(),
            events: Vec::new(),
        }
    }

    /// Adds past moments (any order).
    pub fn with_history(mut self, moments: impl IntoIterator<Item = Moment>) -> Self {
        self.history.extend(moments);
        self.history
            .sort_by(|a, b| a.t.seconds().total_cmp(&b.t.seconds()));
        self
    }

    /// Adds events (any order).
    pub fn with_events(mut self, events: impl IntoIterator<Item = Event>) -> Self {
        self.events.extend(events);
        self.events.sort_by(time_then_id);
        self
    }

    /// Replaces the present moment.
    pub fn set_now(&mut self, now: Moment) {
        self.now = now;
    }
}

impl Memory for InMemory {
    fn now(&self) -> Result<Moment, MemoryError> {
        Ok(self.now.clone())
    }

    fn events(&self, query: &EventQuery) -> Result<Vec<Event>, MemoryError> {
        query
            .select(&self.events)
            .map(|page| page.events)
            .map_err(|cursor| {
                MemoryError::message(format!("cursor {cursor} names no event in memory"))
            })
    }

    fn moment_after(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        let later = self
            .history
            .iter()
            .chain(std::iter::once(&self.now))
            .filter(|m| m.t.seconds() >= t.seconds())
            .min_by(|a, b| a.t.seconds().total_cmp(&b.t.seconds()));
        Ok(later.cloned())
    }

    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        let past = self
            .history
            .iter()
            .chain(std::iter::once(&self.now))
            .filter(|m| m.t.seconds() <= t.seconds())
            .max_by(|a, b| a.t.seconds().total_cmp(&b.t.seconds()));
        Ok(past.cloned())
    }
}

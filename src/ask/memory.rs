//! What the language part needs from the short-term memory, as a trait the store
//! implements, and the narrow event query it asks with.
//!
//! Every question is answered from a handful of indexed look-ups: a query always names
//! an order and a limit, and its filters (kinds, subject, object, time range) are the
//! columns a store indexes. Nothing here ever asks for "all events".

use crate::frame::SessionTime;
use crate::memory::event::{Event, EventKind, ThingKind};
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

/// The order in which a query returns events, by time (`t_s`, then id).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TimeOrder {
    /// Oldest first.
    #[default]
    Ascending,
    /// Newest first.
    Descending,
}

/// A bounded, index-friendly question to the event store.
#[derive(Clone, Debug, PartialEq)]
pub struct EventQuery {
    /// Kinds to return; empty means any kind.
    pub kinds: Vec<EventKind>,
    /// Only events whose subject is of this kind (a hand: "what did I do").
    pub subject_kind: Option<ThingKind>,
    /// Only events whose subject has this id (`obj-3`, `hand-1`).
    pub subject: Option<String>,
    /// Only events whose object has this id.
    pub object: Option<String>,
    /// Only events strictly after this session time, seconds.
    pub after_s: Option<f64>,
    /// Only events strictly before this session time, seconds.
    pub before_s: Option<f64>,
    /// Which end of the time range to start from.
    pub order: TimeOrder,
    /// At most this many events: every query is bounded.
    pub limit: usize,
}

impl EventQuery {
    /// A query over every kind, in `order`, returning at most `limit` events.
    pub fn new(order: TimeOrder, limit: usize) -> Self {
        Self {
            kinds: Vec::new(),
            subject_kind: None,
            subject: None,
            object: None,
            after_s: None,
            before_s: None,
            order,
            limit,
        }
    }

    /// The newest `limit` events (newest first).
    pub fn latest(limit: usize) -> Self {
        Self::new(TimeOrder::Descending, limit)
    }

    /// The oldest `limit` events (oldest first).
    pub fn earliest(limit: usize) -> Self {
        Self::new(TimeOrder::Ascending, limit)
    }

    /// Restricts to these kinds.
    pub fn kinds(mut self, kinds: &[EventKind]) -> Self {
        self.kinds = kinds.to_vec();
        self
    }

    /// Restricts to events whose subject is a hand.
    pub fn by_hand(mut self) -> Self {
        self.subject_kind = Some(ThingKind::Hand);
        self
    }

    /// Restricts to events of this subject id.
    pub fn subject(mut self, id: impl Into<String>) -> Self {
        self.subject = Some(id.into());
        self
    }

    /// Restricts to events with this object id.
    pub fn object(mut self, id: impl Into<String>) -> Self {
        self.object = Some(id.into());
        self
    }

    /// Restricts to events strictly after `t`.
    pub fn after(mut self, t: SessionTime) -> Self {
        self.after_s = Some(t.seconds());
        self
    }

    /// Restricts to events strictly before `t`.
    pub fn before(mut self, t: SessionTime) -> Self {
        self.before_s = Some(t.seconds());
        self
    }

    /// Whether `event` passes every filter (order and limit aside). A store answers
    /// with an index; this is the reference meaning of the filters.
    pub fn accepts(&self, event: &Event) -> bool {
        (self.kinds.is_empty() || self.kinds.contains(&event.kind))
            && self.subject_kind.is_none_or(|k| event.subject.kind == k)
            && self
                .subject
                .as_deref()
                .is_none_or(|id| event.subject.id == id)
            && self
                .object
                .as_deref()
                .is_none_or(|id| event.object.as_ref().is_some_and(|o| o.id == id))
            && self.after_s.is_none_or(|t| event.t_s > t)
            && self.before_s.is_none_or(|t| event.t_s < t)
    }
}

/// The short-term memory as the language part sees it. The event store implements it;
/// [`InMemory`] is a small implementation over vectors for tests and tools.
pub trait Memory {
    /// The situation model's latest moment.
    fn now(&self) -> Result<Moment, MemoryError>;

    /// Events passing `query`'s filters, in its order, at most `query.limit` of them.
    fn events(&self, query: &EventQuery) -> Result<Vec<Event>, MemoryError>;

    /// The latest stored moment at or before `t`, if any (to describe an object that
    /// has since gone).
    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError>;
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
        self.events
            .sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.id.cmp(&b.id)));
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
        let accepted = self.events.iter().filter(|e| query.accepts(e));
        let found: Vec<Event> = match query.order {
            TimeOrder::Ascending => accepted.take(query.limit).cloned().collect(),
            TimeOrder::Descending => accepted.rev().take(query.limit).cloned().collect(),
        };
        Ok(found)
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

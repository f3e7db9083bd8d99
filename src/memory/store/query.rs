//! The one event query of the short-term memory: what the store's [`Reader`](super::Reader),
//! the in-memory reader of the language part and `GET /v1/events` answer.
//!
//! One order: time (`t_s`, on the reader's clock), then id. Time bounds are inclusive
//! (`since` ≤ t ≤ `until`); a cursor is exclusive: a page continues strictly beyond
//! the cursor's event in the query's order, so "the touches before this one" is a
//! cursor on the anchor event read newest first. Every query is bounded by its limit.

use crate::frame::SessionTime;
use crate::memory::event::{Event, EventId, EventKind, ThingKind};
use std::cmp::Ordering;

/// The most events one query returns.
pub const MAX_LIMIT: usize = 10_000;

/// Which end of the order a query starts from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TimeOrder {
    /// Oldest first: ascending (time, id).
    #[default]
    Ascending,
    /// Newest first: descending (time, id).
    Descending,
}

/// The order of events: by time, and by id among events of the same time.
pub fn time_then_id(a: &Event, b: &Event) -> Ordering {
    a.t_s.total_cmp(&b.t_s).then(a.id.cmp(&b.id))
}

/// A bounded filter over stored events. Empty fields do not filter.
#[derive(Clone, Debug, PartialEq)]
pub struct EventQuery {
    /// Any of these kinds (empty = all).
    pub kinds: Vec<EventKind>,
    /// Only events whose subject is of this kind (a hand: "what did I do").
    pub subject_kind: Option<ThingKind>,
    /// Thing 1's id (`hand-1`, `obj-3`).
    pub subject: Option<String>,
    /// Thing 2's id.
    pub object: Option<String>,
    /// Events at or after this time of the current session.
    pub since: Option<SessionTime>,
    /// Events at or before this time of the current session.
    pub until: Option<SessionTime>,
    /// Continue strictly beyond this event, in the query's order (the previous page's
    /// `next`, or an anchor: "before this touch").
    pub cursor: Option<EventId>,
    /// Oldest or newest first.
    pub order: TimeOrder,
    /// At most this many events (more than [`MAX_LIMIT`] counts as [`MAX_LIMIT`]).
    pub limit: usize,
}

impl Default for EventQuery {
    /// Every event, oldest first, one page of [`MAX_LIMIT`].
    fn default() -> Self {
        Self::new(TimeOrder::Ascending, MAX_LIMIT)
    }
}

/// One page of a query: events in the query's order and where the next page starts.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventPage {
    /// The events, by (time, id), ascending or descending as asked.
    pub events: Vec<Event>,
    /// The cursor of the next page, when this one was full.
    pub next: Option<EventId>,
}

impl EventPage {
    /// A page of `events` for a query with `limit`: full pages name their last event
    /// as the next cursor.
    pub fn of(events: Vec<Event>, limit: usize) -> Self {
        let next = (limit > 0 && events.len() >= limit)
            .then(|| events.last().map(|e| e.id))
            .flatten();
        Self { events, next }
    }
}

impl EventQuery {
    /// A query over every kind, in `order`, returning at most `limit` events.
    pub fn new(order: TimeOrder, limit: usize) -> Self {
        Self {
            kinds: Vec::new(),
            subject_kind: None,
            subject: None,
            object: None,
            since: None,
            until: None,
            cursor: None,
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

    /// Restricts to events at or after `t`.
    pub fn since(mut self, t: SessionTime) -> Self {
        self.since = Some(t);
        self
    }

    /// Restricts to events at or before `t`.
    pub fn until(mut self, t: SessionTime) -> Self {
        self.until = Some(t);
        self
    }

    /// Continues strictly beyond `event` in the query's order: read newest first, the
    /// events before it; oldest first, the events after it.
    pub fn beyond(mut self, event: EventId) -> Self {
        self.cursor = Some(event);
        self
    }

    /// The limit actually served.
    pub fn bounded_limit(&self) -> usize {
        self.limit.min(MAX_LIMIT)
    }

    /// Whether `event` passes every filter (cursor, order and limit aside). A store
    /// answers with an index; this is the reference meaning of the filters.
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
            && self.since.is_none_or(|t| event.t_s >= t.0)
            && self.until.is_none_or(|t| event.t_s <= t.0)
    }

    /// Whether `event` lies strictly beyond `cursor` in this query's order.
    pub fn is_beyond(&self, event: &Event, cursor: &Event) -> bool {
        let order = time_then_id(event, cursor);
        match self.order {
            TimeOrder::Ascending => order == Ordering::Greater,
            TimeOrder::Descending => order == Ordering::Less,
        }
    }

    /// The reference answer over events already in (time, id) order: what every reader
    /// must return. `Err` names a cursor that is not among the events.
    pub fn select(&self, ordered: &[Event]) -> Result<EventPage, EventId> {
        let cursor = match self.cursor {
            Some(id) => Some(ordered.iter().find(|e| e.id == id).ok_or(id)?),
            None => None,
        };
        let limit = self.bounded_limit();
        let fits = |e: &&Event| self.accepts(e) && cursor.is_none_or(|c| self.is_beyond(e, c));
        let events: Vec<Event> = match self.order {
            TimeOrder::Ascending => ordered.iter().filter(fits).take(limit).cloned().collect(),
            TimeOrder::Descending => ordered
                .iter()
                .rev()
                .filter(fits)
                .take(limit)
                .cloned()
                .collect(),
        };
        Ok(EventPage::of(events, limit))
    }
}

//! The filter a reader answers and the page it answers with.

use crate::frame::SessionTime;
use crate::memory::event::{Event, EventId, EventKind};

/// The most events one query returns.
pub const MAX_LIMIT: usize = 10_000;
/// A filter over stored events. Empty fields do not filter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventQuery {
    /// Any of these kinds (empty = all).
    pub kinds: Vec<EventKind>,
    /// Thing 1's id (`hand-1`, `obj-3`).
    pub subject: Option<String>,
    /// Thing 2's id.
    pub object: Option<String>,
    /// Events at or after this time of the current session.
    pub since: Option<SessionTime>,
    /// Events at or before this time of the current session.
    pub until: Option<SessionTime>,
    /// Continue after this event, in the page's order (the previous page's `next`).
    pub cursor: Option<EventId>,
    /// Newest first (descending ids) instead of oldest first.
    pub newest_first: bool,
    /// At most this many events (0 = [`MAX_LIMIT`]).
    pub limit: usize,
}

/// One page of a query: events in id order and where the next page starts.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventPage {
    /// The events, ascending ids (or descending with `newest_first`).
    pub events: Vec<Event>,
    /// The cursor of the next page, when this one was full.
    pub next: Option<EventId>,
}

//! The language part's [`Memory`] over the store and the live view: the present is the
//! pipeline's latest moment, the past is the store, queried with its indexes.

use crate::ask::{EventQuery as AskQuery, Memory, MemoryError, TimeOrder};
use crate::frame::SessionTime;
use crate::memory::event::Event;
use crate::memory::store::{EventQuery, Reader};
use crate::situation::moment::Moment;
use std::sync::Arc;

/// Pages read at most for one question's query when the store cannot filter a
/// condition itself (a subject's kind, strict time bounds): the query stays bounded.
const MAX_PAGES: usize = 16;
/// Events read per wanted one when some are filtered out after the store's look-up.
const OVERFETCH: usize = 4;

/// A memory over one store reader and one present moment.
pub struct StoreMemory<'a> {
    /// The store.
    pub reader: &'a Reader,
    /// The situation model now.
    pub now: Arc<Moment>,
}

fn memory_error(e: crate::memory::store::StoreError) -> MemoryError {
    MemoryError::new("reading the event store", e)
}

impl Memory for StoreMemory<'_> {
    fn now(&self) -> Result<Moment, MemoryError> {
        Ok((*self.now).clone())
    }

    fn events(&self, query: &AskQuery) -> Result<Vec<Event>, MemoryError> {
        if query.limit == 0 {
            return Ok(Vec::new());
        }
        // The store filters kinds, ids and (inclusive) times by index; the rest of the
        // query's meaning (`accepts`: strict bounds, the subject's kind) is applied here.
        let post_filtered =
            query.subject_kind.is_some() || query.after_s.is_some() || query.before_s.is_some();
        let mut store_query = EventQuery {
            kinds: query.kinds.clone(),
            subject: query.subject.clone(),
            object: query.object.clone(),
            since: query.after_s.map(SessionTime),
            until: query.before_s.map(SessionTime),
            cursor: None,
            newest_first: query.order == TimeOrder::Descending,
            limit: if post_filtered {
                query.limit.saturating_mul(OVERFETCH)
            } else {
                query.limit
            },
        };
        let mut found = Vec::new();
        for _ in 0..MAX_PAGES {
            let page = self.reader.events(&store_query).map_err(memory_error)?;
            found.extend(page.events.into_iter().filter(|e| query.accepts(e)));
            if found.len() >= query.limit {
                break;
            }
            match page.next {
                Some(next) => store_query.cursor = Some(next),
                None => break,
            }
        }
        found.truncate(query.limit);
        Ok(found)
    }

    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        if t.0 >= self.now.t.0 {
            return Ok(Some((*self.now).clone()));
        }
        self.reader.moment_at(t).map_err(memory_error)
    }
}

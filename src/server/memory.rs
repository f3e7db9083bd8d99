//! The language part's [`Memory`] over the store and the live view: the present is the
//! pipeline's latest moment, the past is the store, queried with its indexes.

use crate::ask::{Memory, MemoryError};
use crate::frame::SessionTime;
use crate::memory::event::Event;
use crate::memory::store::{EventQuery, Reader};
use crate::situation::moment::Moment;
use std::sync::Arc;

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

    fn events(&self, query: &EventQuery) -> Result<Vec<Event>, MemoryError> {
        self.reader
            .events(query)
            .map(|page| page.events)
            .map_err(memory_error)
    }
    fn moment_after(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        match self.reader.moment_after(t).map_err(memory_error)? {
            Some(moment) if moment.t.0 <= self.now.t.0 => Ok(Some(moment)),
            _ if t.0 <= self.now.t.0 => Ok(Some((*self.now).clone())),
            _ => Ok(None),
        }
    }

    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        if t.0 >= self.now.t.0 {
            return Ok(Some((*self.now).clone()));
        }
        self.reader.moment_at(t).map_err(memory_error)
    }
}

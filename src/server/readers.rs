//! A small pool of store readers: SQLite connections are `Send` but not `Sync`, and a
//! query blocks, so each one runs on a blocking thread with a reader of its own.

use super::error::ApiError;
use crate::memory::store::{Reader, StoreError};
use std::path::Path;
use std::sync::{Arc, Mutex};
use tokio::sync::Semaphore;

/// Readers shared by the handlers, cheap to clone.
#[derive(Clone)]
pub struct ReaderPool {
    idle: Arc<Mutex<Vec<Reader>>>,
    permits: Arc<Semaphore>,
}

impl ReaderPool {
    /// A pool over readers the caller opened (e.g. `Store::open_reader`).
    pub fn new(readers: Vec<Reader>) -> Self {
        let permits = Arc::new(Semaphore::new(readers.len()));
        Self {
            idle: Arc::new(Mutex::new(readers)),
            permits,
        }
    }

    /// A pool of `size` read-only readers on the store file at `path`.
    pub fn open(path: &Path, size: usize) -> Result<Self, StoreError> {
        let readers = (0..size.max(1))
            .map(|_| Reader::open(path))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self::new(readers))
    }

    /// Runs `work` with a reader, off the async scheduler; waits while every reader is busy.
    pub async fn run<T, F>(&self, work: F) -> Result<T, ApiError>
    where
        T: Send + 'static,
        F: FnOnce(&Reader) -> Result<T, ApiError> + Send + 'static,
    {
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| ApiError::internal("store", "the reader pool is closed"))?;
        let idle = Arc::clone(&self.idle);
        let query = move || {
            let _permit = permit;
            let reader = idle.lock().unwrap_or_else(|p| p.into_inner()).pop();
            let Some(reader) = reader else {
                return Err(ApiError::internal(
                    "store",
                    "no idle store reader although a permit was held",
                ));
            };
            // A panicking query must not take its reader with it.
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&reader)));
            idle.lock().unwrap_or_else(|p| p.into_inner()).push(reader);
            result.unwrap_or_else(|_| Err(ApiError::internal("store", "a store query panicked")))
        };
        // On the service's multi-threaded runtime the query runs on this worker, its
        // other tasks handed to the rest: a hop to the blocking pool means waking a
        // thread, which on a busy machine (the pipeline shares the cores) is what set
        // the ask's p99 (docs/BENCHMARKS.md). A current-thread runtime cannot block in
        // place, so there the query goes to the pool.
        if tokio::runtime::Handle::current().runtime_flavor()
            == tokio::runtime::RuntimeFlavor::MultiThread
        {
            return tokio::task::block_in_place(query);
        }
        let joined = tokio::task::spawn_blocking(query).await;
        joined.map_err(|e| ApiError::internal("store", format!("a store query failed: {e}")))?
    }
}

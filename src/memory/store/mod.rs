//! The event and moment store: one embedded SQLite file under the data directory, in
//! WAL mode with `synchronous = NORMAL`, so a killed process loses at most the writes
//! of the transaction still open.
//!
//! Writes go into one open transaction that is committed by [`Store::flush`] (the
//! actor calls it on a timer) and, in any case, by the first append that finds it
//! older than `flush_interval_ms`: a SIGKILL loses at most that much. Queries through
//! [`Store::read`] see everything appended, committed or not; a [`Reader`] opened with
//! [`Store::open_reader`] (another thread, its own connection) sees what is committed.
//!
//! Times: every row keeps its session time `t_s` and the absolute instant (Unix
//! seconds), so the session's start instant turns one into the other; time filters are
//! seconds of the current session.
//!
//! Sessions: each `Store::open` starts a session in the same file, and the past of
//! earlier ones stays queryable. A [`Reader`] answers on the clock of its session:
//! rows of earlier sessions come back with their times re-based onto it (an event of
//! the previous run has a negative `t_s`), so orders, time filters and "how long ago"
//! mean one thing across a restart. Event ids are unique and increasing over every
//! session of the file and never reused, so cursors stay stable: the writer hands out
//! ids from blocks it has claimed durably beforehand (the `events` row of
//! `sqlite_sequence` is raised and committed before any id above the old claim is
//! given), so an event streamed and then lost in a crash leaves its id unused.
//! [`Store::past_session`] hands the situation model what it needs to keep object ids

mod query;
mod reader;
mod schema;
mod writer;

pub use query::{EventPage, EventQuery, MAX_LIMIT, TimeOrder, time_then_id};
pub use reader::Reader;
pub use schema::SCHEMA_VERSION;
pub use writer::Store;

use crate::frame::SessionTime;
use chrono::{DateTime, SecondsFormat, TimeDelta, Utc};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

/// How long a connection waits for another one's lock before it gives up.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Statements kept prepared per connection: the query shapes (filters combine) plus the writes.
const STATEMENT_CACHE: usize = 128;

/// `[storage]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StoreConfig {
    /// Directory that holds the database file (created if missing).
    pub data_dir: PathBuf,
    /// The database file's name inside `data_dir`.
    pub file_name: String,
    /// Seconds of moment history kept; older moments are dropped.
    pub history_retention_s: f64,
    /// Seconds events are kept; absent = for ever.
    pub events_retention_s: Option<f64>,
    /// Longest time appended rows wait for their commit, milliseconds.
    pub flush_interval_ms: u64,
    /// A moment is stored when something in it moved farther than this since the last
    /// stored one, metres (or changed otherwise: appeared, touched, pointed at...).
    pub moment_tolerance_m: f64,
    /// A moment is stored at least this often even when nothing changes, seconds.
    pub moment_every_s: f64,
}

impl Default for StoreConfig {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("data"),
            file_name: "ripley.sqlite3".to_string(),
            history_retention_s: 3600.0,
            events_retention_s: None,
            flush_interval_ms: 200,
            moment_tolerance_m: 0.005,
            moment_every_s: 1.0,
        }
    }
}

impl StoreConfig {
    /// The database file.
    pub fn path(&self) -> PathBuf {
        self.data_dir.join(&self.file_name)
    }

    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), StoreError> {
        let bad = |key, problem: String| Err(StoreError::Config { key, problem });
        if self.file_name.is_empty() || self.file_name.contains(['/', '\\']) {
            return bad(
                "file_name",
                format!("must be a plain file name, got '{}'", self.file_name),
            );
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.history_retention_s) {
            return bad(
                "history_retention_s",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.history_retention_s
                ),
            );
        }
        if let Some(v) = self.events_retention_s.filter(|v| !positive(*v)) {
            return bad(
                "events_retention_s",
                format!("must be a positive number of seconds, got {v}"),
            );
        }
        if self.flush_interval_ms == 0 {
            return bad("flush_interval_ms", "must be at least 1 ms".to_string());
        }
        if !(self.moment_tolerance_m.is_finite() && self.moment_tolerance_m >= 0.0) {
            return bad(
                "moment_tolerance_m",
                format!(
                    "must be a finite number ≥ 0, got {}",
                    self.moment_tolerance_m
                ),
            );
        }
        if !positive(self.moment_every_s) {
            return bad(
                "moment_every_s",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.moment_every_s
                ),
            );
        }
        Ok(())
    }
}

/// What can go wrong with the store; every error names the file.
#[derive(Debug, Error)]
pub enum StoreError {
    /// A bad `[storage]` value.
    #[error("storage.{key}: {problem}")]
    Config {
        /// The config key under `[storage]`.
        key: &'static str,
        /// What is wrong, with the value found.
        problem: String,
    },
    /// The data directory or file could not be reached.
    #[error("{path}: {source}")]
    Io {
        /// The directory or file.
        path: PathBuf,
        /// The operating system's word.
        source: std::io::Error,
    },
    /// The file exists but is not an SQLite database (or is damaged past reading).
    #[error(
        "{path} is not an SQLite database (damaged, or some other kind of file); it was left untouched"
    )]
    NotADatabase {
        /// The file.
        path: PathBuf,
    },
    /// An SQLite store whose pages fail `PRAGMA quick_check`: refused before anything
    /// is written to it, so the damage does not spread.
    #[error(
        "{path} is damaged (SQLite quick_check: {problems}); it was left untouched. To recover: \
         stop ripley, keep a copy of the file, salvage what reads with \
         `sqlite3 {path} .recover | sqlite3 recovered.sqlite3` and point storage.file_name at \
         the result, or move the file away to start an empty store"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// The first problems SQLite names, joined by "; ".
        problems: String,
    },
    /// An SQLite database that belongs to something else.
    #[error(
        "{path} is an SQLite database of something else (tables: {tables}); it was left untouched"
    )]
    Foreign {
        /// The file.
        path: PathBuf,
        /// Its tables, comma-separated.
        tables: String,
    },
    /// A store written by a newer version of ripley.
    #[error("{path} has store schema version {found}; this ripley reads up to {supported}")]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its `user_version`.
        found: i64,
        /// [`SCHEMA_VERSION`].
        supported: i64,
    },
    /// An SQLite error on a store that opened well.
    #[error("{path}: {source}")]
    Sql {
        /// The file.
        path: PathBuf,
        /// SQLite's word.
        source: rusqlite::Error,
    },
    /// A stored row that does not read back (the file was edited by something else).
    #[error("{path}: stored {what} does not read back: {problem}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Which row.
        what: String,
        /// Why.
        problem: String,
    },
    /// An event or moment that cannot be stored; nothing of the batch was written.
    #[error("refused to store {what}: {problem}")]
    BadInput {
        /// Which input.
        what: String,
        /// Why.
        problem: String,
    },
}

fn sql_error(path: &Path, source: rusqlite::Error) -> StoreError {
    if source.sqlite_error_code() == Some(rusqlite::ErrorCode::NotADatabase) {
        StoreError::NotADatabase {
            path: path.to_path_buf(),
        }
    } else {
        StoreError::Sql {
            path: path.to_path_buf(),
            source,
        }
    }
}

fn unix_seconds(t: DateTime<Utc>) -> f64 {
    t.timestamp() as f64 + f64::from(t.timestamp_subsec_nanos()) * 1e-9
}

/// The RFC 3339 (UTC, milliseconds) form of a session time.
pub fn wall_time(session_start: DateTime<Utc>, t: SessionTime) -> String {
    let offset = TimeDelta::microseconds((t.0 * 1e6).round() as i64);
    (session_start + offset).to_rfc3339_opts(SecondsFormat::Millis, true)
}

#[cfg(test)]
mod tests;

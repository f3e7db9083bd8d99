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
//! mean one thing across a restart. Event ids come from `AUTOINCREMENT`: unique and
//! increasing over every session of the file, never reused, so cursors stay stable.
//! [`Store::past_session`] hands the situation model what it needs to keep object ids
//! unique and to recognise the objects of the previous run.

use crate::frame::SessionTime;
use crate::memory::detectors::{DraftId, EventDraft};
use crate::memory::event::{Event, EventId, EventKind, Evidence, ThingRef};
use crate::situation::model::PastSession;
use crate::situation::moment::Moment;
use chrono::{DateTime, SecondsFormat, TimeDelta, Utc};
use rusqlite::{Connection, OpenFlags, OptionalExtension, params, params_from_iter};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The schema this code writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 1;

/// The first 16 bytes of every SQLite 3 database file.
const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// How long a connection waits for another one's lock before it gives up.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Statements kept prepared per connection: the query shapes (filters combine) plus the writes.
const STATEMENT_CACHE: usize = 128;

/// How many recent drafts keep their stored id, so composite events built on them
/// can name them (a pick-up's touch may be minutes old; a put-down names the pick-up).
const DRAFT_MEMORY: usize = 65_536;

/// Session seconds between two retention passes.
const RETENTION_EVERY_S: f64 = 10.0;

/// The most events one query returns.
pub const MAX_LIMIT: usize = 10_000;

const SCHEMA: &str = "
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    started_unix REAL NOT NULL,
    started_at TEXT NOT NULL
);
CREATE TABLE events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    session INTEGER NOT NULL REFERENCES sessions(id),
    at_unix REAL NOT NULL,
    t_s REAL NOT NULL,
    time TEXT NOT NULL,
    detected_s REAL NOT NULL,
    kind TEXT NOT NULL,
    subject TEXT NOT NULL,
    object TEXT,
    subject_json TEXT NOT NULL,
    object_json TEXT,
    evidence_json TEXT NOT NULL
);
CREATE INDEX events_kind_t ON events(kind, at_unix);
CREATE INDEX events_subject_t ON events(subject, at_unix);
CREATE INDEX events_object_t ON events(object, at_unix);
-- Single-column indexes are (column, id): they give the id order of cursors and of
-- «the last ...» questions without sorting every event of a kind or a thing.
CREATE INDEX events_kind ON events(kind);
CREATE INDEX events_subject ON events(subject);
CREATE INDEX events_object ON events(object);
CREATE TABLE moments (
    at_unix REAL NOT NULL,
    session INTEGER NOT NULL REFERENCES sessions(id),
    t_s REAL NOT NULL,
    moment_json TEXT NOT NULL
);
CREATE INDEX moments_at ON moments(at_unix);
";

/// Indexes for a kind and a thing together ("when did the blue one appear": the last
/// `appeared` of `obj-2`), in (kind, thing, id) order: without them SQLite walks every
/// event of the thing newest first to find one of the kind, or none. Made at open, so
/// files written before them get them too (once, on the writer's first open).
const KIND_THING_INDEXES: &str = "
CREATE INDEX IF NOT EXISTS events_kind_subject ON events(kind, subject);
CREATE INDEX IF NOT EXISTS events_kind_object ON events(kind, object);
";

/// The tables of [`SCHEMA`]: a file with other tables is not ours.
const OUR_TABLES: [&str; 4] = ["events", "moments", "sessions", "sqlite_sequence"];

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

/// Read access to a store: the queries. [`Store::read`] gives the writer's own
/// connection; [`Store::open_reader`] a separate one for another thread.
pub struct Reader {
    conn: Connection,
    path: PathBuf,
    /// The session whose clock answers are given on.
    session: i64,
    session_start: DateTime<Utc>,
    /// Start instants (Unix seconds) of earlier sessions, read once each.
    session_starts: RefCell<BTreeMap<i64, f64>>,
}

impl Reader {
    fn sql(&self, e: rusqlite::Error) -> StoreError {
        sql_error(&self.path, e)
    }

    fn at_unix(&self, t: SessionTime) -> f64 {
        unix_seconds(self.session_start) + t.0
    }

    /// Seconds to add to a row's own session times to put them on this reader's clock:
    /// the row's session start less this one's (zero for its own session, so its times
    /// come back exactly as stored).
    fn shift(&self, session: i64) -> Result<f64, StoreError> {
        if session == self.session {
            return Ok(0.0);
        }
        if let Some(start) = self.session_starts.borrow().get(&session) {
            return Ok(start - unix_seconds(self.session_start));
        }
        let start: Option<f64> = self
            .conn
            .prepare_cached("SELECT started_unix FROM sessions WHERE id = ?1")
            .and_then(|mut s| s.query_row(params![session], |r| r.get(0)).optional())
            .map_err(|e| self.sql(e))?;
        let start = start.ok_or_else(|| StoreError::Corrupt {
            path: self.path.clone(),
            what: format!("session {session}"),
            problem: "rows name a session the sessions table does not hold".into(),
        })?;
        self.session_starts.borrow_mut().insert(session, start);
        Ok(start - unix_seconds(self.session_start))
    }

    /// A read-only reader on an existing store file, on a connection of its own, for the
    /// newest session in it (a server's reader pool, `ripley ask --db`). It sees
    /// committed rows; it never writes, so a running pipeline's file is safe to open.
    pub fn open(path: &Path) -> Result<Reader, StoreError> {
        check_magic(path)?;
        if !path.is_file() {
            return Err(StoreError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such store file"),
            });
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| sql_error(path, e))?;
        conn.busy_timeout(BUSY_TIMEOUT)
            .map_err(|e| sql_error(path, e))?;
        conn.set_prepared_statement_cache_capacity(STATEMENT_CACHE);
        let newest: Option<(i64, f64)> = conn
            .query_row(
                "SELECT id, started_unix FROM sessions ORDER BY id DESC LIMIT 1",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(|e| sql_error(path, e))?;
        let (session, started) = newest.ok_or_else(|| StoreError::Corrupt {
            path: path.to_path_buf(),
            what: "sessions".into(),
            problem: "the file holds no session".into(),
        })?;
        let session_start = DateTime::<Utc>::from_timestamp_micros((started * 1e6).round() as i64)
            .ok_or_else(|| StoreError::Corrupt {
                path: path.to_path_buf(),
                what: "session start".into(),
                problem: format!("{started} is not a representable Unix time"),
            })?;
        Ok(Reader {
            conn,
            path: path.to_path_buf(),
            session,
            session_start,
            session_starts: RefCell::default(),
        })
    }

    /// The file this reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The instant the current session started.
    pub fn session_start(&self) -> DateTime<Utc> {
        self.session_start
    }

    /// Events that pass the filter, in id order, one page.
    pub fn events(&self, query: &EventQuery) -> Result<EventPage, StoreError> {
        let limit = match query.limit {
            0 => MAX_LIMIT,
            n => n.min(MAX_LIMIT),
        };
        let mut sql = String::from(EVENT_COLUMNS);
        let mut values: Vec<rusqlite::types::Value> = Vec::new();
        let mut clauses: Vec<String> = Vec::new();
        if !query.kinds.is_empty() {
            let marks = vec!["?"; query.kinds.len()].join(",");
            clauses.push(format!("kind IN ({marks})"));
            values.extend(query.kinds.iter().map(|k| k.as_str().to_string().into()));
        }
        if let Some(subject) = &query.subject {
            clauses.push("subject = ?".into());
            values.push(subject.clone().into());
        }
        if let Some(object) = &query.object {
            clauses.push("object = ?".into());
            values.push(object.clone().into());
        }
        if let Some(since) = query.since {
            clauses.push("at_unix >= ?".into());
            values.push(self.at_unix(since).into());
        }
        if let Some(until) = query.until {
            clauses.push("at_unix <= ?".into());
            values.push(self.at_unix(until).into());
        }
        if let Some(cursor) = query.cursor {
            clauses.push(
                if query.newest_first {
                    "id < ?"
                } else {
                    "id > ?"
                }
                .into(),
            );
            values.push(id_value(cursor)?.into());
        }
        if !clauses.is_empty() {
            sql.push_str(" WHERE ");
            sql.push_str(&clauses.join(" AND "));
        }
        sql.push_str(if query.newest_first {
            " ORDER BY id DESC LIMIT ?"
        } else {
            " ORDER BY id ASC LIMIT ?"
        });
        values.push(i64::try_from(limit).unwrap_or(i64::MAX).into());
        let events = self.collect_events(&sql, params_from_iter(values))?;
        let next = (events.len() == limit)
            .then(|| events.last().map(|e| e.id))
            .flatten();
        Ok(EventPage { events, next })
    }

    /// One event by id.
    pub fn event(&self, id: EventId) -> Result<Option<Event>, StoreError> {
        let sql = format!("{EVENT_COLUMNS} WHERE id = ?");
        Ok(self
            .collect_events(&sql, params![id_value(id)?])?
            .into_iter()
            .next())
    }

    /// Up to `limit` events stored after `id`, oldest first: what a stream subscriber
    /// that reconnects missed.
    pub fn events_after(&self, id: EventId, limit: usize) -> Result<Vec<Event>, StoreError> {
        let query = EventQuery {
            cursor: Some(id),
            limit,
            ..EventQuery::default()
        };
        Ok(self.events(&query)?.events)
    }

    /// The newest event id stored, if any.
    pub fn last_event_id(&self) -> Result<Option<EventId>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT MAX(id) FROM events")
            .map_err(|e| self.sql(e))?;
        let max: Option<i64> = stmt.query_row([], |r| r.get(0)).map_err(|e| self.sql(e))?;
        Ok(max.and_then(|m| u64::try_from(m).ok()).map(EventId))
    }

    /// How many events of each kind lie in the time range (of the current session).
    pub fn counts_by_kind(
        &self,
        since: Option<SessionTime>,
        until: Option<SessionTime>,
    ) -> Result<BTreeMap<EventKind, u64>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT kind, COUNT(*) FROM events WHERE at_unix >= ?1 AND at_unix <= ?2 GROUP BY kind",
            )
            .map_err(|e| self.sql(e))?;
        let from = since.map_or(f64::NEG_INFINITY, |t| self.at_unix(t));
        let to = until.map_or(f64::INFINITY, |t| self.at_unix(t));
        let rows = stmt
            .query_map(params![from, to], |r| {
                Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?))
            })
            .map_err(|e| self.sql(e))?;
        let mut counts = BTreeMap::new();
        for row in rows {
            let (kind, n) = row.map_err(|e| self.sql(e))?;
            let kind = kind.parse().map_err(|problem| StoreError::Corrupt {
                path: self.path.clone(),
                what: "event kind".into(),
                problem,
            })?;
            counts.insert(kind, u64::try_from(n).unwrap_or(0));
        }
        Ok(counts)
    }

    /// The stored moment at or just before a time of the current session: the scene
    /// as it was then, on this session's clock (of any session of the file).
    pub fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT session, moment_json FROM moments \
                 WHERE at_unix <= ?1 ORDER BY at_unix DESC LIMIT 1",
            )
            .map_err(|e| self.sql(e))?;
        let row: Option<(i64, String)> = stmt
            .query_row(params![self.at_unix(t)], |r| Ok((r.get(0)?, r.get(1)?)))
            .optional()
            .map_err(|e| self.sql(e))?;
        drop(stmt);
        let Some((session, json)) = row else {
            return Ok(None);
        };
        let moment = serde_json::from_str::<Moment>(&json).map_err(|e| StoreError::Corrupt {
            path: self.path.clone(),
            what: "moment".into(),
            problem: e.to_string(),
        })?;
        Ok(Some(moment.shifted(self.shift(session)?)))
    }

    /// How many moments are stored.
    pub fn moment_count(&self) -> Result<u64, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT COUNT(*) FROM moments")
            .map_err(|e| self.sql(e))?;
        let n: i64 = stmt.query_row([], |r| r.get(0)).map_err(|e| self.sql(e))?;
        Ok(u64::try_from(n).unwrap_or(0))
    }

    fn collect_events(
        &self,
        sql: &str,
        params: impl rusqlite::Params,
    ) -> Result<Vec<Event>, StoreError> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| self.sql(e))?;
        let rows = stmt
            .query_map(params, |r| {
                Ok(RawEvent {
                    id: r.get(0)?,
                    t_s: r.get(1)?,
                    time: r.get(2)?,
                    detected_s: r.get(3)?,
                    kind: r.get(4)?,
                    subject: r.get(5)?,
                    object: r.get(6)?,
                    evidence: r.get(7)?,
                    session: r.get(8)?,
                })
            })
            .map_err(|e| self.sql(e))?;
        let mut events = Vec::new();
        for raw in rows {
            let mut raw = raw.map_err(|e| self.sql(e))?;
            let shift = self.shift(raw.session)?;
            raw.t_s += shift;
            raw.detected_s += shift;
            events.push(raw.into_event().map_err(|problem| StoreError::Corrupt {
                path: self.path.clone(),
                what: "event".into(),
                problem,
            })?);
        }
        Ok(events)
    }
}

const EVENT_COLUMNS: &str = "SELECT id, t_s, time, detected_s, kind, subject_json, object_json, \
     evidence_json, session FROM events";

/// An event row as SQLite hands it over.
struct RawEvent {
    id: i64,
    t_s: f64,
    time: String,
    detected_s: f64,
    kind: String,
    subject: String,
    object: Option<String>,
    evidence: String,
    /// The session that stored it: to re-base `t_s` onto the reader's clock.
    session: i64,
}

impl RawEvent {
    fn into_event(self) -> Result<Event, String> {
        let json = |what: &str, e: serde_json::Error| format!("event {} {what}: {e}", self.id);
        Ok(Event {
            id: EventId(u64::try_from(self.id).map_err(|e| e.to_string())?),
            t_s: self.t_s,
            time: self.time.clone(),
            kind: self.kind.parse()?,
            subject: serde_json::from_str(&self.subject).map_err(|e| json("subject", e))?,
            object: self
                .object
                .as_deref()
                .map(serde_json::from_str::<ThingRef>)
                .transpose()
                .map_err(|e| json("object", e))?,
            evidence: serde_json::from_str::<Evidence>(&self.evidence)
                .map_err(|e| json("evidence", e))?,
            detected_s: self.detected_s,
        })
    }
}

fn id_value(id: EventId) -> Result<i64, StoreError> {
    i64::try_from(id.0).map_err(|_| StoreError::BadInput {
        what: format!("event id {id}"),
        problem: "beyond the stored id range".into(),
    })
}

fn unix_seconds(t: DateTime<Utc>) -> f64 {
    t.timestamp() as f64 + f64::from(t.timestamp_subsec_nanos()) * 1e-9
}

/// The RFC 3339 (UTC, milliseconds) form of a session time.
pub fn wall_time(session_start: DateTime<Utc>, t: SessionTime) -> String {
    let offset = TimeDelta::microseconds((t.0 * 1e6).round() as i64);
    (session_start + offset).to_rfc3339_opts(SecondsFormat::Millis, true)
}

/// The writer: appends events and moments in batched transactions, and keeps the
/// retention. One per data file.
pub struct Store {
    reader: Reader,
    config: StoreConfig,
    session: i64,
    /// When the open transaction began (`None`: nothing waits for a commit).
    open_since: Option<Instant>,
    /// Stored ids of recent drafts, for composite events' `from_events`.
    drafts: BTreeMap<DraftId, EventId>,
    last_moment: Option<Moment>,
    /// The latest session time appended: "now" for retention.
    latest: Option<SessionTime>,
    last_retention: Option<SessionTime>,
}

impl Store {
    /// Opens (or creates) the store file of `config` for a session that started at
    /// `session_start`. A file that is not a ripley store is refused and left as it was.
    pub fn open(config: StoreConfig, session_start: DateTime<Utc>) -> Result<Self, StoreError> {
        config.validate()?;
        std::fs::create_dir_all(&config.data_dir).map_err(|source| StoreError::Io {
            path: config.data_dir.clone(),
            source,
        })?;
        let path = config.path();
        check_magic(&path)?;
        let conn = Connection::open(&path).map_err(|e| sql_error(&path, e))?;
        conn.busy_timeout(BUSY_TIMEOUT)
            .map_err(|e| sql_error(&path, e))?;
        conn.set_prepared_statement_cache_capacity(STATEMENT_CACHE);
        prepare_schema(&conn, &path)?;
        conn.execute_batch(KIND_THING_INDEXES)
            .map_err(|e| sql_error(&path, e))?;
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(|e| sql_error(&path, e))?;
        conn.pragma_update(None, "synchronous", "NORMAL")
            .map_err(|e| sql_error(&path, e))?;
        conn.execute(
            "INSERT INTO sessions (started_unix, started_at) VALUES (?1, ?2)",
            params![
                unix_seconds(session_start),
                session_start.to_rfc3339_opts(SecondsFormat::Millis, true)
            ],
        )
        .map_err(|e| sql_error(&path, e))?;
        let session = conn.last_insert_rowid();
        Ok(Self {
            reader: Reader {
                conn,
                path,
                session,
                session_start,
                session_starts: RefCell::default(),
            },
            config,
            session,
            open_since: None,
            drafts: BTreeMap::new(),
            last_moment: None,
            latest: None,
            last_retention: None,
        })
    }

    /// The queries, on the writer's connection (they see uncommitted appends too).
    pub fn read(&self) -> &Reader {
        &self.reader
    }

    /// A reader on a connection of its own, for another thread; it sees committed rows.
    pub fn open_reader(&self) -> Result<Reader, StoreError> {
        let path = self.reader.path.clone();
        let conn = Connection::open_with_flags(
            &path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| sql_error(&path, e))?;
        conn.busy_timeout(BUSY_TIMEOUT)
            .map_err(|e| sql_error(&path, e))?;
        conn.set_prepared_statement_cache_capacity(STATEMENT_CACHE);
        Ok(Reader {
            conn,
            path,
            session: self.session,
            session_start: self.reader.session_start,
            session_starts: RefCell::default(),
        })
    }

    /// What earlier sessions of this file leave to this one: the last stored moment
    /// before it began (on this session's clock) and the first object and hand ids no
    /// stored event or that moment uses. Read once at start-up (it scans the id
    /// indexes), before the situation model takes its first frame.
    pub fn past_session(&self) -> Result<PastSession, StoreError> {
        let last_moment = self.reader.moment_at(SessionTime(0.0))?;
        let next = |prefix: &str, in_moment: Option<u32>| -> Result<u32, StoreError> {
            let mut stmt = self
                .reader
                .conn
                .prepare_cached(
                    "SELECT MAX(n) FROM ( \
                     SELECT CAST(substr(subject, ?2) AS INTEGER) AS n FROM events WHERE subject GLOB ?1 \
                     UNION ALL \
                     SELECT CAST(substr(object, ?2) AS INTEGER) FROM events WHERE object GLOB ?1)",
                )
                .map_err(|e| self.reader.sql(e))?;
            let stored: Option<i64> = stmt
                .query_row(
                    params![format!("{prefix}*"), prefix.len() as i64 + 1],
                    |r| r.get(0),
                )
                .map_err(|e| self.reader.sql(e))?;
            let stored = stored.and_then(|n| u32::try_from(n).ok()).unwrap_or(0);
            Ok(stored.max(in_moment.unwrap_or(0)).saturating_add(1))
        };
        let moment_objects = last_moment
            .as_ref()
            .and_then(|m| m.objects.iter().map(|o| o.id.0).max());
        let moment_hands = last_moment
            .as_ref()
            .and_then(|m| m.hands.iter().map(|h| h.id.0).max());
        Ok(PastSession {
            next_object_id: next("obj-", moment_objects)?,
            next_hand_id: next("hand-", moment_hands)?,
            last_moment,
        })
    }

    /// The settings it was opened with.
    pub fn config(&self) -> &StoreConfig {
        &self.config
    }

    /// Stores drafts (in their order), giving each the next id; composite drafts'
    /// `from` become `evidence.from_events`. Either all are appended or none.
    pub fn append_events(&mut self, drafts: &[EventDraft]) -> Result<Vec<Event>, StoreError> {
        for draft in drafts {
            check_draft(draft)?;
        }
        if drafts.is_empty() {
            return Ok(Vec::new());
        }
        self.begin()?;
        self.reader
            .conn
            .execute_batch("SAVEPOINT append_events")
            .map_err(|e| self.reader.sql(e))?;
        let stored = self.insert_events(drafts);
        let end = if stored.is_ok() {
            "RELEASE append_events"
        } else {
            "ROLLBACK TO append_events; RELEASE append_events"
        };
        self.reader
            .conn
            .execute_batch(end)
            .map_err(|e| self.reader.sql(e))?;
        let events = stored?;
        for (draft, event) in drafts.iter().zip(&events) {
            self.drafts.insert(draft.draft, event.id);
            self.note_time(draft.detected);
        }
        while self.drafts.len() > DRAFT_MEMORY {
            self.drafts.pop_first();
        }
        self.commit_if_due()?;
        Ok(events)
    }

    fn insert_events(&mut self, drafts: &[EventDraft]) -> Result<Vec<Event>, StoreError> {
        let mut batch: BTreeMap<DraftId, EventId> = BTreeMap::new();
        let mut events = Vec::with_capacity(drafts.len());
        let start = self.reader.session_start;
        let path = self.reader.path.clone();
        let mut stmt = self
            .reader
            .conn
            .prepare_cached(
                "INSERT INTO events (session, at_unix, t_s, time, detected_s, kind, subject, object, \
                 subject_json, object_json, evidence_json) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
            )
            .map_err(|e| sql_error(&path, e))?;
        for draft in drafts {
            let mut evidence = draft.evidence.clone();
            evidence.from_events = draft
                .from
                .iter()
                .filter_map(|d| batch.get(d).or_else(|| self.drafts.get(d)).copied())
                .collect();
            if evidence.from_events.len() < draft.from.len() {
                tracing::warn!(
                    kind = %draft.kind,
                    "a composite event names drafts the store no longer remembers"
                );
            }
            let time = wall_time(start, draft.t);
            stmt.execute(params![
                self.session,
                unix_seconds(start) + draft.t.0,
                draft.t.0,
                time,
                draft.detected.0,
                draft.kind.as_str(),
                draft.subject.id,
                draft.object.as_ref().map(|o| o.id.as_str()),
                to_json(&draft.subject)?,
                draft.object.as_ref().map(to_json).transpose()?,
                to_json(&evidence)?,
            ])
            .map_err(|e| sql_error(&path, e))?;
            let id = EventId(u64::try_from(self.reader.conn.last_insert_rowid()).unwrap_or(0));
            batch.insert(draft.draft, id);
            events.push(Event {
                id,
                t_s: draft.t.0,
                time,
                kind: draft.kind,
                subject: draft.subject.clone(),
                object: draft.object.clone(),
                evidence,
                detected_s: draft.detected.0,
            });
        }
        Ok(events)
    }

    /// Offers one moment to the history: it is stored when something in it changed
    /// beyond the tolerance since the last stored one, or `moment_every_s` has passed.
    /// Returns whether it was stored.
    pub fn append_moment(&mut self, moment: &Moment) -> Result<bool, StoreError> {
        if !moment.t.0.is_finite() {
            return Err(StoreError::BadInput {
                what: "a moment".into(),
                problem: format!("its time is {}", moment.t.0),
            });
        }
        let due = self.last_moment.as_ref().is_none_or(|last| {
            moment.t.0 - last.t.0 >= self.config.moment_every_s
                || changed(last, moment, self.config.moment_tolerance_m)
        });
        if !due {
            return Ok(false);
        }
        let json = serde_json::to_string(moment).map_err(|e| StoreError::BadInput {
            what: "a moment".into(),
            problem: e.to_string(),
        })?;
        self.begin()?;
        let at = self.reader.at_unix(moment.t);
        let mut stmt = self
            .reader
            .conn
            .prepare_cached(
                "INSERT INTO moments (at_unix, session, t_s, moment_json) VALUES (?1, ?2, ?3, ?4)",
            )
            .map_err(|e| self.reader.sql(e))?;
        stmt.execute(params![at, self.session, moment.t.0, json])
            .map_err(|e| sql_error(&self.reader.path, e))?;
        drop(stmt);
        self.last_moment = Some(moment.clone());
        self.note_time(moment.t);
        self.commit_if_due()?;
        Ok(true)
    }

    /// Commits what is waiting, and applies the retention when it is due.
    pub fn flush(&mut self) -> Result<(), StoreError> {
        let due = match (self.latest, self.last_retention) {
            (Some(now), Some(last)) => now.0 - last.0 >= RETENTION_EVERY_S,
            (Some(_), None) => true,
            _ => false,
        };
        if due {
            self.apply_retention()?;
        }
        self.commit()
    }

    /// Drops moments older than `history_retention_s` and events older than
    /// `events_retention_s` before the latest time appended; returns how many
    /// (moments, events) went.
    pub fn apply_retention(&mut self) -> Result<(u64, u64), StoreError> {
        let Some(now) = self.latest else {
            return Ok((0, 0));
        };
        self.last_retention = Some(now);
        self.begin()?;
        let now_unix = self.reader.at_unix(now);
        let conn = &self.reader.conn;
        let moments = conn
            .prepare_cached("DELETE FROM moments WHERE at_unix < ?1")
            .and_then(|mut s| s.execute(params![now_unix - self.config.history_retention_s]))
            .map_err(|e| self.reader.sql(e))?;
        let events = match self.config.events_retention_s {
            Some(keep) => conn
                .prepare_cached("DELETE FROM events WHERE at_unix < ?1")
                .and_then(|mut s| s.execute(params![now_unix - keep]))
                .map_err(|e| self.reader.sql(e))?,
            None => 0,
        };
        Ok((moments as u64, events as u64))
    }

    fn note_time(&mut self, t: SessionTime) {
        if self.latest.is_none_or(|l| t.0 > l.0) {
            self.latest = Some(t);
        }
    }

    fn begin(&mut self) -> Result<(), StoreError> {
        if self.open_since.is_none() {
            self.reader
                .conn
                .execute_batch("BEGIN IMMEDIATE")
                .map_err(|e| self.reader.sql(e))?;
            self.open_since = Some(Instant::now());
        }
        Ok(())
    }

    fn commit(&mut self) -> Result<(), StoreError> {
        if self.open_since.take().is_some() {
            self.reader
                .conn
                .execute_batch("COMMIT")
                .map_err(|e| self.reader.sql(e))?;
        }
        Ok(())
    }

    fn commit_if_due(&mut self) -> Result<(), StoreError> {
        let interval = Duration::from_millis(self.config.flush_interval_ms);
        if self
            .open_since
            .is_some_and(|since| since.elapsed() >= interval)
        {
            self.commit()?;
        }
        Ok(())
    }
}

impl Drop for Store {
    fn drop(&mut self) {
        if let Err(e) = self.commit() {
            tracing::error!(error = %e, "the store's last writes could not be committed");
        }
    }
}

/// The JSON text of an event's part (subject, object, evidence).
fn to_json<T: Serialize>(value: &T) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|e| StoreError::BadInput {
        what: "an event".into(),
        problem: e.to_string(),
    })
}

fn check_draft(draft: &EventDraft) -> Result<(), StoreError> {
    let bad = |problem: String| {
        Err(StoreError::BadInput {
            what: format!("an event draft ({})", draft.kind),
            problem,
        })
    };
    if !(draft.t.0.is_finite() && draft.detected.0.is_finite()) {
        return bad(format!(
            "its times are t = {}, detected = {}",
            draft.t.0, draft.detected.0
        ));
    }
    let positions = std::iter::once(&draft.subject).chain(draft.object.as_ref());
    if positions.flat_map(|r| r.position).any(|c| !c.is_finite()) {
        return bad("a position is not a finite number".into());
    }
    Ok(())
}

/// Whether anything in `now` differs from `last` enough to keep: a thing came or went,
/// moved beyond `tolerance_m`, or changed its state (presence, touch, pointing).
fn changed(last: &Moment, now: &Moment, tolerance_m: f64) -> bool {
    if last.objects.len() != now.objects.len() || last.hands.len() != now.hands.len() {
        return true;
    }
    let objects_changed = now.objects.iter().any(|o| {
        last.object(o.id).is_none_or(|l| {
            l.position.distance(o.position).0 > tolerance_m
                || l.presence != o.presence
                || l.moving != o.moving
        })
    });
    let hands_changed = now.hands.iter().any(|h| {
        last.hand(h.id).is_none_or(|l| {
            l.tip.distance(h.tip).0 > tolerance_m
                || l.touching != h.touching
                || l.pointing_at != h.pointing_at
                || l.moving != h.moving
        })
    });
    objects_changed || hands_changed
}

/// Refuses, before SQLite touches it, a file that is not an SQLite database.
fn check_magic(path: &Path) -> Result<(), StoreError> {
    use std::io::Read;
    let mut file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(StoreError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    let mut head = Vec::with_capacity(SQLITE_MAGIC.len());
    file.by_ref()
        .take(SQLITE_MAGIC.len() as u64)
        .read_to_end(&mut head)
        .map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    // An empty file is an empty database to SQLite; anything else must start right.
    if head.is_empty() || head == SQLITE_MAGIC {
        Ok(())
    } else {
        Err(StoreError::NotADatabase {
            path: path.to_path_buf(),
        })
    }
}

/// Creates the schema in a new file, or checks that an existing one is ours.
fn prepare_schema(conn: &Connection, path: &Path) -> Result<(), StoreError> {
    let sql = |e| sql_error(path, e);
    let version: i64 = conn
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .map_err(sql)?;
    let tables: Vec<String> = {
        let mut stmt = conn
            .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
            .map_err(sql)?;
        let rows = stmt.query_map([], |r| r.get(0)).map_err(sql)?;
        rows.collect::<Result<_, _>>().map_err(sql)?
    };
    let foreign = || StoreError::Foreign {
        path: path.to_path_buf(),
        tables: if tables.is_empty() {
            format!("none, user_version {version}")
        } else {
            tables.join(", ")
        },
    };
    match version {
        0 if tables.is_empty() => conn
            .execute_batch(&format!(
                "BEGIN; {SCHEMA} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"
            ))
            .map_err(sql),
        SCHEMA_VERSION => {
            let ours = tables.iter().all(|t| OUR_TABLES.contains(&t.as_str()))
                && ["events", "moments", "sessions"]
                    .iter()
                    .all(|t| tables.iter().any(|have| have == t));
            if ours { Ok(()) } else { Err(foreign()) }
        }
        found if found > SCHEMA_VERSION => Err(StoreError::NewerSchema {
            path: path.to_path_buf(),
            found,
            supported: SCHEMA_VERSION,
        }),
        _ => Err(foreign()),
    }
}

#[cfg(test)]
#[path = "store_tests.rs"]
mod tests;

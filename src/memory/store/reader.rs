//! The queries: events by filter and page, single events, counts, and moments.

use super::query::{EventPage, EventQuery, MAX_LIMIT, TimeOrder, time_then_id};
use super::schema::check_magic;
use super::{BUSY_TIMEOUT, STATEMENT_CACHE, StoreError, sql_error, unix_seconds};
use crate::frame::SessionTime;
use crate::memory::event::{Event, EventId, EventKind, Evidence, ThingKind, ThingRef};
use crate::situation::moment::Moment;
use chrono::{DateTime, Utc};
use rusqlite::{Connection, OpenFlags, OptionalExtension, params, params_from_iter};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Read access to a store: the queries. [`Store::read`] gives the writer's own
/// connection; [`Store::open_reader`] a separate one for another thread.
pub struct Reader {
    pub(super) conn: Connection,
    pub(super) path: PathBuf,
    /// The session whose clock answers are given on.
    pub(super) session: i64,
    pub(super) session_start: DateTime<Utc>,
    /// Start instants (Unix seconds) of earlier sessions, read once each.
    pub(super) session_starts: RefCell<BTreeMap<i64, f64>>,
}

impl Reader {
    pub(super) fn sql(&self, e: rusqlite::Error) -> StoreError {
        sql_error(&self.path, e)
    }

    pub(super) fn at_unix(&self, t: SessionTime) -> f64 {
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

    /// Events that pass the filter, in (time, id) order, one page. A query over several
    /// kinds reads each kind down its own index and merges them.
    pub fn events(&self, query: &EventQuery) -> Result<EventPage, StoreError> {
        let limit = query.bounded_limit();
        if limit == 0 {
            return Ok(EventPage::default());
        }
        let cursor = query.cursor.map(|id| self.position(id)).transpose()?;
        let mut kinds = query.kinds.clone();
        kinds.sort();
        kinds.dedup();
        let events = match kinds.as_slice() {
            [] => self.select_events(query, None, cursor, limit)?,
            [kind] => self.select_events(query, Some(*kind), cursor, limit)?,
            several => {
                let mut merged = Vec::new();
                for kind in several {
                    merged.extend(self.select_events(query, Some(*kind), cursor, limit)?);
                }
                merged.sort_by(time_then_id);
                if query.order == TimeOrder::Descending {
                    merged.reverse();
                }
                merged.truncate(limit);
                merged
            }
        };
        Ok(EventPage::of(events, limit))
    }

    /// Where a cursor's event lies in the order: its instant and id.
    fn position(&self, id: EventId) -> Result<(f64, i64), StoreError> {
        let row = id_value(id)?;
        let at: Option<f64> = self
            .conn
            .prepare_cached("SELECT at_unix FROM events WHERE id = ?1")
            .and_then(|mut s| s.query_row(params![row], |r| r.get(0)).optional())
            .map_err(|e| self.sql(e))?;
        let at = at.ok_or_else(|| StoreError::BadInput {
            what: format!("cursor {id}"),
            problem: "it names no stored event (never stored, or dropped by the retention); \
                      start again without a cursor"
                .into(),
        })?;
        Ok((at, row))
    }

    /// One kind (or any) of the query, in its order, from the index ending in `at_unix`.
    fn select_events(
        &self,
        query: &EventQuery,
        kind: Option<EventKind>,
        cursor: Option<(f64, i64)>,
        limit: usize,
    ) -> Result<Vec<Event>, StoreError> {
        let (sql, values) = self.event_sql(query, kind, cursor, limit);
        self.collect_events(&sql, params_from_iter(values))
    }

    /// The statement and its values for [`Self::select_events`].
    pub(super) fn event_sql(
        &self,
        query: &EventQuery,
        kind: Option<EventKind>,
        cursor: Option<(f64, i64)>,
        limit: usize,
    ) -> (String, Vec<rusqlite::types::Value>) {
        let mut sql = String::from(EVENT_COLUMNS);
        let mut values: Vec<rusqlite::types::Value> = Vec::new();
        let mut clauses: Vec<&str> = Vec::new();
        if let Some(kind) = kind {
            clauses.push("kind = ?");
            values.push(kind.as_str().to_string().into());
        }
        if let Some(subject_kind) = query.subject_kind {
            clauses.push("json_extract(subject_json, '$.kind') = ?");
            values.push(thing_kind_name(subject_kind).to_string().into());
        }
        if let Some(subject) = &query.subject {
            clauses.push("subject = ?");
            values.push(subject.clone().into());
        }
        if let Some(object) = &query.object {
            clauses.push("object = ?");
            values.push(object.clone().into());
        }
        if let Some(since) = query.since {
            clauses.push("at_unix >= ?");
            values.push(self.at_unix(since).into());
        }
        if let Some(until) = query.until {
            clauses.push("at_unix <= ?");
            values.push(self.at_unix(until).into());
        }
        let descending = query.order == TimeOrder::Descending;
        if let Some((at, id)) = cursor {
            // The first term bounds the index range; the second steps past the
            // cursor's own instant by id.
            clauses.push(if descending {
                "at_unix <= ? AND (at_unix < ? OR id < ?)"
            } else {
                "at_unix >= ? AND (at_unix > ? OR id > ?)"
            });
            values.extend([at.into(), at.into(), id.into()]);
        }
        if !clauses.is_empty() {
            sql.push_str(" WHERE ");
            sql.push_str(&clauses.join(" AND "));
        }
        sql.push_str(if descending {
            " ORDER BY at_unix DESC, id DESC LIMIT ?"
        } else {
            " ORDER BY at_unix ASC, id ASC LIMIT ?"
        });
        values.push(i64::try_from(limit).unwrap_or(i64::MAX).into());
        (sql, values)
    }

    /// One event by id.
    pub fn event(&self, id: EventId) -> Result<Option<Event>, StoreError> {
        let sql = format!("{EVENT_COLUMNS} WHERE id = ?");
        Ok(self
            .collect_events(&sql, params![id_value(id)?])?
            .into_iter()
            .next())
    }

    /// Up to `limit` events stored after `id`, in the order they were stored: what a
    /// stream subscriber that reconnects missed (the stream sends events as they are
    /// stored, so its order is the id order, not the time order of queries).
    pub fn events_after(&self, id: EventId, limit: usize) -> Result<Vec<Event>, StoreError> {
        let sql = format!("{EVENT_COLUMNS} WHERE id > ? ORDER BY id ASC LIMIT ?");
        let limit = i64::try_from(limit.min(MAX_LIMIT)).unwrap_or(i64::MAX);
        self.collect_events(&sql, params![id_value(id)?, limit])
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
        self.moment_where(
            "SELECT session, moment_json FROM moments \
             WHERE at_unix <= ?1 ORDER BY at_unix DESC LIMIT 1",
            t,
        )
    }

    /// The one moment `sql` selects for time `t`, re-based onto this session's clock.
    fn moment_where(&self, sql: &str, t: SessionTime) -> Result<Option<Moment>, StoreError> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| self.sql(e))?;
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

    /// The stored moment at or just after a time of the current session (the first
    /// scene of a run, "at the start"), on this session's clock.
    pub fn moment_after(&self, t: SessionTime) -> Result<Option<Moment>, StoreError> {
        self.moment_where(
            "SELECT session, moment_json FROM moments \
             WHERE at_unix >= ?1 ORDER BY at_unix ASC LIMIT 1",
            t,
        )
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

/// A thing kind as the stored JSON spells it (serde's snake_case).
fn thing_kind_name(kind: ThingKind) -> &'static str {
    match kind {
        ThingKind::Hand => "hand",
        ThingKind::Object => "object",
        ThingKind::Human => "human",
        ThingKind::Eyes => "eyes",
    }
}

//! The writer: batched appends of events and moments, sessions, and retention.

use super::reader::Reader;
use super::schema::{ORDER_INDEXES, check_integrity, check_magic, prepare_schema};
use super::{
    BUSY_TIMEOUT, STATEMENT_CACHE, StoreConfig, StoreError, sql_error, unix_seconds, wall_time,
};
use crate::frame::SessionTime;
use crate::memory::detectors::{DraftId, EventDraft};
use crate::memory::event::{Event, EventId};
use crate::situation::model::PastSession;
use crate::situation::moment::Moment;
use chrono::{DateTime, SecondsFormat, Utc};
use rusqlite::{Connection, OpenFlags, params};
use serde::Serialize;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How many recent drafts keep their stored id, so composite events built on them
/// can name them (a pick-up's touch may be minutes old; a put-down names the pick-up).
const DRAFT_MEMORY: usize = 65_536;

/// Session seconds between two retention passes.
const RETENTION_EVERY_S: f64 = 10.0;

/// Event ids claimed per durable reservation. Each claim costs one extra commit; a
/// crash leaves at most this many ids unused (a gap, never a reuse).
const ID_BLOCK: i64 = 1024;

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
    /// The id the next event gets.
    next_event_id: i64,
    /// The highest id whose claim is committed (`sqlite_sequence` of `events`): no id
    /// above it is handed out before a new claim reaches the file, so ids published
    /// before a crash are never given to other events after it.
    reserved_through: i64,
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
        // Every check that can refuse the file runs before the first write to it.
        check_integrity(&conn, &path)?;
        prepare_schema(&conn, &path)?;
        conn.execute_batch(ORDER_INDEXES)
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
        let claimed: i64 = conn
            .query_row(
                "SELECT MAX(COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'events'), 0), \
                 COALESCE((SELECT MAX(id) FROM events), 0))",
                [],
                |r| r.get(0),
            )
            .map_err(|e| sql_error(&path, e))?;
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
            next_event_id: claimed + 1,
            reserved_through: claimed,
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
        self.claim_ids(drafts.len())?;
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
        self.next_event_id += events.len() as i64;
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

    /// Makes sure the next `count` ids are claimed durably: when they are not, raises
    /// the claim by a block and commits it (with whatever else waits) before any of
    /// them is handed out.
    fn claim_ids(&mut self, count: usize) -> Result<(), StoreError> {
        let last_needed = self.next_event_id + count as i64 - 1;
        if last_needed <= self.reserved_through {
            return Ok(());
        }
        let claim = last_needed.max(self.reserved_through) + ID_BLOCK;
        self.begin()?;
        let conn = &self.reader.conn;
        let updated = conn
            .prepare_cached("UPDATE sqlite_sequence SET seq = ?1 WHERE name = 'events'")
            .and_then(|mut s| s.execute(params![claim]))
            .map_err(|e| self.reader.sql(e))?;
        if updated == 0 {
            conn.prepare_cached("INSERT INTO sqlite_sequence (name, seq) VALUES ('events', ?1)")
                .and_then(|mut s| s.execute(params![claim]))
                .map_err(|e| self.reader.sql(e))?;
        }
        self.commit()?;
        self.reserved_through = claim;
        Ok(())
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
                 subject_json, object_json, evidence_json, id) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
            )
            .map_err(|e| sql_error(&path, e))?;
        for (draft, id) in drafts.iter().zip(self.next_event_id..) {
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
                id,
            ])
            .map_err(|e| sql_error(&path, e))?;
            let id = EventId(u64::try_from(id).unwrap_or(0));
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

#[cfg(test)]
impl Store {
    /// What a SIGKILL leaves: the open transaction is lost, nothing else is done.
    pub(super) fn crash(mut self) {
        if self.open_since.take().is_some() {
            let _ = self.reader.conn.execute_batch("ROLLBACK");
        }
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
/// moved beyond `tolerance_m`, or changed its state (presence, touch, pointing, the
/// shape and size words).
fn changed(last: &Moment, now: &Moment, tolerance_m: f64) -> bool {
    if last.objects.len() != now.objects.len() || last.hands.len() != now.hands.len() {
        return true;
    }
    let objects_changed = now.objects.iter().any(|o| {
        last.object(o.id).is_none_or(|l| {
            l.position.distance(o.position).0 > tolerance_m
                || l.presence != o.presence
                || l.moving != o.moving
                || l.shape != o.shape
                || l.size != o.size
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

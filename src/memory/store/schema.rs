//! The file's layout: the tables, their indexes, and the checks that refuse a file
//! that is not a ripley store.

use super::{StoreError, sql_error};
use rusqlite::Connection;
use std::path::Path;

/// The schema this code writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 1;

/// The first 16 bytes of every SQLite 3 database file.
const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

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
CREATE TABLE moments (
    at_unix REAL NOT NULL,
    session INTEGER NOT NULL REFERENCES sessions(id),
    t_s REAL NOT NULL,
    moment_json TEXT NOT NULL
);
CREATE INDEX moments_at ON moments(at_unix);
";

/// The indexes of the one event order, (time, id): every index ends in `at_unix`, and
/// SQLite appends the id, so "the last touch of obj-2" is one step down an index, and
/// a page after a cursor one range. Made at open, so files written before them get
/// them too (once, on the writer's first open); the indexes of the id order the store
/// once kept go.
pub(super) const ORDER_INDEXES: &str = "
CREATE INDEX IF NOT EXISTS events_t ON events(at_unix);
CREATE INDEX IF NOT EXISTS events_kind_subject_t ON events(kind, subject, at_unix);
CREATE INDEX IF NOT EXISTS events_kind_object_t ON events(kind, object, at_unix);
DROP INDEX IF EXISTS events_kind;
DROP INDEX IF EXISTS events_subject;
DROP INDEX IF EXISTS events_object;
DROP INDEX IF EXISTS events_kind_subject;
DROP INDEX IF EXISTS events_kind_object;
";

/// The tables of [`SCHEMA`]: a file with other tables is not ours.
const OUR_TABLES: [&str; 4] = ["events", "moments", "sessions", "sqlite_sequence"];

/// Refuses, before SQLite touches it, a file that is not an SQLite database.
pub(super) fn check_magic(path: &Path) -> Result<(), StoreError> {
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

/// How many of `quick_check`'s complaints an error quotes.
const PROBLEMS_QUOTED: usize = 3;

/// Refuses a file whose pages do not pass `PRAGMA quick_check` (b-tree structure, page
/// and record formats; it reads every page, so it costs a pass over the file at open).
pub(super) fn check_integrity(conn: &Connection, path: &Path) -> Result<(), StoreError> {
    let sql = |e: rusqlite::Error| {
        if e.sqlite_error_code() == Some(rusqlite::ErrorCode::DatabaseCorrupt) {
            StoreError::Damaged {
                path: path.to_path_buf(),
                problems: e.to_string(),
            }
        } else {
            sql_error(path, e)
        }
    };
    let mut stmt = conn
        .prepare(&format!("PRAGMA quick_check({PROBLEMS_QUOTED})"))
        .map_err(sql)?;
    let found: Vec<String> = stmt
        .query_map([], |r| r.get(0))
        .map_err(sql)?
        .collect::<Result<_, _>>()
        .map_err(sql)?;
    if found.iter().all(|line| line == "ok") {
        Ok(())
    } else {
        Err(StoreError::Damaged {
            path: path.to_path_buf(),
            problems: found.join("; "),
        })
    }
}

/// Creates the schema in a new file, or checks that an existing one is ours.
pub(super) fn prepare_schema(conn: &Connection, path: &Path) -> Result<(), StoreError> {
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

//! The messages between eyes and memory: a header (schema version, robot, the
//! sender's session start and clock, a sequence number) and a body, as JSON.
//!
//! The schema version is `MAJOR.MINOR`. A minor step only adds fields a reader may
//! ignore; a major step may change anything, so a message of another major version is
//! refused before its body is read: never misread.

use chrono::{DateTime, Utc};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// The version of the messages this build writes.
/// 1.1: the eyes' pairs carry the memory's last gap (`memory_gap`).
pub const SCHEMA: SchemaVersion = SchemaVersion { major: 1, minor: 1 };

/// A schema version, written `"MAJOR.MINOR"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SchemaVersion {
    /// Readers refuse another major version.
    pub major: u32,
    /// Readers of the same major version read any minor one.
    pub minor: u32,
}

impl fmt::Display for SchemaVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

impl std::str::FromStr for SchemaVersion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (major, minor) = s
            .split_once('.')
            .ok_or_else(|| format!("schema {s:?}: not MAJOR.MINOR"))?;
        let number = |part: &str| {
            part.parse::<u32>()
                .map_err(|_| format!("schema {s:?}: not MAJOR.MINOR"))
        };
        Ok(SchemaVersion {
            major: number(major)?,
            minor: number(minor)?,
        })
    }
}

impl Serialize for SchemaVersion {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for SchemaVersion {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// What every message says about itself and its sender.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// The schema the message is written in.
    pub schema: SchemaVersion,
    /// The robot it is about.
    pub robot: String,
    /// The wall-clock instant of the sender's session time 0, on the sender's clock: a
    /// new value means the sender restarted.
    pub session_start: DateTime<Utc>,
    /// The sender's wall clock when it sent the message (the memory's offset estimate).
    pub sent: DateTime<Utc>,
    /// Counts the sender's messages on this key from 0 in each of its sessions: the
    /// receiver sees gaps and duplicates.
    pub seq: u64,
}

/// A header and a body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Message<T> {
    /// About the message.
    pub header: Header,
    /// What it carries.
    pub body: T,
}

/// A message that cannot be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Not JSON, or no header with a schema version.
    #[error("not a ripley message (no header with a schema version): {0}")]
    NoHeader(String),
    /// A peer speaking another major version: refused, not misread.
    #[error(
        "refused: the peer writes schema {theirs}, this ripley reads {}.x; \
         run the same major version on both sides",
        ours.major
    )]
    OtherMajor {
        /// The message's version.
        theirs: SchemaVersion,
        /// This build's.
        ours: SchemaVersion,
    },
    /// The right version, but the body does not parse.
    #[error("schema {schema} message with a body that does not parse: {reason}")]
    BadBody {
        /// The message's version.
        schema: SchemaVersion,
        /// What serde said.
        reason: String,
    },
}

/// The part of a message read before anything else.
#[derive(Deserialize)]
struct Probe {
    header: ProbeHeader,
}

#[derive(Deserialize)]
struct ProbeHeader {
    schema: SchemaVersion,
}

/// The bytes of `message`.
pub fn encode<T: Serialize>(message: &Message<T>) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec(message)
}

/// Reads a message, refusing another major version before the body is looked at.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<Message<T>, WireError> {
    let probe: Probe =
        serde_json::from_slice(bytes).map_err(|e| WireError::NoHeader(e.to_string()))?;
    let theirs = probe.header.schema;
    if theirs.major != SCHEMA.major {
        return Err(WireError::OtherMajor {
            theirs,
            ours: SCHEMA,
        });
    }
    serde_json::from_slice(bytes).map_err(|e| WireError::BadBody {
        schema: theirs,
        reason: e.to_string(),
    })
}

/// A sender's numbering of one key: a header per message.
#[derive(Clone, Debug)]
pub struct Sender {
    robot: String,
    session_start: DateTime<Utc>,
    next_seq: u64,
}

impl Sender {
    /// Numbering from 0 for `robot` in the session that started at `session_start`.
    pub fn new(robot: &str, session_start: DateTime<Utc>) -> Self {
        Self {
            robot: robot.to_owned(),
            session_start,
            next_seq: 0,
        }
    }

    /// The next message, sent now.
    pub fn wrap<T>(&mut self, body: T) -> Message<T> {
        let header = Header {
            schema: SCHEMA,
            robot: self.robot.clone(),
            session_start: self.session_start,
            sent: Utc::now(),
            seq: self.next_seq,
        };
        self.next_seq += 1;
        Message { header, body }
    }
}

/// What a receiver makes of a message's sequence number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// The next one (or the first of a sender's session).
    InOrder,
    /// After `missed` messages that never came.
    AfterGap {
        /// How many were lost.
        missed: u64,
    },
    /// Already had, or older than one already had: dropped.
    Stale,
}

/// The receiving side of [`Sender`]: in order, none twice, gaps counted.
#[derive(Clone, Debug, Default)]
pub struct Receiver {
    last: Option<(DateTime<Utc>, u64)>,
}

impl Receiver {
    /// Where `header` stands among what came before from its sender.
    pub fn arrive(&mut self, header: &Header) -> Arrival {
        let arrival = match self.last {
            Some((session, last)) if session == header.session_start => {
                if header.seq <= last {
                    return Arrival::Stale;
                }
                match header.seq - last - 1 {
                    0 => Arrival::InOrder,
                    missed => Arrival::AfterGap { missed },
                }
            }
            // An older session than the one being heard: a late message of a sender
            // that has restarted since.
            Some((session, _)) if header.session_start < session => return Arrival::Stale,
            _ => Arrival::InOrder,
        };
        self.last = Some((header.session_start, header.seq));
        arrival
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start() -> DateTime<Utc> {
        "2026-05-01T10:00:00Z".parse().unwrap()
    }

    #[test]
    fn a_message_reads_back_as_written() {
        let mut sender = Sender::new("r1", start());
        let message = sender.wrap(vec![1.5, 2.25]);
        let read: Message<Vec<f64>> = decode(&encode(&message).unwrap()).unwrap();
        assert_eq!(read, message);
        assert_eq!(read.header.schema, SCHEMA);
        assert_eq!(sender.wrap(()).header.seq, 1);
    }

    #[test]
    fn another_major_version_is_refused_before_its_body_is_read() {
        // A body this build could not read at all: refused for the version, not the body.
        let text = r#"{"header":{"schema":"2.0","robot":"r1"},"body":{"new":"shape"}}"#;
        let error = decode::<Vec<f64>>(text.as_bytes()).unwrap_err();
        assert_eq!(
            error,
            WireError::OtherMajor {
                theirs: SchemaVersion { major: 2, minor: 0 },
                ours: SCHEMA
            }
        );
        let line = error.to_string();
        assert!(line.contains("schema 2.0"), "{line}");
        assert!(line.contains("reads 1.x"), "{line}");
    }

    #[test]
    fn a_newer_minor_version_is_read_and_its_new_fields_ignored() {
        let mut message = Sender::new("r1", start()).wrap(serde_json::json!({"x": 1}));
        message.header.schema = SchemaVersion { major: 1, minor: 7 };
        let mut value = serde_json::to_value(&message).unwrap();
        value["header"]["added_in_1_7"] = serde_json::json!(true);
        #[derive(Deserialize, Debug)]
        struct Body {
            x: i32,
        }
        let read: Message<Body> = decode(&serde_json::to_vec(&value).unwrap()).unwrap();
        assert_eq!((read.header.schema.minor, read.body.x), (7, 1));
    }

    #[test]
    fn garbage_and_bad_bodies_are_told_apart() {
        assert!(matches!(
            decode::<()>(b"\x00\x01 not json"),
            Err(WireError::NoHeader(_))
        ));
        assert!(matches!(
            decode::<()>(br#"{"header":{"schema":"one"}}"#),
            Err(WireError::NoHeader(_))
        ));
        let message = Sender::new("r1", start()).wrap("text");
        assert!(matches!(
            decode::<Vec<f64>>(&encode(&message).unwrap()),
            Err(WireError::BadBody { .. })
        ));
    }

    #[test]
    fn the_receiver_keeps_order_drops_repeats_and_counts_gaps() {
        let mut sender = Sender::new("r1", start());
        let headers: Vec<Header> = (0..6).map(|_| sender.wrap(()).header).collect();
        let mut receiver = Receiver::default();
        assert_eq!(receiver.arrive(&headers[0]), Arrival::InOrder);
        assert_eq!(receiver.arrive(&headers[1]), Arrival::InOrder);
        assert_eq!(receiver.arrive(&headers[1]), Arrival::Stale);
        assert_eq!(
            receiver.arrive(&headers[4]),
            Arrival::AfterGap { missed: 2 }
        );
        assert_eq!(receiver.arrive(&headers[3]), Arrival::Stale);
        assert_eq!(receiver.arrive(&headers[5]), Arrival::InOrder);
        // The sender restarts: its numbering starts again, and the old session's
        // late messages are stale.
        let mut restarted = Sender::new("r1", start() + chrono::TimeDelta::seconds(30));
        assert_eq!(
            receiver.arrive(&restarted.wrap(()).header),
            Arrival::InOrder
        );
        assert_eq!(receiver.arrive(&headers[5]), Arrival::Stale);
    }
}

//! The pipeline across two processes (issue 14): the eyes (cameras to stereo) publish
//! stereo percepts, the memory (situation model, memory, API) subscribes, over Zenoh.
//!
//! Plain parts, built with or without the `zenoh` feature: [`LinkConfig`] (`[link]`,
//! the roles and endpoints), [`wire`] (the messages and their schema version) and
//! [`clock`] (the eyes' clock on the memory's side). The transport itself is
//! [`zenoh`](self::zenoh) (feature `zenoh`); the key expressions are [`keys`].

pub mod body;
pub mod clock;
pub mod keys;
pub mod outage;
pub mod wire;
#[cfg(feature = "zenoh")]
pub mod zenoh;

use serde::{Deserialize, Serialize};
use std::sync::Mutex;
use std::time::Instant;
use utoipa::ToSchema;

/// The link as the memory sees it (`GET /v1/health`, `link`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LinkSnapshot {
    /// This process's role (`memory`).
    pub role: String,
    /// The robot whose percepts this memory takes.
    pub robot: String,
    /// The eyes' liveliness token is up.
    pub eyes_alive: bool,
    /// No percepts came for `link.stale_after_ms`: the scene is as last seen, not now.
    pub stale: bool,
    /// Seconds since the last percepts arrived (absent: none yet).
    pub percept_age_s: Option<f64>,
    /// Percept messages taken in.
    pub percepts: u64,
    /// Percept messages that never came (gaps in the eyes' numbering).
    pub missed: u64,
    /// Messages dropped as repeats or older than one already taken.
    pub dropped_stale: u64,
    /// Messages refused: another major schema version, another robot, unreadable.
    pub refused: u64,
    /// The eyes' current session start, on the eyes' clock, RFC 3339.
    pub eyes_session_start: Option<String>,
    /// Memory clock minus eyes clock now, seconds (late by at most the least delay).
    pub clock_offset_s: Option<f64>,
    /// What was added to this eyes session's capture times to put them on the
    /// memory's session clock, seconds (fixed for the session; docs/ARCHITECTURE.md).
    pub shift_s: Option<f64>,
}

/// The memory's link figures, shared by the transport (writer) and the API (reader).
#[derive(Debug)]
pub struct LinkStatus {
    snapshot: Mutex<LinkSnapshot>,
    last_percepts: Mutex<Option<Instant>>,
}

impl LinkStatus {
    /// For `robot`'s memory.
    pub fn new(role: Role, robot: &str) -> Self {
        Self {
            snapshot: Mutex::new(LinkSnapshot {
                role: role.as_str().to_owned(),
                robot: robot.to_owned(),
                stale: true,
                ..LinkSnapshot::default()
            }),
            last_percepts: Mutex::new(None),
        }
    }

    /// Changes the figures.
    pub fn update(&self, change: impl FnOnce(&mut LinkSnapshot)) {
        change(&mut self.snapshot.lock().unwrap_or_else(|p| p.into_inner()));
    }

    /// Percepts arrived now.
    pub fn percepts_arrived(&self) {
        *self.last_percepts.lock().unwrap_or_else(|p| p.into_inner()) = Some(Instant::now());
    }

    /// How long since percepts last arrived.
    pub fn percept_age(&self) -> Option<std::time::Duration> {
        self.last_percepts
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .map(|at| at.elapsed())
    }

    /// The figures now.
    pub fn snapshot(&self) -> LinkSnapshot {
        let mut snapshot = self
            .snapshot
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        snapshot.percept_age_s = self.percept_age().map(|a| a.as_secs_f64());
        snapshot
    }
}

/// What one `ripley serve` process runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The whole pipeline in one process; no Zenoh anywhere in its path.
    #[default]
    All,
    /// Cameras, segmenters, objecters and stereo; publishes the stereo percepts.
    Eyes,
    /// Situation model, memory, API and dashboard; subscribes to the percepts.
    Memory,
}

impl Role {
    /// `all`, `eyes`, `memory`: as the flag and the config spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::All => "all",
            Role::Eyes => "eyes",
            Role::Memory => "memory",
        }
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Role::All, Role::Eyes, Role::Memory]
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| format!("{s:?}: the role is all, eyes or memory"))
    }
}

/// What `cargo build` without `--features zenoh` says to `--role eyes|memory`.
pub const ZENOH_FEATURE_MISSING: &str =
    "this ripley was built without the `zenoh` feature: build with `--features zenoh`";

/// The longest robot id: it is one chunk of every key expression.
pub const MAX_ROBOT_ID_CHARS: usize = 64;

/// `[link]`: the process's role and, for `eyes` and `memory`, the Zenoh link between
/// them (scouting is off: the endpoints below are the only way peers find each other).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// `all` (one process, no Zenoh), `eyes` (cameras to stereo; publishes percepts) or
    /// `memory` (situation model, memory, API; subscribes). `eyes` and `memory` need a
    /// build with the `zenoh` feature.
    pub role: Role,
    /// The robot's id, one chunk of every key expression (`ripley/<robot>/...`):
    /// letters, digits, `_` and `-`, at most 64.
    pub robot: String,
    /// Zenoh endpoints this process listens on, e.g. `tcp/0.0.0.0:7447`.
    pub zenoh_listen: Vec<String>,
    /// Zenoh endpoints this process connects to (retried until they answer), e.g.
    /// `tcp/192.168.1.20:7447`.
    pub zenoh_connect: Vec<String>,
    /// The memory marks the robot's percepts stale when none came for this long,
    /// milliseconds (100 to 600000); the objects it knew stay as they were.
    pub stale_after_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            role: Role::All,
            robot: "ripley".to_string(),
            zenoh_listen: Vec::new(),
            zenoh_connect: Vec::new(),
            stale_after_ms: 2_000,
        }
    }
}

/// `link.stale_after_ms` bounds.
const STALE_AFTER_MS: std::ops::RangeInclusive<u64> = 100..=600_000;

/// A `[link]` that cannot work.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct LinkConfigError(pub String);

impl LinkConfig {
    /// Checks every key; the message names it.
    pub fn validate(&self) -> Result<(), LinkConfigError> {
        let bad = |m: String| Err(LinkConfigError(m));
        check_robot_id(&self.robot).map_err(|m| LinkConfigError(format!("link.robot: {m}")))?;
        if !STALE_AFTER_MS.contains(&self.stale_after_ms) {
            return bad(format!(
                "link.stale_after_ms = {}: must be {} to {} ms",
                self.stale_after_ms,
                STALE_AFTER_MS.start(),
                STALE_AFTER_MS.end()
            ));
        }
        for (key, endpoints) in [
            ("link.zenoh_listen", &self.zenoh_listen),
            ("link.zenoh_connect", &self.zenoh_connect),
        ] {
            for endpoint in endpoints {
                check_endpoint(endpoint).map_err(|m| LinkConfigError(format!("{key}: {m}")))?;
            }
        }
        if self.role != Role::All && self.zenoh_listen.is_empty() && self.zenoh_connect.is_empty() {
            return bad(format!(
                "link.role = {:?} needs link.zenoh_listen or link.zenoh_connect \
                 (--zenoh-listen / --zenoh-connect): scouting is off, so a peer is found \
                 only at an endpoint",
                self.role.as_str()
            ));
        }
        if self.role != Role::All && !cfg!(feature = "zenoh") {
            return bad(format!(
                "link.role = {:?}: {ZENOH_FEATURE_MISSING}",
                self.role.as_str()
            ));
        }
        Ok(())
    }
}

/// A robot id that is one key-expression chunk and nothing else: no `/`, no wildcard.
pub fn check_robot_id(robot: &str) -> Result<(), String> {
    if robot.is_empty() || robot.chars().count() > MAX_ROBOT_ID_CHARS {
        return Err(format!(
            "{robot:?}: must be 1 to {MAX_ROBOT_ID_CHARS} characters"
        ));
    }
    if let Some(c) = robot
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "{robot:?}: {c:?} is not allowed (letters, digits, '_' and '-' only)"
        ));
    }
    Ok(())
}

/// `tcp/HOST:PORT`: ripley's links are TCP (the build has Zenoh's TCP transport only).
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let Some(address) = endpoint.strip_prefix("tcp/") else {
        return Err(format!(
            "{endpoint:?}: not a TCP endpoint (`tcp/HOST:PORT`, e.g. `tcp/127.0.0.1:7447`)"
        ));
    };
    let port = address
        .rsplit_once(':')
        .and_then(|(host, port)| (!host.is_empty()).then_some(port))
        .and_then(|port| port.parse::<u16>().ok());
    match port {
        Some(_) => Ok(()),
        None => Err(format!(
            "{endpoint:?}: `tcp/` must be followed by HOST:PORT"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_one_process_and_valid() {
        let config = LinkConfig::default();
        assert_eq!(config.role, Role::All);
        config.validate().unwrap();
    }

    #[test]
    fn bad_keys_are_named() {
        let cases = [
            (
                LinkConfig {
                    robot: "a/b".into(),
                    ..LinkConfig::default()
                },
                "link.robot: \"a/b\": '/' is not allowed",
            ),
            (
                LinkConfig {
                    robot: String::new(),
                    ..LinkConfig::default()
                },
                "link.robot: \"\": must be 1 to 64",
            ),
            (
                LinkConfig {
                    zenoh_connect: vec!["udp/1.2.3.4:7447".into()],
                    ..LinkConfig::default()
                },
                "link.zenoh_connect: \"udp/1.2.3.4:7447\": not a TCP endpoint",
            ),
            (
                LinkConfig {
                    zenoh_listen: vec!["tcp/127.0.0.1".into()],
                    ..LinkConfig::default()
                },
                "link.zenoh_listen: \"tcp/127.0.0.1\": `tcp/` must be followed by HOST:PORT",
            ),
            (
                LinkConfig {
                    role: Role::Memory,
                    ..LinkConfig::default()
                },
                "link.role = \"memory\" needs link.zenoh_listen or link.zenoh_connect",
            ),
            (
                LinkConfig {
                    stale_after_ms: 5,
                    ..LinkConfig::default()
                },
                "link.stale_after_ms = 5: must be 100 to 600000 ms",
            ),
        ];
        for (config, expected) in cases {
            let error = config.validate().unwrap_err().to_string();
            assert!(error.contains(expected), "{error} lacks {expected}");
        }
    }

    #[cfg(not(feature = "zenoh"))]
    #[test]
    fn a_split_role_without_the_feature_says_how_to_build_it() {
        let config = LinkConfig {
            role: Role::Eyes,
            zenoh_connect: vec!["tcp/127.0.0.1:7447".into()],
            ..LinkConfig::default()
        };
        let error = config.validate().unwrap_err().to_string();
        assert!(error.contains(ZENOH_FEATURE_MISSING), "{error}");
    }
}

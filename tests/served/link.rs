//! The two halves of a split pipeline as processes: `ripley serve --role memory` and
//! `--role eyes` for robot `t1`, and what the tests read of the memory's link.

use super::{DEMO, Served, Streamed, get};
use serde_json::Value;
use std::path::Path;

/// The memory's stale time in these tests (`link.stale_after_ms`): short, so a gap
/// shows at once, and well over the longest pause of eyes that share two loaded cores
/// with the memory and the test (600 ms was not: a busy machine made a gap of a delay).
pub const STALE_AFTER_MS: u64 = 1000;

/// `ripley serve --role memory` for robot `t1`, listening for the eyes at `endpoint`.
pub fn start_memory(endpoint: &str, data: &Path, log: &Path) -> Served {
    let args = [
        "--role",
        "memory",
        "--robot",
        "t1",
        "--zenoh-listen",
        endpoint,
    ]
    .map(String::from);
    let stale = STALE_AFTER_MS.to_string();
    Served::start_args(
        &args,
        &[("RIPLEY__LINK__STALE_AFTER_MS", stale.as_str())],
        data,
        log,
    )
}

/// `ripley serve --role eyes` for robot `t1` on the demo, connecting to `endpoint`,
/// run by `launcher` (empty: directly).
pub fn start_eyes_through(launcher: &[&str], endpoint: &str, log: &Path) -> Served {
    let args = [
        "--role",
        "eyes",
        "--robot",
        "t1",
        "--zenoh-connect",
        endpoint,
        "--scenario",
        DEMO,
    ]
    .map(String::from);
    Served::spawn_through(launcher, &args, &[], log)
}

/// `ripley serve --role eyes` for robot `t1` on the demo, connecting to `endpoint`.
pub fn start_eyes(endpoint: &str, log: &Path) -> Served {
    start_eyes_through(&[], endpoint, log)
}

/// Every event the memory at `base` has stored, in id order (the API lists them by
/// `t_s`, and an event is often dated before one stored ahead of it).
pub async fn stored_events(client: &reqwest::Client, base: &str) -> Vec<Value> {
    let page = get(client, &format!("{base}/v1/events?limit=1000"))
        .await
        .expect("the events");
    let mut events = page["events"].as_array().cloned().unwrap_or_default();
    events.sort_by_key(event_number);
    events
}

/// The N of an event id `ev-N`: the order the store gave ids in.
pub fn event_number(e: &Value) -> u64 {
    e["id"]
        .as_str()
        .and_then(|id| id.strip_prefix("ev-"))
        .and_then(|n| n.parse().ok())
        .expect("an event id ev-N")
}

/// Events in the order of their ids, none twice.
pub fn assert_ids_increase(events: &[Value]) {
    let ids: Vec<u64> = events.iter().map(event_number).collect();
    assert!(
        ids.windows(2).all(|w| w[0] < w[1]),
        "ids out of order or repeated: {ids:?}"
    );
}

/// The events of `kind` among `events`.
pub fn of_kind<'a>(events: &'a [Value], kind: &str) -> Vec<&'a Value> {
    events.iter().filter(|e| e["kind"] == kind).collect()
}

/// The events the stream has delivered so far, in the order it gave them.
pub fn streamed_so_far(streamed: &Streamed) -> Vec<Value> {
    streamed
        .lock()
        .expect("the recorder does not panic holding the lock")
        .iter()
        .map(|(_, e)| e.clone())
        .collect()
}

/// The link's own events (`link_lost`, `link_restored`) among `events`.
pub fn link_events(events: &[Value]) -> Vec<&Value> {
    events
        .iter()
        .filter(|e| e["kind"].as_str().is_some_and(|k| k.starts_with("link_")))
        .collect()
}

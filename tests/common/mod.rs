//! Builders for moments and events shared by the `ask` tests, the failed checks of a
//! `/v1/ready` answer, and what tests need from outside the repository (`requirements`).
#![allow(dead_code)]

pub mod perceive;
pub mod requirements;

use ripley::ask::{InMemory, Reply, Value, ask};
use ripley::frame::SessionTime;
use ripley::memory::event::{Event, EventId, EventKind, Evidence, ThingKind, ThingRef};
use ripley::situation::moment::{
    ColourName, HandId, HandState, Moment, ObjectId, ObjectState, Presence, Shape, SizeClass,
};
use ripley::units::{Meters, Rgb8, TablePoint};
use std::path::Path;

/// The names of the checks a `/v1/ready` answer says failed, in its order.
pub fn failing_checks(ready: &serde_json::Value) -> Vec<&str> {
    ready["checks"]
        .as_array()
        .map(|checks| {
            checks
                .iter()
                .filter(|c| c["ok"] == false)
                .filter_map(|c| c["name"].as_str())
                .collect()
        })
        .unwrap_or_default()
}

/// An object resting on the table at (x, y), seen, surely coloured.
pub fn object(
    id: u32,
    colour: ColourName,
    size: SizeClass,
    shape: Shape,
    x: f64,
    y: f64,
) -> ObjectState {
    let radius = match size {
        SizeClass::Small => 0.02,
        SizeClass::Medium => 0.03,
        SizeClass::Large => 0.045,
    };
    ObjectState {
        id: ObjectId(id),
        position: TablePoint::new(x, y, radius),
        velocity: [0.0; 3],
        radius: Meters(radius),
        mean_colour: Rgb8::new(128, 128, 128),
        colour,
        colour_confidence: 0.95,
        size,
        shape,
        solid: Default::default(),
        presence: Presence::Seen,
        moving: false,
        first_seen: SessionTime(0.0),
        last_seen: SessionTime(0.0),
    }
}

/// A still hand with its tip at (x, y, z), touching and pointing at nothing.
pub fn hand(x: f64, y: f64, z: f64) -> HandState {
    HandState {
        id: HandId(1),
        tip: TablePoint::new(x, y, z),
        direction: [0.0, -1.0, 0.0],
        finger_direction: None,
        inclination: 0.3,
        palm_half_width: None,
        velocity: [0.0; 3],
        moving: false,
        touching: Vec::new(),
        pointing_at: None,
        first_seen: SessionTime(0.0),
        last_seen: SessionTime(0.0),
    }
}

/// How an event names an object, with its attributes.
pub fn thing(object: &ObjectState) -> ThingRef {
    ThingRef {
        id: object.id.to_string(),
        kind: ThingKind::Object,
        color: Some(object.colour.as_str().to_owned()),
        size: Some(object.size.as_str().to_owned()),
        shape: Some(object.shape.as_str().to_owned()),
        position: [object.position.x, object.position.y, object.position.z],
    }
}

/// How an event names the hand.
pub fn hand_thing() -> ThingRef {
    ThingRef {
        id: HandId(1).to_string(),
        kind: ThingKind::Hand,
        color: None,
        size: None,
        shape: None,
        position: [0.0, 0.3, 0.1],
    }
}

/// An event at session time `t_s` (the session started at 10:00:00 UTC).
pub fn event(
    id: u64,
    t_s: f64,
    kind: EventKind,
    subject: ThingRef,
    object: Option<ThingRef>,
) -> Event {
    let whole = t_s.floor() as u64;
    Event {
        id: EventId(id),
        t_s,
        time: format!("2024-05-01T10:{:02}:{:02}Z", whole / 60 % 60, whole % 60),
        kind,
        subject,
        object,
        evidence: Evidence::default(),
        detected_s: t_s + 0.2,
    }
}

/// Every moment the store file `db` kept, in time order.
pub fn stored_moments(db: &Path) -> Vec<Moment> {
    let db = rusqlite::Connection::open(db).expect("open db");
    let mut stmt = db
        .prepare("SELECT moment_json FROM moments ORDER BY t_s")
        .expect("moments table");
    let rows = stmt
        .query_map([], |row| row.get::<_, String>(0))
        .expect("query moments");
    rows.map(|json| serde_json::from_str(&json.expect("a row")).expect("a stored moment parses"))
        .collect()
}

/// Runs the scenario file `scenario` through the whole pipeline with the shipped config
/// (`simulation::simulate`, the path of `ripley simulate`) into the store file `db`,
/// the session starting at the fixed `2026-01-01T12:00:00Z`.
pub fn simulate_with_shipped_config(
    scenario: &Path,
    db: &Path,
) -> ripley::simulation::SimulationRun {
    let config = ripley::config::Config::load(Path::new("config/default.toml"))
        .expect("shipped config loads");
    simulate_with(&config, scenario, db)
}

/// [`simulate_with_shipped_config`] with another config.
pub fn simulate_with(
    config: &ripley::config::Config,
    scenario: &Path,
    db: &Path,
) -> ripley::simulation::SimulationRun {
    let start: chrono::DateTime<chrono::Utc> = "2026-01-01T12:00:00Z"
        .parse()
        .expect("a valid RFC 3339 time");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    runtime
        .block_on(ripley::simulation::simulate(config, scenario, db, start))
        .unwrap_or_else(|e| panic!("simulating {}: {e}", scenario.display()))
}

/// One line saying how a run scored against its scenario's `[[expect]]`.
pub fn score_report(label: &str, s: &ripley::simulation::Score) -> String {
    format!(
        "{label}: precision {:.3} recall {:.3} timing {:.3} s; missed {:?}; spurious {:?}",
        s.precision, s.recall, s.timing_error_s, s.missed, s.spurious
    )
}

/// Asserts that the scenario expected something and that the score holds the floors
/// and, when given, the timing ceiling; returns the report.
pub fn assert_score(
    label: &str,
    s: &ripley::simulation::Score,
    min_precision: f64,
    min_recall: f64,
    max_timing_error_s: Option<f64>,
) -> String {
    let report = score_report(label, s);
    assert!(s.expected > 0, "{label}: the scenario expects nothing");
    assert!(s.precision >= min_precision, "{report}");
    assert!(s.recall >= min_recall, "{report}");
    if let Some(max) = max_timing_error_s {
        assert!(s.timing_error_s <= max, "{report}");
    }
    report
}

/// Runs `command`, fails the test unless it succeeds, and gives its standard output.
pub fn run_ok(command: &mut std::process::Command) -> String {
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("cannot run {command:?}: {e}"));
    assert!(
        out.status.success(),
        "{command:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The reply to a question that must be understood.
pub fn ask_ok(memory: &InMemory, question: &str) -> Reply {
    ask(question, memory).unwrap_or_else(|e| panic!("{question:?}: {e}"))
}

/// The objects an answer names, in its order (a place names its object).
pub fn objects(value: &Value) -> Vec<u32> {
    match value {
        Value::Objects { objects } => objects.iter().map(|o| o.0).collect(),
        Value::Place {
            object: Some(o), ..
        } => vec![o.0],
        other => panic!("not objects: {other:?}"),
    }
}

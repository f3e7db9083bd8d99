//! Every shipped scenario through the whole pipeline (`ripley::simulation::simulate`,
//! the code path of `ripley simulate`), scored against its `[[expect]]`: precision and
//! recall ≥ 0.95, timing error ≤ 0.2 s (the requirement), plus each scenario's
//! own promise (no touch in a near miss, no disappearance under occlusion, nothing seen
//! by one eye in the 3-D model) and determinism.
//!
//! Each test runs its scenario once (2–8 s in the debug profile); the test harness runs
//! them on parallel threads.

mod common;

use ripley::camera::synthetic::Scenario;
use ripley::memory::event::{Event, EventKind, ThingKind};
use ripley::simulation::{NAME_RADIUS_M, SimulationRun, score};
use ripley::situation::moment::Moment;
use ripley::units::{Seconds, TablePoint};
use std::path::{Path, PathBuf};

/// The floors and ceiling.
const MIN_PRECISION: f64 = 0.95;
const MIN_RECALL: f64 = 0.95;
const MAX_TIMING_ERROR_S: f64 = 0.2;

fn scenario_path(name: &str) -> PathBuf {
    Path::new("config/scenarios").join(format!("{name}.toml"))
}

/// Runs `name` into a fresh database in `dir`.
fn run_in(dir: &Path, name: &str) -> (Scenario, SimulationRun) {
    let scenario = Scenario::load(scenario_path(name)).expect("shipped scenario loads");
    let db = dir.join(format!("{name}.db"));
    let run = common::simulate_with_shipped_config(&scenario_path(name), &db);
    (scenario, run)
}

/// Runs `name` and asserts the score; returns the run and the temp dir holding its
/// database (for the moment checks).
fn run_and_score(name: &str) -> (Scenario, SimulationRun, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("temp dir");
    let (scenario, run) = run_in(dir.path(), name);
    let s = score(&scenario, &run.events);
    common::assert_score(
        name,
        &s,
        MIN_PRECISION,
        MIN_RECALL,
        Some(MAX_TIMING_ERROR_S),
    );
    (scenario, run, dir)
}

fn of_kind(events: &[Event], kind: EventKind) -> Vec<&Event> {
    events.iter().filter(|e| e.kind == kind).collect()
}

/// Every moment the store kept for the run in `dir`.
fn stored_moments(dir: &Path, name: &str) -> Vec<Moment> {
    common::stored_moments(&dir.join(format!("{name}.db")))
}

fn on_table_distance(a: TablePoint, b: [f64; 3]) -> f64 {
    ((a.x - b[0]).powi(2) + (a.y - b[1]).powi(2)).sqrt()
}

/// The true centre of scenario object `name` at time `t`.
fn true_centre(scenario: &Scenario, name: &str, t: f64) -> TablePoint {
    let index = scenario
        .objects
        .iter()
        .position(|o| o.name == name)
        .unwrap_or_else(|| panic!("{} has no object {name}", scenario.name));
    scenario.state_at(Seconds(t)).objects[index].centre
}

#[test]
fn touch_scenario_meets_the_requirement() {
    run_and_score("touch");
}

#[test]
fn pick_place_scenario_meets_the_requirement() {
    run_and_score("pick-place");
}

#[test]
fn demo_scenario_meets_the_requirement() {
    run_and_score("demo");
}

#[test]
fn near_miss_meets_the_requirement_and_makes_no_touch() {
    let (_, run, _dir) = run_and_score("near-miss");
    let touches = of_kind(&run.events, EventKind::TouchStart);
    assert!(touches.is_empty(), "a near miss touched: {touches:#?}");
    assert!(of_kind(&run.events, EventKind::PickUp).is_empty());
}

#[test]
fn occlusion_meets_the_requirement_and_the_occluded_object_keeps_its_id() {
    let (scenario, run, dir) = run_and_score("occlusion");
    let objects_gone: Vec<_> = of_kind(&run.events, EventKind::Disappeared)
        .into_iter()
        .filter(|e| e.subject.kind == ThingKind::Object)
        .collect();
    assert!(
        objects_gone.is_empty(),
        "an object disappeared: {objects_gone:#?}"
    );
    // Each object appeared once: none came back under a new id after the hand left it.
    let appeared: Vec<_> = of_kind(&run.events, EventKind::Appeared)
        .into_iter()
        .filter(|e| e.subject.kind == ThingKind::Object)
        .collect();
    assert_eq!(
        appeared.len(),
        scenario.objects.len(),
        "objects appeared more than once: {appeared:#?}"
    );
    // In every stored moment each object is there, under the id it appeared with.
    let moments = stored_moments(dir.path(), "occlusion");
    assert!(!moments.is_empty());
    let last_appearance = appeared.iter().map(|e| e.t_s).fold(0.0, f64::max);
    for moment in moments.iter().filter(|m| m.t.0 > last_appearance + 0.5) {
        for e in &appeared {
            assert!(
                moment
                    .objects
                    .iter()
                    .any(|o| o.id.to_string() == e.subject.id),
                "{} missing from the moment at {} s",
                e.subject.id,
                moment.t.0
            );
        }
    }
}

#[test]
fn one_eye_meets_the_requirement_and_border_objects_stay_out_of_the_model() {
    let (scenario, run, dir) = run_and_score("one-eye");
    for name in ["far-left", "far-right"] {
        let centre = true_centre(&scenario, name, 0.0);
        let notices: Vec<_> = of_kind(&run.events, EventKind::SeenByOneEye)
            .into_iter()
            .filter(|e| on_table_distance(centre, e.subject.position) <= NAME_RADIUS_M)
            .collect();
        assert_eq!(notices.len(), 1, "{name}: one seen_by_one_eye notice");
        // No event other than the notice is about it ...
        let about: Vec<_> = run
            .events
            .iter()
            .filter(|e| e.kind != EventKind::SeenByOneEye)
            .filter(|e| {
                std::iter::once(&e.subject)
                    .chain(e.object.as_ref())
                    .any(|t| {
                        t.kind == ThingKind::Object
                            && on_table_distance(centre, t.position) <= NAME_RADIUS_M
                    })
            })
            .collect();
        assert!(about.is_empty(), "{name} entered the model: {about:#?}");
        // ... and no stored moment has an object where it is.
        for moment in stored_moments(dir.path(), "one-eye") {
            for o in &moment.objects {
                let d = on_table_distance(centre, [o.position.x, o.position.y, o.position.z]);
                assert!(d > NAME_RADIUS_M, "{name} in the model at {} s", moment.t.0);
            }
        }
    }
}

#[test]
fn two_runs_with_the_same_start_give_identical_events() {
    let dir = tempfile::tempdir().expect("temp dir");
    let json = |sub: &str| {
        let path = dir.path().join(sub);
        std::fs::create_dir_all(&path).expect("sub dir");
        let (_, run) = run_in(&path, "touch");
        run.events
            .iter()
            .map(|e| serde_json::to_string(e).expect("event serialises"))
            .collect::<Vec<_>>()
    };
    let (first, second) = (json("a"), json("b"));
    assert!(!first.is_empty());
    assert_eq!(first, second);
}

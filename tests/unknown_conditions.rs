//! The shipped touch and pick-and-place scenes laid on the cloths and under the lights
//! the colour models were not trained on (they know the navy cloth under the default
//! light only, as a user's would). Each runs through the whole pipeline
//! (`simulation::simulate`) and is scored against the scene's own `[[expect]]`, which
//! come from its geometry and do not depend on the cloth or the light: no object made
//! up from the cloth, every expected event found, no motion of an object that stays.
//!
//! `cargo test --test unknown_conditions -- --nocapture` prints each run's figures.

mod common;

use ripley::camera::synthetic::Scenario;
use ripley::memory::event::{Event, EventKind, ThingKind};
use ripley::simulation::{SimulationRun, score};
use std::path::Path;

const MIN_PRECISION: f64 = 0.95;
const MIN_RECALL: f64 = 0.95;

/// Runs config/scenarios/`name`.toml with `conditions` (a `[conditions]` table's body)
/// and checks it against its truth.
fn run(name: &str, label: &str, conditions: &str) {
    let shipped = Path::new("config/scenarios").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&shipped).expect("shipped scenario");
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(format!("{name}-{label}.toml"));
    std::fs::write(&path, format!("{text}\n[conditions]\n{conditions}\n")).expect("write scene");
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{name} {label}: {e}"));
    let SimulationRun { events, .. } =
        common::simulate_with_shipped_config(&path, &dir.path().join("run.db"));
    let s = score(&scenario, &events);
    let report = common::score_report(&format!("{name} on {label}"), &s);
    eprintln!("{report}");
    let objects_appeared = events
        .iter()
        .filter(|e| e.kind == EventKind::Appeared && e.subject.kind == ThingKind::Object)
        .count();
    assert_eq!(
        objects_appeared,
        scenario.objects.len(),
        "objects made up or lost: {report}"
    );
    common::assert_score(
        &format!("{name} on {label}"),
        &s,
        MIN_PRECISION,
        MIN_RECALL,
        None,
    );
    let object_motion = |e: &&Event| {
        e.subject.kind == ThingKind::Object
            && matches!(
                e.kind,
                EventKind::StartedMoving
                    | EventKind::StoppedMoving
                    | EventKind::MovingUp
                    | EventKind::MovingDown
            )
    };
    if name == "touch" {
        let motion: Vec<&Event> = events.iter().filter(object_motion).collect();
        assert!(motion.is_empty(), "no object moves in {name}: {motion:#?}");
    }
}

#[test]
fn touch_on_the_grey_cloth() {
    run("touch", "grey", "cloth = \"grey\"");
}

#[test]
fn touch_on_the_dark_green_cloth_in_cool_light() {
    run(
        "touch",
        "dark-green-cool",
        "cloth = \"dark_green\"\ntemperature_k = 8000",
    );
}

#[test]
fn pick_and_place_on_the_grey_cloth_in_dim_light() {
    run("pick-place", "grey-dim", "cloth = \"grey\"\nlight = 0.6");
}

#[test]
fn touch_in_dim_drifting_light_with_a_tinged_eye() {
    run(
        "touch",
        "dim-drift-tinge",
        "light = 0.6\ndrift = 0.3\nright_tinge = [1.06, 0.95, 0.97]",
    );
}

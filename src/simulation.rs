//! Headless runs on the synthetic world (`ripley simulate`, the integration tests):
//! the whole actor pipeline in lossless mode, as fast as it goes, and the score of
//! its events against the scenario's `[[expect]]` (docs/EVENTS.md, "Scoring").

use crate::camera::config::SourceKind;
use crate::camera::synthetic::Scenario;
use crate::config::Config;
use crate::frame::SessionTime;
use crate::memory::event::{Event, EventKind, ThingKind, ThingRef};
use crate::memory::store::{EventQuery, StoreConfig};
use crate::pipeline::assemble::FlowMode;
use crate::pipeline::stats::StageSnapshot;
use crate::runtime::{self, RunOptions, RuntimeError};
use crate::situation::moment::Moment;
use crate::units::TablePoint;
use chrono::{DateTime, Utc};
use std::collections::BTreeSet;
use std::path::Path;

/// A detected event matches an expected one within this time (docs/EVENTS.md).
pub const MATCH_WINDOW_S: f64 = 0.5;
/// An event's object is the scenario object whose true centre is nearest, if that is
/// within this distance.
pub const NAME_RADIUS_M: f64 = 0.12;
/// Kinds always scored, whether a scenario expects them or not: a touch where none is
/// expected (a near miss) is a false positive.
const ALWAYS_SCORED: [EventKind; 4] = [
    EventKind::TouchStart,
    EventKind::TouchEnd,
    EventKind::PickUp,
    EventKind::PutDown,
];

/// What a simulation gives.
pub struct SimulationRun {
    pub events: Vec<Event>,
    /// Every moment the store kept (it keeps one when the scene changed), in time order.
    pub moments: Vec<Moment>,
    pub stages: Vec<StageSnapshot>,
}

/// Moments closer than this in time are one stored moment, seconds (far below a frame).
const MOMENT_STEP_S: f64 = 1e-4;

/// Runs `scenario_path` through the pipeline of `config` (its camera source is set to
/// the synthetic world playing that scenario once), storing into `db`.
pub async fn simulate(
    config: &Config,
    scenario_path: &Path,
    db: &Path,
    session_start: DateTime<Utc>,
) -> Result<SimulationRun, RuntimeError> {
    let mut config = config.clone();
    config.cameras.source = SourceKind::Synthetic;
    config.cameras.synthetic.scenario = Some(scenario_path.to_path_buf());
    config.cameras.synthetic.looping = false;
    let store = StoreConfig {
        data_dir: db.parent().map(Path::to_path_buf).unwrap_or_default(),
        file_name: db
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| RuntimeError::StoreFile(db.to_path_buf()))?,
        ..config.storage.clone()
    };
    let pipeline = runtime::start(
        &config,
        RunOptions {
            flow: FlowMode::Lossless,
            store: Some(store),
            session_start,
        },
    )
    .await?;
    pipeline.finished().await;
    let status = pipeline.status();
    let stages = pipeline.view.stats.snapshot();
    let (events, moments) = {
        let mut store = pipeline.store.lock().unwrap_or_else(|p| p.into_inner());
        store.flush()?;
        let mut moments: Vec<Moment> = Vec::new();
        // Before the session started: its first moment is the first after this.
        let mut after = SessionTime(-1.0);
        while let Some(moment) = store.read().moment_after(after)? {
            after = SessionTime(moment.t.0 + MOMENT_STEP_S);
            moments.push(moment);
        }
        let mut all = Vec::new();
        let mut query = EventQuery::default();
        loop {
            let page = store.read().events(&query)?;
            all.extend(page.events);
            match page.next {
                Some(next) => query.cursor = Some(next),
                None => break,
            }
        }
        (all, moments)
    };
    pipeline.shutdown().await?;
    if let Some(stage) = status.failed.first() {
        return Err(RuntimeError::GaveUp {
            stage: stage.to_string(),
        });
    }
    Ok(SimulationRun {
        events,
        moments,
        stages,
    })
}

/// Precision, recall and timing error against `[[expect]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Score {
    pub precision: f64,
    pub recall: f64,
    /// Mean |t_detected − t_expected| over matched pairs, seconds.
    pub timing_error_s: f64,
    pub matched: usize,
    pub scored_detections: usize,
    pub expected: usize,
    /// Expected events nobody detected, as `kind object@t`.
    pub missed: Vec<String>,
    /// Detected events no expectation explains.
    pub spurious: Vec<String>,
}

/// The scenario object an event's thing is (by nearest true position), or `None`
/// for the hand.
fn name_of(scenario: &Scenario, thing: &ThingRef, t: f64) -> Option<Option<usize>> {
    if thing.kind == ThingKind::Hand {
        return Some(None);
    }
    let state = scenario.state_at(crate::units::Seconds(t.clamp(0.0, scenario.duration.0)));
    let p = TablePoint::new(thing.position[0], thing.position[1], thing.position[2]);
    state
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            // On-table distance: a one-eye sighting is placed on the table surface.
            let d = ((o.centre.x - p.x).powi(2) + (o.centre.y - p.y).powi(2)).sqrt();
            (i, d)
        })
        .filter(|(_, d)| *d <= NAME_RADIUS_M)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| Some(i))
}

/// Which scenario thing an event is about: the object of a relation, else its subject
/// (`Some(None)`: a hand; `None`: nothing of the scenario near where the event places it).
pub fn event_target(scenario: &Scenario, e: &Event) -> Option<Option<usize>> {
    match &e.object {
        Some(object) => name_of(scenario, object, e.t_s),
        None => name_of(scenario, &e.subject, e.t_s),
    }
}

fn label(scenario: &Scenario, kind: EventKind, target: Option<usize>, t: f64) -> String {
    let name = target
        .and_then(|i| scenario.objects.get(i))
        .map_or("hand", |o| o.name.as_str());
    format!("{kind} {name}@{t:.2}")
}

/// Scores detected events against the scenario's expectations: greedy matching in
/// time order, each expectation used once.
pub fn score(scenario: &Scenario, events: &[Event]) -> Score {
    let scored: BTreeSet<EventKind> = scenario
        .expect
        .iter()
        .map(|x| x.kind)
        .chain(ALWAYS_SCORED)
        .collect();
    let mut used = vec![false; scenario.expect.len()];
    let (mut matched, mut err_sum, mut scored_detections) = (0usize, 0.0, 0usize);
    let mut spurious = Vec::new();
    for e in events.iter().filter(|e| scored.contains(&e.kind)) {
        scored_detections += 1;
        let target = event_target(scenario, e);
        let best = scenario
            .expect
            .iter()
            .enumerate()
            .filter(|(i, x)| !used[*i] && x.kind == e.kind && Some(x.object) == target)
            .map(|(i, x)| (i, (x.t.0 - e.t_s).abs()))
            .filter(|(_, dt)| *dt <= MATCH_WINDOW_S)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, dt)) => {
                used[i] = true;
                matched += 1;
                err_sum += dt;
            }
            None => spurious.push(label(scenario, e.kind, target.flatten(), e.t_s)),
        }
    }
    let missed = scenario
        .expect
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(x, _)| label(scenario, x.kind, x.object, x.t.0))
        .collect();
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    Score {
        precision: ratio(matched, scored_detections),
        recall: ratio(matched, scenario.expect.len()),
        timing_error_s: if matched == 0 {
            0.0
        } else {
            err_sum / matched as f64
        },
        matched,
        scored_detections,
        expected: scenario.expect.len(),
        missed,
        spurious,
    }
}

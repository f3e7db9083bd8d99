//! Two free-running cameras on the synthetic world: the right eye out of phase (17 ms
//! late) and at a slightly different rate (14.9 fps against 15). Through the whole
//! pipeline (`ripley::simulation::simulate`), the events must score against the
//! scenario's `[[expect]]` as with eyes in step (tests/scenarios.rs's floors), and
//! pairing must lose next to no frames. A real server reports the skew in `/v1/health`.

mod common;
mod served;

use chrono::{DateTime, Utc};
use ripley::camera::synthetic::Scenario;
use ripley::config::Config;
use ripley::pipeline::assemble::names;
use ripley::simulation::{SimulationRun, score, simulate};
use std::path::Path;
use std::time::Duration;

/// tests/scenarios.rs's floors and ceiling.
const MIN_PRECISION: f64 = 0.95;
const MIN_RECALL: f64 = 0.95;
const MAX_TIMING_ERROR_S: f64 = 0.2;

const SCENARIO: &str = "config/scenarios/pick-place.toml";

/// A headless run ends once both eyes' streams are over; one that takes longer than
/// this hangs (a frame held for a partner that never comes keeps its credit).
const RUN_TIMEOUT: Duration = Duration::from_secs(120);

/// Runs [`SCENARIO`] with the right eye delayed and at its own rate.
fn run(right_delay_ms: f64, right_fps: Option<f64>) -> (Scenario, SimulationRun) {
    run_scenario(SCENARIO, right_delay_ms, right_fps)
}

/// Runs `path` with the right eye delayed and at its own rate; panics if the run does
/// not end within [`RUN_TIMEOUT`].
fn run_scenario(
    path: &str,
    right_delay_ms: f64,
    right_fps: Option<f64>,
) -> (Scenario, SimulationRun) {
    let mut config = Config::load(Path::new("config/default.toml")).expect("shipped config loads");
    config.cameras.synthetic.right_delay_ms = right_delay_ms;
    config.cameras.synthetic.right_fps = right_fps;
    let scenario = Scenario::load(path).expect("shipped scenario loads");
    let start: DateTime<Utc> = "2026-01-01T12:00:00Z".parse().expect("an RFC 3339 time");
    let dir = tempfile::tempdir().expect("temp dir");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let db = dir.path().join("eyes.db");
    let outcome = runtime.block_on(async {
        tokio::time::timeout(RUN_TIMEOUT, simulate(&config, Path::new(path), &db, start)).await
    });
    let Ok(simulated) = outcome else {
        // The hung pipeline's tasks are left behind rather than waited for.
        runtime.shutdown_timeout(Duration::from_secs(1));
        panic!("{path} did not end within {RUN_TIMEOUT:?}: the run hangs");
    };
    let run = simulated.unwrap_or_else(|e| panic!("simulating {path}: {e}"));
    (scenario, run)
}

fn stage<'a>(run: &'a SimulationRun, name: &str) -> &'a ripley::pipeline::stats::StageSnapshot {
    run.stages
        .iter()
        .find(|s| s.stage == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
}

/// Scores the run as tests/scenarios.rs does and returns the frames the stereo stage
/// dropped.
fn assert_scores_as_in_step(label: &str, scenario: &Scenario, run: &SimulationRun) -> u64 {
    let s = score(scenario, &run.events);
    let report = common::assert_score(
        label,
        &s,
        MIN_PRECISION,
        MIN_RECALL,
        Some(MAX_TIMING_ERROR_S),
    );
    let dropped = stage(run, names::STEREO).dropped;
    eprintln!("{report}; the stereo stage dropped {dropped}");
    dropped
}

#[test]
fn a_right_eye_17_ms_late_gives_the_events_and_loses_no_pair() {
    let (scenario, run) = run(17.0, None);
    let dropped = assert_scores_as_in_step("right eye 17 ms late", &scenario, &run);
    let frames = scenario.frame_count();
    let left = stage(&run, &names::camera(ripley::frame::CameraId::Left)).processed;
    let right = stage(&run, &names::camera(ripley::frame::CameraId::Right)).processed;
    assert_eq!((left, right), (frames, frames));
    assert!(dropped <= 1, "{dropped} frames dropped of {frames} a side");
    // Every frame reached the situation model as one of a pair.
    let paired = stage(&run, names::SITUATION).processed;
    assert!(paired + 1 >= frames, "{paired} pairs of {frames} frames");
}

#[test]
fn eyes_at_15_and_14_9_fps_give_the_events_and_drop_only_the_surplus() {
    let (scenario, run) = run(0.0, Some(14.9));
    let dropped = assert_scores_as_in_step("right eye at 14.9 fps", &scenario, &run);
    let left = stage(&run, &names::camera(ripley::frame::CameraId::Left)).processed;
    let right = stage(&run, &names::camera(ripley::frame::CameraId::Right)).processed;
    assert!(right < left, "left {left} right {right} frames");
    // The faster eye's surplus frames have no partner; nothing else may be lost.
    let surplus = left - right;
    assert!(
        dropped <= surplus + 2,
        "{dropped} dropped, the surplus is {surplus} (left {left}, right {right})"
    );
    let paired = stage(&run, names::SITUATION).processed;
    assert!(
        paired + 2 >= right,
        "{paired} pairs of {right} right frames"
    );
}

/// A real `ripley serve` with the right eye 17 ms late reports the skew, the pairing
/// and each eye's negotiated interval in `/v1/health`, over a real socket.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_reports_the_skew_and_each_eye_s_capture() {
    let dir = tempfile::tempdir().expect("temp dir");
    let log = dir.path().join("serve.log");
    let served = served::Served::start_with(
        "config/scenarios/touch.toml",
        &[("RIPLEY__CAMERAS__SYNTHETIC__RIGHT_DELAY_MS", "17")],
        &dir.path().join("data"),
        &log,
    );
    let client = reqwest::Client::new();
    let health = served::wait_for(&client, &format!("{}/v1/health", served.base), &log, |h| {
        h["pairing"]["pairs"].as_u64().is_some_and(|n| n >= 20)
    })
    .await;
    let pairing = &health["pairing"];
    let median = pairing["skew_p50_ms"].as_f64().expect("a median skew");
    assert!((median - 17.0).abs() < 0.5, "{health}");
    let period = pairing["frame_period_ms"].as_f64().expect("a frame period");
    assert!((period - 1_000.0 / 15.0).abs() < 1.0, "{health}");
    let tolerance = pairing["tolerance_ms"].as_f64().expect("a tolerance");
    assert!((tolerance - (period / 2.0 + 5.0)).abs() < 1e-6, "{health}");
    let eyes = health["cameras"].as_array().expect("cameras");
    assert_eq!(eyes.len(), 2, "{health}");
    for (eye, name) in eyes.iter().zip(["left", "right"]) {
        assert_eq!(eye["camera"], name, "{health}");
        assert_eq!(eye["bad_frames"], 0, "{health}");
        assert_eq!(eye["driver_drops"], 0, "{health}");
        let interval = eye["frame_interval_ms"].as_f64().expect("an interval");
        assert!((interval - 1_000.0 / 15.0).abs() < 1e-6, "{health}");
        assert_eq!(eye["controls"], serde_json::json!([]), "{health}");
    }
    drop(served);
}

/// The right eye 30 ms late: every left frame waits for the left eye's next one (it
/// could be nearer its partner), so the right eye's last frame is still held, with
/// its credit, when the left eye's stream ends. Told of that end, the pairer pairs it,
/// and the headless run ends with every frame paired.
#[test]
fn a_headless_run_ends_when_the_right_eye_s_last_frame_waits_on_an_ended_left_eye() {
    let (scenario, run) = run_scenario("config/scenarios/touch.toml", 30.0, None);
    let frames = scenario.frame_count();
    let left = stage(&run, &names::camera(ripley::frame::CameraId::Left)).processed;
    let right = stage(&run, &names::camera(ripley::frame::CameraId::Right)).processed;
    assert_eq!((left, right), (frames, frames));
    assert_eq!(stage(&run, names::STEREO).dropped, 0);
    let paired = stage(&run, names::SITUATION).processed;
    assert_eq!(paired, frames, "{paired} pairs of {frames} frames a side");
}

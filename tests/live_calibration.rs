//! Live calibration end to end (feature `opencv`): `ripley serve` plays a scenario
//! whose cameras are not ideal (distorted lenses, unequal focal lengths, the right
//! eye turned) and in which a chessboard is held at a sweep of places for the first
//! seconds of every loop, then taken away, leaving a still ball. Over HTTP the test
//! starts a live calibration, waits until the coverage suffices, commits, and checks
//! that the ball's position in `/v1/scene` is then within 1 cm of where the scenario
//! put it — before the commit, ranged through the ideal `[rig]`, it is off by the
//! ideal rig's error. `ripley calibrate --live` on the same scenario writes the files
//! `ripley calibrate` writes and ends with its summary line.
//!
//! Truth is the scenario's geometry: the ball's centre is its `at` on the table, its
//! radius up.

#![cfg(feature = "opencv")]

mod common;

use common::run_ok;
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The pipeline is debug-built here and the machine is shared: give it time.
const READY_TIMEOUT: Duration = Duration::from_secs(180);
/// How long the collector may take to see enough of the sweep (a few loops).
const COVERAGE_TIMEOUT: Duration = Duration::from_secs(240);
const OBJECT_TOLERANCE_M: f64 = 0.01;

/// The ball: a 5 cm ball near the edge of the view, where the lenses bend most.
const BALL_AT: [f64; 2] = [-0.15, -0.1];
const BALL_RADIUS_M: f64 = 0.025;
/// Each board view is held this long.
const HOLD_S: f64 = 0.6;
/// The still tail of each loop after the boards, seconds.
const TAIL_S: f64 = 8.0;

/// The world's cameras: two webcams as they come out of the box.
const LENS: &str = include_str!("fixtures/webcam-lens.toml");

/// Where the board is held (tests/fixtures/board-sweep.toml).
fn sweep() -> Vec<([f64; 3], [f64; 3])> {
    #[derive(serde::Deserialize)]
    struct Sweep {
        views: Vec<([f64; 3], [f64; 3])>,
    }
    let sweep: Sweep =
        toml::from_str(include_str!("fixtures/board-sweep.toml")).expect("board-sweep.toml");
    sweep.views
}

/// The scenario's text and the time its still tail begins in each loop.
fn scenario() -> (String, f64) {
    let views = sweep();
    let boards_end = views.len() as f64 * HOLD_S;
    let mut text = format!(
        "name = \"live-calibration\"\nduration_s = {}\nfps = 15.0\nseed = 11\n{LENS}\n\
         [board]\ncolumns = 9\nrows = 6\nsquare_m = 0.03\n\
         [[objects]]\nname = \"ball\"\nshape = \"ball\"\ncolor = \"#2e9e4a\"\nsize_m = {}\nat = [{}, {}]\n",
        boards_end + TAIL_S,
        2.0 * BALL_RADIUS_M,
        BALL_AT[0],
        BALL_AT[1]
    );
    for (k, (centre, turn)) in views.iter().enumerate() {
        text.push_str(&format!(
            "[[board_view]]\ncentre = {centre:?}\nturn_deg = {turn:?}\nat_s = {}\nhold_s = {HOLD_S}\n",
            k as f64 * HOLD_S
        ));
    }
    (text, boards_end)
}

/// Stops the server when the test ends, passing or not.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    listener.local_addr().expect("address").port()
}

async fn get_json(url: &str) -> Option<(u16, Value)> {
    let response = reqwest::get(url).await.ok()?;
    let status = response.status().as_u16();
    Some((status, response.json().await.ok()?))
}

async fn post_json(url: &str, body: Value) -> (u16, Value) {
    let response = reqwest::Client::new()
        .post(url)
        .json(&body)
        .send()
        .await
        .expect("POST");
    let status = response.status().as_u16();
    (status, response.json().await.expect("a JSON reply"))
}

fn point(value: &Value) -> Option<[f64; 3]> {
    let p = |k: &str, i: usize| {
        value
            .get(k)
            .or_else(|| value.get(i))
            .and_then(Value::as_f64)
    };
    Some([p("x", 0)?, p("y", 1)?, p("z", 2)?])
}

/// The ball's distance from its truth in the scene of a still moment: a moment in
/// the tail of a loop (the board away, `settle_s` into it), the nearest object.
async fn ball_error(url: &str, loop_s: f64, boards_end: f64, settle_s: f64) -> f64 {
    let truth = [BALL_AT[0], BALL_AT[1], BALL_RADIUS_M];
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no still moment with the ball"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
        let Some((200, scene)) = get_json(&format!("{url}/v1/scene")).await else {
            continue;
        };
        let Some(t) = scene["t_s"].as_f64() else {
            continue;
        };
        let phase = t.rem_euclid(loop_s);
        if phase < boards_end + settle_s || phase > loop_s - 0.3 {
            continue;
        }
        let nearest = scene["objects"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|o| point(&o["position"]))
            .map(|p| {
                ((p[0] - truth[0]).powi(2) + (p[1] - truth[1]).powi(2) + (p[2] - truth[2]).powi(2))
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        if nearest.is_finite() {
            return nearest;
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_live_calibration_over_http_swaps_in_and_brings_depth_within_a_centimetre() {
    let root = env!("CARGO_MANIFEST_DIR");
    let work = tempfile::tempdir().expect("work dir");
    let (text, boards_end) = scenario();
    let loop_s = boards_end + TAIL_S + 1.0 / 15.0;
    let file = work.path().join("live.toml");
    std::fs::write(&file, text).expect("scenario file");
    let data = work.path().join("data");
    let url = format!("http://127.0.0.1:{}", free_port());
    let bind = url.trim_start_matches("http://").to_string();
    let _server = Server(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .current_dir(root)
            .args(["serve", "--bind", &bind, "--scenario"])
            .arg(&file)
            .arg("--data-dir")
            .arg(&data)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("ripley serve"),
    );
    let start = Instant::now();
    loop {
        if let Some((200, _)) = get_json(&format!("{url}/v1/ready")).await {
            break;
        }
        assert!(
            start.elapsed() < READY_TIMEOUT,
            "the server did not get ready"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    let (_, health) = get_json(&format!("{url}/v1/health")).await.expect("health");
    assert_eq!(health["rig"], "ideal rig from [rig]", "{health}");

    let live = format!("{url}/v1/calibration/live");
    let (status, reply) = post_json(&live, serde_json::json!({"action": "commit"})).await;
    assert_eq!(status, 409, "a commit with no session is refused: {reply}");
    let (status, reply) = post_json(
        &live,
        serde_json::json!({"action": "start", "board": "9x6", "square_mm": 30}),
    )
    .await;
    assert_eq!(status, 200, "{reply}");
    assert_eq!(reply["state"], "collecting");

    // Ranged through the ideal rig while the views are collected.
    let before = ball_error(&url, loop_s, boards_end, 1.5).await;

    let start = Instant::now();
    let status = loop {
        let (_, status) = get_json(&live).await.expect("live status");
        if status["coverage"]["ready"] == true {
            break status;
        }
        assert!(
            start.elapsed() < COVERAGE_TIMEOUT,
            "coverage never sufficed: {status}"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    };
    eprintln!("coverage: {}", status["coverage"]);
    assert!(status["coverage"]["views"].as_u64().unwrap_or(0) >= 3);

    let (status, solving) = post_json(&live, serde_json::json!({"action": "commit"})).await;
    assert_eq!(status, 200, "{solving}");
    assert_eq!(solving["state"], "solving");
    let start = Instant::now();
    let committed = loop {
        let (_, status) = get_json(&live).await.expect("live status");
        if status["state"] == "committed" {
            break status;
        }
        assert!(
            status["state"] == "solving" && start.elapsed() < Duration::from_secs(120),
            "the commit did not complete: {status}"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    };
    let rms = committed["committed"]["rms_px"].as_f64().expect("rms");
    assert!(rms < 1.0, "{committed}");
    let saved = data.join("live-calibration.toml");
    assert!(saved.is_file(), "{committed}");
    assert!(data.join("live-calibration.left.yaml").is_file());
    ripley::calibration::Calibration::load(&saved).expect("the saved calibration loads");
    let (_, health) = get_json(&format!("{url}/v1/health")).await.expect("health");
    let rig = health["rig"].as_str().unwrap_or_default();
    assert!(rig.starts_with("calibrated live at "), "{health}");

    // The next still stretch is ranged through the calibration.
    let after = ball_error(&url, loop_s, boards_end, 2.5).await;
    eprintln!(
        "ball error: {before:.4} m through the ideal rig, {after:.4} m after the live calibration"
    );
    assert!(
        after < OBJECT_TOLERANCE_M,
        "after {after} m (before {before} m)"
    );
    assert!(before > after, "before {before} m, after {after} m");
}

#[test]
fn calibrate_live_on_the_scenario_writes_the_files_of_ripley_calibrate() {
    let work = tempfile::tempdir().expect("work dir");
    let (text, _) = scenario();
    let file = work.path().join("live.toml");
    std::fs::write(&file, text).expect("scenario file");
    let out = work.path().join("stereo.toml");
    let printed = run_ok(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .args(["calibrate", "--live", "--scenario"])
            .arg(&file)
            .args(["--board", "9x6", "--square-mm", "30", "--out"])
            .arg(&out),
    );
    assert!(printed.contains("kept view 1: views=1 "), "{printed}");
    assert!(printed.contains("coverage suffices after"), "{printed}");
    let last = printed.lines().last().unwrap_or_default();
    assert!(last.starts_with("calibration pairs="), "{printed}");
    for field in ["rms_px=", "fx=", "fy=", "baseline="] {
        assert!(last.contains(field), "{last}");
    }
    let calibration = ripley::calibration::Calibration::load(&out).expect("it loads");
    // The world's left lens: fx 462, fy 469; the eyes 120 mm apart.
    assert!((calibration.left.fx / 462.0 - 1.0).abs() < 0.005, "{last}");
    assert!((calibration.left.fy / 469.0 - 1.0).abs() < 0.005, "{last}");
    assert!(
        (calibration.stereo.baseline().0 / 0.12 - 1.0).abs() < 0.01,
        "{last}"
    );
    for eye in ["left", "right"] {
        assert!(Path::new(&out.with_file_name(format!("stereo.{eye}.yaml"))).is_file());
    }
}

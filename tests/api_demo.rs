//! The served demo end to end: the real `ripley serve` plays the demo scenario
//! on the synthetic cameras; `POST /v1/ask` "when did my hand touch the green one" gives
//! the time of that touch within 0.2 s of the scenario's truth, and `ripley ask --url`
//! asks the same server from the command line.

mod served;

use ripley::camera::synthetic::Scenario;
use ripley::memory::event::EventKind;
use serde_json::{Value, json};
use served::{DEMO, Served, is_green_touch, wait_for_green_touch};
use std::process::{Command, Output};

/// Issue 5's bound on the answer's timing error, seconds.
const TIMING_TOLERANCE_S: f64 = 0.2;

const QUESTION: &str = "when did my hand touch the green one";

/// The scenario's authored time of the hand's touch_start of the green ball, and the
/// period after which the looping demo plays it again.
fn truth() -> (f64, f64) {
    let root = env!("CARGO_MANIFEST_DIR");
    let scenario = Scenario::load(format!("{root}/{DEMO}")).expect("the demo scenario");
    let green = scenario
        .objects
        .iter()
        .position(|o| o.name == "green")
        .expect("a green object in the demo");
    let touch = scenario
        .expect
        .iter()
        .find(|e| e.kind == EventKind::TouchStart && e.object == Some(green))
        .expect("the demo expects a touch of the green ball");
    // Frame k is captured at session time k / fps and shows the scene at
    // (k mod frame_count) / fps: session time modulo this period is scenario time.
    let period = scenario.frame_count() as f64 / scenario.fps;
    (touch.t.0, period)
}

fn ask_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ripley"))
        .arg("ask")
        .args(args)
        .output()
        .expect("ripley ask runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).trim().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_served_demo_says_when_the_hand_touched_the_green_one() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("serve.log");
    let server = Served::start(&dir.path().join("data"), &log);
    let client = reqwest::Client::new();
    wait_for_green_touch(&client, &server, &log).await;

    let response = client
        .post(format!("{}/v1/ask", server.base))
        .json(&json!({ "question": QUESTION }))
        .send()
        .await
        .unwrap();
    assert!(response.status().is_success());
    let reply: Value = response.json().await.unwrap();
    let touches: Vec<&Value> = reply["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| &m["event"])
        .collect();
    assert!(
        !touches.is_empty() && touches.iter().all(|e| is_green_touch(e)),
        "{reply:#}"
    );
    let (expected, period) = truth();
    for touch in &touches {
        let t = touch["t_s"].as_f64().unwrap().rem_euclid(period);
        assert!(
            (t - expected).abs() <= TIMING_TOLERANCE_S,
            "the touch is reported at {t:.3} s of the scenario, the truth is {expected} s: {reply:#}"
        );
    }
    assert!(
        reply["answer"].as_str().unwrap().contains("green"),
        "{reply:#}"
    );

    // The same question from the command line, against the same server.
    let out = ask_cli(&["--url", &server.base, "--json", QUESTION]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let cli: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(cli["matches"], reply["matches"]);
    let out = ask_cli(&["--url", &server.base, QUESTION]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let sentence = text(&out.stdout);
    assert!(
        sentence.contains("touched") && sentence.contains("green"),
        "{sentence}"
    );
    // A question the grammar cannot parse: the server's code and message, exit 1.
    let out = ask_cli(&["--url", &server.base, "fly me to the moon"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("422") && err.contains("not_understood"),
        "{err}"
    );
    drop(server);

    // Nobody listening: said so, naming the address.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .unwrap()
        .port();
    let nowhere = format!("http://127.0.0.1:{port}");
    let out = ask_cli(&["--url", &nowhere, QUESTION]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("cannot reach the ripley server") && err.contains(&nowhere),
        "{err}"
    );
    let out = ask_cli(&["--url", "ftp://example.org", QUESTION]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("only http://"));
}

/// A build without the opencv feature (the default) says so when asked what live
/// calibration can do, and refuses a session naming the feature.
#[cfg(not(feature = "opencv"))]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_build_without_opencv_says_so_and_refuses_live_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("serve.log");
    let server = Served::start(&dir.path().join("data"), &log);
    let client = reqwest::Client::new();
    let url = format!("{}/v1/calibration/live", server.base);
    // Any answer of 200 is the status: wait_for polls until the server is up.
    let status = served::wait_for(&client, &url, &log, |_| true).await;
    assert_eq!(status["available"], json!(false), "{status:#}");
    assert!(
        status["unavailable"]
            .as_str()
            .unwrap_or_default()
            .contains("opencv"),
        "{status:#}"
    );
    let refused = client
        .post(&url)
        .json(&json!({ "action": "start", "square_mm": 30.0 }))
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status().as_u16(), 501);
    let body: Value = refused.json().await.unwrap();
    assert_eq!(body["error"]["code"], json!("feature_missing"), "{body:#}");
}

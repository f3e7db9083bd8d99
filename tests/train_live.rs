//! `ripley train --live` against a real `ripley serve` on the demo scenario: the
//! command samples the middle of the left view, then the background, the service
//! retrains, saves into its models directory (a copy, here) and swaps the model in
//! while it keeps running; the next frames are segmented with it.

use ripley::vision::colour_model::ColourModel;
use serde_json::Value;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The pipeline is debug-built here and the machine is shared: give it time.
const READY_TIMEOUT: Duration = Duration::from_secs(120);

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

#[tokio::test(flavor = "multi_thread")]
async fn live_training_round_trip_swaps_and_saves_the_model() {
    let root = env!("CARGO_MANIFEST_DIR");
    let work = tempfile::tempdir().expect("work dir");
    let models = work.path().join("models");
    std::fs::create_dir(&models).expect("models dir");
    for entry in std::fs::read_dir(format!("{root}/config/models")).expect("shipped models") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "rcm") {
            std::fs::copy(&path, models.join(path.file_name().expect("name"))).expect("copy");
        }
    }
    let shipped = std::fs::read(models.join("left-hand.rcm")).expect("shipped left-hand");
    let url = format!("http://127.0.0.1:{}", free_port());
    let bind = url.trim_start_matches("http://").to_string();
    let _server = Server(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .current_dir(root)
            .args(["serve", "--bind", &bind, "--data-dir"])
            .arg(work.path().join("data"))
            .env("RIPLEY__MODELS__DIR", &models)
            // The model trained here calls the whole view hand, the sign that the swap
            // took effect; the cloth learned online would make the cloth background in
            // it again.
            .env("RIPLEY__SEGMENTER__CLOTH__ENABLED", "false")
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

    let roc = work.path().join("roc.png");
    let output = tokio::task::spawn_blocking({
        let (url, roc) = (url.clone(), roc.clone());
        move || {
            Command::new(env!("CARGO_BIN_EXE_ripley"))
                .args(["train", "--live", "--class", "hand", "--camera", "left"])
                .args(["--seconds", "1", "--rate", "4", "--pause", "0", "--save"])
                .args(["--url", &url, "--roc-out"])
                .arg(&roc)
                .output()
                .expect("ripley train --live")
        }
    })
    .await
    .expect("train task");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.contains("Place your hand in the middle of the left view"),
        "{stdout}"
    );
    assert!(stdout.contains("take it away"), "{stdout}");
    assert!(
        stdout.contains("controls in force on the left camera: none set"),
        "{stdout}"
    );
    assert!(stdout.contains("chosen: passes="), "{stdout}");
    let saved = models.join("left-hand.rcm");
    assert!(
        stdout.contains(&format!("saved on the service: {}", saved.display())),
        "{stdout}"
    );

    // The service took four samples of each, retrained and saved a new model.
    let (status, session) = get_json(&format!("{url}/v1/training/left/hand"))
        .await
        .expect("training status");
    assert_eq!(status, 200);
    assert_eq!(session["foreground"]["samples"], 4);
    assert_eq!(session["background"]["samples"], 4);
    assert_eq!(session["background"]["pixels"], 4 * 720 * 480);
    let chosen = &session["last_retrain"]["chosen"];
    assert!(chosen["f1"].as_f64().is_some(), "{session}");
    let new_model = std::fs::read(&saved).expect("saved model");
    assert_ne!(new_model, shipped, "the model file was not replaced");
    let new_model = ColourModel::load(&saved).expect("a valid model");
    // From scratch: only the samples' pixels (4 × 108 × 72 foreground).
    assert_eq!(new_model.foreground().total(), 4 * 108 * 72);
    assert!(models.join("left-hand.rcm.roc.png").exists());
    let png = std::fs::read(&roc).expect("downloaded ROC");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    // The running segmenter reads the swapped table from its next frame: a model
    // taught that the whole frame is both hand and background can only do best (F1)
    // by calling everything hand, so the left eye's hand region becomes the frame.
    let client = reqwest::Client::new();
    for label in ["foreground", "background"] {
        let r = client
            .post(format!("{url}/v1/training/left/hand/samples"))
            .json(&serde_json::json!({"label": label, "rect": {"x": 0, "y": 0, "width": 720, "height": 480}}))
            .send()
            .await
            .expect("sample");
        assert_eq!(r.status(), 200);
    }
    let r = client
        .post(format!("{url}/v1/training/left/hand/retrain"))
        .json(&serde_json::json!({}))
        .send()
        .await
        .expect("retrain");
    assert_eq!(r.status(), 200);
    let largest_hand = |overlay: &Value| {
        overlay["regions"]
            .as_array()
            .map(|rs| {
                rs.iter()
                    .filter(|r| r["class"] == "hand")
                    .filter_map(|r| r["area_px"].as_u64())
                    .max()
                    .unwrap_or(0)
            })
            .unwrap_or(0)
    };
    let start = Instant::now();
    loop {
        let (_, overlay) = get_json(&format!("{url}/v1/cameras/left/overlay"))
            .await
            .expect("overlay");
        if largest_hand(&overlay) > 720 * 480 * 9 / 10 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the swapped model is not in use: {overlay}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    // Still serving on the swapped model, no restart: the left eye keeps delivering.
    let seq = |v: &Value| v["checks"][0]["detail"].as_str().unwrap_or("").to_string();
    let (_, before) = get_json(&format!("{url}/v1/ready")).await.expect("ready");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (status, after) = get_json(&format!("{url}/v1/ready")).await.expect("ready");
    assert_eq!(status, 200, "{after}");
    assert_ne!(seq(&before), seq(&after), "the left camera stopped");
}

//! `/v1/ready` tells the truth about a real `ripley serve`: ready while both eyes
//! deliver and the situation model takes percepts, not ready once the scenario has
//! ended and the cameras are silent; `/v1/health` and `/metrics` give the ages.

mod common;
mod served;

use common::failing_checks;
use serde_json::Value;
use served::{Served, wait_for};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ready_only_while_frames_and_percepts_are_fresh() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("serve.log");
    // Played once: after 7.5 s the cameras end.
    let served = Served::start_with(
        "config/scenarios/touch.toml",
        &[("RIPLEY__CAMERAS__SYNTHETIC__LOOPING", "false")],
        &dir.path().join("data"),
        &log,
    );
    let base = served.base.clone();
    let client = reqwest::Client::new();
    let status_of = |path: &'static str| {
        let (client, base) = (client.clone(), base.clone());
        async move {
            let r = client.get(format!("{base}{path}")).send().await.ok()?;
            let status = r.status().as_u16();
            Some((status, r.json::<Value>().await.ok()?))
        }
    };
    // Ready while the scenario plays.
    let began = std::time::Instant::now();
    loop {
        if let Some((200, _)) = status_of("/v1/ready").await {
            break;
        }
        assert!(
            began.elapsed() < Duration::from_secs(25),
            "never ready: {:?}\n{}",
            status_of("/v1/ready").await,
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let health = wait_for(&client, &format!("{base}/v1/health"), &log, |_| true).await;
    assert!(
        health["left_frame_age_s"].as_f64().unwrap() < 2.0,
        "{health}"
    );
    assert!(health["percept_age_s"].as_f64().unwrap() < 2.0, "{health}");
    // After the end: not ready, and the checks say which ages are stale.
    let began = std::time::Instant::now();
    // Frames and percepts go stale a frame apart (the last pair may never reach the
    // model), so wait until both have.
    let verdict = loop {
        if let Some((503, body)) = status_of("/v1/ready").await {
            let failed = failing_checks(&body);
            if failed.contains(&"camera_left") && failed.contains(&"percepts") {
                break body;
            }
        }
        assert!(
            began.elapsed() < Duration::from_secs(20),
            "still ready after the cameras ended: {:?}",
            status_of("/v1/ready").await
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let failed = failing_checks(&verdict);
    assert!(failed.contains(&"camera_left"), "{verdict}");
    assert!(failed.contains(&"percepts"), "{verdict}");
    let health = wait_for(&client, &format!("{base}/v1/health"), &log, |_| true).await;
    assert!(
        health["right_frame_age_s"].as_f64().unwrap() > 2.0,
        "{health}"
    );
    let metrics = client
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains("ripley_newest_frame_age_seconds{camera=\"left\"}"),
        "{metrics}"
    );
    assert!(
        metrics.contains("ripley_newest_percept_age_seconds "),
        "{metrics}"
    );
    drop(served);
}

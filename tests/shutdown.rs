//! Shutdown that finishes: `ripley serve` on the demo scenario gets a SIGTERM while
//! events are streaming; it exits 0, and the store file holds every event the
//! WebSocket stream delivered, before and after the signal, with the same content.

mod served;

use ripley::memory::store::{EventQuery, Reader};
use serde_json::Value;
use served::{PATIENCE, Served, record_events, wait_for_green_touch};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sigterm_drains_every_stage_commits_the_store_and_exits_zero() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let log = dir.path().join("serve.log");
    let client = reqwest::Client::new();
    let (mut serve, socket) = Served::start_subscribed(&data, &log, &client).await;
    let (streamed, recorder) = record_events(socket);
    // The demo goes on after the touch (pick-up, carry, lift): the signal comes while
    // the hand moves and events are on their way through the stages.
    wait_for_green_touch(&client, &serve, &log).await;
    tokio::time::sleep(Duration::from_millis(700)).await;
    let before_signal = streamed.lock().unwrap().len();

    let signalled = Instant::now();
    let status = serve.terminate(PATIENCE);
    eprintln!("exited {:?} after SIGTERM", signalled.elapsed());
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "exit status {status}; log:\n{log_text}");
    for stuck in ["did not drain", "did not stop", "did not answer"] {
        assert!(!log_text.contains(stuck), "{stuck}; log:\n{log_text}");
    }
    // The stream ends when the server closes it; what it delivered is all there is.
    tokio::time::timeout(Duration::from_secs(5), recorder)
        .await
        .expect("the stream closes once the server is gone")
        .unwrap();
    let streamed: Vec<Value> = streamed
        .lock()
        .unwrap()
        .iter()
        .map(|(_, event)| event.clone())
        .collect();
    assert!(
        before_signal > 0 && streamed.len() >= before_signal,
        "events were streamed before the signal: {before_signal} of {}",
        streamed.len()
    );

    let reader = Reader::open(&data.join("ripley.sqlite3")).unwrap();
    let mut stored = Vec::new();
    let mut query = EventQuery::default();
    loop {
        let page = reader.events(&query).unwrap();
        stored.extend(
            page.events
                .into_iter()
                .map(|e| serde_json::to_value(e).unwrap()),
        );
        match page.next {
            Some(next) => query.cursor = Some(next),
            None => break,
        }
    }
    for event in &streamed {
        let kept = stored.iter().find(|s| s["id"] == event["id"]);
        assert_eq!(
            kept,
            Some(event),
            "streamed but not stored: {event}\nstored ids: {:?}",
            stored.iter().map(|s| &s["id"]).collect::<Vec<_>>()
        );
    }
}

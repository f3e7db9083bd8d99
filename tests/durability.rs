//! Issue 4's store promise with a real kill of a real process: `ripley serve` on the
//! demo scenario is SIGKILLed after the hand touched the green ball; the store file
//! keeps every event reported more than a second before the kill; a new `ripley serve`
//! on the same data directory answers questions about the first run over HTTP.

mod served;

use futures_util::StreamExt;
use ripley::frame::SessionTime;
use ripley::memory::store::{EventQuery, Reader};
use serde_json::{Value, json};
use served::{Served, get, is_green_touch, record_events, wait_for, wait_for_green_touch};
use std::time::{Duration, Instant, SystemTime};
use tokio_tungstenite::tungstenite::Message;

/// The promise under test: a SIGKILL loses at most this much.
const AT_MOST_LOST: Duration = Duration::from_secs(1);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sigkilled_server_loses_at_most_a_second_and_the_next_one_remembers() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let client = reqwest::Client::new();

    // --- first run: up to the touch of the green ball, and a little beyond ----------
    let log1 = dir.path().join("first.log");
    let (mut first, socket) = Served::start_subscribed(&data, &log1, &client).await;
    // Every streamed event with the instant it arrived.
    let (streamed, recorder) = record_events(socket);
    let touch = wait_for_green_touch(&client, &first, &log1).await;
    // The demo goes on (pick-up, lift): events keep coming until the kill.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let listed = get(&client, &format!("{}/v1/events?limit=1000", first.base))
        .await
        .unwrap();
    let killed_at = Instant::now();
    let killed_wall = SystemTime::now();
    first.kill();
    recorder.abort();

    // --- the file after the kill -----------------------------------------------------
    let reader = Reader::open(&data.join("ripley.sqlite3")).unwrap();
    let stored = reader
        .events(&EventQuery::default())
        .unwrap()
        .events
        .into_iter()
        .map(|e| serde_json::to_value(e).unwrap())
        .collect::<Vec<_>>();
    let stored_ids: Vec<&Value> = stored.iter().map(|e| &e["id"]).collect();
    let streamed = streamed.lock().unwrap().clone();
    let old_enough: Vec<&Value> = streamed
        .iter()
        .filter(|(at, _)| killed_at.duration_since(*at) >= AT_MOST_LOST)
        .map(|(_, e)| e)
        .collect();
    assert!(
        old_enough.iter().any(|e| is_green_touch(e)),
        "the touch was streamed over a second before the kill: {streamed:?}"
    );
    for event in old_enough
        .iter()
        .copied()
        .chain(listed["events"].as_array().unwrap())
    {
        let kept = stored.iter().find(|s| s["id"] == event["id"]);
        assert_eq!(kept, Some(event), "lost: {event}; stored {stored_ids:?}");
    }
    // The history of moments reaches to within a second of the kill (the hand moves
    // all the while, so moments are stored at the frame rate).
    let last = reader.moment_at(SessionTime(f64::MAX)).unwrap().unwrap();
    let last_wall =
        reader.session_start() + chrono::TimeDelta::microseconds((last.t.0 * 1e6) as i64);
    let gap = chrono::DateTime::<chrono::Utc>::from(killed_wall) - last_wall;
    assert!(
        gap <= chrono::TimeDelta::from_std(AT_MOST_LOST).unwrap(),
        "the last stored moment is {gap} before the kill"
    );
    drop(reader);

    // --- second run on the same data directory: the past is there --------------------
    let log2 = dir.path().join("second.log");
    let second = Served::start(&data, &log2);
    // Asked as soon as the green ball is in view again.
    let scene_now = wait_for(&client, &format!("{}/v1/scene", second.base), &log2, |s| {
        s["objects"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["colour"] == "green")
    })
    .await;
    let reply: Value = client
        .post(format!("{}/v1/ask", second.base))
        .json(&json!({"question": "when did my hand touch the green one"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let matched: Vec<&Value> = reply["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| &m["event"]["id"])
        .collect();
    assert!(
        matched.contains(&&touch["id"]),
        "the first run's touch {} is not in the answer: {reply:#}\nfirst run's events: {:?}\nits last moment: {:?}\nthe scene now: {scene_now}",
        touch["id"],
        stored
            .iter()
            .map(|e| format!(
                "{} {} {} {}",
                e["id"], e["kind"], e["subject"]["id"], e["object"]["id"]
            ))
            .collect::<Vec<_>>(),
        last.objects
            .iter()
            .map(|o| (o.id, o.colour, o.position))
            .collect::<Vec<_>>()
    );
    // The same event through /v1/events, on the new session's clock (it happened
    // before this session started), at the same instant.
    let page = get(
        &client,
        &format!("{}/v1/events?kind=touch_start&limit=1000", second.base),
    )
    .await
    .unwrap();
    let again = page["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == touch["id"])
        .unwrap_or_else(|| panic!("{} not listed after the restart: {page}", touch["id"]));
    assert_eq!(again["time"], touch["time"]);
    assert!(again["t_s"].as_f64().unwrap() < 0.0, "{again}");
    // One stable order over both runs, time then id: page through everything by cursor.
    let mut ids = Vec::new();
    let mut cursor = String::new();
    loop {
        let page = get(
            &client,
            &format!("{}/v1/events?limit=7{cursor}", second.base),
        )
        .await
        .unwrap();
        for e in page["events"].as_array().unwrap() {
            let id: u64 = e["id"].as_str().unwrap()[3..].parse().unwrap();
            ids.push((e["t_s"].as_f64().unwrap(), id));
        }
        match page["next_cursor"].as_str() {
            Some(next) => cursor = format!("&cursor={next}"),
            None => break,
        }
    }
    assert!(
        ids.windows(2)
            .all(|w| w[0].0 < w[1].0 || (w[0].0 == w[1].0 && w[0].1 < w[1].1)),
        "{ids:?}"
    );
    assert!(ids.len() >= stored.len());
    // The scene at the time of the touch, from the first run's history.
    let at = touch["time"].as_str().unwrap();
    let scene = get(
        &client,
        &format!("{}/v1/scene?at={}", second.base, at.replace('+', "%2B")),
    )
    .await
    .unwrap();
    assert_eq!(scene["source"], "history");
    assert!(scene["t_s"].as_f64().unwrap() < 0.0);
    let green = scene["objects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["colour"] == "green")
        .unwrap_or_else(|| panic!("no green object in the scene then: {scene}"));
    assert_eq!(green["id"], touch["object"]["id"]);
    assert!(!scene["hands"].as_array().unwrap().is_empty(), "{scene}");
}

/// Every event of `base`'s `/v1/events`, id → event.
async fn listed_events(client: &reqwest::Client, base: &str) -> Vec<Value> {
    get(client, &format!("{base}/v1/events?limit=1000"))
        .await
        .and_then(|page| page["events"].as_array().cloned())
        .unwrap_or_default()
}

fn id_number(event: &Value) -> u64 {
    event["id"].as_str().unwrap()[3..].parse().unwrap()
}

/// An id streamed a few milliseconds before a SIGKILL (so not committed yet) must not
/// name another event after the restart.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_streamed_just_before_a_sigkill_never_name_other_events() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let client = reqwest::Client::new();
    let log1 = dir.path().join("first.log");
    let (mut first, mut socket) = Served::start_subscribed(&data, &log1, &client).await;
    // Kill the moment an event arrives after the green touch: it is younger than the
    // store's flush interval, so its row is still uncommitted.
    wait_for_green_touch(&client, &first, &log1).await;
    let mut streamed = Vec::new();
    while let Some(Ok(message)) = socket.next().await {
        let Message::Text(text) = message else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).unwrap();
        if v["type"] == "event" {
            streamed.push(v["event"].clone());
            first.kill();
            break;
        }
    }
    let last_streamed = streamed.last().expect("an event before the kill").clone();

    let log2 = dir.path().join("second.log");
    let second = Served::start(&data, &log2);
    // The second run makes events of its own (the demo starts again).
    let after_restart = wait_for(
        &client,
        &format!("{}/v1/events?limit=1000", second.base),
        &log2,
        |page| {
            page["events"]
                .as_array()
                .is_some_and(|e| e.iter().any(|e| e["t_s"].as_f64().unwrap() >= 0.0))
        },
    )
    .await;
    let events = after_restart["events"].as_array().unwrap();
    for event in events.iter().filter(|e| e["t_s"].as_f64().unwrap() >= 0.0) {
        assert!(
            id_number(event) > id_number(&last_streamed),
            "{} was streamed before the kill as {last_streamed}, and after it names {event}",
            last_streamed["id"]
        );
    }
    // The streamed event is either kept as it was (then on the new clock) or gone.
    if let Some(kept) = listed_events(&client, &second.base)
        .await
        .iter()
        .find(|e| e["id"] == last_streamed["id"])
    {
        assert_eq!(kept["time"], last_streamed["time"]);
        assert_eq!(kept["kind"], last_streamed["kind"]);
        assert_eq!(kept["subject"]["id"], last_streamed["subject"]["id"]);
    }
}

//! Issue 14 with real processes: `ripley serve --role eyes` and `--role memory` over
//! Zenoh on loopback give the same events as one `ripley serve` (`--role all`) on the
//! same scenario; the memory publishes its events, answers `ripley/<robot>/ask` as
//! `POST /v1/ask` does, and tells of its link in `/v1/health`.
#![cfg(feature = "zenoh")]

mod served;

use ripley::link::LinkConfig;
use serde_json::{Value, json};
use served::link::{
    STALE_AFTER_MS, assert_ids_increase, link_events, of_kind, start_eyes, start_memory,
    stored_events, streamed_so_far,
};
use served::{DEMO, Served, free_port, get, record_events, subscribe, wait_for};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One frame of the demo (15 fps).
const FRAME_S: f64 = 1.0 / 15.0;

/// The tests of this file run one at a time: each starts two or three servers, and
/// side by side on a small machine they would starve each other's live pipelines.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// How far apart the two runs' event times may be: both are live (latest wins), so a
/// loaded machine drops frames in either, and the motion filters fire later for it.
/// On 2 cores at a load of 7 (other builds beside) the runs came out up to 4 frames
/// apart, with the same events; five frames. An exact comparison needs a lossless
/// link (credits across it), which the link does not have.
const TOLERANCE_S: f64 = 5.0 * FRAME_S;

/// Both runs of the comparison are live (latest wins): the demo has no human, and the
/// face stage's whole-frame searches would only take CPU from the stages whose
/// dropped frames move event times. The face path across the link has its own tests
/// (`link::body`).
const NO_FACES: (&str, &str) = ("RIPLEY__FACES__ENABLED", "false");

/// The demo's length: one loop of the scenario (its `duration_s`).
fn demo_loop_s() -> f64 {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(DEMO))
        .expect("the demo scenario");
    let value: toml::Value = toml::from_str(&text).expect("the demo is TOML");
    value["duration_s"].as_float().expect("duration_s")
}

/// An event as the comparison sees it: kind, the object's colour, time in the loop.
#[derive(Clone, Debug)]
struct Logged {
    kind: String,
    object: String,
    t_s: f64,
}

/// The events of the scenario's first loop, once the server's scene has passed its
/// end by a second (the detectors' latency); times less `shift_s` (0 for one
/// process; the memory's shift of the eyes' times otherwise).
async fn first_loop(
    client: &reqwest::Client,
    base: &str,
    log: &Path,
    shift_s: f64,
    loop_s: f64,
) -> Vec<Logged> {
    wait_for(client, &format!("{base}/v1/scene"), log, |scene| {
        scene["t_s"]
            .as_f64()
            .is_some_and(|t| t - shift_s > loop_s + 1.0)
    })
    .await;
    let page = get(client, &format!("{base}/v1/events?limit=1000"))
        .await
        .expect("the events");
    page["events"]
        .as_array()
        .expect("a list of events")
        .iter()
        .map(|e| Logged {
            kind: e["kind"].as_str().unwrap_or_default().to_owned(),
            object: e["object"]["color"].as_str().unwrap_or_default().to_owned(),
            t_s: e["t_s"].as_f64().expect("t_s") - shift_s,
        })
        .filter(|e| (0.0..loop_s).contains(&e.t_s))
        .collect()
}

/// Pairs each event of `one` with an unpaired one of `two` of the same kind and
/// object within [`TOLERANCE_S`]; what is left unpaired on either side.
fn unpaired(one: &[Logged], two: &[Logged]) -> (Vec<Logged>, Vec<Logged>) {
    let mut left = Vec::new();
    let mut rest: Vec<Option<&Logged>> = two.iter().map(Some).collect();
    for e in one {
        let best = rest
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.map(|o| (i, o)))
            .filter(|(_, o)| o.kind == e.kind && o.object == e.object)
            .map(|(i, o)| (i, (o.t_s - e.t_s).abs()))
            .filter(|(_, d)| *d <= TOLERANCE_S + 1e-3)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, _)) => rest[i] = None,
            None => left.push(e.clone()),
        }
    }
    (left, rest.into_iter().flatten().cloned().collect())
}

/// A Zenoh session of the test's, connected to `endpoint`, with ripley's settings
/// (no scouting).
async fn test_session(endpoint: &str) -> zenoh::Session {
    let link = LinkConfig {
        zenoh_connect: vec![endpoint.to_owned()],
        ..LinkConfig::default()
    };
    let config = ripley::link::zenoh::session_config(&link).expect("a zenoh config");
    zenoh::open(config).await.expect("the test's zenoh session")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eyes_and_memory_over_the_link_give_the_events_of_one_process() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let loop_s = demo_loop_s();

    // --- one process --------------------------------------------------------------
    let log_all = dir.path().join("all.log");
    let demo = ["--scenario", DEMO].map(String::from);
    let all = Served::start_args(&demo, &[NO_FACES], &dir.path().join("all"), &log_all);
    let one = first_loop(&client, &all.base, &log_all, 0.0, loop_s).await;
    drop(all);

    // --- the memory, then the eyes, over Zenoh on loopback ---------------------------
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let log_memory = dir.path().join("memory.log");
    let memory_args = [
        "--role",
        "memory",
        "--robot",
        "t1",
        "--zenoh-listen",
        &endpoint,
    ]
    .map(String::from);
    let memory = Served::start_args(
        &memory_args,
        &[NO_FACES],
        &dir.path().join("memory"),
        &log_memory,
    );
    let health = wait_for(
        &client,
        &format!("{}/v1/health", memory.base),
        &log_memory,
        |_| true,
    )
    .await;
    assert_eq!(health["link"]["robot"], "t1", "{health}");
    assert_eq!(health["link"]["eyes_alive"], false, "{health}");

    // Everything the memory publishes on ripley/t1/events/**, as it arrives.
    let session = test_session(&endpoint).await;
    let published: Arc<Mutex<Vec<Value>>> = Arc::default();
    let subscriber = {
        let published = Arc::clone(&published);
        session
            .declare_subscriber("ripley/t1/events/**")
            .callback(move |sample| {
                let message: Value =
                    serde_json::from_slice(&sample.payload().to_bytes()).expect("events are JSON");
                published.lock().unwrap().push(json!({
                    "key": sample.key_expr().as_str(),
                    "message": message,
                }));
            })
            .await
            .expect("an event subscriber")
    };

    let log_eyes = dir.path().join("eyes.log");
    let eyes_args = [
        "--role",
        "eyes",
        "--robot",
        "t1",
        "--zenoh-connect",
        &endpoint,
        "--scenario",
        DEMO,
    ]
    .map(String::from);
    let mut eyes = Served::spawn(&eyes_args, &[NO_FACES], &log_eyes);
    let ready = wait_for(
        &client,
        &format!("{}/v1/ready", memory.base),
        &log_memory,
        |r| r["ready"] == true,
    )
    .await;
    assert!(
        ready["checks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["name"] == "link"),
        "{ready}"
    );
    let health = get(&client, &format!("{}/v1/health", memory.base))
        .await
        .unwrap();
    let link = &health["link"];
    assert_eq!(link["eyes_alive"], true, "{health}");
    let shift_s = link["shift_s"]
        .as_f64()
        .expect("the shift of the eyes' times");
    let two = first_loop(&client, &memory.base, &log_memory, shift_s, loop_s).await;

    // --- the same events, within five frames -----------------------------------------------
    let (only_one, only_two) = unpaired(&one, &two);
    assert!(
        only_one.is_empty() && only_two.is_empty() && !one.is_empty(),
        "one process only: {only_one:?}\nover zenoh only: {only_two:?}\n\
         one process: {one:?}\nover zenoh: {two:?}\nmemory log:\n{}\neyes log:\n{}",
        std::fs::read_to_string(&log_memory).unwrap_or_default(),
        std::fs::read_to_string(&log_eyes).unwrap_or_default(),
    );
    let health = get(&client, &format!("{}/v1/health", memory.base))
        .await
        .unwrap();
    let link = &health["link"];
    assert_eq!(link["refused"], 0, "{health}");
    // The cameras are on the eyes' side: the memory says so rather than collect nothing.
    let calibration = get(&client, &format!("{}/v1/calibration/live", memory.base))
        .await
        .unwrap();
    assert_eq!(calibration["available"], false, "{calibration}");
    assert!(
        calibration["unavailable"]
            .as_str()
            .is_some_and(|why| why.contains("--role memory")),
        "{calibration}"
    );
    assert_eq!(link["dropped_stale"], 0, "{health}");
    assert!(
        link["clock_offset_s"].as_f64().unwrap().abs() < 0.5,
        "{health}"
    );

    // --- events on Zenoh: every stored one of the first loop, under its kind --------
    let stored = get(&client, &format!("{}/v1/events?limit=1000", memory.base))
        .await
        .unwrap();
    let published = published.lock().unwrap().clone();
    for event in stored["events"].as_array().unwrap() {
        if event["t_s"].as_f64().unwrap() - shift_s >= loop_s {
            continue;
        }
        let on_zenoh = published
            .iter()
            .find(|p| p["message"]["body"]["id"] == event["id"])
            .unwrap_or_else(|| panic!("{event} was not published; published {published:?}"));
        assert_eq!(on_zenoh["message"]["body"], *event);
        assert_eq!(
            on_zenoh["key"],
            format!("ripley/t1/events/{}", event["kind"].as_str().unwrap())
        );
        assert_eq!(
            on_zenoh["message"]["header"]["schema"],
            ripley::link::wire::SCHEMA.to_string()
        );
    }
    drop(subscriber);

    // --- ask over Zenoh: the same JSON as POST /v1/ask ---------------------------------
    let question = json!({"question": "did I touch the green one"});
    let over_http: Value = client
        .post(format!("{}/v1/ask", memory.base))
        .json(&question)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let replies = session
        .get("ripley/t1/ask")
        .payload(question.to_string())
        .timeout(Duration::from_secs(10))
        .await
        .expect("the ask query is sent");
    let reply = replies.recv_async().await.expect("a reply to ask");
    let over_zenoh: Value = serde_json::from_slice(
        &reply
            .result()
            .expect("an answer, not an error reply")
            .payload()
            .to_bytes(),
    )
    .unwrap();
    assert_eq!(over_zenoh, over_http);
    assert_eq!(over_zenoh["value"]["yes"], true, "{over_zenoh}");
    // A question the API refuses is refused the same way, as an error reply.
    let bad = json!({"question": ""});
    let replies = session
        .get("ripley/t1/ask")
        .payload(bad.to_string())
        .timeout(Duration::from_secs(10))
        .await
        .unwrap();
    let reply = replies.recv_async().await.expect("a reply to a bad ask");
    let error: Value = serde_json::from_slice(
        &reply
            .result()
            .expect_err("an error reply")
            .payload()
            .to_bytes(),
    )
    .unwrap();
    assert!(error["error"]["code"].is_string(), "{error}");

    // --- the eyes stop cleanly on SIGTERM ------------------------------------------------
    let status = eyes.terminate(Duration::from_secs(15));
    assert!(status.success(), "eyes exited with {status}");
    session.close().await.unwrap();
}

/// The ids of the objects of the memory's scene now.
async fn scene_objects(client: &reqwest::Client, base: &str) -> Vec<String> {
    let scene = get(client, &format!("{base}/v1/scene"))
        .await
        .expect("the scene");
    let mut ids: Vec<String> = scene["objects"]
        .as_array()
        .expect("objects")
        .iter()
        .map(|o| o["id"].as_str().unwrap_or_default().to_owned())
        .collect();
    ids.sort();
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_eyes_leave_the_scene_stale_not_empty_and_restarted_eyes_link_again() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let log_memory = dir.path().join("memory.log");
    let memory = start_memory(&endpoint, &dir.path().join("data"), &log_memory);
    let health_url = format!("{}/v1/health", memory.base);
    wait_for(&client, &health_url, &log_memory, |_| true).await;
    let mut eyes = start_eyes(&endpoint, &dir.path().join("eyes1.log"));
    // The demo's three objects are on the table.
    wait_for(
        &client,
        &format!("{}/v1/scene", memory.base),
        &log_memory,
        |s| s["objects"].as_array().is_some_and(|o| o.len() >= 3),
    )
    .await;
    let before = wait_for(&client, &health_url, &log_memory, |h| {
        h["link"]["eyes_alive"] == true && h["link"]["stale"] == false
    })
    .await;
    let objects = scene_objects(&client, &memory.base).await;
    let (streamed, _recording) = record_events(subscribe(&memory.base).await);
    let last_event = get(&client, &format!("{}/v1/events?limit=1000", memory.base))
        .await
        .unwrap()["events"]
        .as_array()
        .and_then(|e| e.last().map(|e| e["id"].clone()));
    let last_seen = get(&client, &format!("{}/v1/scene", memory.base))
        .await
        .unwrap()["t_s"]
        .as_f64()
        .unwrap();

    eyes.kill();
    let after = wait_for(&client, &health_url, &log_memory, |h| {
        h["link"]["eyes_alive"] == false && h["link"]["stale"] == true
    })
    .await;
    // Twice the stale time on: what the memory knew is still there, nothing vanished.
    tokio::time::sleep(Duration::from_millis(2 * STALE_AFTER_MS)).await;
    assert_eq!(scene_objects(&client, &memory.base).await, objects);
    let since = get(&client, &format!("{}/v1/events?limit=1000", memory.base))
        .await
        .unwrap();
    let new: Vec<&Value> = since["events"]
        .as_array()
        .unwrap()
        .iter()
        .skip_while(|e| Some(e["id"].clone()) != last_event)
        .skip(1)
        .collect();
    assert!(
        new.iter().all(|e| e["kind"] != "disappeared"),
        "objects disappeared because the eyes went: {new:?}"
    );
    // The gap is an event: one link_lost, dated to the last pair heard.
    let lost = of_kind(&stored_events(&client, &memory.base).await, "link_lost")
        .into_iter()
        .cloned()
        .collect::<Vec<_>>();
    assert_eq!(lost.len(), 1, "{lost:?}");
    let lost = &lost[0];
    assert_eq!(lost["subject"]["kind"], "eyes", "{lost}");
    let lost_t = lost["t_s"].as_f64().unwrap();
    assert!(
        lost_t >= last_seen && lost_t < last_seen + 1.0,
        "link_lost at {lost_t} s, the scene last at {last_seen} s"
    );
    let lost_delay = lost["detected_s"].as_f64().unwrap() - lost_t;
    assert!(
        lost_delay >= STALE_AFTER_MS as f64 / 1e3 && lost_delay < 3.0,
        "link_lost detected {lost_delay} s after the last pair"
    );
    let ready = get(&client, &format!("{}/v1/ready", memory.base)).await;
    assert!(ready.is_none(), "a memory without eyes is not ready");

    // New eyes: a new session on the eyes' clock, percepts again, events again.
    let _eyes = start_eyes(&endpoint, &dir.path().join("eyes2.log"));
    let back = wait_for(&client, &health_url, &log_memory, |h| {
        h["link"]["eyes_alive"] == true
            && h["link"]["stale"] == false
            && h["link"]["eyes_session_start"] != before["link"]["eyes_session_start"]
    })
    .await;
    assert!(
        back["link"]["shift_s"].as_f64() > before["link"]["shift_s"].as_f64(),
        "the new eyes session starts later: {before} then {back}"
    );
    assert_eq!(after["link"]["refused"], 0, "{after}");
    wait_for(
        &client,
        &format!("{}/v1/ready", memory.base),
        &log_memory,
        |r| r["ready"] == true,
    )
    .await;
    // The new eyes restored the link: one link_restored naming the link_lost, the gap
    // (kill to the new eyes' first pair) in its evidence.
    let events = stored_events(&client, &memory.base).await;
    let restored = of_kind(&events, "link_restored");
    assert_eq!(restored.len(), 1, "{restored:?}");
    assert_eq!(restored[0]["evidence"]["from_events"], json!([lost["id"]]));
    let gap = restored[0]["evidence"]["gap_s"].as_f64().unwrap();
    assert!(
        gap > 1.2,
        "the gap of {gap} s is shorter than the eyes were away"
    );
    // The stream gave the same two, in the order of their ids, as the store has them.
    let streamed = streamed_so_far(&streamed);
    assert_eq!(
        link_events(&streamed),
        [lost, restored[0]],
        "the stream's link events"
    );
    assert_ids_increase(&streamed);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_memory_leaves_the_eyes_running_and_a_new_one_links_to_them() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let data = dir.path().join("data");
    let log1 = dir.path().join("memory1.log");
    let mut memory = start_memory(&endpoint, &data, &log1);
    wait_for(
        &client,
        &format!("{}/v1/health", memory.base),
        &log1,
        |_| true,
    )
    .await;
    let log_eyes = dir.path().join("eyes.log");
    let mut eyes = start_eyes(&endpoint, &log_eyes);
    wait_for(&client, &format!("{}/v1/ready", memory.base), &log1, |r| {
        r["ready"] == true
    })
    .await;
    let before = stored_events(&client, &memory.base).await;
    memory.kill();
    // The eyes go on publishing into nothing.
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert!(
        eyes.exited().is_none(),
        "the eyes died with the memory; log:\n{}",
        std::fs::read_to_string(&log_eyes).unwrap_or_default()
    );
    let log2 = dir.path().join("memory2.log");
    let memory = start_memory(&endpoint, &data, &log2);
    // The eyes reconnect; events of this session come in.
    wait_for(
        &client,
        &format!("{}/v1/events?limit=1000&order=desc", memory.base),
        &log2,
        |page| {
            page["events"]
                .as_array()
                .is_some_and(|e| e.iter().any(|e| e["t_s"].as_f64() > Some(0.0)))
        },
    )
    .await;
    let health = get(&client, &format!("{}/v1/health", memory.base))
        .await
        .unwrap();
    assert_eq!(health["link"]["eyes_alive"], true, "{health}");
    // Only the eyes saw the gap: the new memory stored it from their note, link_lost
    // before its own session began, link_restored at the first pair it heard.
    let page = wait_for(
        &client,
        &format!("{}/v1/events?limit=1000&kind=link_restored", memory.base),
        &log2,
        |page| page["events"].as_array().is_some_and(|e| !e.is_empty()),
    )
    .await;
    let after = stored_events(&client, &memory.base).await;
    let lost = of_kind(&after, "link_lost");
    assert_eq!(lost.len(), 1, "{lost:?}");
    let restored = &page["events"][0];
    assert_eq!(restored["evidence"]["from_events"], json!([lost[0]["id"]]));
    let (lost_t, restored_t) = (
        lost[0]["t_s"].as_f64().unwrap(),
        restored["t_s"].as_f64().unwrap(),
    );
    assert!(
        lost_t < 0.0 && restored_t >= 0.0,
        "lost at {lost_t} s, restored at {restored_t} s"
    );
    let gap = restored["evidence"]["gap_s"].as_f64().unwrap();
    assert!(
        gap >= 2.0,
        "a gap of {gap} s, the memory was down 2 s and more"
    );
    // Nothing the first memory had stored is lost.
    for e in &before {
        assert!(
            after
                .iter()
                .any(|a| a["id"] == e["id"] && a["kind"] == e["kind"]),
            "lost {e}"
        );
    }
    assert!(eyes.exited().is_none(), "the eyes still run");
    let status = eyes.terminate(Duration::from_secs(15));
    assert!(status.success(), "eyes exited with {status}");
}

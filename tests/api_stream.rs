//! The WebSocket `/v1/stream` against a real server with a real client: every message
//! is checked against `api/stream.schema.json`.

mod api_common;

use api_common::{TestServer, check_server_message};
use futures_util::{SinkExt, StreamExt};
use ripley::server::ServerConfig;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Longest a test waits for one message.
const PATIENCE: Duration = Duration::from_secs(5);

async fn connect(server: &TestServer) -> Socket {
    tokio_tungstenite::connect_async(server.ws.as_str())
        .await
        .unwrap()
        .0
}

async fn send(socket: &mut Socket, message: Value) {
    socket
        .send(Message::text(message.to_string()))
        .await
        .unwrap();
}

/// The next JSON message (heartbeats included), checked against the schema.
async fn next(socket: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(PATIENCE, socket.next())
            .await
            .expect("no message in time")
            .expect("stream ended")
            .unwrap();
        if let Message::Text(text) = message {
            let value: Value = serde_json::from_str(text.as_str()).unwrap();
            check_server_message(&value);
            return value;
        }
    }
}

/// The next message that is not a heartbeat.
async fn next_news(socket: &mut Socket) -> Value {
    loop {
        let m = next(socket).await;
        if m["type"] != "heartbeat" {
            return m;
        }
    }
}

async fn subscribe(socket: &mut Socket, subscription: Value) {
    let mut message = subscription;
    message["type"] = json!("subscribe");
    send(socket, message).await;
    let ack = next_news(socket).await;
    assert_eq!(ack["type"], "subscribed", "{ack}");
}

#[tokio::test]
async fn a_subscriber_gets_touch_start_within_100_ms() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let mut socket = connect(&server).await;
    subscribe(&mut socket, json!({"kinds": ["touch_start"]})).await;
    let mut delays = Vec::new();
    for _ in 0..3 {
        // Eight steps per object; the third is the touch.
        let published = Instant::now();
        let events = server.generate(8);
        let touch = events
            .iter()
            .find(|e| e.kind.as_str() == "touch_start")
            .unwrap();
        let got = next_news(&mut socket).await;
        delays.push(published.elapsed());
        assert_eq!(got["type"], "event");
        assert_eq!(got["event"]["id"], touch.id.to_string());
        assert_eq!(got["event"]["kind"], "touch_start");
    }
    for d in &delays {
        assert!(*d < Duration::from_millis(100), "delivery took {d:?}");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_killed_and_reconnected_subscriber_misses_nothing() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let mut socket = connect(&server).await;
    subscribe(&mut socket, json!({})).await;
    let mut received: Vec<String> = Vec::new();
    let first = server.generate(10);
    while received.len() < 4 {
        received.push(
            next_news(&mut socket).await["event"]["id"]
                .as_str()
                .unwrap()
                .into(),
        );
    }
    // Killed: the TCP connection goes without a close handshake.
    drop(socket);
    let mut all: Vec<String> = first.iter().map(|e| e.id.to_string()).collect();
    // Events stored and published while it is away, some not yet committed when it
    // comes back, and more while it catches up.
    all.extend(server.generate(20).iter().map(|e| e.id.to_string()));
    // Stored and published but not yet committed when it comes back: neither its
    // catch-up from the store nor the broadcast (already past) has them at first.
    let uncommitted = server.store_only(5);
    server.feed.publish_events(&uncommitted);
    all.extend(uncommitted.iter().map(|e| e.id.to_string()));
    let last_seen = received.last().unwrap().clone();
    let mut socket = connect(&server).await;
    subscribe(&mut socket, json!({"after": last_seen})).await;
    let more = server.generate(5);
    all.extend(more.iter().map(|e| e.id.to_string()));
    while received.len() < all.len() {
        let m = next_news(&mut socket).await;
        assert_eq!(m["type"], "event", "{m}");
        received.push(m["event"]["id"].as_str().unwrap().into());
    }
    assert_eq!(received, all);
    server.stop().await;
}

#[tokio::test]
async fn a_slow_subscriber_is_told_what_it_missed_and_stalls_no_one() {
    // A burst far beyond any pipeline's rate, which the fast one takes only with the
    // kernel's buffers; and the slow one is not closed while it lasts (the byte bound
    // and the grace period are tests/api_slow_subscriber.rs's business).
    let mut server = TestServer::start(ServerConfig {
        subscriber_max_bytes: 4 * 1024 * 1024,
        subscriber_lag_grace_ms: 600_000,
        ..ServerConfig::default()
    })
    .await;
    let mut slow = connect(&server).await;
    subscribe(&mut slow, json!({})).await;
    let mut fast = connect(&server).await;
    subscribe(&mut fast, json!({})).await;
    // More than the socket buffers and the queue of a subscriber that reads nothing
    // hold: copies of one event with consecutive ids, straight onto the broadcast.
    let template = server.generate(1).remove(0);
    assert_eq!(next_news(&mut slow).await["type"], "event");
    assert_eq!(next_news(&mut fast).await["type"], "event");
    let total = 20_000u64;
    let burst = 200u64;
    // The fast one sets the pace (a burst goes out once it has read all but the last
    // one), so "fast" means "reads as it comes", whatever else loads the machine; the
    // slow one, reading nothing, falls behind all the same.
    let fast_read = Arc::new(AtomicU64::new(0));
    let reader = {
        let fast_read = Arc::clone(&fast_read);
        tokio::spawn(async move {
            let mut n = 0u64;
            while n < total {
                let m = next_news(&mut fast).await;
                assert_eq!(m["type"], "event", "the fast subscriber lagged: {m}");
                n += 1;
                fast_read.store(n, Ordering::Release);
            }
            n
        })
    };
    for b in 0..(total / burst) {
        let pace = tokio::time::timeout(Duration::from_secs(30), async {
            while fast_read.load(Ordering::Acquire) + burst < b * burst {
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
        });
        assert!(
            pace.await.is_ok(),
            "the fast subscriber stalled at burst {b}"
        );
        let events: Vec<_> = (0..burst)
            .map(|i| {
                let mut e = template.clone();
                e.id = ripley::memory::event::EventId(template.id.0 + 1 + b * burst + i);
                e
            })
            .collect();
        server.feed.publish_events(&events);
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let read = tokio::time::timeout(Duration::from_secs(30), reader).await;
    assert_eq!(read.unwrap().unwrap(), total);
    // Now the slow one reads: events, at least one lagged notice with a count, and
    // events and missed counts add up to everything sent.
    let mut events = 0u64;
    let mut missed = 0u64;
    while events + missed < total {
        let m = next_news(&mut slow).await;
        match m["type"].as_str().unwrap() {
            "event" => events += 1,
            "lagged" => missed += m["missed"].as_u64().unwrap(),
            other => panic!("unexpected {other}: {m}"),
        }
    }
    assert!(missed > 0, "the slow subscriber was never told it lagged");
    assert_eq!(events + missed, total);
    server.stop().await;
}

#[tokio::test]
async fn filters_by_description_and_one_shot_triggers() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let mut socket = connect(&server).await;
    // "When the hand touches the blue one": once.
    subscribe(
        &mut socket,
        json!({"kinds": ["touch_start"], "object": "the blue one", "once": true}),
    )
    .await;
    let events = server.generate(48);
    let m = next_news(&mut socket).await;
    assert_eq!(m["type"], "event");
    assert_eq!(m["event"]["object"]["color"], "blue");
    let first_blue_touch = events
        .iter()
        .find(|e| {
            e.kind.as_str() == "touch_start"
                && e.object.as_ref().and_then(|o| o.color.as_deref()) == Some("blue")
        })
        .unwrap();
    assert_eq!(m["event"]["id"], first_blue_touch.id.to_string());
    assert_eq!(next_news(&mut socket).await["type"], "done");
    // Nothing more comes for that subscription (the second round's blue touch).
    server.generate(24);
    let quiet = tokio::time::timeout(Duration::from_millis(300), next_news(&mut socket)).await;
    assert!(
        quiet.is_err(),
        "a one-shot subscription fired twice: {quiet:?}"
    );
    server.stop().await;
}

#[tokio::test]
async fn heartbeats_scenes_and_bad_messages() {
    let mut server = TestServer::start(ServerConfig {
        heartbeat_interval_ms: 100,
        ..ServerConfig::default()
    })
    .await;
    server.generate(3);
    let mut socket = connect(&server).await;
    assert_eq!(next(&mut socket).await["type"], "heartbeat");
    send(
        &mut socket,
        json!({"type": "subscribe", "kinds": ["flew_away"]}),
    )
    .await;
    let m = next_news(&mut socket).await;
    assert_eq!(m["type"], "error");
    assert_eq!(m["error"]["code"], "bad_message");
    assert!(
        m["error"]["message"]
            .as_str()
            .unwrap()
            .contains("flew_away"),
        "{m}"
    );
    send(
        &mut socket,
        json!({"type": "subscribe", "scene_every_s": 0.0}),
    )
    .await;
    let m = next_news(&mut socket).await;
    assert_eq!(m["error"]["code"], "bad_scene_rate");
    socket.send(Message::text("{not json")).await.unwrap();
    assert_eq!(next_news(&mut socket).await["type"], "error");
    subscribe(
        &mut socket,
        json!({"scene_every_s": 0.1, "kinds": ["appeared"]}),
    )
    .await;
    let m = next_news(&mut socket).await;
    assert_eq!(m["type"], "scene");
    assert_eq!(m["scene"]["objects"].as_array().unwrap().len(), 3);
    server.stop().await;
}

//! A stream subscriber that stops reading, against a real server over real sockets: it
//! is told it lagged, it is closed with 1008 and a reason once the grace period is
//! over, and the subscribers that keep reading get every event no later than they do
//! without it (their delivery p99, measured in the same test without and with it).

mod api_common;

use api_common::TestServer;
use futures_util::{SinkExt, StreamExt};
use ripley::memory::event::{Event, EventId};
use ripley::server::ServerConfig;
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

type Socket<S> = tokio_tungstenite::WebSocketStream<S>;

/// Subscribers that keep reading.
const READERS: usize = 4;
/// Bursts published per phase, one every `PERIOD`.
const BURSTS: u64 = 200;
/// Events per burst.
const BURST: u64 = 10;
const PERIOD: Duration = Duration::from_millis(10);
/// The grace period under test.
const GRACE: Duration = Duration::from_millis(1000);
/// What the close may come after the grace period: the time to fill the slow
/// subscriber's bound, and a loaded machine.
const SLACK: Duration = Duration::from_millis(1500);
/// How much worse the readers' p99 may be with the slow subscriber (generous: the
/// machine is shared), and the p99 below which differences are noise.
const P99_RATIO: f64 = 5.0;
const P99_FLOOR: Duration = Duration::from_millis(5);

fn config() -> ServerConfig {
    ServerConfig {
        subscriber_max_bytes: 128 * 1024,
        subscriber_send_timeout_ms: 200,
        subscriber_lag_grace_ms: GRACE.as_millis() as u64,
        ..ServerConfig::default()
    }
}

async fn subscribe<S>(socket: &mut Socket<S>)
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    socket
        .send(Message::text(json!({"type": "subscribe"}).to_string()))
        .await
        .unwrap();
    loop {
        let m = next_json(socket).await.expect("closed before the ack");
        if m["type"] == "subscribed" {
            return;
        }
    }
}

/// The next JSON text message; `None` at a close frame or the end.
async fn next_json<S>(socket: &mut Socket<S>) -> Option<Value>
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    loop {
        match tokio::time::timeout(Duration::from_secs(10), socket.next())
            .await
            .expect("no message in 10 s")?
        {
            Ok(Message::Text(text)) => return Some(serde_json::from_str(text.as_str()).unwrap()),
            Ok(Message::Close(_)) | Err(_) => return None,
            Ok(_) => continue,
        }
    }
}

/// A reader that takes `expected` events and notes when each arrived.
fn reader(
    mut socket: Socket<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
    expected: u64,
) -> tokio::task::JoinHandle<Vec<(u64, Instant)>> {
    tokio::spawn(async move {
        let mut got = Vec::new();
        while (got.len() as u64) < expected {
            let m = next_json(&mut socket).await.expect("a reader was closed");
            match m["type"].as_str() {
                Some("event") => {
                    let id: EventId = m["event"]["id"].as_str().unwrap().parse().unwrap();
                    got.push((id.0, Instant::now()));
                }
                Some("heartbeat") => {}
                _ => panic!("a reader got {m}"),
            }
        }
        got
    })
}

/// Publishes `BURSTS` bursts of copies of `template` with ids from `first`; returns
/// when each id was published.
async fn publish(server: &TestServer, template: &Event, first: u64) -> Vec<(u64, Instant)> {
    let mut published = Vec::new();
    let mut tick = tokio::time::interval(PERIOD);
    for b in 0..BURSTS {
        tick.tick().await;
        let events: Vec<Event> = (0..BURST)
            .map(|i| {
                let mut e = template.clone();
                e.id = EventId(first + b * BURST + i);
                e
            })
            .collect();
        let now = Instant::now();
        server.feed.publish_events(&events);
        published.extend(events.iter().map(|e| (e.id.0, now)));
    }
    published
}

/// Every reader got exactly the published ids, in order; the 99th percentile of their
/// delivery delays.
fn p99(published: &[(u64, Instant)], readers: Vec<Vec<(u64, Instant)>>) -> Duration {
    let mut delays = Vec::new();
    for got in readers {
        let ids: Vec<u64> = got.iter().map(|(id, _)| *id).collect();
        let want: Vec<u64> = published.iter().map(|(id, _)| *id).collect();
        assert_eq!(ids, want, "a reader missed or reordered events");
        delays.extend(
            got.iter()
                .zip(published)
                .map(|((_, at), (_, sent))| at.saturating_duration_since(*sent)),
        );
    }
    delays.sort();
    delays[delays.len() * 99 / 100]
}

async fn subscribers_now(base: &str) -> u64 {
    let text = reqwest::get(format!("{base}/metrics"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix("ripley_stream_subscribers "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no subscriber gauge in {text}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_stops_reading_is_told_then_closed_and_slows_no_one() {
    let mut server = TestServer::start(config()).await;
    let template = server.generate(1).remove(0);
    let per_phase = BURSTS * BURST;

    // Phase one: the readers alone.
    let mut sockets = Vec::new();
    for _ in 0..READERS {
        let mut s = tokio_tungstenite::connect_async(server.ws.as_str())
            .await
            .unwrap()
            .0;
        subscribe(&mut s).await;
        sockets.push(s);
    }
    // Each reader takes a warm-up's events (connections and caches settle, not timed)
    // and both phases'.
    let readers: Vec<_> = sockets
        .into_iter()
        .map(|s| reader(s, 3 * per_phase))
        .collect();
    let warm_up = template.id.0 + 1;
    publish(&server, &template, warm_up).await;
    let first = warm_up + per_phase;
    let alone = publish(&server, &template, first).await;

    // Phase two: with a subscriber that reads nothing, its receive buffer tiny.
    let tcp = tokio::net::TcpSocket::new_v4().unwrap();
    tcp.set_recv_buffer_size(4096).unwrap();
    let stream = tcp.connect(server.addr).await.unwrap();
    let (mut slow, _) = tokio_tungstenite::client_async(server.ws.as_str(), stream)
        .await
        .unwrap();
    subscribe(&mut slow).await;
    assert_eq!(subscribers_now(&server.base).await, READERS as u64 + 1);
    let began = Instant::now();
    // When the server lets the slow one go.
    let watcher = {
        let base = server.base.clone();
        tokio::spawn(async move {
            while began.elapsed() < GRACE + SLACK {
                if subscribers_now(&base).await == READERS as u64 {
                    return Some(began.elapsed());
                }
                tokio::time::sleep(Duration::from_millis(25)).await;
            }
            None
        })
    };
    let with_slow = publish(&server, &template, first + per_phase).await;
    let closed_after = watcher.await.unwrap();
    let mut delivered: Vec<Vec<(u64, Instant)>> = Vec::new();
    for r in readers {
        delivered.push(
            tokio::time::timeout(Duration::from_secs(30), r)
                .await
                .expect("a reader did not get every event")
                .unwrap(),
        );
    }
    let closed_after =
        closed_after.expect("the slow subscriber was not closed within grace + slack");
    assert!(
        closed_after >= GRACE,
        "closed after {closed_after:?}, before the grace period"
    );

    // What the slow one finds when it reads at last: events, a lagged count, the close.
    let mut events = 0u64;
    let mut missed = 0u64;
    let close = loop {
        match tokio::time::timeout(Duration::from_secs(5), slow.next())
            .await
            .expect("the slow subscriber's socket went quiet without a close")
        {
            Some(Ok(Message::Text(text))) => {
                let m: Value = serde_json::from_str(text.as_str()).unwrap();
                match m["type"].as_str().unwrap() {
                    "event" => {
                        assert_eq!(missed, 0, "an event after the last lagged notice: {m}");
                        events += 1;
                    }
                    "lagged" => missed += m["missed"].as_u64().unwrap(),
                    "heartbeat" => {}
                    other => panic!("unexpected {other}: {m}"),
                }
            }
            Some(Ok(Message::Close(frame))) => break frame.expect("a close without a code"),
            Some(Ok(_)) => {}
            other => panic!("the slow subscriber ended without a close frame: {other:?}"),
        }
    };
    assert_eq!(close.code, CloseCode::Policy, "{close:?}");
    assert!(close.reason.contains("too slow"), "{close:?}");
    assert!(missed > 0, "no lagged notice before the close");
    assert!(events > 0 && events < per_phase, "{events} events");

    let phase = |n: usize| -> Vec<Vec<(u64, Instant)>> {
        let size = per_phase as usize;
        delivered
            .iter()
            .map(|got| got[n * size..(n + 1) * size].to_vec())
            .collect()
    };
    let p99_alone = p99(&alone, phase(1));
    let p99_with = p99(&with_slow, phase(2));
    eprintln!(
        "readers' delivery p99: {p99_alone:?} alone, {p99_with:?} with a stalled subscriber; \
         it was closed {closed_after:?} after it stopped reading ({events} events, {missed} missed)"
    );
    assert!(
        p99_with.as_secs_f64() <= P99_RATIO * p99_alone.max(P99_FLOOR).as_secs_f64(),
        "the readers' p99 went from {p99_alone:?} to {p99_with:?}"
    );
    server.stop().await;
}

//! The API's speed figures, printed, each beside a baseline measured in the
//! same run (docs/BENCHMARKS.md "API"):
//!
//! * `POST /v1/ask` latency, p50/p99, over a real server on loopback with many events
//!   stored (filled through the store API), against `GET /v1/health` on the same
//!   connection, interleaved request by request.
//! * WebSocket fan-out: subscribers that each get every event of a 30 events/s stream
//!   (delivery latency p50/p99, missed, lagged), served by the API of the real live
//!   pipeline playing the demo scenario, whose frame rate is measured without and then
//!   with the subscribers.
//!
//! `cargo bench --bench api` runs a short version (100,000 events, 100 subscribers);
//! `RIPLEY_BENCH_FULL=1 cargo bench --bench api` (or `-- --full`) runs the full sizes
//! (1,000,000 events, 1,000 subscribers).

use chrono::Utc;
use futures_util::{SinkExt, StreamExt};
use ripley::config::Config;
use ripley::memory::store::{Store, StoreConfig};
use ripley::pipeline::assemble::{FlowMode, names};
use ripley::pipeline::live::live_channel;
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::SupervisorStatus;
use ripley::runtime::{self, RunOptions};
use ripley::server::{AppState, Controls, ServerConfig, demo, serve};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// Set to 1 for the full sizes.
const FULL_ENV: &str = "RIPLEY_BENCH_FULL";
/// Draft ids of generated events, apart from the pipeline's own detectors'.
const FIRST_DRAFT: u64 = 1 << 40;
/// Longest wait after the stream for deliveries still in flight.
const DRAIN: Duration = Duration::from_secs(10);
/// The stream's rate, events a second.
const STREAM_RATE_HZ: f64 = 30.0;
/// Questions asked in turn: every kind the dialogue answers (docs/DIALOGUE.md),
/// present and past; each is also sent as its typed query to
/// `POST /v1/query` (the query `/v1/ask` echoes).
const QUESTIONS: [(&str, &str); 18] = [
    ("when", "when did my hand touch the green one"),
    ("which (history)", "what did I pick up"),
    ("where (now)", "where is the red one"),
    ("what happened", "what did I do"),
    ("when (object)", "when did the blue one appear"),
    ("which (after)", "what did I touch after the green one"),
    ("yes/no (now)", "is my hand moving"),
    ("how many (now)", "how many objects are there"),
    ("yes/no (past)", "did I touch the green one"),
    ("yes/no (moved)", "has the red cylinder been moved"),
    ("which (superlative)", "which one is the biggest"),
    ("which (ordinal)", "which one did I touch second"),
    ("attribute", "what colour was the thing I put down"),
    ("how long", "how long did I hold the blue box"),
    ("where (past)", "where was the green ball at the start"),
    ("how many (past)", "how many did I touch"),
    ("which (negated)", "which ones haven't I touched"),
    (
        "yes/no (comparison)",
        "is the red cylinder bigger than the blue box",
    ),
];

struct Sizes {
    events: u64,
    ask_rounds: usize,
    subscribers: usize,
    window: Duration,
}

type Failure = Box<dyn std::error::Error + Send + Sync>;

fn main() -> Result<(), Failure> {
    let full =
        std::env::var(FULL_ENV).is_ok_and(|v| v == "1") || std::env::args().any(|a| a == "--full");
    let sizes = if full {
        Sizes {
            events: 1_000_000,
            ask_rounds: 250,
            subscribers: 1000,
            window: Duration::from_secs(10),
        }
    } else {
        Sizes {
            events: 100_000,
            ask_rounds: 50,
            subscribers: 100,
            window: Duration::from_secs(4),
        }
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        ask_latency(&sizes).await?;
        fan_out(&sizes).await
    })
}

/// p50 and p99 of `samples`, and how many there were.
fn percentiles(samples: &mut [Duration]) -> (Duration, Duration, usize) {
    samples.sort_unstable();
    let n = samples.len();
    if n == 0 {
        return (Duration::ZERO, Duration::ZERO, 0);
    }
    let at = |q: f64| samples[((n as f64 * q).ceil() as usize).clamp(1, n) - 1];
    (at(0.50), at(0.99), n)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

async fn ask_latency(sizes: &Sizes) -> Result<(), Failure> {
    let dir = tempfile::tempdir()?;
    let session_start = Utc::now();
    let mut store = Store::open(
        StoreConfig {
            data_dir: dir.path().to_path_buf(),
            ..StoreConfig::default()
        },
        session_start,
    )?;
    let began = Instant::now();
    let last_t = demo::fill(&mut store, sizes.events, FIRST_DRAFT)?;
    println!(
        "ask: filled {} events through the store API in {:.1} s",
        sizes.events,
        began.elapsed().as_secs_f64()
    );
    // What a restart on this file costs before the first frame (it scans the id indexes).
    let t0 = Instant::now();
    store.past_session()?;
    println!(
        "ask: Store::past_session (start-up of the next run) on that file: {:.1} ms",
        ms(t0.elapsed())
    );
    let (_status, status_rx) = tokio::sync::watch::channel(SupervisorStatus::default());
    let (feed, view) = live_channel(
        StatsRegistry::default(),
        status_rx,
        session_start,
        store.config().path(),
    );
    feed.publish_moment(demo::moment(last_t));
    let state = AppState::open(ServerConfig::default(), view, Controls::default())?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let server = tokio::spawn(serve(listener, state, std::future::pending()));
    let client = reqwest::Client::new();
    let post = |path: &str, body: serde_json::Value| {
        let request = client.post(format!("{base}{path}")).json(&body);
        async move {
            let t0 = Instant::now();
            let response = request.send().await?;
            let ok = response.status().is_success();
            let body = response.bytes().await?;
            if !ok {
                return Err(format!("{}", String::from_utf8_lossy(&body)).into());
            }
            let took = t0.elapsed();
            let reply: serde_json::Value = serde_json::from_slice(&body)?;
            Ok::<(Duration, serde_json::Value), Failure>((took, reply))
        }
    };
    let health = || {
        let request = client.get(format!("{base}/v1/health"));
        async move {
            let t0 = Instant::now();
            request.send().await?.bytes().await?;
            Ok::<Duration, Failure>(t0.elapsed())
        }
    };
    // Each question's typed query, as `/v1/ask` understood it.
    let mut queries: HashMap<&str, serde_json::Value> = HashMap::new();
    for (kind, question) in QUESTIONS {
        let (_, reply) = post("/v1/ask", serde_json::json!({ "question": question })).await?;
        queries.insert(kind, reply["understood"]["query"].clone());
        health().await?;
    }
    let mut asks = Vec::new();
    let mut typed = Vec::new();
    let mut healths = Vec::new();
    let mut by_kind: HashMap<&str, (Vec<Duration>, Vec<Duration>)> = HashMap::new();
    for _ in 0..sizes.ask_rounds {
        for (kind, question) in QUESTIONS {
            let (took, _) = post("/v1/ask", serde_json::json!({ "question": question })).await?;
            asks.push(took);
            let query = serde_json::json!({ "query": queries[kind] });
            let (took_typed, _) = post("/v1/query", query).await?;
            typed.push(took_typed);
            let entry = by_kind.entry(kind).or_default();
            entry.0.push(took);
            entry.1.push(took_typed);
            healths.push(health().await?);
        }
    }
    let (a50, a99, n) = percentiles(&mut asks);
    let (q50, q99, _) = percentiles(&mut typed);
    let (h50, h99, _) = percentiles(&mut healths);
    println!(
        "ask: POST /v1/ask over loopback, {} events stored, {n} requests: p50 {:.3} ms, p99 {:.3} ms",
        sizes.events,
        ms(a50),
        ms(a99)
    );
    println!(
        "ask: POST /v1/query, same questions as typed queries, {n} requests: p50 {:.3} ms, p99 {:.3} ms",
        ms(q50),
        ms(q99)
    );
    println!(
        "ask: baseline GET /v1/health, same run: p50 {:.3} ms, p99 {:.3} ms; ask/health p50 {:.2}x, p99 {:.2}x",
        ms(h50),
        ms(h99),
        ms(a50) / ms(h50),
        ms(a99) / ms(h99)
    );
    for (kind, question) in QUESTIONS {
        let (ask_times, query_times) = by_kind.entry(kind).or_default();
        let (k50, k99, _) = percentiles(ask_times);
        let (t50, t99, _) = percentiles(query_times);
        println!(
            "ask:   {kind:20} {question:40} ask p50 {:.3} p99 {:.3} ms; query p50 {:.3} p99 {:.3} ms",
            ms(k50),
            ms(k99),
            ms(t50),
            ms(t99)
        );
    }
    server.abort();
    Ok(())
}

/// Frames the whole pipeline finished per second over `window`.
async fn frame_rate(stats: &StatsRegistry, window: Duration) -> (f64, u64) {
    let count = || {
        stats
            .snapshot()
            .into_iter()
            .find(|s| s.stage == names::PIPELINE)
            .map_or((0, 0), |s| (s.processed, s.dropped))
    };
    let (before, dropped_before) = count();
    let t0 = Instant::now();
    tokio::time::sleep(window).await;
    let (after, dropped_after) = count();

    (
        (after - before) as f64 / t0.elapsed().as_secs_f64(),
        dropped_after - dropped_before,
    )
}

/// The number of the event id of an `{"type":"event","event":{"id":"ev-N",...}}` message.
fn event_id(text: &str) -> Option<u64> {
    let rest = text.strip_prefix(r#"{"type":"event","event":{"id":"ev-"#)?;
    let end = rest.find('"')?;
    rest[..end].parse().ok()
}

/// What all subscribers saw.
#[derive(Default)]
struct Seen {
    /// Publish instant of each generated event, by id.
    published: Mutex<HashMap<u64, Instant>>,
    /// Delivery latencies, every subscriber × event.
    latencies: Mutex<Vec<Duration>>,
    lagged: AtomicU64,
}

async fn fan_out(sizes: &Sizes) -> Result<(), Failure> {
    let dir = tempfile::tempdir()?;
    // The synthetic cameras render each eye on its own core; at 720×480 on this shared
    // 2-core machine they fall below the scenario's 15 fps by themselves, and the eyes
    // then drift apart (docs/BENCHMARKS.md). At 360×240 they keep the rate, so a drop
    // measured here is the subscribers' doing.
    let mut config = Config::default();
    config.rig.width = 360;
    config.rig.height = 240;
    let pipeline = runtime::start(
        &config,
        RunOptions {
            flow: FlowMode::Live,
            store: Some(StoreConfig {
                data_dir: dir.path().to_path_buf(),
                ..StoreConfig::default()
            }),
            session_start: Utc::now(),
        },
    )
    .await?;
    let server_config = ServerConfig {
        max_subscribers: sizes.subscribers + 16,
        ..ServerConfig::default()
    };
    let state = AppState::open(server_config, pipeline.view.clone(), Controls::default())?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let ws = format!("ws://{}/v1/stream", listener.local_addr()?);
    let server = tokio::spawn(serve(listener, state, std::future::pending()));
    // Let the cameras and the models settle.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let (alone, alone_drops) = frame_rate(&pipeline.view.stats, sizes.window).await;

    let seen = Arc::new(Seen::default());
    let mut clients = Vec::with_capacity(sizes.subscribers);
    for _ in 0..sizes.subscribers {
        let (mut socket, _) = tokio_tungstenite::connect_async(&ws).await?;
        socket
            .send(Message::text(r#"{"type":"subscribe"}"#))
            .await?;
        // In force once the server says so.
        while let Some(message) = socket.next().await {
            if let Message::Text(text) = message?
                && text.contains("\"subscribed\"")
            {
                break;
            }
        }
        let seen = Arc::clone(&seen);
        let got = Arc::new(AtomicU64::new(0));
        let counter = Arc::clone(&got);
        clients.push((
            got,
            tokio::spawn(async move {
                while let Some(Ok(message)) = socket.next().await {
                    let at = Instant::now();
                    let Message::Text(text) = message else {
                        continue;
                    };
                    // The clients share the machine with the server and the pipeline: they
                    // read the id by its place in the message instead of parsing it all.
                    if text.starts_with(r#"{"type":"lagged""#) {
                        seen.lagged.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let sent = event_id(&text).and_then(|id| {
                        seen.published.lock().ok().and_then(|p| p.get(&id).copied())
                    });
                    if let Some(sent) = sent {
                        counter.fetch_add(1, Ordering::Relaxed);
                        if let Ok(mut l) = seen.latencies.lock() {
                            l.push(at.duration_since(sent));
                        }
                    }
                }
            }),
        ));
    }
    println!("stream: {} subscribers connected", sizes.subscribers);

    // The stream: generated events stored and published as the memory stage does.
    let stream = {
        let store = Arc::clone(&pipeline.store);
        let events = pipeline.view.events.clone();
        let seen = Arc::clone(&seen);
        let window = sizes.window;
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / STREAM_RATE_HZ));
            let t0 = Instant::now();
            let mut n = 0u64;
            while t0.elapsed() < window {
                ticker.tick().await;
                let store = Arc::clone(&store);
                let stored = tokio::task::spawn_blocking(move || {
                    let mut store = store.lock().unwrap_or_else(|p| p.into_inner());
                    store.append_events(&[demo::draft(n, FIRST_DRAFT)])
                })
                .await;
                let Ok(Ok(stored)) = stored else { continue };
                for event in stored {
                    if let Ok(mut p) = seen.published.lock() {
                        p.insert(event.id.0, Instant::now());
                    }
                    let _ = events.send(Arc::new(event));
                }
                n += 1;
            }
            n
        })
    };
    let (with, with_drops) = frame_rate(&pipeline.view.stats, sizes.window).await;
    let sent = stream.await?;
    // Deliveries still in flight are late, not missed: wait for them (a while).
    let drain = Instant::now();
    while drain.elapsed() < DRAIN
        && clients
            .iter()
            .any(|(got, _)| got.load(Ordering::Relaxed) < sent)
    {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    server.abort();
    let mut missed = 0u64;
    for (got, client) in clients {
        client.abort();
        missed += sent.saturating_sub(got.load(Ordering::Relaxed));
    }
    let mut latencies = std::mem::take(&mut *seen.latencies.lock().map_err(|e| e.to_string())?);
    let (d50, d99, n) = percentiles(&mut latencies);
    let max = latencies.last().copied().unwrap_or_default();
    println!(
        "stream: {sent} events at {STREAM_RATE_HZ} /s to {} subscribers: {n} deliveries, p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; missed {missed}, lagged notices {}",
        sizes.subscribers,
        ms(d50),
        ms(d99),
        ms(max),
        seen.lagged.load(Ordering::Relaxed)
    );
    println!(
        "stream: pipeline frame rate (demo, live): {alone:.2} /s alone ({alone_drops} dropped), {with:.2} /s with the subscribers ({with_drops} dropped): {:.3}x",
        with / alone
    );
    pipeline.shutdown().await.expect("the store commits");
    Ok(())
}

//! The fault campaign's own checks against real `ripley serve` processes (run by
//! scripts/fault-campaign.sh, figures in docs/RELIABILITY.md):
//!
//! * **kills**: the demo runs on one data directory and is SIGKILLed at a random
//!   moment, again and again; after each kill the store must hold every event the
//!   stream delivered more than a second before it, and no id may name two events.
//! * **abuse**: malformed JSON, bad paths and parameters, huge heads and bodies, bad
//!   tokens, foreign `Host` headers, raw garbage, then thousands of such requests
//!   at once; every answer must be below 500 and the server must stay up.
//!
//! One line a check (`PASS|FAIL <check> <figure>`), then `SUMMARY key=value …`.
//!
//! ```text
//! cargo build --bin ripley --example fault_campaign
//! target/debug/examples/fault_campaign [--kills 6] [--requests 4000] [--ripley PATH]
//! ```

mod support;

use futures_util::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use ripley::memory::store::{EventQuery, Reader};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use support::{Flags, Server};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;

/// A SIGKILL may lose what was reported this recently (the store's promise).
const AT_MOST_LOST: Duration = Duration::from_secs(1);

/// The token of the server under abuse.
const TOKEN: &str = "campaign-token-0123456789";

struct Options {
    kills: usize,
    requests: usize,
    ripley: std::path::PathBuf,
}

fn options() -> anyhow::Result<Options> {
    let flags = Flags::parse()?;
    let known = ["--kills", "--requests"];
    Ok(Options {
        kills: flags.count("--kills", 6, &known)?,
        requests: flags.count("--requests", 4000, &known)?,
        ripley: flags.ripley,
    })
}

fn report(pass: bool, check: &str, figure: impl std::fmt::Display) -> bool {
    println!("{} {check} {figure}", if pass { "PASS" } else { "FAIL" });
    pass
}

/// What the kills showed.
#[derive(Default)]
struct KillFigures {
    survived: usize,
    streamed: usize,
    lost: usize,
    /// The oldest lost event's age at the kill, over every kill.
    max_loss_window: Duration,
    ids_reused: usize,
}

fn stored_events(data: &Path) -> anyhow::Result<Vec<Value>> {
    let reader = Reader::open(&data.join("ripley.sqlite3"))?;
    let mut stored = Vec::new();
    let mut query = EventQuery::default();
    loop {
        let page = reader.events(&query)?;
        for event in page.events {
            stored.push(serde_json::to_value(event)?);
        }
        match page.next {
            Some(next) => query.cursor = Some(next),
            None => return Ok(stored),
        }
    }
}

/// Ids and what they named, as (kind, subject, time) — a reused id names another.
fn identity(event: &Value) -> (String, String, String) {
    (
        event["kind"].to_string(),
        event["subject"]["id"].to_string(),
        event["time"].to_string(),
    )
}

async fn kills(options: &Options, rng: &mut impl Rng) -> anyhow::Result<KillFigures> {
    let dir = tempfile::tempdir()?;
    let data = dir.path().join("data");
    let mut figures = KillFigures::default();
    let mut named: HashMap<String, (String, String, String)> = HashMap::new();
    for _ in 0..options.kills {
        let mut server = Server::start(&options.ripley, &data, &[], None).await?;
        let ws = format!("ws://{}/v1/stream", server.addr);
        let (mut socket, _) = tokio_tungstenite::connect_async(&ws).await?;
        socket
            .send(Message::text(json!({"type": "subscribe"}).to_string()))
            .await?;
        let streamed: Arc<Mutex<Vec<(Instant, Value)>>> = Arc::default();
        let recorder = {
            let streamed = Arc::clone(&streamed);
            tokio::spawn(async move {
                while let Some(Ok(message)) = socket.next().await {
                    let Message::Text(text) = message else {
                        continue;
                    };
                    let Ok(v) = serde_json::from_str::<Value>(&text) else {
                        continue;
                    };
                    if v["type"] == "event" {
                        let mut streamed = streamed.lock().unwrap_or_else(|p| p.into_inner());
                        streamed.push((Instant::now(), v["event"].clone()));
                    }
                }
            })
        };
        // The demo's touch comes a few seconds in; kill anywhere from before to after.
        let run = Duration::from_millis(rng.random_range(2_000..9_000));
        tokio::time::sleep(run).await;
        let killed_at = Instant::now();
        server.kill();
        recorder.abort();
        let streamed = streamed.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let stored = stored_events(&data)?;
        let by_id: HashMap<&str, &Value> = stored
            .iter()
            .filter_map(|e| Some((e["id"].as_str()?, e)))
            .collect();
        let mut lost_old = 0;
        for (arrived, event) in &streamed {
            figures.streamed += 1;
            let id = event["id"].as_str().unwrap_or_default();
            let age = killed_at.duration_since(*arrived);
            match by_id.get(id) {
                Some(kept) if identity(kept) == identity(event) => {}
                Some(_) => figures.ids_reused += 1,
                None => {
                    figures.lost += 1;
                    figures.max_loss_window = figures.max_loss_window.max(age);
                    if age > AT_MOST_LOST {
                        lost_old += 1;
                    }
                }
            }
        }
        for event in &stored {
            let id = event["id"].as_str().unwrap_or_default().to_owned();
            let seen = named.entry(id).or_insert_with(|| identity(event));
            // Times of earlier sessions shift with each session; kind and subject stay.
            if (&seen.0, &seen.1) != (&identity(event).0, &identity(event).1) {
                figures.ids_reused += 1;
            }
        }
        if lost_old == 0 {
            figures.survived += 1;
        }
    }
    Ok(figures)
}

/// Sends raw bytes on a fresh connection; the reply's status (`None`: closed without
/// one, which a server may do with garbage).
async fn raw(addr: SocketAddr, request: Vec<u8>) -> Option<u16> {
    let exchange = async {
        let mut socket = tokio::net::TcpStream::connect(addr).await.ok()?;
        // The server may answer and close before it read everything (a head too large).
        let _ = socket.write_all(&request).await;
        let mut reply = Vec::new();
        let mut buffer = [0u8; 4096];
        while !reply.windows(2).any(|w| w == b"\r\n") {
            let n = socket.read(&mut buffer).await.ok()?;
            if n == 0 {
                break;
            }
            reply.extend_from_slice(&buffer[..n]);
        }
        let line = String::from_utf8_lossy(&reply);
        line.split_whitespace().nth(1)?.parse().ok()
    };
    tokio::time::timeout(Duration::from_secs(15), exchange)
        .await
        .ok()
        .flatten()
}

fn request(method: &str, path: &str, headers: &[(&str, String)], body: &[u8]) -> Vec<u8> {
    let mut head = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    for (name, value) in headers {
        head += &format!("{name}: {value}\r\n");
    }
    if !body.is_empty() {
        head += &format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            body.len()
        );
    }
    head += "\r\n";
    let mut bytes = head.into_bytes();
    bytes.extend_from_slice(body);
    bytes
}

/// Every hostile input, by family, as raw requests to `addr`.
fn hostile_inputs(addr: SocketAddr) -> Vec<(&'static str, Vec<u8>)> {
    let host = ("Host", addr.to_string());
    let auth = ("Authorization", format!("Bearer {TOKEN}"));
    let good = [host.clone(), auth.clone()];
    let mut inputs = Vec::new();
    for body in [
        &b"{"[..],
        b"null",
        b"[]",
        b"{\"question\": 5}",
        b"{\"question\": null}",
        b"{\"question\": \"\"}",
        b"{\"question\": \"where is \\ud800 the ball\"}",
        b"\xff\xfe\x00garbage",
        b"{\"question\": \"what\", \"extra\": {\"deep\": [[[[[[[[[[]]]]]]]]]]}}",
    ] {
        for path in ["/v1/ask", "/v1/query", "/v1/imagine", "/v1/triggers"] {
            inputs.push(("malformed json", request("POST", path, &good, body)));
        }
    }
    let deep = format!("{{\"question\": {}}}", "[".repeat(10_000));
    inputs.push((
        "malformed json",
        request("POST", "/v1/ask", &good, deep.as_bytes()),
    ));
    let big = format!("{{\"question\": \"{}\"}}", "a".repeat(1 << 20));
    inputs.push((
        "huge body",
        request("POST", "/v1/ask", &good, big.as_bytes()),
    ));
    for path in [
        "/v1/events?limit=-1",
        "/v1/events?limit=99999999999999999999",
        "/v1/events?limit=abc",
        "/v1/events?after=yesterday",
        "/v1/events?kind=%ff",
        "/v1/events?cursor=AAAA",
        "/v1/events/999999999999999999999",
        "/v1/events/%00",
        "/v1/objects/-1",
        "/v1/cameras/middle/frame.jpg",
        "/v1/cameras/%C3%28/overlay",
        "/v1/../../etc/passwd",
        "/v1/scene?at=1e308",
        "/v1/scene?at=NaN",
        "/nothing/here",
        "//",
        "/v1/training/left/%fe/roc.png",
    ] {
        inputs.push(("bad path", request("GET", path, &good, b"")));
    }
    let long_path = format!("/v1/events/{}", "9".repeat(60_000));
    inputs.push(("bad path", request("GET", &long_path, &good, b"")));
    let huge_header = ("X-Filler", "x".repeat(200_000));
    inputs.push((
        "huge header",
        request("GET", "/v1/health", &[host.clone(), huge_header], b""),
    ));
    let many: Vec<(&str, String)> = (0..2_000)
        .map(|_| ("X-Many", "y".repeat(20)))
        .chain([host.clone()])
        .collect();
    inputs.push(("huge header", request("GET", "/v1/health", &many, b"")));
    for token in [
        "Bearer wrong",
        "Bearer ",
        "Basic dXNlcjpwYXNz",
        "bearer campaign-token-012345678",
        "Bearer campaign-token-0123456789-and-more",
        &format!("Bearer {}", "t".repeat(10_000)),
    ] {
        let headers = [host.clone(), ("Authorization", token.to_owned())];
        inputs.push(("bad token", request("GET", "/v1/events", &headers, b"")));
        inputs.push((
            "bad token",
            request(
                "POST",
                "/v1/ask",
                &headers,
                b"{\"question\": \"what moved?\"}",
            ),
        ));
    }
    for foreign in [
        "evil.example",
        "evil.example:80",
        "127.0.0.1.evil.example",
        "localhost@evil.example",
        "",
        "[::1",
    ] {
        let headers = [("Host", foreign.to_owned()), auth.clone()];
        inputs.push(("host attack", request("GET", "/v1/events", &headers, b"")));
    }
    inputs.push((
        "host attack",
        request(
            "GET",
            "/v1/events",
            &[host.clone(), host.clone(), auth.clone()],
            b"",
        ),
    ));
    for garbage in [
        &b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03"[..],
        b"GET\r\n\r\n",
        b"GET / HTTP/9.9\r\n\r\n",
        b"POST /v1/ask HTTP/1.1\r\nContent-Length: 99999\r\n\r\n{",
        b"POST /v1/ask HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n",
    ] {
        inputs.push(("garbage", garbage.to_vec()));
    }
    inputs
}

/// What the abuse showed.
#[derive(Default)]
struct AbuseFigures {
    tried: usize,
    server_errors: usize,
    by_family: Vec<(&'static str, usize, usize)>,
    rss_before: f64,
    rss_after: f64,
    up_after: bool,
}

async fn abuse(options: &Options) -> anyhow::Result<AbuseFigures> {
    let dir = tempfile::tempdir()?;
    let mut server =
        Server::start(&options.ripley, &dir.path().join("data"), &[], Some(TOKEN)).await?;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let mut figures = AbuseFigures {
        rss_before: server.rss_mib()?,
        ..AbuseFigures::default()
    };
    let inputs = hostile_inputs(server.addr);
    // Each input once, in order, so a 5xx is tied to its family.
    let mut families: Vec<(&'static str, usize, usize)> = Vec::new();
    for (family, bytes) in &inputs {
        let status = raw(server.addr, bytes.clone()).await;
        let bad = status.is_some_and(|s| s >= 500);
        match families.iter_mut().find(|(f, _, _)| f == family) {
            Some(entry) => {
                entry.1 += 1;
                entry.2 += usize::from(bad);
            }
            None => families.push((family, 1, usize::from(bad))),
        }
        figures.tried += 1;
        figures.server_errors += usize::from(bad);
    }
    // Then `requests` of them at once, 64 connections at a time.
    let addr = server.addr;
    let inputs = Arc::new(inputs);
    let next = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let total = options.requests;
    let workers: Vec<_> = (0..64)
        .map(|_| {
            let (inputs, next) = (Arc::clone(&inputs), Arc::clone(&next));
            tokio::spawn(async move {
                let mut server_errors = 0;
                let mut tried = 0;
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= total {
                        return (tried, server_errors);
                    }
                    let (_, bytes) = &inputs[i % inputs.len()];
                    tried += 1;
                    if raw(addr, bytes.clone()).await.is_some_and(|s| s >= 500) {
                        server_errors += 1;
                    }
                }
            })
        })
        .collect();
    let mut flood_errors = 0;
    for worker in workers {
        let (tried, server_errors) = worker.await?;
        figures.tried += tried;
        flood_errors += server_errors;
    }
    figures.server_errors += flood_errors;
    families.push(("flood", total, flood_errors));
    figures.by_family = families;
    tokio::time::sleep(Duration::from_secs(3)).await;
    figures.up_after =
        server.alive() && server.get_status("/v1/health", Some(TOKEN)).await == Some(200);
    figures.rss_after = server.rss_mib()?;
    Ok(figures)
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let options = options()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let mut all_pass = true;

    let k = kills(&options, &mut rng).await?;
    all_pass &= report(
        k.survived == options.kills,
        "kill.sigkill_keeps_events_older_than_1s",
        format!(
            "survived={}/{} streamed={} lost={}",
            k.survived, options.kills, k.streamed, k.lost
        ),
    );
    all_pass &= report(
        k.ids_reused == 0,
        "kill.ids_never_name_two_events",
        format!("reused={}", k.ids_reused),
    );

    let a = abuse(&options).await?;
    for (family, tried, server_errors) in &a.by_family {
        all_pass &= report(
            *server_errors == 0,
            &format!("api.{}", family.replace(' ', "_")),
            format!("tried={tried} 5xx={server_errors}"),
        );
    }
    all_pass &= report(a.up_after, "api.server_up_after_abuse", "health=200");
    println!(
        "SUMMARY kills_survived={}/{} events_streamed={} events_lost={} max_loss_window_ms={} \
         inputs_tried={} 5xx_seen={} rss_before_mib={:.1} rss_after_mib={:.1}",
        k.survived,
        options.kills,
        k.streamed,
        k.lost,
        k.max_loss_window.as_millis(),
        a.tried,
        a.server_errors,
        a.rss_before,
        a.rss_after
    );
    if !all_pass {
        std::process::exit(1);
    }
    Ok(())
}

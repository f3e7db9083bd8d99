//! Issue 14's faults across the link, with real processes: a TCP proxy of the test's
//! own between the eyes and the memory delays, stalls and cuts the connection, and
//! the two sides run on two addresses of a veth pair, the eyes in a network namespace.
//! The events stay in order, none twice; each gap is one `link_lost` / `link_restored`
//! pair; the loss window of a cut is measured and printed.
#![cfg(feature = "zenoh")]

mod served;

use serde_json::{Value, json};
use served::link::{
    STALE_AFTER_MS, assert_ids_increase, event_number, link_events, of_kind, start_eyes,
    start_eyes_through, start_memory, stored_events, streamed_so_far,
};
use served::{free_port, get, record_events, subscribe, wait_for};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, watch};

/// The tests of this file run one at a time: each runs a live pipeline split in two.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// What the proxy does to the bytes between the two sides.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Forwards at once.
    Pass,
    /// Forwards each chunk this long after it was read (both ways; order kept).
    Delay(Duration),
    /// Holds everything read, forwarding nothing, connections open.
    Stall,
    /// Closes every connection and refuses new ones.
    Cut,
}

/// A TCP proxy on loopback to `upstream`, whose mode the test sets.
struct Proxy {
    port: u16,
    mode: watch::Sender<Mode>,
    connections: Arc<Mutex<u32>>,
}

impl Proxy {
    async fn start(upstream: u16) -> Proxy {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let (mode, _) = watch::channel(Mode::Pass);
        let connections = Arc::new(Mutex::new(0));
        let (modes, count) = (mode.clone(), Arc::clone(&connections));
        tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                if *modes.borrow() == Mode::Cut {
                    drop(client);
                    continue;
                }
                let Ok(server) = TcpStream::connect(("127.0.0.1", upstream)).await else {
                    continue;
                };
                *count.lock().unwrap() += 1;
                let (client_read, client_write) = client.into_split();
                let (server_read, server_write) = server.into_split();
                pump(client_read, server_write, modes.subscribe());
                pump(server_read, client_write, modes.subscribe());
            }
        });
        Proxy {
            port,
            mode,
            connections,
        }
    }

    fn set(&self, mode: Mode) {
        self.mode.send_replace(mode);
    }
}

/// One direction: a reader that stamps each chunk, a writer that forwards it when the
/// mode allows. A cut drops both halves, closing the connection.
fn pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    mut mode: watch::Receiver<Mode>,
) {
    let (chunks, mut pending) = mpsc::unbounded_channel::<(Instant, Vec<u8>)>();
    let mut cut = mode.clone();
    tokio::spawn(async move {
        let mut buffer = vec![0u8; 64 * 1024];
        loop {
            tokio::select! {
                read = from.read(&mut buffer) => match read {
                    Ok(n) if n > 0 => {
                        if chunks.send((Instant::now(), buffer[..n].to_vec())).is_err() {
                            return;
                        }
                    }
                    _ => return,
                },
                _ = cut.wait_for(|m| *m == Mode::Cut) => return,
            }
        }
    });
    tokio::spawn(async move {
        while let Some((read_at, bytes)) = pending.recv().await {
            loop {
                let now = *mode.borrow_and_update();
                match now {
                    Mode::Cut => return,
                    Mode::Stall => {
                        if mode.changed().await.is_err() {
                            return;
                        }
                    }
                    Mode::Delay(delay) => {
                        let due = read_at + delay;
                        if Instant::now() >= due {
                            break;
                        }
                        tokio::select! {
                            _ = tokio::time::sleep_until(due.into()) => break,
                            changed = mode.changed() => if changed.is_err() { return },
                        }
                    }
                    Mode::Pass => break,
                }
            }
            if to.write_all(&bytes).await.is_err() {
                return;
            }
        }
    });
}

/// The memory's link figures now.
async fn link(client: &reqwest::Client, base: &str) -> Value {
    get(client, &format!("{base}/v1/health"))
        .await
        .expect("the health")["link"]
        .clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_proxy_that_delays_stalls_and_cuts_leaves_events_in_order_and_gaps_as_events() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let memory_port = free_port();
    let log = dir.path().join("memory.log");
    let memory = start_memory(
        &format!("tcp/127.0.0.1:{memory_port}"),
        &dir.path().join("data"),
        &log,
    );
    wait_for(&client, &format!("{}/v1/health", memory.base), &log, |_| {
        true
    })
    .await;
    let (streamed, _recording) = record_events(subscribe(&memory.base).await);
    let proxy = Proxy::start(memory_port).await;
    let _eyes = start_eyes(
        &format!("tcp/127.0.0.1:{}", proxy.port),
        &dir.path().join("eyes.log"),
    );
    let ready = format!("{}/v1/ready", memory.base);
    wait_for(&client, &ready, &log, |r| r["ready"] == true).await;
    tokio::time::sleep(Duration::from_secs(1)).await;

    // --- delay: 150 ms each way is no gap (under the stale time) ---------------------
    proxy.set(Mode::Delay(Duration::from_millis(150)));
    tokio::time::sleep(Duration::from_secs(3)).await;
    let delayed = link(&client, &memory.base).await;
    assert_eq!(delayed["stale"], false, "{delayed}");
    proxy.set(Mode::Pass);
    tokio::time::sleep(Duration::from_secs(1)).await;
    let early = stored_events(&client, &memory.base).await;
    let early = link_events(&early);
    assert!(
        early.is_empty(),
        "a delay under the stale time is no gap: {early:?}"
    );

    // --- stall: nothing for 1.5 s (past the stale time, inside Zenoh's 3 s lease) -----
    let stalled_at = Instant::now();
    proxy.set(Mode::Stall);
    wait_for(&client, &format!("{}/v1/health", memory.base), &log, |h| {
        h["link"]["stale"] == true
    })
    .await;
    let stale_after = stalled_at.elapsed();
    tokio::time::sleep(Duration::from_millis(1500).saturating_sub(stale_after)).await;
    proxy.set(Mode::Pass);
    wait_for(&client, &ready, &log, |r| r["ready"] == true).await;
    tokio::time::sleep(Duration::from_secs(1)).await;

    // --- cut: connections closed, new ones refused, for 2 s --------------------------
    let connections = *proxy.connections.lock().unwrap();
    let before_cut = link(&client, &memory.base).await;
    proxy.set(Mode::Cut);
    tokio::time::sleep(Duration::from_secs(2)).await;
    proxy.set(Mode::Pass);
    wait_for(&client, &ready, &log, |r| r["ready"] == true).await;
    let after_cut = link(&client, &memory.base).await;
    assert!(
        *proxy.connections.lock().unwrap() > connections,
        "the eyes reconnected through the proxy"
    );
    tokio::time::sleep(Duration::from_secs(1)).await;

    // --- what the store and the stream hold ------------------------------------------
    let stored = stored_events(&client, &memory.base).await;
    let gaps = link_events(&stored);
    let kinds: Vec<&str> = gaps.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        ["link_lost", "link_restored", "link_lost", "link_restored"],
        "one pair for the stall, one for the cut: {gaps:?}"
    );
    for pair in gaps.chunks(2) {
        assert_eq!(pair[1]["evidence"]["from_events"], json!([pair[0]["id"]]));
        let held = pair[1]["detected_s"].as_f64().unwrap() - pair[0]["t_s"].as_f64().unwrap();
        assert!(held > STALE_AFTER_MS as f64 / 1e3, "{pair:?}");
    }
    // The stall held the percepts up; the cut lost them. The loss window is the
    // capture time the memory never saw, and the pairs it counted as missed.
    let stall_gap = gaps[1]["evidence"]["gap_s"].as_f64().unwrap();
    let cut_gap = gaps[3]["evidence"]["gap_s"].as_f64().unwrap();
    let missed = after_cut["missed"].as_u64().unwrap() - before_cut["missed"].as_u64().unwrap();
    let restarted = after_cut["eyes_session_start"] != before_cut["eyes_session_start"];
    println!(
        "stall 1.5 s: gap {stall_gap:.3} s of capture time unseen; \
         cut 2.0 s: gap {cut_gap:.3} s unseen, {missed} pairs missed (eyes restarted: {restarted})"
    );
    assert!(!restarted, "the eyes kept their session through the faults");
    assert!(
        (1.8..6.0).contains(&cut_gap),
        "a 2 s cut leaves a loss window of {cut_gap} s"
    );
    assert!(missed > 0, "a cut loses the pairs sent meanwhile");
    assert!(
        stall_gap < cut_gap,
        "a stall holds percepts up; a cut loses them"
    );

    // Every stored event reached the stream once, in id order.
    let streamed = streamed_so_far(&streamed);
    assert_ids_increase(&streamed);
    let numbers: Vec<u64> = streamed.iter().map(event_number).collect();
    let stored_numbers: Vec<u64> = stored.iter().map(event_number).collect();
    let first = numbers.first().copied().unwrap_or_default();
    let stored_since: Vec<u64> = stored_numbers.into_iter().filter(|n| *n >= first).collect();
    assert_eq!(
        numbers[..stored_since.len().min(numbers.len())],
        stored_since[..],
        "the stream gives what the store holds"
    );
    // Percepts came in order and none twice: the memory dropped repeats, refused none.
    assert_eq!(after_cut["refused"], 0, "{after_cut}");
    assert_eq!(
        of_kind(&stored, "disappeared")
            .iter()
            .filter(|e| e["subject"]["kind"] == "object")
            .count(),
        0,
        "an object disappeared because the link failed"
    );
}

/// A veth pair: the memory on the host's end, the eyes in a network namespace made for
/// the test at the other end; removed when dropped.
struct Namespace {
    name: String,
    host_end: String,
}

impl Namespace {
    const HOST: &str = "10.231.7.1";
    const EYES: &str = "10.231.7.2";

    fn make() -> Result<Namespace, String> {
        let tag = std::process::id() % 100_000;
        let (name, host_end, inner_end) = (
            format!("ripley-eyes-{tag}"),
            format!("rph{tag}"),
            format!("rpe{tag}"),
        );
        let made = Namespace {
            name: name.clone(),
            host_end: host_end.clone(),
        };
        let steps: [&[&str]; 7] = [
            &["netns", "add", &name],
            &[
                "link", "add", &host_end, "type", "veth", "peer", "name", &inner_end,
            ],
            &["link", "set", &inner_end, "netns", &name],
            &[
                "addr",
                "add",
                &format!("{}/24", Self::HOST),
                "dev",
                &host_end,
            ],
            &["link", "set", &host_end, "up"],
            &[
                "-n",
                &name,
                "addr",
                "add",
                &format!("{}/24", Self::EYES),
                "dev",
                &inner_end,
            ],
            &["-n", &name, "link", "set", &inner_end, "up"],
        ];
        for step in steps
            .iter()
            .copied()
            .chain([&["-n", &name, "link", "set", "lo", "up"][..]])
        {
            let status = std::process::Command::new("ip").args(step).status();
            if !status.as_ref().is_ok_and(|s| s.success()) {
                return Err(format!("ip {}: {status:?}", step.join(" ")));
            }
        }
        Ok(made)
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let _ = std::process::Command::new("ip")
            .args(["link", "del", &self.host_end])
            .status();
        let _ = std::process::Command::new("ip")
            .args(["netns", "del", &self.name])
            .status();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eyes_in_a_network_namespace_reach_the_memory_across_a_veth_pair() {
    let _alone = ONE_AT_A_TIME.lock().await;
    let namespace = match Namespace::make() {
        Ok(n) => n,
        // Network namespaces need root (CI runs as root, and fails here instead).
        Err(why) if std::env::var_os("CI").is_none() => {
            eprintln!("skipped: no network namespace ({why})");
            return;
        }
        Err(why) => panic!("no network namespace: {why}"),
    };
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let endpoint = format!("tcp/{}:{}", Namespace::HOST, free_port());
    let log = dir.path().join("memory.log");
    let memory = start_memory(&endpoint, &dir.path().join("data"), &log);
    wait_for(&client, &format!("{}/v1/health", memory.base), &log, |_| {
        true
    })
    .await;
    let eyes_log = dir.path().join("eyes.log");
    let _eyes = start_eyes_through(
        &["ip", "netns", "exec", &namespace.name],
        &endpoint,
        &eyes_log,
    );
    wait_for(&client, &format!("{}/v1/ready", memory.base), &log, |r| {
        r["ready"] == true
    })
    .await;
    // The demo's first touch of the green ball comes across.
    let page = wait_for(
        &client,
        &format!("{}/v1/events?kind=touch_start", memory.base),
        &log,
        |page| page["events"].as_array().is_some_and(|e| !e.is_empty()),
    )
    .await;
    assert!(!page["events"].as_array().unwrap().is_empty());
    let health = link(&client, &memory.base).await;
    assert_eq!(health["eyes_alive"], true, "{health}");
    assert_eq!(health["refused"], 0, "{health}");
    // The link is a TCP connection from the namespace's address, in the host's table.
    assert!(
        established_from(Namespace::EYES),
        "no connection from {} in /proc/net/tcp",
        Namespace::EYES
    );
}

/// A TCP connection from `address` (IPv4) is established in this namespace.
fn established_from(address: &str) -> bool {
    let octets: Vec<u8> = address.split('.').filter_map(|o| o.parse().ok()).collect();
    // /proc/net/tcp writes an address as its 32 bits in host order (little endian).
    let hex = format!(
        "{:02X}{:02X}{:02X}{:02X}:",
        octets[3], octets[2], octets[1], octets[0]
    );
    let table = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    table.lines().skip(1).any(|line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        fields.len() > 3 && fields[2].starts_with(&hex) && fields[3] == "01"
    })
}

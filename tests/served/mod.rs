//! A real `ripley serve` child process on the demo scenario, a free loopback port and
//! a data directory of the test's, and the polling the tests wait with.
#![allow(dead_code)] // each test file uses its own part

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// A client's end of `/v1/stream`.
pub type Stream =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The events a stream delivered, each with the instant it arrived.
pub type Streamed = Arc<Mutex<Vec<(Instant, Value)>>>;

/// Longest wait for a server to come up or for the demo to reach a step.
pub const PATIENCE: Duration = Duration::from_secs(25);

/// The demo scenario the server plays.
pub const DEMO: &str = "config/scenarios/demo.toml";

/// A `ripley serve` child process, killed (SIGKILL) when dropped.
pub struct Served {
    child: Child,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
}

impl Served {
    /// The demo scenario, looping.
    pub fn start(data_dir: &Path, log: &Path) -> Served {
        Self::start_with(DEMO, &[], data_dir, log)
    }

    /// `scenario` (a path from the repository's root), with `env` set for the child.
    pub fn start_with(scenario: &str, env: &[(&str, &str)], data_dir: &Path, log: &Path) -> Served {
        let args = ["--scenario", scenario].map(String::from);
        Self::start_args(&args, env, data_dir, log)
    }

    /// `ripley serve ARGS` on a free loopback port with `data_dir`, `env` set for it.
    pub fn start_args(
        args: &[String],
        env: &[(&str, &str)],
        data_dir: &Path,
        log: &Path,
    ) -> Served {
        let port = free_port();
        let mut all: Vec<String> = args.to_vec();
        all.extend([
            "--bind".into(),
            format!("127.0.0.1:{port}"),
            "--data-dir".into(),
        ]);
        all.push(data_dir.display().to_string());
        let mut served = Self::spawn(&all, env, log);
        served.base = format!("http://127.0.0.1:{port}");
        served
    }

    /// `ripley serve ARGS` as given (no API port of the test's: `--role eyes`);
    /// `base` is empty.
    pub fn spawn(args: &[String], env: &[(&str, &str)], log: &Path) -> Served {
        Self::spawn_through(&[], args, env, log)
    }

    /// [`Served::spawn`] run by `launcher` (e.g. `ip netns exec NS`), which is given
    /// the binary and its arguments.
    pub fn spawn_through(
        launcher: &[&str],
        args: &[String],
        env: &[(&str, &str)],
        log: &Path,
    ) -> Served {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let binary = env!("CARGO_BIN_EXE_ripley");
        let mut command = match launcher.split_first() {
            Some((first, rest)) => {
                let mut command = Command::new(first);
                command.args(rest).arg(binary);
                command
            }
            None => Command::new(binary),
        };
        let child = command
            .current_dir(&root)
            .arg("serve")
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).expect("log file"))
            .spawn()
            .expect("ripley serve starts");
        Served {
            child,
            base: String::new(),
        }
    }

    /// The demo, once it answers `/v1/health`, and a stream subscribed to its events.
    pub async fn start_subscribed(
        data_dir: &Path,
        log: &Path,
        client: &reqwest::Client,
    ) -> (Served, Stream) {
        let served = Self::start(data_dir, log);
        wait_for(client, &format!("{}/v1/health", served.base), log, |_| true).await;
        let socket = subscribe(&served.base).await;
        (served, socket)
    }

    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM, then waits up to `patience` for the exit; panics (after a SIGKILL) if
    /// the server is still running then.
    pub fn terminate(&mut self, patience: Duration) -> ExitStatus {
        let sent = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        assert!(
            sent.as_ref().is_ok_and(|s| s.success()),
            "kill -TERM failed: {sent:?}"
        );
        let began = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().expect("the child can be waited for") {
                return status;
            }
            if began.elapsed() > patience {
                self.kill();
                panic!("ripley serve did not exit within {patience:?} of SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The exit status, if the child has exited.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().expect("the child can be waited for")
    }

    /// SIGKILL (what `Child::kill` sends on unix), and reap it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A loopback port free now: bind one, let it go, hand it over.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// The JSON of a 2xx answer to GET `url`; `None` for anything else (not up yet, 4xx).
pub async fn get(client: &reqwest::Client, url: &str) -> Option<Value> {
    let response = client.get(url).send().await.ok()?;
    response.status().is_success().then_some(())?;
    response.json().await.ok()
}

/// Polls `url` until `check` accepts its JSON; panics with the log after `PATIENCE`.
pub async fn wait_for(
    client: &reqwest::Client,
    url: &str,
    log: &Path,
    check: impl Fn(&Value) -> bool,
) -> Value {
    let began = Instant::now();
    loop {
        if let Some(v) = get(client, url).await
            && check(&v)
        {
            return v;
        }
        assert!(
            began.elapsed() < PATIENCE,
            "{url} did not give what was waited for within {PATIENCE:?}; server log:\n{}",
            std::fs::read_to_string(log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// A stream subscribed to every event of the server at `base` (`http://…`).
pub async fn subscribe(base: &str) -> Stream {
    let ws = base.replace("http://", "ws://") + "/v1/stream";
    let (mut socket, _) = tokio_tungstenite::connect_async(&ws)
        .await
        .expect("the stream accepts a connection");
    socket
        .send(Message::text(json!({"type": "subscribe"}).to_string()))
        .await
        .expect("the subscription is sent");
    socket
}

/// Keeps every event `socket` delivers, until the stream ends (the task then ends).
pub fn record_events(mut socket: Stream) -> (Streamed, tokio::task::JoinHandle<()>) {
    let streamed: Streamed = Arc::default();
    let recorder = {
        let streamed = Arc::clone(&streamed);
        tokio::spawn(async move {
            while let Some(Ok(message)) = socket.next().await {
                let Message::Text(text) = message else {
                    continue;
                };
                let v: Value = serde_json::from_str(&text).expect("stream messages are JSON");
                if v["type"] == "event" {
                    streamed
                        .lock()
                        .expect("the recorder does not panic holding the lock")
                        .push((Instant::now(), v["event"].clone()));
                }
            }
        })
    };
    (streamed, recorder)
}

/// A touch_start of the green ball, as the API gives events.
pub fn is_green_touch(e: &Value) -> bool {
    e["kind"] == "touch_start" && e["object"]["color"] == "green"
}

/// Waits until `server` lists a touch of the green ball; returns that event.
pub async fn wait_for_green_touch(client: &reqwest::Client, server: &Served, log: &Path) -> Value {
    let page = wait_for(
        client,
        &format!("{}/v1/events?kind=touch_start", server.base),
        log,
        |page| {
            page["events"]
                .as_array()
                .is_some_and(|e| e.iter().any(is_green_touch))
        },
    )
    .await;
    page["events"]
        .as_array()
        .and_then(|e| e.iter().find(|e| is_green_touch(e)))
        .cloned()
        .unwrap_or_default()
}

pub mod link;

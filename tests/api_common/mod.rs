//! A real API server on an ephemeral loopback port, over a real store and live view,
//! fed by the test as the pipeline would feed it; and validation of responses against
//! the committed specs in `api/`.

#![allow(dead_code)] // each test file uses its own part of the harness

use chrono::{DateTime, Utc};
use ripley::memory::event::Event;
use ripley::memory::store::{Store, StoreConfig};
use ripley::pipeline::live::{LiveFeed, LiveView, live_channel};
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::SupervisorStatus;
use ripley::server::{AppState, Controls, ReaderPool, ServerConfig, demo, serve};
use serde_json::Value;
use std::net::SocketAddr;
use std::sync::OnceLock;
use tokio::sync::{oneshot, watch};

/// First draft id the harness uses (apart from the detectors' own).
const FIRST_DRAFT: u64 = 1 << 40;

/// A running server and the pipeline side that feeds it.
pub struct TestServer {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// `ws://127.0.0.1:PORT/v1/stream`.
    pub ws: String,
    /// The address it listens on.
    pub addr: SocketAddr,
    /// The pipeline's write side.
    pub feed: LiveFeed,
    /// The store the pipeline writes.
    pub store: Store,
    /// Events generated so far.
    pub generated: u64,
    /// The session start.
    pub session_start: DateTime<Utc>,
    _status: watch::Sender<SupervisorStatus>,
    _dir: tempfile::TempDir,
    shutdown: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl TestServer {
    /// Starts a server with `config` (its bind address is ignored: 127.0.0.1:0).
    pub async fn start(config: ServerConfig) -> Self {
        Self::start_with(config, Controls::default()).await
    }

    /// Starts a server with the given pipeline controls.
    pub async fn start_with(config: ServerConfig, controls: Controls) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let session_start: DateTime<Utc> = "2026-05-01T10:00:00Z".parse().unwrap();
        let store_config = StoreConfig {
            data_dir: dir.path().to_path_buf(),
            ..StoreConfig::default()
        };
        let store = Store::open(store_config.clone(), session_start).unwrap();
        let (status_tx, status_rx) = watch::channel(SupervisorStatus::default());
        let (feed, view): (LiveFeed, LiveView) = live_channel(
            StatsRegistry::default(),
            status_rx,
            session_start,
            store_config.path(),
        );
        let readers = ReaderPool::new(
            (0..config.readers)
                .map(|_| store.open_reader().unwrap())
                .collect(),
        );
        let state = AppState::new(config, view, readers, controls).unwrap();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (shutdown, stop) = oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            serve(listener, state, async {
                let _ = stop.await;
            })
            .await
            .unwrap();
        });
        Self {
            base: format!("http://{addr}"),
            ws: format!("ws://{addr}/v1/stream"),
            addr,
            feed,
            store,
            generated: 0,
            session_start,
            _status: status_tx,
            _dir: dir,
            shutdown: Some(shutdown),
            task,
        }
    }

    /// Appends the next `n` generated events (and their moments) to the store, commits
    /// them, then publishes them as the pipeline would.
    pub fn generate(&mut self, n: u64) -> Vec<Event> {
        let events = self.store_only(n);
        self.store.flush().unwrap();
        self.feed.publish_events(&events);
        events
    }

    /// Appends the next `n` generated events without committing or publishing them.
    pub fn store_only(&mut self, n: u64) -> Vec<Event> {
        let drafts: Vec<_> = (self.generated..self.generated + n)
            .map(|i| demo::draft(i, FIRST_DRAFT))
            .collect();
        let events = self.store.append_events(&drafts).unwrap();
        for d in &drafts {
            let m = demo::moment(d.t.0);
            self.store.append_moment(&m).unwrap();
            self.feed.publish_moment(m);
        }
        self.generated += n;
        events
    }

    /// Stops the server and waits for it.
    pub async fn stop(mut self) {
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        let _ = (&mut self.task).await;
    }
}

fn load(path: &str) -> Value {
    let text = std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR")))
        .unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

/// The committed OpenAPI document.
pub fn openapi() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| load("api/openapi.json"))
}

/// The committed stream schema.
pub fn stream_schema() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| load("api/stream.schema.json"))
}

fn validator(root: &Value, schema: Value, what: &str) -> jsonschema::Validator {
    // The schema is embedded in its document, so its `$ref`s resolve in place.
    let mut doc = root.clone();
    let map = doc.as_object_mut().unwrap();
    map.remove("$id");
    map.insert(
        "$schema".into(),
        Value::String("https://json-schema.org/draft/2020-12/schema".into()),
    );
    map.insert("allOf".into(), Value::Array(vec![schema]));
    map.remove("oneOf");
    jsonschema::validator_for(&doc).unwrap_or_else(|e| panic!("{what}: {e}"))
}

fn validate_with(validator: &jsonschema::Validator, instance: &Value, what: &str) {
    let errors: Vec<String> = validator
        .iter_errors(instance)
        .map(|e| format!("{} at {}", e, e.instance_path))
        .collect();
    assert!(
        errors.is_empty(),
        "{what} does not match its schema:\n{}\n{}",
        errors.join("\n"),
        serde_json::to_string_pretty(instance).unwrap()
    );
}

/// Checks a JSON response of `method path` (the OpenAPI path template) with `status`
/// against the document: the status must be documented and the body must fit.
pub fn check_response(method: &str, path: &str, status: u16, body: &Value) {
    let doc = openapi();
    let response = &doc["paths"][path][method]["responses"][status.to_string()];
    assert!(
        !response.is_null(),
        "{method} {path} answered {status}, which api/openapi.json does not document"
    );
    let schema = response["content"]["application/json"]["schema"].clone();
    assert!(
        !schema.is_null(),
        "{method} {path} {status} has no JSON schema"
    );
    let what = format!("{method} {path} {status}");
    validate_with(&validator(doc, schema, &what), body, &what);
}

/// Checks a stream message the server sent against `$defs/ServerMessage`.
pub fn check_server_message(message: &Value) {
    static VALIDATOR: OnceLock<jsonschema::Validator> = OnceLock::new();
    let v = VALIDATOR.get_or_init(|| {
        validator(
            stream_schema(),
            serde_json::json!({"$ref": "#/$defs/ServerMessage"}),
            "stream message",
        )
    });
    validate_with(v, message, "stream message");
}

/// Reads one HTTP/1.1 response off a raw socket: the status, the head (lower case)
/// and the JSON body.
pub async fn read_response(socket: &mut tokio::net::TcpStream) -> (u16, String, Value) {
    use tokio::io::AsyncReadExt;
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        let n = socket.read(&mut chunk).await.unwrap();
        assert!(
            n > 0,
            "closed before a response: {:?}",
            String::from_utf8_lossy(&buffer)
        );
        buffer.extend_from_slice(&chunk[..n]);
        if let Some(i) = buffer.windows(4).position(|w| w == b"\r\n\r\n") {
            break i + 4;
        }
    };
    let head = String::from_utf8_lossy(&buffer[..head_end]).to_lowercase();
    let status: u16 = head[9..12].parse().unwrap();
    let length: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .map(|v| v.trim().parse().unwrap())
        .unwrap_or_else(|| panic!("no content-length: {head}"));
    while buffer.len() < head_end + length {
        let n = socket.read(&mut chunk).await.unwrap();
        assert!(n > 0, "body cut off");
        buffer.extend_from_slice(&chunk[..n]);
    }
    let body = serde_json::from_slice(&buffer[head_end..head_end + length])
        .unwrap_or_else(|e| panic!("not JSON ({e}): {head}"));
    (status, head, body)
}

//! The HTTP and WebSocket API (axum): what the dialogue system of a robot talks to.
//! It asks over HTTP (`/v1/...`) and reacts to events over the WebSocket `/v1/stream`.
//!
//! The server takes every dependency as a value ([`AppState`]): the pipeline's
//! [`LiveView`], a pool of store [`Reader`]s, and the two controls the pipeline owns
//! (hot-swapping colour models, imagining objects). Tests drive a real server with a
//! [`LiveFeed`](crate::pipeline::live::LiveFeed) and a [`Store`](crate::memory::store::Store),
//! without the pipeline.
//!
//! * [`error`] — JSON errors `{"error": {"code", "message"}}` and the JSON/query
//!   extractors that turn bad input into a clear 4xx.
//! * [`auth`] — loopback by default; elsewhere a bearer token on every route; the
//!   `Host` of every request checked by [`host`] against where the server listens.
//! * [`listener`] — the accepted connections: hyper's own error replies made JSON,
//!   the socket a slow stream subscriber is measured on.
//! * [`routes`] — one file per API area.
//! * [`stream`] — the WebSocket: filtered events, catch-up from the store, lag notices.
//! * [`openapi`] — the OpenAPI document generated from the handlers (`api/openapi.json`).
//! * [`training`] — the online training sessions behind `/v1/training`.

pub mod auth;
pub mod backlog;
pub mod calibration;
pub mod demo;
pub mod describe;
pub mod error;
pub mod host;
pub mod listener;
pub mod memory;
pub mod metrics;
pub mod openapi;
pub mod pipeline_port;
pub mod readers;
pub mod routes;
pub mod stream;
pub mod time;
pub mod training;

use crate::memory::store::{Reader, StoreError};
use crate::pipeline::live::LiveView;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, Method, header};
use serde::{Deserialize, Serialize};
use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use thiserror::Error;
use tokio::sync::broadcast;
use tower_http::cors::{AllowOrigin, CorsLayer};

pub use pipeline_port::{ModelControl, SceneControl};
pub use readers::ReaderPool;

/// The environment variable a bearer token may come from when the config has none.
pub const TOKEN_ENV: &str = "RIPLEY_API_TOKEN";

/// The smallest `server.subscriber_max_bytes`: a few messages.
const MIN_SUBSCRIBER_BYTES: usize = 4096;
/// The longest `server.subscriber_send_timeout_ms`.
const MAX_SEND_TIMEOUT_MS: u64 = 60_000;
/// The longest `server.subscriber_lag_grace_ms`: an hour.
const MAX_LAG_GRACE_MS: u64 = 3_600_000;

/// `[server]` in config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Address and port to listen on. Anything but a loopback address needs a token.
    pub bind: SocketAddr,
    /// Bearer token every request must carry (`Authorization: Bearer <token>`); when
    /// absent, the environment variable `RIPLEY_API_TOKEN` is read. Required off loopback.
    pub token: Option<String>,
    /// Largest request body accepted, bytes (a question or a training request is small).
    pub max_body_bytes: usize,
    /// Largest total size of a request's headers, bytes.
    pub max_header_bytes: usize,
    /// Longest an HTTP request may take before it is answered 408, milliseconds.
    pub request_timeout_ms: u64,
    /// Origins allowed by CORS (`https://example.org`); none by default: no CORS headers.
    pub cors_origins: Vec<String>,
    /// Names this server answers to besides its bound address (and, bound to loopback,
    /// `localhost`): `ripley.local` (any port) or `ripley.local:8080`. A request whose
    /// `Host` is none of them is refused (421), which stops DNS rebinding.
    pub allowed_hosts: Vec<String>,
    /// How often an idle stream subscriber gets a heartbeat, milliseconds.
    pub heartbeat_interval_ms: u64,
    /// Messages waiting for one stream subscriber; beyond that it gets `lagged`.
    pub subscriber_queue: usize,
    /// Bytes waiting for one stream subscriber, in its queue and its socket's send
    /// buffer together; beyond that new messages are missed (and counted in `lagged`).
    /// At least 4096.
    pub subscriber_max_bytes: usize,
    /// Longest a message may wait for a subscriber's socket to take it, milliseconds;
    /// one that waits longer is missed. 1 to 60000.
    pub subscriber_send_timeout_ms: u64,
    /// How long a stream subscriber may stay behind (missing messages, its socket over
    /// `subscriber_max_bytes`) before it is closed with code 1008 and a reason,
    /// milliseconds. 1 to 3600000.
    pub subscriber_lag_grace_ms: u64,
    /// Most stream subscribers at once; more are refused with 503.
    pub max_subscribers: usize,
    /// Store readers (SQLite connections) that serve queries at the same time.
    pub readers: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token: None,
            max_body_bytes: 64 * 1024,
            max_header_bytes: 16 * 1024,
            request_timeout_ms: 10_000,
            cors_origins: Vec::new(),
            allowed_hosts: Vec::new(),
            heartbeat_interval_ms: 5_000,
            subscriber_queue: 256,
            subscriber_max_bytes: 1024 * 1024,
            subscriber_send_timeout_ms: 2_000,
            subscriber_lag_grace_ms: 10_000,
            max_subscribers: 4_096,
            readers: 4,
        }
    }
}

impl ServerConfig {
    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ServerError> {
        let bad = |key, problem: String| Err(ServerError::Config { key, problem });
        if self.max_body_bytes == 0 {
            return bad("max_body_bytes", "must be at least 1 byte".into());
        }
        if self.max_header_bytes == 0 {
            return bad("max_header_bytes", "must be at least 1 byte".into());
        }
        if self.request_timeout_ms == 0 {
            return bad("request_timeout_ms", "must be at least 1 ms".into());
        }
        if self.heartbeat_interval_ms == 0 {
            return bad("heartbeat_interval_ms", "must be at least 1 ms".into());
        }
        if self.subscriber_queue == 0 {
            return bad("subscriber_queue", "must hold at least 1 message".into());
        }
        if self.subscriber_max_bytes < MIN_SUBSCRIBER_BYTES {
            return bad(
                "subscriber_max_bytes",
                format!(
                    "must be at least {MIN_SUBSCRIBER_BYTES} bytes, got {}",
                    self.subscriber_max_bytes
                ),
            );
        }
        for (key, value, max) in [
            (
                "subscriber_send_timeout_ms",
                self.subscriber_send_timeout_ms,
                MAX_SEND_TIMEOUT_MS,
            ),
            (
                "subscriber_lag_grace_ms",
                self.subscriber_lag_grace_ms,
                MAX_LAG_GRACE_MS,
            ),
        ] {
            if !(1..=max).contains(&value) {
                return bad(key, format!("must be 1 to {max} ms, got {value}"));
            }
        }
        if self.max_subscribers == 0 {
            return bad("max_subscribers", "must allow at least 1 subscriber".into());
        }
        if self.readers == 0 {
            return bad("readers", "must be at least 1 connection".into());
        }
        for origin in &self.cors_origins {
            if HeaderValue::from_str(origin).is_err() || !origin.contains("://") {
                return bad(
                    "cors_origins",
                    format!("'{origin}' is not an origin like https://example.org"),
                );
            }
        }
        host::HostPolicy::new(self.bind, &self.allowed_hosts)?;
        if self.token.as_deref().is_some_and(str::is_empty) {
            return bad("token", "must not be empty (leave it out instead)".into());
        }
        Ok(())
    }

    /// The limits of one stream subscriber.
    pub fn subscriber_limits(&self) -> backlog::SubscriberLimits {
        backlog::SubscriberLimits {
            queue: self.subscriber_queue,
            max_bytes: self.subscriber_max_bytes,
            send_timeout: Duration::from_millis(self.subscriber_send_timeout_ms),
            grace: Duration::from_millis(self.subscriber_lag_grace_ms),
        }
    }

    /// The token in force: the config's, else the environment's (`RIPLEY_API_TOKEN`).
    pub fn resolved_token(&self) -> Option<String> {
        self.token.clone().or_else(|| {
            std::env::var(TOKEN_ENV)
                .ok()
                .filter(|t| !t.trim().is_empty())
        })
    }
}

/// What can stop the server from starting or serving.
#[derive(Debug, Error)]
pub enum ServerError {
    /// A bad `[server]` value.
    #[error("server.{key}: {problem}")]
    Config {
        /// The config key under `[server]`.
        key: &'static str,
        /// What is wrong, with the value found.
        problem: String,
    },
    /// Listening off loopback without a token would let anyone on the network in.
    #[error(
        "refusing to serve on {addr} without a bearer token: set server.token or {TOKEN_ENV}, or bind a loopback address"
    )]
    TokenRequired {
        /// The address the listener is bound to.
        addr: SocketAddr,
    },
    /// A `server.allowed_hosts` entry that is not a host.
    #[error("server.allowed_hosts: {0}")]
    AllowedHost(#[from] host::BadHost),
    /// The listening socket failed.
    #[error("server socket: {0}")]
    Io(#[from] std::io::Error),
    /// The store could not be opened for reading.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Everything a handler needs, cheap to clone.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Shared>,
}

struct Shared {
    config: ServerConfig,
    token: Option<String>,
    live: LiveView,
    readers: ReaderPool,
    models: Option<Arc<dyn ModelControl>>,
    scene: Option<Arc<dyn SceneControl>>,
    training: Arc<training::TrainingDesk>,
    calibration: Arc<calibration::CalibrationDesk>,
    subscribers: AtomicUsize,
    wire: OnceLock<broadcast::Sender<Arc<stream::WireEvent>>>,
    dialogue: Arc<routes::dialogue::Dialogue>,
}

/// The pipeline's controls the API drives; either may be absent (a server over a
/// recorded store has no live models and no situation model to imagine into).
#[derive(Clone, Default)]
pub struct Controls {
    /// Hot-swaps colour models (training over HTTP).
    pub models: Option<Arc<dyn ModelControl>>,
    /// Puts imagined objects into the situation model.
    pub scene: Option<Arc<dyn SceneControl>>,
    /// Where the running colour models were loaded from: online training merges with
    /// them and saves into it.
    pub models_dir: Option<PathBuf>,
    /// Where a live calibration's commit writes its files (the data directory).
    pub calibration_dir: Option<PathBuf>,
}

impl AppState {
    /// A state over the pipeline's view, a pool of store readers and the pipeline's
    /// controls. The token is resolved now (config, else environment); the config is
    /// checked.
    pub fn new(
        config: ServerConfig,
        live: LiveView,
        readers: ReaderPool,
        controls: Controls,
    ) -> Result<Self, ServerError> {
        config.validate()?;
        let token = config.resolved_token();
        Ok(Self {
            inner: Arc::new(Shared {
                config,
                token,
                live,
                readers,
                models: controls.models,
                scene: controls.scene,
                training: Arc::new(training::TrainingDesk::new(controls.models_dir)),
                calibration: Arc::new(calibration::CalibrationDesk::new(controls.calibration_dir)),
                subscribers: AtomicUsize::new(0),
                wire: OnceLock::new(),
                dialogue: Arc::default(),
            }),
        })
    }

    /// A state whose readers are opened on the live view's store file.
    pub fn open(
        config: ServerConfig,
        live: LiveView,
        controls: Controls,
    ) -> Result<Self, ServerError> {
        let readers = ReaderPool::open(&live.store_path, config.readers)?;
        Self::new(config, live, readers, controls)
    }

    /// The server's settings.
    pub fn config(&self) -> &ServerConfig {
        &self.inner.config
    }

    /// The pipeline's outside view.
    pub fn live(&self) -> &LiveView {
        &self.inner.live
    }

    /// The store readers.
    pub fn readers(&self) -> &ReaderPool {
        &self.inner.readers
    }

    /// The token every request must carry, if any.
    pub fn token(&self) -> Option<&str> {
        self.inner.token.as_deref()
    }

    /// The model control, when a pipeline attached one.
    pub fn models(&self) -> Option<&Arc<dyn ModelControl>> {
        self.inner.models.as_ref()
    }

    /// The situation model's control, when a pipeline attached one.
    pub fn scene(&self) -> Option<&Arc<dyn SceneControl>> {
        self.inner.scene.as_ref()
    }

    /// The online training sessions.
    pub fn training(&self) -> &Arc<training::TrainingDesk> {
        &self.inner.training
    }

    /// The live calibration sessions.
    pub fn calibration(&self) -> &Arc<calibration::CalibrationDesk> {
        &self.inner.calibration
    }

    /// Stream subscribers connected now.
    pub fn subscribers(&self) -> &AtomicUsize {
        &self.inner.subscribers
    }

    /// The encoded-event broadcast the stream's pumps read (see [`stream`]).
    pub(crate) fn wire(&self) -> &OnceLock<broadcast::Sender<Arc<stream::WireEvent>>> {
        &self.inner.wire
    }

    /// The conversations and triggers of `/v1/ask`, `/v1/query`, `/v1/triggers`.
    pub fn dialogue(&self) -> &Arc<routes::dialogue::Dialogue> {
        &self.inner.dialogue
    }

    /// Runs a store query on a blocking thread with a pooled reader.
    pub async fn query<T, F>(&self, work: F) -> Result<T, error::ApiError>
    where
        T: Send + 'static,
        F: FnOnce(&Reader) -> Result<T, error::ApiError> + Send + 'static,
    {
        self.inner.readers.run(work).await
    }
}

/// The whole API as a router, with its limits, timeouts, CORS, `Host` check (for a
/// server listening on `bound`) and authentication.
pub fn router(state: AppState, bound: SocketAddr) -> Result<Router, ServerError> {
    let hosts = host::HostPolicy::new(bound, &state.config().allowed_hosts)?;
    let (api, _) = openapi::api_router().split_for_parts();
    // The dashboard's page and camera views sit behind the same token and limits.
    let dashboard: Router<AppState> = crate::dashboard::routes()
        .with_state(state.live().clone())
        .with_state(());
    let api = api.merge(dashboard);
    let config = state.config().clone();
    let mut app = api
        .fallback(error::not_found)
        .method_not_allowed_fallback(error::method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ))
        .layer(axum::middleware::from_fn_with_state(
            Arc::new(hosts),
            auth::check_host,
        ))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::limit_headers,
        ))
        // The extractors' own limit: an oversized body is rejected by them, so the 413
        // is JSON like every other error.
        .layer(DefaultBodyLimit::max(config.max_body_bytes))
        // Our own timeout rather than tower-http's, whose 408 has an empty body: every
        // error the server gives is JSON with a code and a message.
        .layer(axum::middleware::from_fn_with_state(
            Duration::from_millis(config.request_timeout_ms),
            error::time_limit,
        ))
        .layer(axum::middleware::from_fn(error::json_errors))
        .with_state(state);
    if !config.cors_origins.is_empty() {
        let origins: Vec<HeaderValue> = config
            .cors_origins
            .iter()
            .filter_map(|o| HeaderValue::from_str(o).ok())
            .collect();
        app = app.layer(
            CorsLayer::new()
                .allow_origin(AllowOrigin::list(origins))
                .allow_methods([Method::GET, Method::POST, Method::PUT, Method::DELETE])
                .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE]),
        );
    }
    Ok(app)
}

/// Serves the API on `listener` until `shutdown` completes, then lets open requests
/// finish. Refuses a listener off loopback when no token is configured.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let addr = listener.local_addr()?;
    auth::check_exposure(addr, state.token())?;
    metrics::install();
    tracing::info!(%addr, "API listening");
    let app =
        router(state, addr)?.into_make_service_with_connect_info::<listener::ConnectionInfo>();
    axum::serve(listener::ApiListener::new(listener), app)
        .with_graceful_shutdown(shutdown)
        .await?;
    Ok(())
}

/// Where the generated OpenAPI document is kept in the repository.
pub fn openapi_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("api/openapi.json")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscriber_bounds_are_checked_by_key() {
        let cases = [
            (
                ServerConfig {
                    subscriber_max_bytes: 100,
                    ..ServerConfig::default()
                },
                "server.subscriber_max_bytes: must be at least 4096 bytes, got 100",
            ),
            (
                ServerConfig {
                    subscriber_send_timeout_ms: 0,
                    ..ServerConfig::default()
                },
                "server.subscriber_send_timeout_ms: must be 1 to 60000 ms, got 0",
            ),
            (
                ServerConfig {
                    subscriber_lag_grace_ms: 3_600_001,
                    ..ServerConfig::default()
                },
                "server.subscriber_lag_grace_ms: must be 1 to 3600000 ms, got 3600001",
            ),
        ];
        for (config, message) in cases {
            assert_eq!(config.validate().unwrap_err().to_string(), message);
        }
        assert!(ServerConfig::default().validate().is_ok());
    }
}

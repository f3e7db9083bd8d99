//! The WebSocket `/v1/stream`: a client subscribes with a filter and gets events as
//! JSON; heartbeats keep idle connections honest; a slow subscriber is told how many
//! messages it missed and never stalls the pipeline or the other subscribers; a
//! reconnecting client passes the last event id it saw and gets what it missed from
//! the store first; a subscription can be a one-shot trigger.
//!
//! Per connection three tasks run:
//! * the **pump** turns the pipeline's event broadcast (and the store, for catch-up)
//!   into messages for this client and pushes them, without ever waiting, into the
//!   client's bounded queue; what does not fit is counted and reported as `lagged`;
//! * the **writer** drains that queue onto the socket and sends heartbeats when idle;
//! * the **reader** takes the client's messages and (re)starts the pump.
//!
//! A subscriber's backlog is bounded in bytes, its queue and its socket's send buffer
//! together (`server.subscriber_max_bytes`; the kernel's count of unsent bytes is read,
//! so megabytes cannot hide there). A message the socket does not take within
//! `server.subscriber_send_timeout_ms` is dropped and counted. A subscriber still behind
//! after `server.subscriber_lag_grace_ms` gets a last `lagged` and is closed with 1008
//! and a reason; the socket's send buffer is sized to keep room for those two.
//!
//! Events are serialised once for all subscribers (the fan-out task), so a thousand
//! subscribers cost a thousand queue pushes per event, not a thousand encodings.

use crate::memory::event::{Event, EventId, EventKind};
use crate::server::AppState;
use crate::server::backlog::{LagClock, SubscriberLimits};
use crate::server::describe::{ThingSelector, event_selected};
use crate::server::error::{ApiError, ErrorBody};
use crate::server::listener::{ConnectionInfo, SocketProbe};
use crate::server::routes::scene::{Scene, SceneSource, current_moment};
use axum::extract::rejection::ExtensionRejection;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade, close_code};
use axum::extract::{ConnectInfo, State};
use axum::response::Response;
use futures_util::stream::SplitSink;
use futures_util::{SinkExt, StreamExt};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc};
use tokio::task::JoinHandle;
use tokio::time::Instant;
use utoipa::ToSchema;

/// Events read from the store per catch-up query.
const CATCH_UP_PAGE: usize = 1000;
/// How long the pump waits for events it saw on the broadcast to be committed to the
/// store (the store commits at least every `flush_interval_ms`).
const GAP_FILL_PATIENCE: Duration = Duration::from_millis(1500);
/// Pause between two store looks while filling a gap.
const GAP_FILL_RETRY: Duration = Duration::from_millis(25);
/// The fastest scene snapshot rate a client may ask for, seconds between snapshots.
pub const MIN_SCENE_EVERY_S: f64 = 0.05;
/// The slowest, seconds between snapshots.
pub const MAX_SCENE_EVERY_S: f64 = 3600.0;
/// The largest client message taken, bytes.
const MAX_CLIENT_MESSAGE_BYTES: usize = 16 * 1024;
/// How often a pump retries a pending `lagged` notice while no event comes to carry it.
const LAG_NOTICE_RETRY: Duration = Duration::from_millis(50);
/// Events kept for the pumps between the fan-out task and them.
const WIRE_CAPACITY: usize = 4096;
/// Room kept in a subscriber's socket send buffer beyond `subscriber_max_bytes`, for
/// the last `lagged` notice and the close frame of a subscriber that stopped reading.
const SOCKET_RESERVE_BYTES: usize = 64 * 1024;
/// How often a writer looks again at a socket over its byte bound (the kernel wakes
/// no one when its send queue shrinks below a level).
const BACKLOG_POLL: Duration = Duration::from_millis(10);
/// The longest close reason WebSocket frames carry, bytes.
const MAX_CLOSE_REASON_BYTES: usize = 123;

/// What a client sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// Starts (or replaces) this connection's subscription.
    Subscribe(Subscription),
    /// Ends the subscription; the connection stays open.
    Unsubscribe,
    /// A head pose sample from a motor controller, as `PUT /v1/head` takes it; taken
    /// silently, a refused one is answered with an `error` message.
    Head(crate::server::routes::head::HeadSampleRequest),
}

/// A subscription's filter and options; every field is optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Subscription {
    /// Only these kinds (absent or empty: every kind).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub kinds: Vec<EventKind>,
    /// Only events about this thing: an id (`hand-1`, `obj-3`) or a description.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject: Option<String>,
    /// Only events whose second thing is this: an id or a description ("the blue one").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<String>,
    /// The last event id this client saw: what was stored after it comes first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after: Option<EventId>,
    /// Also send the scene every this many seconds (0.05 to 3600).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_every_s: Option<f64>,
    /// A one-shot trigger: after the first matching event the subscription ends
    /// (a `done` message follows the event).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub once: bool,
}

/// What the server sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// The subscription is in force; `after` echoes where catch-up starts.
    Subscribed {
        /// The event id catch-up starts after, if one was given.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        after: Option<EventId>,
    },
    /// One event that passes the filter.
    Event {
        /// The event, as `GET /v1/events` gives it.
        // Boxed: every other message is a few words.
        event: Box<Event>,
    },
    /// Messages this subscriber missed because it read too slowly.
    Lagged {
        /// How many.
        missed: u64,
    },
    /// Nothing to say; the connection is alive.
    Heartbeat,
    /// A scene snapshot, at the rate the subscription asked for.
    Scene {
        /// The situation model now.
        scene: Scene,
    },
    /// A one-shot subscription fired and ended.
    Done {
        /// Why it ended.
        reason: String,
    },
    /// A conditional command (`/v1/triggers`) fired: sent to every subscriber.
    Trigger {
        /// Which trigger, the command's words and the ids of the objects they name.
        fired: crate::ask::trigger::Fired,
    },
    /// A client message that was not understood; the connection stays open.
    Error {
        /// As in HTTP error bodies.
        error: crate::server::error::ErrorDetail,
    },
}

/// An event with its wire text, shared by every pump.
pub struct WireEvent {
    event: Arc<Event>,
    text: Utf8Bytes,
}

fn encode(message: &ServerMessage) -> Utf8Bytes {
    // Our own types always serialise; a failure would be a bug, reported in-band.
    serde_json::to_string(message)
        .unwrap_or_else(|e| {
            format!(
                r#"{{"type":"error","error":{{"code":"encoding","message":"{}"}}}}"#,
                e.to_string().replace('"', "'")
            )
        })
        .into()
}

/// The broadcast of encoded events, started on first use.
fn wire(state: &AppState) -> broadcast::Sender<Arc<WireEvent>> {
    state
        .wire()
        .get_or_init(|| {
            let (tx, _) = broadcast::channel(WIRE_CAPACITY);
            let mut events = state.live().events.subscribe();
            let out = tx.clone();
            tokio::spawn(async move {
                loop {
                    match events.recv().await {
                        Ok(event) => {
                            let text = encode(&ServerMessage::Event {
                                event: Box::new((*event).clone()),
                            });
                            // No pump listening is not an error.
                            let _ = out.send(Arc::new(WireEvent { event, text }));
                        }
                        Err(broadcast::error::RecvError::Lagged(n)) => {
                            tracing::warn!(missed = n, "stream fan-out fell behind the pipeline");
                            metrics::counter!("ripley_stream_fanout_missed_total").increment(n);
                        }
                        Err(broadcast::error::RecvError::Closed) => break,
                    }
                }
            });
            tx
        })
        .clone()
}

/// Subscribe to events over a WebSocket. Messages are described by
/// `api/stream.schema.json`.
#[utoipa::path(get, path = "/v1/stream", tag = "stream",
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        (status = 400, description = "Not a WebSocket upgrade request", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 426, description = "The connection cannot be upgraded", body = ErrorBody),
        (status = 503, description = "Too many subscribers", body = ErrorBody),
    ))]
pub async fn upgrade(
    State(state): State<AppState>,
    connection_info: Result<ConnectInfo<ConnectionInfo>, ExtensionRejection>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let ws = ws.map_err(|r| ApiError::new(r.status(), "not_a_websocket", r.body_text()))?;
    let limit = state.config().max_subscribers;
    if state.subscribers().load(Ordering::Relaxed) >= limit {
        return Err(ApiError::unavailable(
            "too_many_subscribers",
            format!("{limit} subscribers are connected, the most this server takes"),
        ));
    }
    Ok(ws
        .max_message_size(MAX_CLIENT_MESSAGE_BYTES)
        .on_upgrade(move |socket| {
            // A router served without `serve` (in-process tests) has no socket to look at.
            let probe = connection_info.ok().map(|ConnectInfo(info)| info.probe);
            connection(socket, state, probe)
        }))
}

/// Counts a subscriber for as long as it lives.
struct SubscriberGuard(AppState);

impl SubscriberGuard {
    fn new(state: AppState) -> Self {
        state.subscribers().fetch_add(1, Ordering::Relaxed);
        Self(state)
    }
}

impl Drop for SubscriberGuard {
    fn drop(&mut self) {
        self.0.subscribers().fetch_sub(1, Ordering::Relaxed);
    }
}

/// What goes into a subscriber's queue.
enum Outgoing {
    /// An encoded message.
    Text(Utf8Bytes),
    /// A `lagged` notice for this many missed messages.
    Lagged(u64),
}

/// What the pump and the writer of one connection share: the bytes waiting and the
/// messages missed.
struct Backlog {
    limits: SubscriberLimits,
    /// The connection's socket, when the server was started by `serve`.
    probe: Option<SocketProbe>,
    /// Bytes of the messages in the queue.
    queued_bytes: AtomicUsize,
    /// Bytes the socket still held when last looked at.
    in_socket: AtomicUsize,
    /// Messages the pump missed and has not yet put a notice in the queue for.
    unreported: AtomicU64,
    clock: Mutex<LagClock>,
}

impl Backlog {
    fn new(limits: SubscriberLimits, probe: Option<SocketProbe>) -> Self {
        Self {
            limits,
            probe,
            queued_bytes: AtomicUsize::new(0),
            in_socket: AtomicUsize::new(0),
            unreported: AtomicU64::new(0),
            clock: Mutex::new(LagClock::default()),
        }
    }

    /// Looks at the socket now.
    fn in_socket_now(&self) -> usize {
        let n = self
            .probe
            .as_ref()
            .and_then(SocketProbe::unsent_bytes)
            .unwrap_or(0);
        self.in_socket.store(n, Ordering::Relaxed);
        n
    }

    /// Whether a message of `len` bytes may be queued; the socket is looked at again
    /// only when its last count says no.
    fn admits(&self, len: usize) -> bool {
        let queued = self.queued_bytes.load(Ordering::Relaxed);
        self.limits
            .fits(queued, self.in_socket.load(Ordering::Relaxed), len)
            || self.limits.fits(queued, self.in_socket_now(), len)
    }

    fn with_clock<T>(&self, f: impl FnOnce(&mut LagClock) -> T) -> T {
        // A panic elsewhere cannot leave a clock half-updated: take it as it is.
        let mut clock = self
            .clock
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut clock)
    }

    fn fell_behind(&self) {
        self.with_clock(|c| c.fell_behind(Instant::now()));
    }

    fn overdue(&self) -> bool {
        self.with_clock(|c| c.overdue(Instant::now(), self.limits.grace))
    }

    fn is_behind(&self) -> bool {
        self.with_clock(|c| c.behind_for(Instant::now()).is_some())
    }

    fn count_missed(n: u64) {
        metrics::counter!("ripley_stream_missed_total").increment(n);
    }
}

/// The writing half of a connection and what it has not reported yet.
struct Writer {
    sink: SplitSink<WebSocket, Message>,
    drain: mpsc::Receiver<Outgoing>,
    backlog: Arc<Backlog>,
    heartbeat: Duration,
    /// Messages this writer dropped (the socket would not take them in time), not yet
    /// reported.
    dropped: u64,
    last_write: Instant,
}

/// What a write left the connection as.
enum Step {
    Open,
    /// Behind for longer than the grace period.
    TooSlow,
    /// The socket failed: the client is gone.
    Gone,
}

/// What the writer has to send.
enum Payload {
    /// A message of the subscription: missed if it cannot go.
    Message(Utf8Bytes),
    /// A heartbeat: nothing is missed without it.
    Heartbeat(Utf8Bytes),
    /// Only the pending `lagged` notice.
    Notice,
}

/// Whether the socket has room under the byte bound.
enum Room {
    Free,
    /// Not before the send deadline.
    None,
    /// The subscriber has been behind for longer than the grace period.
    TooSlow,
}

/// What became of one frame handed to the socket.
enum Sent {
    Accepted,
    /// Not taken by the deadline: lost.
    Late,
    Gone,
}

impl Writer {
    async fn run(mut self) {
        let heartbeat_text = encode(&ServerMessage::Heartbeat);
        loop {
            let wait = if self.backlog.is_behind() {
                BACKLOG_POLL
            } else {
                self.heartbeat
            };
            let step = match tokio::time::timeout(wait, self.drain.recv()).await {
                Ok(Some(Outgoing::Text(text))) => {
                    self.backlog
                        .queued_bytes
                        .fetch_sub(text.len(), Ordering::Relaxed);
                    self.deliver(Payload::Message(text)).await
                }
                Ok(Some(Outgoing::Lagged(missed))) => {
                    self.dropped += missed;
                    self.deliver(Payload::Notice).await
                }
                Ok(None) => break,
                Err(_idle) if self.backlog.overdue() => Step::TooSlow,
                Err(_idle) if self.dropped > 0 => self.deliver(Payload::Notice).await,
                Err(_idle) if self.last_write.elapsed() >= self.heartbeat => {
                    self.deliver(Payload::Heartbeat(heartbeat_text.clone()))
                        .await
                }
                Err(_idle) => {
                    self.note_caught_up();
                    Step::Open
                }
            };
            match step {
                Step::Open => {}
                Step::TooSlow => return self.close_too_slow().await,
                Step::Gone => return,
            }
        }
        let _ = self.sink.close().await;
    }

    /// Writes the pending `lagged` notice, then the payload, once the socket has room
    /// under the byte bound and within the send deadline; a message that cannot go is
    /// counted as missed.
    async fn deliver(&mut self, payload: Payload) -> Step {
        let deadline = Instant::now() + self.backlog.limits.send_timeout;
        let len = match &payload {
            Payload::Message(text) | Payload::Heartbeat(text) => text.len(),
            Payload::Notice => 0,
        };
        match self.room(len, deadline).await {
            Room::Free => {}
            Room::None => return self.lost(&payload),
            Room::TooSlow => return Step::TooSlow,
        }
        if self.dropped > 0 {
            let missed = std::mem::take(&mut self.dropped);
            let notice = encode(&ServerMessage::Lagged { missed });
            match self.write(Message::Text(notice), deadline).await {
                Sent::Accepted => {}
                Sent::Late => {
                    self.dropped += missed;
                    return self.lost(&payload);
                }
                Sent::Gone => return Step::Gone,
            }
        }
        let text = match payload {
            Payload::Message(ref text) | Payload::Heartbeat(ref text) => text.clone(),
            Payload::Notice => {
                self.note_caught_up();
                return Step::Open;
            }
        };
        match self.write(Message::Text(text), deadline).await {
            Sent::Accepted => {
                self.note_caught_up();
                Step::Open
            }
            Sent::Late => self.lost(&payload),
            Sent::Gone => Step::Gone,
        }
    }

    /// Counts a message that could not go.
    fn lost(&mut self, payload: &Payload) -> Step {
        if let Payload::Message(_) = payload {
            self.dropped += 1;
            Backlog::count_missed(1);
        }
        Step::Open
    }

    /// Waits, until `deadline`, for the socket to hold few enough bytes to take `len`
    /// more.
    async fn room(&self, len: usize, deadline: Instant) -> Room {
        let limits = self.backlog.limits;
        loop {
            if limits.socket_takes(self.backlog.in_socket_now(), len) {
                return Room::Free;
            }
            self.backlog.fell_behind();
            if self.backlog.overdue() {
                return Room::TooSlow;
            }
            let now = Instant::now();
            if now >= deadline {
                return Room::None;
            }
            tokio::time::sleep(BACKLOG_POLL.min(deadline - now)).await;
        }
    }

    /// Hands one frame to the socket by `deadline`. One accepted but not yet flushed by
    /// then goes out with the next flush.
    async fn write(&mut self, message: Message, deadline: Instant) -> Sent {
        match tokio::time::timeout_at(deadline, self.sink.feed(message)).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => return Sent::Gone,
            Err(_late) => {
                self.backlog.fell_behind();
                return Sent::Late;
            }
        }
        self.last_write = Instant::now();
        match tokio::time::timeout_at(deadline, self.sink.flush()).await {
            Ok(Ok(())) => Sent::Accepted,
            Ok(Err(_)) => Sent::Gone,
            Err(_late) => {
                self.backlog.fell_behind();
                Sent::Accepted
            }
        }
    }

    /// Behind no more once nothing waits: the queue empty, nothing unreported, the
    /// socket under its bound.
    fn note_caught_up(&self) {
        if !self.backlog.is_behind() {
            return;
        }
        let idle = self.drain.is_empty()
            && self.dropped == 0
            && self.backlog.unreported.load(Ordering::Relaxed) == 0
            && self
                .backlog
                .limits
                .socket_takes(self.backlog.in_socket_now(), 1);
        if idle {
            self.backlog.with_clock(LagClock::caught_up);
        }
    }

    /// The last `lagged` (everything queued counts as missed) and a close frame, 1008
    /// with the reason; the socket's reserve has room for both.
    async fn close_too_slow(mut self) {
        self.drain.close();
        let mut missed = self.dropped + self.backlog.unreported.swap(0, Ordering::Relaxed);
        while let Ok(left) = self.drain.try_recv() {
            missed += match left {
                Outgoing::Text(_) => 1,
                Outgoing::Lagged(n) => n,
            };
        }
        let grace = self.backlog.limits.grace;
        tracing::info!(
            missed,
            grace_ms = grace.as_millis(),
            "closing a stream subscriber that stayed behind"
        );
        metrics::counter!("ripley_stream_closed_slow_total").increment(1);
        let deadline = Instant::now() + self.backlog.limits.send_timeout;
        if missed > 0 {
            let notice = encode(&ServerMessage::Lagged { missed });
            let _ = tokio::time::timeout_at(deadline, self.sink.feed(Message::Text(notice))).await;
        }
        let frame = CloseFrame {
            code: close_code::POLICY,
            reason: too_slow_reason(grace, missed).into(),
        };
        let closing = async {
            self.sink.feed(Message::Close(Some(frame))).await?;
            self.sink.flush().await
        };
        // The client is not reading: no wait for its half of the close handshake.
        let _ = tokio::time::timeout_at(deadline, closing).await;
    }
}

/// Why a slow subscriber was closed, within the 123 bytes a close frame carries.
fn too_slow_reason(grace: Duration, missed: u64) -> String {
    let mut reason = format!(
        "too slow: behind for {} ms, {missed} messages missed; resubscribe with 'after' to catch up",
        grace.as_millis()
    );
    while reason.len() > MAX_CLOSE_REASON_BYTES {
        reason.pop();
    }
    reason
}

async fn connection(socket: WebSocket, state: AppState, probe: Option<SocketProbe>) {
    let _guard = SubscriberGuard::new(state.clone());
    let config = state.config();
    let limits = config.subscriber_limits();
    if let Some(probe) = &probe
        && let Err(e) = probe.set_send_buffer(limits.max_bytes + SOCKET_RESERVE_BYTES)
    {
        tracing::warn!(error = %e, "could not size a stream subscriber's send buffer");
    }
    let backlog = Arc::new(Backlog::new(limits, probe));
    let (sink, mut source) = socket.split();
    let (queue, drain) = mpsc::channel::<Outgoing>(limits.queue);
    let mut writer = tokio::spawn(
        Writer {
            sink,
            drain,
            backlog: Arc::clone(&backlog),
            heartbeat: Duration::from_millis(config.heartbeat_interval_ms),
            dropped: 0,
            last_write: Instant::now(),
        }
        .run(),
    );
    let outbox = Outbox { queue, backlog };
    let mut pump: Option<JoinHandle<()>> = None;
    let mut writer_done = false;
    loop {
        let message = tokio::select! {
            message = source.next() => message,
            _ = &mut writer => {
                writer_done = true;
                break;
            }
        };
        let Some(Ok(message)) = message else { break };
        let text = match message {
            Message::Text(text) => text,
            Message::Close(_) => break,
            // Pings are answered by the protocol layer; binary is not ours.
            Message::Ping(_) | Message::Pong(_) => continue,
            Message::Binary(_) => {
                outbox
                    .reply_error("binary_message", "send JSON text messages")
                    .await;
                continue;
            }
        };
        let parsed = serde_json::from_str::<ClientMessage>(text.as_str());
        match parsed {
            Ok(ClientMessage::Subscribe(subscription)) => match Filter::new(&subscription) {
                Ok(filter) => {
                    if let Some(old) = pump.take() {
                        old.abort();
                    }
                    pump = Some(tokio::spawn(run_pump(
                        state.clone(),
                        outbox.clone(),
                        filter,
                        subscription,
                    )));
                }
                Err(e) => outbox.reply_error(e.code, &e.message).await,
            },
            Ok(ClientMessage::Unsubscribe) => {
                if let Some(old) = pump.take() {
                    old.abort();
                }
            }
            Ok(ClientMessage::Head(sample)) => {
                if let Err(refused) = crate::server::routes::head::take_sample(&state, &sample) {
                    outbox.reply_error(refused.code, &refused.message).await;
                }
            }
            Err(e) => outbox.reply_error("bad_message", &format!("{e}")).await,
        }
    }
    if let Some(old) = pump.take() {
        old.abort();
    }
    drop(outbox);
    if !writer_done {
        let _ = writer.await;
    }
}

/// The sending side of a subscriber's queue, with its byte count.
#[derive(Clone)]
struct Outbox {
    queue: mpsc::Sender<Outgoing>,
    backlog: Arc<Backlog>,
}

impl Outbox {
    /// Queues without waiting, when the queue has room and the bytes fit.
    fn try_push(&self, text: Utf8Bytes) -> bool {
        let len = text.len();
        if !self.backlog.admits(len) {
            return false;
        }
        self.backlog.queued_bytes.fetch_add(len, Ordering::Relaxed);
        if self.queue.try_send(Outgoing::Text(text)).is_err() {
            self.backlog.queued_bytes.fetch_sub(len, Ordering::Relaxed);
            return false;
        }
        true
    }

    /// Waits for room in the queue: catch-up from the store and replies are lossless.
    async fn push(&self, text: Utf8Bytes) -> bool {
        let len = text.len();
        self.backlog.queued_bytes.fetch_add(len, Ordering::Relaxed);
        if self.queue.send(Outgoing::Text(text)).await.is_err() {
            self.backlog.queued_bytes.fetch_sub(len, Ordering::Relaxed);
            return false;
        }
        true
    }

    async fn reply_error(&self, code: &str, message: &str) {
        let text = encode(&ServerMessage::Error {
            error: crate::server::error::ErrorDetail {
                code: code.to_string(),
                message: message.to_string(),
            },
        });
        self.push(text).await;
    }
}

/// A subscription's filter, checked.
struct Filter {
    kinds: Vec<EventKind>,
    subject: Option<ThingSelector>,
    object: Option<ThingSelector>,
}

impl Filter {
    fn new(s: &Subscription) -> Result<Self, ApiError> {
        if let Some(every) = s.scene_every_s
            && !(MIN_SCENE_EVERY_S..=MAX_SCENE_EVERY_S).contains(&every)
        {
            return Err(ApiError::unprocessable(
                "bad_scene_rate",
                format!(
                    "scene_every_s must be between {MIN_SCENE_EVERY_S} and {MAX_SCENE_EVERY_S} seconds, got {every}"
                ),
            ));
        }
        Ok(Self {
            kinds: s.kinds.clone(),
            subject: s
                .subject
                .as_deref()
                .map(|t| ThingSelector::parse("subject", t))
                .transpose()?,
            object: s
                .object
                .as_deref()
                .map(|t| ThingSelector::parse("object", t))
                .transpose()?,
        })
    }

    fn passes(&self, event: &Event) -> bool {
        (self.kinds.is_empty() || self.kinds.contains(&event.kind))
            && event_selected(event, self.subject.as_ref(), self.object.as_ref())
    }
}

/// One subscription's delivery state: the client's queue, where it is.
struct Delivery {
    outbox: Outbox,
    once: bool,
    finished: bool,
}

impl Delivery {
    /// Pushes without waiting; a full queue (or too many bytes waiting) counts the
    /// message as missed. A pending `lagged` notice goes first, as soon as there is
    /// room for it, so no message after a gap arrives before the notice of the gap.
    fn offer(&mut self, text: Utf8Bytes) {
        self.flush_missed();
        let unreported = &self.outbox.backlog.unreported;
        if unreported.load(Ordering::Relaxed) > 0 || !self.outbox.try_push(text) {
            unreported.fetch_add(1, Ordering::Relaxed);
            Backlog::count_missed(1);
            self.outbox.backlog.fell_behind();
        }
    }

    /// Counts messages missed on the way to this pump.
    fn missed(&mut self, n: u64) {
        self.outbox
            .backlog
            .unreported
            .fetch_add(n, Ordering::Relaxed);
        self.outbox.backlog.fell_behind();
    }

    fn has_missed(&self) -> bool {
        self.outbox.backlog.unreported.load(Ordering::Relaxed) > 0
    }

    /// Sends a pending `lagged` notice if there is room now.
    fn flush_missed(&mut self) {
        let unreported = &self.outbox.backlog.unreported;
        let missed = unreported.swap(0, Ordering::Relaxed);
        if missed > 0
            && self
                .outbox
                .queue
                .try_send(Outgoing::Lagged(missed))
                .is_err()
        {
            unreported.fetch_add(missed, Ordering::Relaxed);
        }
    }

    /// Waits for room: catch-up from the store is lossless.
    async fn send(&mut self, text: Utf8Bytes) -> bool {
        self.outbox.push(text).await
    }

    /// After an event went out: a one-shot subscription ends.
    fn delivered_event(&mut self) {
        if self.once && !self.finished {
            self.finished = true;
            self.offer(encode(&ServerMessage::Done {
                reason: "the one-shot subscription fired".into(),
            }));
        }
    }
}

async fn run_pump(state: AppState, outbox: Outbox, filter: Filter, subscription: Subscription) {
    // Subscribe before reading the store, so nothing falls between the two.
    let mut live = wire(&state).subscribe();
    let mut triggers = state.dialogue().subscribe_fired();
    let mut delivery = Delivery {
        outbox,
        once: subscription.once,
        finished: false,
    };
    if !delivery
        .send(encode(&ServerMessage::Subscribed {
            after: subscription.after,
        }))
        .await
    {
        return;
    }
    let filter = Arc::new(filter);
    let mut last_seen = subscription.after;
    if let Some(after) = subscription.after {
        match catch_up(&state, &filter, &mut delivery, after).await {
            Ok(last) => last_seen = Some(last),
            Err(e) => {
                delivery.outbox.reply_error(e.code, &e.message).await;
                return;
            }
        }
    }
    let mut scenes = subscription.scene_every_s.map(|every| {
        let mut t = tokio::time::interval(Duration::from_secs_f64(every));
        t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        t
    });
    while !delivery.finished {
        let next = tokio::select! {
            next = live.recv() => next,
            _ = tokio::time::sleep(LAG_NOTICE_RETRY), if delivery.has_missed() => {
                delivery.flush_missed();
                continue;
            }
            fired = triggers.recv() => {
                if let Ok(fired) = fired {
                    delivery.offer(encode(&ServerMessage::Trigger { fired: (*fired).clone() }));
                }
                continue;
            }
            _ = tick(&mut scenes) => {
                let scene = Scene::of(&current_moment(&state), SceneSource::Live, &state);
                delivery.offer(encode(&ServerMessage::Scene { scene }));
                continue;
            }
        };
        let wire = match next {
            Ok(wire) => wire,
            Err(broadcast::error::RecvError::Lagged(n)) => {
                delivery.missed(n);
                // What the pump itself missed is gone from the broadcast; do not
                // try to fill it as a gap.
                last_seen = None;
                continue;
            }
            Err(broadcast::error::RecvError::Closed) => break,
        };
        let id = wire.event.id;
        if last_seen.is_some_and(|seen| id <= seen) {
            continue;
        }
        if let Some(seen) = last_seen
            && id.0 > seen.0 + 1
        {
            let wanted = id.0 - seen.0 - 1;
            match fill_gap(&state, &filter, &mut delivery, seen, id).await {
                Ok(got) if got < wanted => delivery.missed(wanted - got),
                Ok(_) => {}
                Err(e) => {
                    delivery.outbox.reply_error(e.code, &e.message).await;
                    return;
                }
            }
            if delivery.finished {
                break;
            }
        }
        last_seen = Some(id);
        if filter.passes(&wire.event) {
            delivery.offer(wire.text.clone());
            delivery.delivered_event();
        }
    }
}

async fn tick(scenes: &mut Option<tokio::time::Interval>) {
    match scenes {
        Some(t) => {
            t.tick().await;
        }
        None => std::future::pending().await,
    }
}

/// Sends what the store holds after `after`, page by page; returns the last id read.
async fn catch_up(
    state: &AppState,
    filter: &Arc<Filter>,
    delivery: &mut Delivery,
    after: EventId,
) -> Result<EventId, ApiError> {
    let mut last = after;
    loop {
        let from = last;
        let page = state
            .query(move |reader| Ok(reader.events_after(from, CATCH_UP_PAGE)?))
            .await?;
        let Some(newest) = page.last().map(|e| e.id) else {
            return Ok(last);
        };
        for event in page.into_iter().filter(|e| filter.passes(e)) {
            if !delivery
                .send(encode(&ServerMessage::Event {
                    event: Box::new(event),
                }))
                .await
            {
                return Ok(newest);
            }
            delivery.delivered_event();
            if delivery.finished {
                return Ok(newest);
            }
        }
        last = newest;
    }
}

/// Delivers the events with ids strictly between `seen` and `next` from the store,
/// waiting (a little) for them to be committed; returns how many were found.
async fn fill_gap(
    state: &AppState,
    filter: &Arc<Filter>,
    delivery: &mut Delivery,
    seen: EventId,
    next: EventId,
) -> Result<u64, ApiError> {
    let wanted = next.0 - seen.0 - 1;
    let give_up = Instant::now() + GAP_FILL_PATIENCE;
    loop {
        let limit = usize::try_from(wanted)
            .unwrap_or(usize::MAX)
            .min(CATCH_UP_PAGE);
        let found: Vec<Event> = state
            .query(move |reader| Ok(reader.events_after(seen, limit)?))
            .await?
            .into_iter()
            .filter(|e| e.id < next)
            .collect();
        let complete = found.len() as u64 >= wanted.min(CATCH_UP_PAGE as u64);
        if complete || Instant::now() >= give_up {
            let got = found.len() as u64;
            for event in found.into_iter().filter(|e| filter.passes(e)) {
                delivery.offer(encode(&ServerMessage::Event {
                    event: Box::new(event),
                }));
                delivery.delivered_event();
                if delivery.finished {
                    break;
                }
            }
            return Ok(got);
        }
        tokio::time::sleep(GAP_FILL_RETRY).await;
    }
}

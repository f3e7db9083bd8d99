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
//! Events are serialised once for all subscribers (the fan-out task), so a thousand
//! subscribers cost a thousand queue pushes per event, not a thousand encodings.

use crate::memory::event::{Event, EventId, EventKind};
use crate::server::AppState;
use crate::server::describe::{ThingSelector, event_selected};
use crate::server::error::{ApiError, ErrorBody};
use crate::server::routes::scene::{Scene, SceneSource, current_moment};
use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::Ordering;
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

/// What a client sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// Starts (or replaces) this connection's subscription.
    Subscribe(Subscription),
    /// Ends the subscription; the connection stays open.
    Unsubscribe,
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
        event: Event,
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
                                event: (*event).clone(),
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
        .on_upgrade(move |socket| connection(socket, state)))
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

async fn connection(socket: WebSocket, state: AppState) {
    let _guard = SubscriberGuard::new(state.clone());
    let (mut sink, mut source) = socket.split();
    let (queue, mut drain) = mpsc::channel::<Utf8Bytes>(state.config().subscriber_queue);
    let heartbeat = Duration::from_millis(state.config().heartbeat_interval_ms);
    let heartbeat_text = encode(&ServerMessage::Heartbeat);
    let writer = tokio::spawn(async move {
        loop {
            let next = tokio::time::timeout(heartbeat, drain.recv()).await;
            let text = match next {
                Ok(Some(text)) => text,
                Ok(None) => break,
                Err(_idle) => heartbeat_text.clone(),
            };
            if sink.send(Message::Text(text)).await.is_err() {
                break;
            }
        }
        let _ = sink.close().await;
    });
    let mut pump: Option<JoinHandle<()>> = None;
    while let Some(Ok(message)) = source.next().await {
        let text = match message {
            Message::Text(text) => text,
            Message::Close(_) => break,
            // Pings are answered by the protocol layer; binary is not ours.
            Message::Ping(_) | Message::Pong(_) => continue,
            Message::Binary(_) => {
                reply_error(&queue, "binary_message", "send JSON text messages").await;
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
                        queue.clone(),
                        filter,
                        subscription,
                    )));
                }
                Err(e) => reply_error(&queue, e.code, &e.message).await,
            },
            Ok(ClientMessage::Unsubscribe) => {
                if let Some(old) = pump.take() {
                    old.abort();
                }
            }
            Err(e) => reply_error(&queue, "bad_message", &format!("{e}")).await,
        }
        if writer.is_finished() {
            break;
        }
    }
    if let Some(old) = pump.take() {
        old.abort();
    }
    drop(queue);
    let _ = writer.await;
}

async fn reply_error(queue: &mpsc::Sender<Utf8Bytes>, code: &str, message: &str) {
    let text = encode(&ServerMessage::Error {
        error: crate::server::error::ErrorDetail {
            code: code.to_string(),
            message: message.to_string(),
        },
    });
    let _ = queue.send(text).await;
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

/// One subscription's delivery state: the client's queue, what it missed, where it is.
struct Delivery {
    queue: mpsc::Sender<Utf8Bytes>,
    missed: u64,
    once: bool,
    finished: bool,
}

impl Delivery {
    /// Pushes without waiting; a full queue counts the message as missed. A pending
    /// `lagged` notice goes first, as soon as there is room for it.
    fn offer(&mut self, text: Utf8Bytes) {
        self.flush_missed();
        if self.missed > 0 || self.queue.try_send(text).is_err() {
            self.missed += 1;
            metrics::counter!("ripley_stream_missed_total").increment(1);
        }
    }

    /// Sends a pending `lagged` notice if there is room now.
    fn flush_missed(&mut self) {
        if self.missed > 0 {
            let notice = encode(&ServerMessage::Lagged {
                missed: self.missed,
            });
            if self.queue.try_send(notice).is_ok() {
                self.missed = 0;
            }
        }
    }

    /// Waits for room: catch-up from the store is lossless.
    async fn send(&mut self, text: Utf8Bytes) -> bool {
        self.queue.send(text).await.is_ok()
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

async fn run_pump(
    state: AppState,
    queue: mpsc::Sender<Utf8Bytes>,
    filter: Filter,
    subscription: Subscription,
) {
    // Subscribe before reading the store, so nothing falls between the two.
    let mut live = wire(&state).subscribe();
    let mut triggers = state.dialogue().subscribe_fired();
    let mut delivery = Delivery {
        queue,
        missed: 0,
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
                reply_error(&delivery.queue, e.code, &e.message).await;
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
            _ = tokio::time::sleep(LAG_NOTICE_RETRY), if delivery.missed > 0 => {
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
                delivery.missed += n;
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
                Ok(got) if got < wanted => delivery.missed += wanted - got,
                Ok(_) => {}
                Err(e) => {
                    reply_error(&delivery.queue, e.code, &e.message).await;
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
            if !delivery.send(encode(&ServerMessage::Event { event })).await {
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
                delivery.offer(encode(&ServerMessage::Event { event }));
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

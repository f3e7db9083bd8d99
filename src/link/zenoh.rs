//! The link over Zenoh (feature `zenoh`): the eyes publish each pair's percepts, the
//! memory takes them into its situation stage, publishes its events and moments,
//! answers questions, and each side holds a liveliness token the other watches.
//!
//! Peers find each other only at the endpoints of `[link]`: multicast scouting and
//! gossip are off, so nothing leaves the host but what those endpoints name.

use super::body::{EyesPair, FaceLook};
use super::clock::EyesClock;
use super::outage::{LinkWatch, MemoryWatch, eyes_ref};
use super::wire::{self, Arrival, Message, Receiver, Sender};
use super::{LinkConfig, LinkStatus, Role, keys};
use crate::frame::SessionTime;
use crate::head::HeadFeed;
use crate::memory::detectors::EventDraft;
use crate::memory::event::Event;
use crate::memory::store::Store;
use crate::pipeline::assemble::PerceptSink;
use crate::pipeline::flow::Tagged;
use crate::pipeline::live::LiveView;
use crate::pipeline::stage_shell::Inlet;
use crate::pipeline::stages::EventRecorder;
use crate::pipeline::stages::face::FaceSink;
use crate::situation::human::FaceSighting;
use crate::situation::model::SituationModel;
use crate::vision::percept::StereoPercepts;
use chrono::{DateTime, Utc};
use std::collections::HashSet;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc};
use tokio::task::JoinHandle;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;

/// Pairs the eyes hold for the link while a put is under way; beyond, the newest
/// are dropped (and counted), as the live pipeline drops what it cannot keep up with.
pub const PERCEPT_QUEUE: usize = 32;

/// A link peer's TCP session is declared dead after this long without a word (Zenoh's
/// lease; keep-alives go four times within it). A killed process closes its sockets
/// and is seen at once; this bounds a link that stalls.
pub const LEASE_MS: u64 = 3_000;

/// How long the eyes wait at start for a memory subscribed to their percepts before
/// their cameras start anyway: a memory already up gets the session's first pairs (a
/// one-eye sighting at the start is made of them), and eyes alone still run.
pub const FIRST_SUBSCRIBER_WAIT: Duration = Duration::from_secs(3);

/// Reconnection to a `connect` endpoint: first retry, and the longest wait between two.
const RETRY_INIT_MS: u64 = 200;
const RETRY_MAX_MS: u64 = 1_000;

/// Face sightings the eyes hold for the next pair's message; beyond, the oldest go
/// (the face stage looks a few times a second, pairs go out 15 times).
pub const FACE_QUEUE: usize = 8;

/// How many distinct reasons for refusing messages are logged (each once).
const REFUSALS_LOGGED: usize = 16;

/// The link cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A setting Zenoh does not take.
    #[error("zenoh setting {key} = {value}: {reason}")]
    Config {
        /// The Zenoh config key.
        key: String,
        /// Its value, JSON5.
        value: String,
        /// What Zenoh said.
        reason: String,
    },
    /// The session did not open (an endpoint that cannot be listened on, mostly).
    #[error("cannot open the zenoh session (listen {listen:?}, connect {connect:?}): {reason}")]
    Open {
        /// `link.zenoh_listen`.
        listen: Vec<String>,
        /// `link.zenoh_connect`.
        connect: Vec<String>,
        /// What Zenoh said.
        reason: String,
    },
    /// A publisher, subscriber, queryable or token could not be declared.
    #[error("cannot declare {what} on {key}: {reason}")]
    Declare {
        /// Which.
        what: &'static str,
        /// Its key expression.
        key: String,
        /// What Zenoh said.
        reason: String,
    },
}

fn declare_error(what: &'static str, key: &str) -> impl FnOnce(zenoh::Error) -> LinkError {
    let key = key.to_owned();
    move |e| LinkError::Declare {
        what,
        key,
        reason: e.to_string(),
    }
}

/// Ripley's Zenoh config: a peer, no scouting, the endpoints of `[link]` only.
pub fn session_config(link: &LinkConfig) -> Result<zenoh::Config, LinkError> {
    let list = |endpoints: &[String]| serde_json::to_string(endpoints).unwrap_or_default();
    let settings = [
        ("mode", "\"peer\"".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("scouting/gossip/enabled", "false".to_owned()),
        ("listen/endpoints", list(&link.zenoh_listen)),
        ("connect/endpoints", list(&link.zenoh_connect)),
        (
            "connect/retry",
            format!(
                "{{\"period_init_ms\": {RETRY_INIT_MS}, \"period_max_ms\": {RETRY_MAX_MS}, \"period_increase_factor\": 2.0}}"
            ),
        ),
        ("transport/link/tx/lease", LEASE_MS.to_string()),
    ];
    let mut config = zenoh::Config::default();
    for (key, value) in settings {
        config
            .insert_json5(key, &value)
            .map_err(|e| LinkError::Config {
                key: key.to_owned(),
                value: value.clone(),
                reason: e.to_string(),
            })?;
    }
    Ok(config)
}

async fn open(link: &LinkConfig) -> Result<zenoh::Session, LinkError> {
    zenoh::open(session_config(link)?)
        .await
        .map_err(|e| LinkError::Open {
            listen: link.zenoh_listen.clone(),
            connect: link.zenoh_connect.clone(),
            reason: e.to_string(),
        })
}

/// Logs when the other side's liveliness token comes and goes.
async fn watch_peer(
    session: &zenoh::Session,
    robot: &str,
    peer: Role,
    on_change: impl Fn(bool) + Send + 'static,
) -> Result<JoinHandle<()>, LinkError> {
    let key = keys::alive(robot, peer);
    let subscriber = session
        .liveliness()
        .declare_subscriber(&key)
        .history(true)
        .await
        .map_err(declare_error("a liveliness subscriber", &key))?;
    Ok(tokio::spawn(async move {
        while let Ok(sample) = subscriber.recv_async().await {
            let alive = sample.kind() == SampleKind::Put;
            if alive {
                tracing::info!(key = %sample.key_expr(), "link: the {} side is up", peer.as_str());
            } else {
                tracing::warn!(key = %sample.key_expr(), "link: the {} side is gone", peer.as_str());
            }
            on_change(alive);
        }
    }))
}

/// Closes a session's tasks and the session.
async fn close(session: zenoh::Session, tasks: Vec<JoinHandle<()>>) {
    for task in &tasks {
        task.abort();
    }
    if let Err(e) = session.close().await {
        tracing::warn!(error = %e, "link: the zenoh session did not close cleanly");
    }
}

/// The eyes' end: each pair's percepts on `ripley/<robot>/percepts`.
pub struct EyesLink {
    session: zenoh::Session,
    publisher: Option<JoinHandle<()>>,
    tasks: Vec<JoinHandle<()>>,
    _token: LivelinessToken,
}

/// What the eyes' pipeline hands its percepts to: a queue the publisher drains.
struct QueueSink {
    queue: mpsc::Sender<StereoPercepts>,
    dropped: AtomicU64,
    /// Sightings since the last pair went out: they ride on the next one.
    faces: Arc<Mutex<Vec<FaceLook>>>,
}

impl FaceSink for QueueSink {
    fn sighted(&self, sighting: &FaceSighting, pose: crate::head::HeadPose) {
        let mut faces = self.faces.lock().unwrap_or_else(|p| p.into_inner());
        if faces.len() == FACE_QUEUE {
            faces.remove(0);
        }
        faces.push(FaceLook::new(sighting, pose));
    }
}

impl PerceptSink for QueueSink {
    fn send(&self, percepts: &StereoPercepts) {
        match self.queue.try_send(percepts.clone()) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => {
                let dropped = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
                metrics::counter!("ripley_link_percepts_dropped_total").increment(1);
                if dropped.is_power_of_two() {
                    tracing::warn!(dropped, "link: the percept queue is full; pairs dropped");
                }
            }
            // The link is closing: nothing more goes out.
            Err(mpsc::error::TrySendError::Closed(_)) => {}
        }
    }
}

impl EyesLink {
    /// Opens the session, declares the publisher and the eyes' token; the sink the
    /// eyes' pipeline sends to. `session_start` is the eyes' session time 0.
    pub async fn start(
        link: &LinkConfig,
        session_start: DateTime<Utc>,
    ) -> Result<(EyesLink, Arc<dyn PerceptSink>), LinkError> {
        let session = open(link).await?;
        let robot = link.robot.clone();
        let key = keys::percepts(&robot);
        let publisher = session
            .declare_publisher(key.clone())
            .await
            .map_err(declare_error("the percept publisher", &key))?;
        let waiting = Instant::now();
        loop {
            let matched = publisher
                .matching_status()
                .await
                .is_ok_and(|status| status.matching());
            if matched {
                tracing::info!(
                    waited_ms = waiting.elapsed().as_millis() as u64,
                    "link: a memory takes the percepts"
                );
                break;
            }
            if waiting.elapsed() >= FIRST_SUBSCRIBER_WAIT {
                tracing::warn!(
                    "link: no memory takes the percepts yet; the eyes start without one"
                );
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let (queue, mut pending) = mpsc::channel::<StereoPercepts>(PERCEPT_QUEUE);
        let mut sender = Sender::new(&robot, session_start);
        let faces = Arc::new(Mutex::new(Vec::new()));
        let faces_out = Arc::clone(&faces);
        let memory_watch = Arc::new(Mutex::new(MemoryWatch::default()));
        let memory_gaps = Arc::clone(&memory_watch);
        let publish = tokio::spawn(async move {
            let mut failing = false;
            while let Some(percepts) = pending.recv().await {
                let looks =
                    std::mem::take(&mut *faces_out.lock().unwrap_or_else(|p| p.into_inner()));
                let gap = memory_gaps
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .last_gap();
                // Masks are made here, off the eyes' stages (the percepts hold handles).
                let message = sender.wrap(EyesPair::new(percepts, looks, gap));
                let sent = match wire::encode(&message) {
                    Ok(bytes) => publisher.put(bytes).await.map_err(|e| e.to_string()),
                    Err(e) => Err(e.to_string()),
                };
                match sent {
                    Ok(()) if failing => {
                        tracing::info!("link: percepts go out again");
                        failing = false;
                    }
                    Ok(()) => {}
                    Err(e) if !failing => {
                        tracing::warn!(error = %e, "link: percepts cannot be published");
                        failing = true;
                    }
                    Err(_) => {}
                }
            }
        });
        let watcher = watch_peer(&session, &robot, Role::Memory, move |alive| {
            memory_watch
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .change(alive, SessionTime::now(session_start))
        })
        .await?;
        let key = keys::alive(&robot, Role::Eyes);
        let token = session
            .liveliness()
            .declare_token(&key)
            .await
            .map_err(declare_error("the eyes' liveliness token", &key))?;
        let sink: Arc<dyn PerceptSink> = Arc::new(QueueSink {
            queue,
            dropped: AtomicU64::new(0),
            faces,
        });
        Ok((
            EyesLink {
                session,
                publisher: Some(publish),
                tasks: vec![watcher],
                _token: token,
            },
            sink,
        ))
    }

    /// Lets the publisher send what is queued (for at most `patience`; the pipeline
    /// has stopped and dropped its sink), then closes the session.
    pub async fn close(mut self, patience: Duration) {
        if let Some(publisher) = self.publisher.take() {
            let abort = publisher.abort_handle();
            if tokio::time::timeout(patience, publisher).await.is_err() {
                abort.abort();
            }
        }
        close(self.session, self.tasks).await
    }
}

/// The answer to one `ripley/<robot>/ask` query: a JSON body, and whether it is a
/// reply (2xx) or an error reply.
pub struct AskAnswer {
    /// 2xx.
    pub ok: bool,
    /// The JSON `POST /v1/ask` answers with.
    pub body: Vec<u8>,
}

/// Answers a question's JSON body as `POST /v1/ask` would.
pub type AskHandler =
    Arc<dyn Fn(Vec<u8>) -> Pin<Box<dyn Future<Output = AskAnswer> + Send>> + Send + Sync>;

/// What the memory's end feeds and reads.
pub struct MemorySide {
    /// Where percepts go in: the situation stage's input.
    pub inlet: Inlet<StereoPercepts>,
    /// The situation model, where the eyes' face sightings go.
    pub situation: Arc<Mutex<SituationModel>>,
    /// The head's mount, with which each pair's rig is rebuilt from its pose.
    pub head: Arc<HeadFeed>,
    /// The events and moments to publish.
    pub view: LiveView,
    /// The memory's session time 0 (its own clock).
    pub session_start: DateTime<Utc>,
    /// The link's figures (`/v1/health`).
    pub status: Arc<LinkStatus>,
    /// Where `link_lost` and `link_restored` are stored and streamed.
    pub recorder: EventRecorder,
    /// Answers `ripley/<robot>/ask`.
    pub ask: AskHandler,
}

/// The memory's end: percepts in, events, moments and answers out.
pub struct MemoryLink {
    session: zenoh::Session,
    tasks: Vec<JoinHandle<()>>,
    _token: LivelinessToken,
}

/// The memory's reading of the percept key: order, the eyes' clock, refusals.
struct Intake {
    robot: String,
    receiver: Receiver,
    clock: EyesClock,
    refusals: HashSet<String>,
    side: Arc<MemorySide>,
    watch: Arc<Mutex<LinkWatch>>,
}

impl Intake {
    fn refuse(&mut self, reason: String) {
        self.side.status.update(|s| s.refused += 1);
        metrics::counter!("ripley_link_refused_total").increment(1);
        if self.refusals.len() < REFUSALS_LOGGED && self.refusals.insert(reason.clone()) {
            tracing::error!(robot = %self.robot, "link: percepts {reason}");
        }
    }

    fn take(&mut self, bytes: &[u8]) {
        let message: Message<EyesPair> = match wire::decode(bytes) {
            Ok(m) => m,
            Err(e) => return self.refuse(e.to_string()),
        };
        let header = message.header;
        if header.robot != self.robot {
            return self.refuse(format!(
                "refused: they name robot {:?}, this memory is {:?}'s",
                header.robot, self.robot
            ));
        }
        match self.receiver.arrive(&header) {
            Arrival::Stale => {
                self.side.status.update(|s| s.dropped_stale += 1);
                return;
            }
            Arrival::AfterGap { missed } => self.side.status.update(|s| s.missed += missed),
            Arrival::InOrder => {}
        }
        let mapping = self.clock.observe(&header, Utc::now());
        let memory_gap = message
            .body
            .memory_gap
            .map(|gap| mapping.to_memory(gap.since));
        // The rig is not sent: both sides build it from the same [rig] and [head].
        let mount = self.side.head.mount();
        let (percepts, faces) = match message
            .body
            .into_memory(&mapping, |pose| mount.rig_at(pose))
        {
            Ok(parts) => parts,
            Err(e) => return self.refuse(format!("refused: {e}")),
        };
        if !faces.is_empty() {
            let mut model = self
                .side
                .situation
                .lock()
                .unwrap_or_else(|p| p.into_inner());
            for sighting in &faces {
                model.observe_faces(sighting);
            }
        }
        let offset = self.clock.offset_s();
        self.side.status.update(|s| {
            s.percepts += 1;
            s.clock_offset_s = offset;
            s.shift_s = Some(mapping.shift_s);
            s.eyes_session_start = Some(mapping.eyes_session_start.to_rfc3339());
        });
        self.side.status.percepts_arrived();
        // Stored before the pair goes in, so a link_restored precedes what it restores.
        let mut watch = self.watch.lock().unwrap_or_else(|p| p.into_inner());
        let now = SessionTime::now(self.side.session_start);
        record_link_events(
            &self.side.recorder,
            &watch.heard(percepts.t, now, memory_gap),
        );
        drop(watch);
        self.side
            .inlet
            .offer(Tagged::new(percepts, Instant::now(), None));
    }
}

/// Stores (to disk at once: no moment may follow to flush them) and streams the link's
/// events; a store that refuses them is logged (the percepts still go in: the scene
/// matters more than the note of its gap).
fn record_link_events(recorder: &EventRecorder, drafts: &[EventDraft]) {
    if drafts.is_empty() {
        return;
    }
    match recorder.record(drafts, Store::flush) {
        Ok(events) => {
            for e in &events {
                tracing::warn!(id = %e.id, kind = %e.kind, t_s = e.t_s, "link: {}", e.kind);
            }
        }
        Err(e) => tracing::error!(error = %e, "link: the link's events were not stored"),
    }
}

impl MemoryLink {
    /// Opens the session, subscribes to the percepts, publishes events and moments,
    /// answers `ask`, and declares the memory's token last (when the eyes see it,
    /// everything else is in place).
    pub async fn start(link: &LinkConfig, side: MemorySide) -> Result<MemoryLink, LinkError> {
        let session = open(link).await?;
        let robot = link.robot.clone();
        let side = Arc::new(side);
        let mut tasks = Vec::new();
        let watch = Arc::new(Mutex::new(LinkWatch::new(
            Duration::from_millis(link.stale_after_ms),
            eyes_ref(side.head.mount().neck()),
        )));

        let key = keys::percepts(&robot);
        let percepts = session
            .declare_subscriber(&key)
            .await
            .map_err(declare_error("the percept subscriber", &key))?;
        let mut intake = Intake {
            robot: robot.clone(),
            receiver: Receiver::default(),
            clock: EyesClock::new(side.session_start),
            refusals: HashSet::new(),
            side: Arc::clone(&side),
            watch: Arc::clone(&watch),
        };
        tasks.push(tokio::spawn(async move {
            while let Ok(sample) = percepts.recv_async().await {
                intake.take(&sample.payload().to_bytes());
            }
        }));

        tasks.push(publish_events(&session, &robot, &side));
        tasks.push(publish_moments(&session, &robot, &side));

        let key = keys::ask(&robot);
        let queryable = session
            .declare_queryable(&key)
            .await
            .map_err(declare_error("the ask queryable", &key))?;
        let ask = Arc::clone(&side.ask);
        tasks.push(tokio::spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                let body = query
                    .payload()
                    .map(|p| p.to_bytes().into_owned())
                    .unwrap_or_default();
                let answer = ask(body).await;
                let replied = if answer.ok {
                    query.reply(query.key_expr().clone(), answer.body).await
                } else {
                    query.reply_err(answer.body).await
                };
                if let Err(e) = replied {
                    tracing::warn!(error = %e, "link: an ask reply was not sent");
                }
            }
        }));

        let status = Arc::clone(&side.status);
        tasks.push(
            watch_peer(&session, &robot, Role::Eyes, move |alive| {
                status.update(|s| s.eyes_alive = alive)
            })
            .await?,
        );
        tasks.push(watch_staleness(
            Arc::clone(&side),
            watch,
            Duration::from_millis(link.stale_after_ms),
        ));

        let key = keys::alive(&robot, Role::Memory);
        let token = session
            .liveliness()
            .declare_token(&key)
            .await
            .map_err(declare_error("the memory's liveliness token", &key))?;
        Ok(MemoryLink {
            session,
            tasks,
            _token: token,
        })
    }

    /// Undeclares everything and closes the session.
    pub async fn close(self) {
        close(self.session, self.tasks).await
    }
}

/// Every stored event on `ripley/<robot>/events/<kind>`, as the API gives it.
fn publish_events(session: &zenoh::Session, robot: &str, side: &MemorySide) -> JoinHandle<()> {
    let (session, robot) = (session.clone(), robot.to_owned());
    let mut events = side.view.events.subscribe();
    let mut sender = Sender::new(&robot, side.session_start);
    tokio::spawn(async move {
        loop {
            let event: Arc<Event> = match events.recv().await {
                Ok(e) => e,
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    tracing::warn!(missed, "link: events fell behind; some were not published");
                    continue;
                }
                Err(broadcast::error::RecvError::Closed) => return,
            };
            let key = keys::event(&robot, event.kind);
            match wire::encode(&sender.wrap(&*event)) {
                Ok(bytes) => {
                    if let Err(e) = session.put(&key, bytes).await {
                        tracing::warn!(error = %e, %key, "link: an event was not published");
                    }
                }
                Err(e) => tracing::warn!(error = %e, "link: an event did not encode"),
            }
        }
    })
}

/// Each new moment on `ripley/<robot>/moment`.
fn publish_moments(session: &zenoh::Session, robot: &str, side: &MemorySide) -> JoinHandle<()> {
    let (session, key) = (session.clone(), keys::moment(robot));
    let mut moments = side.view.moment.clone();
    let mut sender = Sender::new(robot, side.session_start);
    tokio::spawn(async move {
        while moments.changed().await.is_ok() {
            let moment = moments.borrow_and_update().clone();
            match wire::encode(&sender.wrap(&*moment)) {
                Ok(bytes) => {
                    if let Err(e) = session.put(&key, bytes).await {
                        tracing::warn!(error = %e, "link: a moment was not published");
                    }
                }
                Err(e) => tracing::warn!(error = %e, "link: a moment did not encode"),
            }
        }
    })
}

/// Marks the link stale, and stores a `link_lost`, when no percepts came for `after`;
/// fresh when they come again (the intake stores the `link_restored`). The situation
/// model takes nothing meanwhile, so what it knew stays.
fn watch_staleness(
    side: Arc<MemorySide>,
    watch: Arc<Mutex<LinkWatch>>,
    after: Duration,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval((after / 10).max(Duration::from_millis(20)));
        let mut was_stale = true;
        loop {
            tick.tick().await;
            let stale = {
                let mut watch = watch.lock().unwrap_or_else(|p| p.into_inner());
                if let Some(lost) = watch.tick(SessionTime::now(side.session_start)) {
                    record_link_events(&side.recorder, &[lost]);
                }
                // Never heard counts as stale: there is no scene from this robot yet.
                watch.stale()
            };
            if stale != was_stale {
                if stale {
                    tracing::warn!(
                        after_ms = after.as_millis() as u64,
                        "link: no percepts; the robot's scene is stale (kept as last seen)"
                    );
                } else {
                    tracing::info!("link: percepts arrive again; the scene is live");
                }
                side.status.update(|s| s.stale = stale);
                was_stale = stale;
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ripley_s_config_scouts_nothing_and_names_the_endpoints() {
        let link = LinkConfig {
            role: Role::Memory,
            zenoh_listen: vec!["tcp/127.0.0.1:17447".into()],
            zenoh_connect: vec!["tcp/127.0.0.1:17448".into()],
            ..LinkConfig::default()
        };
        let config = session_config(&link).unwrap();
        let get = |key: &str| config.get_json(key).unwrap();
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("scouting/gossip/enabled"), "false");
        assert_eq!(get("mode"), "\"peer\"");
        assert!(get("listen/endpoints").contains("tcp/127.0.0.1:17447"));
        assert!(get("connect/endpoints").contains("tcp/127.0.0.1:17448"));
    }
}

//! Builds the actor pipeline of docs/ARCHITECTURE.md from its parts and starts it
//! under one supervisor: the same actors and code paths for `ripley serve` (live,
//! latest wins) and `ripley simulate` (lossless, as fast as it goes, deterministic).

use super::camera_actor::{CameraActor, SourceFactory};
use super::flow::Credits;
use super::flow::Tagged;
use super::live::LiveFeed;
use super::live::{LiveView, live_channel};
use super::pairing::PairTolerance;
use super::stage_shell::{Inlet, Inlets, Stage, StageActor, StageError, StageFactory};
use super::stages::face::{FACE_DETECTOR, FACES, FaceSink};
use super::stages::hull::{HULL_CARVER, HULL_CARVING};
use super::stages::{
    CarverStats, EventRecorder, FaceStage, HullJob, HullStage, MemoryStage, ObjecterStage,
    SegmentStage, Segmented, SituationStage, StereoStage, Tracked,
};
use super::stats::{StageStats, StatsRegistry};
use super::supervisor::{ChildSpec, RestartPolicy, Supervisor, SupervisorMsg, SupervisorStatus};
use crate::frame::{CameraId, Frame};
use crate::geometry::Rig;
use crate::head::HeadFeed;
use crate::memory::detectors::{EventDetector, EventsConfig};
use crate::memory::store::{Store, StoreError};
use crate::situation::config::ObjecterConfig;
use crate::situation::model::{SituationModel, SituationUpdate};
use crate::situation::shape::ShapeConfig;
use crate::vision::endpoint::EndpointConfig;
use crate::vision::face::FaceConfig;
use crate::vision::model_bank::ModelBank;
use crate::vision::percept::StereoPercepts;
use crate::vision::segmenter::SegmenterConfig;
use crate::vision::stereo::StereoMatcher;
use chrono::{DateTime, Utc};
use ractor::{Actor, ActorRef};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;

/// How long one stage may take at shutdown to finish what reached it.
pub const STAGE_DRAIN: Duration = Duration::from_secs(5);

/// How frames flow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowMode {
    /// Latest wins: a stage that falls behind drops stale frames (the service).
    Live,
    /// Nothing is dropped; cameras wait for the pipeline (simulate, benches).
    Lossless,
}

/// The eyes' part of a pipeline: cameras, segmenters, objecters and the stereo matcher.
pub struct EyesParts {
    /// The head's pose stream: written by the API and the synthetic world, read by
    /// the stereo stage at each pair's capture time.
    pub head: Arc<HeadFeed>,
    /// Opens (and, after a failure, reopens) each camera's source.
    pub open_source: SourceFactory,
    /// Live (latest wins) or lossless.
    pub flow: FlowMode,
    /// The decision tables the segmenters read.
    pub models: Arc<ModelBank>,
    /// `[segmenter]`.
    pub segmenter: SegmenterConfig,
    /// `[situation.objecter]`: the 2-D trackers.
    pub objecter: ObjecterConfig,
    /// `[endpoint]`: the hand tip in each eye.
    pub endpoint: EndpointConfig,
    /// The stereo matcher, configured.
    pub matcher: StereoMatcher,
    /// How far apart in capture time left and right results may be and still pair.
    pub pair_tolerance: PairTolerance,
    /// `[faces]`: the face stage beside the hot path (off: no face stage). It needs
    /// the frames' pixels, so it runs with the cameras.
    pub faces: FaceConfig,
}

/// Everything a pipeline is made of.
pub struct PipelineParts {
    /// The stereo rig every stage shares (the head at rest).
    pub rig: Rig,
    /// The eyes' stages; `None` for the memory of a split pipeline, whose stereo
    /// percepts come from elsewhere (`--role memory`: [`Pipeline::percepts_inlet`]).
    pub eyes: Option<EyesParts>,
    /// The head's pose stream (the eyes' when they run here).
    pub head: Arc<HeadFeed>,
    /// The decision tables in use (the eyes' when they run here).
    pub models: Arc<ModelBank>,
    /// The situation model; it outlives the stage (the API imagines objects into it).
    pub situation: Arc<Mutex<SituationModel>>,
    /// `[events]`: the event detectors.
    pub events: EventsConfig,
    /// Live (latest wins) or lossless: the memory's off-path stage (the hull) skips
    /// or waits as the eyes' stages do.
    pub flow: FlowMode,
    /// `[shape]`: the hull stage beside the hot path (off: no hull stage).
    pub shape: ShapeConfig,
    /// The store; it outlives the memory stage.
    pub store: Arc<Mutex<Store>>,
    /// How often the store commits.
    pub flush_every: Duration,
    /// `[supervision]`.
    pub restart: RestartPolicy,
    /// The wall-clock instant of session time 0.
    pub session_start: DateTime<Utc>,
}

/// Where the eyes of a split pipeline (`--role eyes`) send each pair's percepts and
/// each face sighting: the link to the memory. Called on the stages' threads; it must
/// not block for long.
pub trait PerceptSink: FaceSink {
    /// Sends one pair's percepts on. A link that is down is no stage failure: the
    /// sink counts and logs what it could not send.
    fn send(&self, percepts: &StereoPercepts);
}

/// The eyes of a split pipeline: their stereo percepts go to a [`PerceptSink`].
struct LinkOutStage {
    sink: Arc<dyn PerceptSink>,
}

impl Stage for LinkOutStage {
    type Input = StereoPercepts;

    fn process(&mut self, _index: usize, input: Tagged<StereoPercepts>) -> Result<(), StageError> {
        self.sink.send(&input.value);
        Ok(())
    }
}

/// A started pipeline.
pub struct Pipeline {
    run: Supervised,
    /// What the API reads of the running pipeline.
    pub view: LiveView,
    /// The decision tables in use (swapped by online training).
    pub models: Arc<ModelBank>,
    /// The situation model the stages update.
    pub situation: Arc<Mutex<SituationModel>>,
    /// The store the memory stage writes.
    pub store: Arc<Mutex<Store>>,
    /// Events from outside the stages (the link's watch) enter the store here.
    recorder: EventRecorder,
    /// Where percepts from another process enter (the memory of a split pipeline).
    percepts: Option<Inlet<StereoPercepts>>,
    flusher: tokio::task::JoinHandle<()>,
}

/// The eyes of a split pipeline (`--role eyes`): cameras to stereo, the percepts to a
/// [`PerceptSink`].
pub struct EyesPipeline {
    run: Supervised,
    /// The eyes' figures (capture, pairing, stages).
    pub view: LiveView,
}

/// A supervisor running stages, and the credits of its cameras.
struct Supervised {
    supervisor: ActorRef<SupervisorMsg>,
    status: watch::Receiver<SupervisorStatus>,
    credits: Vec<Arc<Credits>>,
}

/// The stage names, as they appear in figures and logs.
pub mod names {
    use crate::frame::CameraId;
    /// `camera-left`, `camera-right`.
    pub fn camera(c: CameraId) -> String {
        format!("camera-{c}")
    }
    /// `segmenter-left`, `segmenter-right`.
    pub fn segmenter(c: CameraId) -> String {
        format!("segmenter-{c}")
    }
    /// `objecter-left`, `objecter-right`.
    pub fn objecter(c: CameraId) -> String {
        format!("objecter-{c}")
    }
    /// The stereo matcher.
    pub const STEREO: &str = "stereo";
    /// The situation model.
    pub const SITUATION: &str = "situation";
    /// The objects' voxel models (off the hot path).
    pub const HULL: &str = "hull";
    /// The event detectors and the store.
    pub const MEMORY: &str = "memory";
    /// Capture to stored events: the whole pipeline.
    pub const PIPELINE: &str = "pipeline";
    /// The eyes' percepts handed to the link (`--role eyes`).
    pub const LINK_OUT: &str = "link-out";
}

fn stage_spec<S: Stage>(
    name: String,
    inlets: Inlets<S::Input>,
    stats: Arc<StageStats>,
    factory: StageFactory<S>,
) -> ChildSpec {
    let spawn_stats = Arc::clone(&stats);
    let spawn_name = name.clone();
    ChildSpec {
        name,
        stats,
        ends_run: false,
        spawn: Arc::new(move |sup| {
            let actor = StageActor {
                name: spawn_name.clone(),
                inlets: inlets.clone(),
                factory: Arc::clone(&factory),
                stats: Arc::clone(&spawn_stats),
            };
            Box::pin(async move {
                Actor::spawn_linked(None, actor, (), sup)
                    .await
                    .map(|(r, _)| r.get_cell())
            })
        }),
    }
}

/// The memory's stages (situation model, then event detectors and store) into
/// `children`; the situation stage's input, where stereo percepts go in.
fn memory_children(
    parts: &PipelineParts,
    feed: &LiveFeed,
    view: &mut LiveView,
    stats: &StatsRegistry,
    children: &mut Vec<ChildSpec>,
) -> Inlets<StereoPercepts> {
    let memory_in: Inlets<SituationUpdate> = Inlets::new(1);
    let situation_in: Inlets<StereoPercepts> = Inlets::new(1);
    {
        let (events, store, head, feed, flush_every) = (
            parts.events.clone(),
            Arc::clone(&parts.store),
            Arc::clone(&parts.head),
            feed.clone(),
            parts.flush_every,
        );
        let pipeline_stats = stats.stage(names::PIPELINE);
        let factory: StageFactory<MemoryStage> = Arc::new(move || {
            let detector = EventDetector::new(events.clone())
                .map_err(|e| StageError::new(names::MEMORY, e))?;
            Ok(MemoryStage::new(
                detector,
                Arc::clone(&store),
                Arc::clone(&head),
                feed.clone(),
                Arc::clone(&pipeline_stats),
                flush_every,
            ))
        });
        children.push(stage_spec(
            names::MEMORY.into(),
            memory_in.clone(),
            stats.stage(names::MEMORY),
            factory,
        ));
    }
    // The hull stage carves from the silhouettes the percepts carry (shared with the
    // segmenters in one process, masks over the link): it needs the model's objects.
    let hull_in: Inlets<HullJob> = Inlets::new(1);
    let (shape_book, table_z) = {
        let model = parts.situation.lock().unwrap_or_else(|p| p.into_inner());
        (model.shape_book(), model.table_z())
    };
    view.shapes = Some(Arc::clone(&shape_book));
    if parts.shape.enabled {
        let (config, lossless) = (parts.shape.clone(), parts.flow == FlowMode::Lossless);
        let st = stats.stage(names::HULL);
        let (st2, per_pair, per_carving) = (
            Arc::clone(&st),
            stats.stage(HULL_CARVER),
            stats.stage(HULL_CARVING),
        );
        let factory: StageFactory<HullStage> = Arc::new(move || {
            HullStage::new(
                table_z,
                config.clone(),
                lossless,
                Arc::clone(&shape_book),
                Arc::clone(&st2),
                CarverStats {
                    per_pair: Arc::clone(&per_pair),
                    per_carving: Arc::clone(&per_carving),
                },
            )
        });
        children.push(stage_spec(names::HULL.into(), hull_in.clone(), st, factory));
    }
    {
        let (model, out, shapes) = (
            Arc::clone(&parts.situation),
            memory_in.inlet(0),
            parts.shape.enabled.then(|| hull_in.inlet(0)),
        );
        let factory: StageFactory<SituationStage> = Arc::new(move || {
            Ok(SituationStage::new(
                Arc::clone(&model),
                out.clone(),
                shapes.clone(),
            ))
        });
        children.push(stage_spec(
            names::SITUATION.into(),
            situation_in.clone(),
            stats.stage(names::SITUATION),
            factory,
        ));
    }
    situation_in
}

/// The eyes' stages (stereo, the face stage, then per eye objecter, segmenter and
/// camera) into `children`, the stereo percepts offered to `out` and the face
/// sightings to `faces_out`; the cameras' credits (lossless).
fn eyes_children(
    eyes: &EyesParts,
    out: Inlet<StereoPercepts>,
    faces_out: Arc<dyn FaceSink>,
    feed: &LiveFeed,
    stats: &StatsRegistry,
    children: &mut Vec<ChildSpec>,
) -> Vec<Arc<Credits>> {
    let stereo_in: Inlets<Tracked> = Inlets::new(2);
    {
        let (matcher, tolerance, st, figures, head) = (
            eyes.matcher.clone(),
            eyes.pair_tolerance,
            stats.stage(names::STEREO),
            Arc::clone(&feed.capture),
            Arc::clone(&eyes.head),
        );
        let st2 = Arc::clone(&st);
        let factory: StageFactory<StereoStage> = Arc::new(move || {
            Ok(StereoStage::new(
                matcher.clone(),
                tolerance,
                out.clone(),
                Arc::clone(&st2),
                Arc::clone(&figures),
                Arc::clone(&head),
            ))
        });
        let wake = stereo_in.inlet(0);
        feed.capture.ends.on_end(move |_| wake.wake());
        children.push(stage_spec(
            names::STEREO.into(),
            stereo_in.clone(),
            st,
            factory,
        ));
    }
    let faces_in: Inlets<Frame> = Inlets::new(2);
    if eyes.faces.enabled {
        let (config, lossless, head) = (
            eyes.faces.clone(),
            eyes.flow == FlowMode::Lossless,
            Arc::clone(&eyes.head),
        );
        let (st, worker_st) = (stats.stage(FACES), stats.stage(FACE_DETECTOR));
        let st2 = Arc::clone(&st);
        let factory: StageFactory<FaceStage> = Arc::new(move || {
            FaceStage::new(
                config.clone(),
                lossless,
                Arc::clone(&head),
                Arc::clone(&faces_out),
                Arc::clone(&st2),
                Arc::clone(&worker_st),
            )
        });
        let wake = faces_in.inlet(0);
        feed.capture.ends.on_end(move |_| wake.wake());
        children.push(stage_spec(FACES.into(), faces_in.clone(), st, factory));
    }
    let mut credits = Vec::new();
    for (eye, camera) in CameraId::BOTH.into_iter().enumerate() {
        let objecter_in: Inlets<Segmented> = Inlets::new(1);
        let segmenter_in: Inlets<Frame> = Inlets::new(1);
        {
            let (cfg, endpoint, out, feed) = (
                eyes.objecter.clone(),
                eyes.endpoint.clone(),
                stereo_in.inlet(eye),
                feed.clone(),
            );
            let factory: StageFactory<ObjecterStage> = Arc::new(move || {
                Ok(ObjecterStage::new(
                    camera,
                    cfg.clone(),
                    endpoint.clone(),
                    out.clone(),
                    feed.clone(),
                ))
            });
            children.push(stage_spec(
                names::objecter(camera),
                objecter_in.clone(),
                stats.stage(&names::objecter(camera)),
                factory,
            ));
        }
        {
            let (cfg, models, out) = (
                eyes.segmenter.clone(),
                Arc::clone(&eyes.models),
                objecter_in.inlet(0),
            );
            let factory: StageFactory<SegmentStage> = Arc::new(move || {
                SegmentStage::new(camera, cfg.clone(), Arc::clone(&models), out.clone())
            });
            children.push(stage_spec(
                names::segmenter(camera),
                segmenter_in.clone(),
                stats.stage(&names::segmenter(camera)),
                factory,
            ));
        }
        let camera_credits = (eyes.flow == FlowMode::Lossless).then(|| Credits::new(1));
        credits.extend(camera_credits.clone());
        let cam_stats = stats.stage(&names::camera(camera));
        let mut outputs = vec![segmenter_in.inlet(0)];
        if eyes.faces.enabled {
            outputs.push(faces_in.inlet(eye));
        }
        let open = Arc::clone(&eyes.open_source);
        let spawn_stats = Arc::clone(&cam_stats);
        let figures = Arc::clone(&feed.capture);
        children.push(ChildSpec {
            name: names::camera(camera),
            stats: cam_stats,
            ends_run: true,
            spawn: Arc::new(move |sup| {
                let actor = CameraActor {
                    camera,
                    open: Arc::clone(&open),
                    outputs: outputs.clone(),
                    credits: camera_credits.clone(),
                    stats: Arc::clone(&spawn_stats),
                    figures: Arc::clone(&figures),
                };
                Box::pin(async move {
                    Actor::spawn_linked(None, actor, (), sup)
                        .await
                        .map(|(r, _)| r.get_cell())
                })
            }),
        });
    }
    credits
}

impl Supervised {
    /// Starts `children` under one supervisor.
    async fn start(
        policy: RestartPolicy,
        children: Vec<ChildSpec>,
        status: (
            watch::Sender<SupervisorStatus>,
            watch::Receiver<SupervisorStatus>,
        ),
        credits: Vec<Arc<Credits>>,
    ) -> Result<Supervised, StageError> {
        let supervisor = Supervisor {
            policy,
            children,
            status: status.0,
        };
        let (supervisor, _) = Actor::spawn(None, supervisor, ())
            .await
            .map_err(|e| StageError::new("supervisor", e))?;
        Ok(Supervised {
            supervisor,
            status: status.1,
            credits,
        })
    }

    fn status(&self) -> SupervisorStatus {
        self.status.borrow().clone()
    }

    async fn finished(&self) {
        let mut status = self.status.clone();
        loop {
            let done = status.borrow_and_update().finished.len() >= CameraId::BOTH.len();
            if done && self.credits.iter().all(|c| c.all_returned()) {
                return;
            }
            if !status.borrow().failed.is_empty() {
                return;
            }
            // Credits come back from plain threads, not through the watch: poll briefly.
            let _ = tokio::time::timeout(Duration::from_millis(5), status.changed()).await;
        }
    }

    /// Stops the cameras and drains the stages in data-flow order (see
    /// [`Pipeline::shutdown`]).
    async fn wind_down(&self) {
        for c in &self.credits {
            c.close();
        }
        match ractor::call!(self.supervisor, SupervisorMsg::Wind) {
            Ok(children) => {
                for (name, child) in children {
                    if let Err(e) = child.drain_and_wait(Some(STAGE_DRAIN)).await {
                        tracing::warn!(stage = %name, error = %e, "stage did not drain; stopping it");
                        child.stop(Some("shutdown".into()));
                    }
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "the supervisor did not answer; stopping every stage");
                let _ = self.supervisor.send_message(SupervisorMsg::StopAll);
            }
        }
        self.supervisor
            .stop_and_wait(Some("shutdown".into()), Some(STAGE_DRAIN))
            .await
            .unwrap_or_else(|e| tracing::warn!(error = %e, "the supervisor did not stop"));
    }
}

impl Pipeline {
    /// Wires the stages and starts them under a supervisor: the whole pipeline, or
    /// with `parts.eyes` unset the memory of a split one.
    pub async fn start(parts: PipelineParts) -> Result<Pipeline, StageError> {
        let stats = StatsRegistry::default();
        let (status_tx, status_rx) = watch::channel(SupervisorStatus::default());
        let store_path = parts
            .store
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .read()
            .path()
            .to_path_buf();
        let (feed, mut view) = live_channel(
            stats.clone(),
            status_rx.clone(),
            parts.session_start,
            store_path,
        );
        view.head = Some(Arc::clone(&parts.head));
        let mut children = Vec::new();
        let situation_in = memory_children(&parts, &feed, &mut view, &stats, &mut children);
        let (credits, percepts) = match &parts.eyes {
            Some(eyes) => {
                // In one process the face sightings go straight into the model.
                let faces: Arc<dyn FaceSink> = Arc::clone(&parts.situation) as _;
                let out = situation_in.inlet(0);
                let credits = eyes_children(eyes, out, faces, &feed, &stats, &mut children);
                (credits, None)
            }
            None => (Vec::new(), Some(situation_in.inlet(0))),
        };
        let run = Supervised::start(
            parts.restart.clone(),
            children,
            (status_tx, status_rx),
            credits,
        )
        .await?;
        let flusher = spawn_flusher(Arc::clone(&parts.store), parts.flush_every);
        Ok(Pipeline {
            run,
            view,
            models: parts.models,
            situation: parts.situation,
            recorder: EventRecorder::new(Arc::clone(&parts.store), feed),
            store: parts.store,
            percepts,
            flusher,
        })
    }

    /// Where events made outside the stages are stored and streamed, in id order with
    /// the stages' own.
    pub fn recorder(&self) -> EventRecorder {
        self.recorder.clone()
    }

    /// Where stereo percepts from another process go in: the situation stage's input
    /// (`None` when the eyes run in this pipeline).
    pub fn percepts_inlet(&self) -> Option<Inlet<StereoPercepts>> {
        self.percepts.clone()
    }

    /// The supervisor's report: finished, failed, restarts.
    pub fn status(&self) -> SupervisorStatus {
        self.run.status()
    }

    /// Waits until both cameras' streams are over and everything they delivered went
    /// through (lossless runs; a live run of a looping scenario never ends).
    pub async fn finished(&self) {
        self.run.finished().await
    }

    /// Stops the cameras, lets every stage finish what reached it, then commits the
    /// store. Stages are drained with the data flow: a stage's last output is in its
    /// consumer's input before that consumer is drained, so every event published
    /// before this returns is in the committed store. A stage that takes longer than
    /// [`STAGE_DRAIN`] is stopped where it is.
    pub async fn shutdown(self) -> Result<(), StoreError> {
        self.run.wind_down().await;
        self.flusher.abort();
        let mut store = self.store.lock().unwrap_or_else(|p| p.into_inner());
        store.flush()
    }
}

impl EyesPipeline {
    /// The eyes' stages under a supervisor, each pair's percepts sent to `sink`.
    pub async fn start(
        eyes: EyesParts,
        restart: RestartPolicy,
        session_start: DateTime<Utc>,
        sink: Arc<dyn PerceptSink>,
    ) -> Result<EyesPipeline, StageError> {
        let stats = StatsRegistry::default();
        let (status_tx, status_rx) = watch::channel(SupervisorStatus::default());
        // The eyes keep no store: the view's store path names none.
        let (feed, mut view) = live_channel(
            stats.clone(),
            status_rx.clone(),
            session_start,
            std::path::PathBuf::new(),
        );
        view.head = Some(Arc::clone(&eyes.head));
        let out_in: Inlets<StereoPercepts> = Inlets::new(1);
        let faces: Arc<dyn FaceSink> = Arc::clone(&sink) as _;
        let factory: StageFactory<LinkOutStage> = Arc::new(move || {
            Ok(LinkOutStage {
                sink: Arc::clone(&sink),
            })
        });
        let mut children = vec![stage_spec(
            names::LINK_OUT.into(),
            out_in.clone(),
            stats.stage(names::LINK_OUT),
            factory,
        )];
        let credits = eyes_children(&eyes, out_in.inlet(0), faces, &feed, &stats, &mut children);
        let run = Supervised::start(restart, children, (status_tx, status_rx), credits).await?;
        Ok(EyesPipeline { run, view })
    }

    /// The supervisor's report: finished, failed, restarts.
    pub fn status(&self) -> SupervisorStatus {
        self.run.status()
    }

    /// Stops the cameras and lets every stage finish what reached it (the last
    /// percepts are handed to the sink).
    pub async fn shutdown(self) {
        self.run.wind_down().await
    }
}

/// Commits the store on a timer, so that a quiet pipeline still loses at most one
/// flush interval on a SIGKILL.
fn spawn_flusher(store: Arc<Mutex<Store>>, every: Duration) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(every.max(Duration::from_millis(10)));
        loop {
            tick.tick().await;
            let store = Arc::clone(&store);
            let flushed = tokio::task::spawn_blocking(move || {
                store.lock().unwrap_or_else(|p| p.into_inner()).flush()
            })
            .await;
            if let Ok(Err(e)) = flushed {
                tracing::warn!(error = %e, "store flush failed");
            }
        }
    })
}

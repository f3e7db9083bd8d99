//! Builds the actor pipeline of docs/ARCHITECTURE.md from its parts and starts it
//! under one supervisor: the same actors and code paths for `ripley serve` (live,
//! latest wins) and `ripley simulate` (lossless, as fast as it goes, deterministic).

use super::camera_actor::{CameraActor, SourceFactory};
use super::flow::Credits;
use super::live::{LiveView, live_channel};
use super::pairing::PairTolerance;
use super::stage_shell::{Inlets, Stage, StageActor, StageError, StageFactory};
use super::stages::face::{FACE_DETECTOR, FACES};
use super::stages::{
    FaceStage, HullJob, HullStage, MemoryStage, ObjecterStage, SegmentStage, Segmented,
    SituationStage, StereoStage, Tracked,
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

/// Everything a pipeline is made of.
pub struct PipelineParts {
    /// The stereo rig every stage shares (the head at rest).
    pub rig: Rig,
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
    /// The situation model; it outlives the stage (the API imagines objects into it).
    pub situation: Arc<Mutex<SituationModel>>,
    /// `[events]`: the event detectors.
    pub events: EventsConfig,
    /// `[faces]`: the face stage beside the hot path (off: no face stage).
    pub faces: FaceConfig,
    /// The store; it outlives the memory stage.
    pub store: Arc<Mutex<Store>>,
    /// How often the store commits.
    pub flush_every: Duration,
    /// `[supervision]`.
    pub restart: RestartPolicy,
    /// The wall-clock instant of session time 0.
    pub session_start: DateTime<Utc>,
}

/// A started pipeline.
pub struct Pipeline {
    supervisor: ActorRef<SupervisorMsg>,
    status: watch::Receiver<SupervisorStatus>,
    /// What the API reads of the running pipeline.
    pub view: LiveView,
    /// The decision tables in use (swapped by online training).
    pub models: Arc<ModelBank>,
    /// The situation model the stages update.
    pub situation: Arc<Mutex<SituationModel>>,
    /// The store the memory stage writes.
    pub store: Arc<Mutex<Store>>,
    credits: Vec<Arc<Credits>>,
    flusher: tokio::task::JoinHandle<()>,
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

impl Pipeline {
    /// Wires the stages and starts them under a supervisor.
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

        let memory_in: Inlets<SituationUpdate> = Inlets::new(1);
        let hull_in: Inlets<HullJob> = Inlets::new(1);
        let situation_in: Inlets<StereoPercepts> = Inlets::new(1);
        let stereo_in: Inlets<Tracked> = Inlets::new(2);
        let faces_in: Inlets<Frame> = Inlets::new(2);
        let mut children = Vec::new();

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
        let (shape_book, table_z) = {
            let model = parts.situation.lock().unwrap_or_else(|p| p.into_inner());
            (model.shape_book(), model.table_z())
        };
        view.shapes = Some(Arc::clone(&shape_book));
        {
            let factory: StageFactory<HullStage> =
                Arc::new(move || Ok(HullStage::new(table_z, Arc::clone(&shape_book))));
            children.push(stage_spec(
                names::HULL.into(),
                hull_in.clone(),
                stats.stage(names::HULL),
                factory,
            ));
        }
        {
            let (model, out, shapes) = (
                Arc::clone(&parts.situation),
                memory_in.inlet(0),
                hull_in.inlet(0),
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
        {
            let (matcher, tolerance, out, st, figures, head) = (
                parts.matcher.clone(),
                parts.pair_tolerance,
                situation_in.inlet(0),
                stats.stage(names::STEREO),
                Arc::clone(&feed.capture),
                Arc::clone(&parts.head),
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
        if parts.faces.enabled {
            let (config, lossless, head, model) = (
                parts.faces.clone(),
                parts.flow == FlowMode::Lossless,
                Arc::clone(&parts.head),
                Arc::clone(&parts.situation),
            );
            let (st, worker_st) = (stats.stage(FACES), stats.stage(FACE_DETECTOR));
            let st2 = Arc::clone(&st);
            let factory: StageFactory<FaceStage> = Arc::new(move || {
                FaceStage::new(
                    config.clone(),
                    lossless,
                    Arc::clone(&head),
                    Arc::clone(&model),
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
                    parts.objecter.clone(),
                    parts.endpoint.clone(),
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
                    parts.segmenter.clone(),
                    Arc::clone(&parts.models),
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
            let camera_credits = (parts.flow == FlowMode::Lossless).then(|| Credits::new(1));
            credits.extend(camera_credits.clone());
            let cam_stats = stats.stage(&names::camera(camera));
            let mut outputs = vec![segmenter_in.inlet(0)];
            if parts.faces.enabled {
                outputs.push(faces_in.inlet(eye));
            }
            let open = Arc::clone(&parts.open_source);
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
        let supervisor = Supervisor {
            policy: parts.restart.clone(),
            children,
            status: status_tx,
        };
        let (supervisor, _) = Actor::spawn(None, supervisor, ())
            .await
            .map_err(|e| StageError::new("supervisor", e))?;
        let flusher = spawn_flusher(Arc::clone(&parts.store), parts.flush_every);
        Ok(Pipeline {
            supervisor,
            status: status_rx,
            view,
            models: parts.models,
            situation: parts.situation,
            store: parts.store,
            credits,
            flusher,
        })
    }

    /// The supervisor's report: finished, failed, restarts.
    pub fn status(&self) -> SupervisorStatus {
        self.status.borrow().clone()
    }

    /// Waits until both cameras' streams are over and everything they delivered went
    /// through (lossless runs; a live run of a looping scenario never ends).
    pub async fn finished(&self) {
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

    /// Stops the cameras, lets every stage finish what reached it, then commits the
    /// store. Stages are drained with the data flow: a stage's last output is in its
    /// consumer's input before that consumer is drained, so every event published
    /// before this returns is in the committed store. A stage that takes longer than
    /// [`STAGE_DRAIN`] is stopped where it is.
    pub async fn shutdown(self) -> Result<(), StoreError> {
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
        self.flusher.abort();
        let mut store = self.store.lock().unwrap_or_else(|p| p.into_inner());
        store.flush()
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

//! The pipeline's stages: thin shells that call the plain algorithm modules and pass
//! the results on. Each is a [`Stage`] run by the [`StageActor`](super::stage::StageActor)
//! shell; each is built anew (from what outlives it: models, the situation model, the
//! store) when the supervisor restarts it.

use super::live::{CameraView, LiveFeed};
use super::stage::{Inlet, Stage, StageError, Tagged};
use super::stats::StageStats;
use crate::frame::{CameraId, Frame, SessionTime};
use crate::geometry::Rig;
use crate::memory::detectors::{EventDetector, MonoObservation};
use crate::memory::store::Store;
use crate::situation::config::ObjecterConfig;
use crate::situation::model::{SituationModel, SituationUpdate};
use crate::situation::objecter::Objecter;
use crate::vision::colour_model::ColourClass;
use crate::vision::decision_table::DecisionTable;
use crate::vision::endpoint::{EndpointConfig, hand_ends};
use crate::vision::percept::StereoPercepts;
use crate::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig, refine};
use crate::vision::stereo::{StereoInput, StereoMatcher};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

fn stage_error(stage: &str, e: impl std::fmt::Display) -> StageError {
    StageError {
        stage: stage.to_string(),
        message: e.to_string(),
    }
}

/// The decision tables in use, one per camera and class, swappable while running
/// (online training, seed 7) without a restart.
#[derive(Debug, Default)]
pub struct ModelBank {
    tables: RwLock<HashMap<(CameraId, ColourClass), Arc<DecisionTable>>>,
}

impl ModelBank {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Puts `table` in use for `camera` and `class` from the next frame on.
    pub fn swap(&self, camera: CameraId, class: ColourClass, table: DecisionTable) {
        self.tables
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .insert((camera, class), Arc::new(table));
    }

    pub fn get(&self, camera: CameraId, class: ColourClass) -> Option<Arc<DecisionTable>> {
        self.tables
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(&(camera, class))
            .cloned()
    }

    /// Whether every camera has both classes' tables.
    pub fn complete(&self) -> bool {
        CameraId::BOTH.iter().all(|&c| {
            [ColourClass::Hand, ColourClass::Objects]
                .iter()
                .all(|&k| self.get(c, k).is_some())
        })
    }
}

/// A frame with both classes' segmentations.
pub struct Segmented {
    pub frame: Frame,
    pub hands: Segmentation,
    pub objects: Segmentation,
}

/// Segments each frame with the hand and the object model of its camera.
pub struct SegmentStage {
    pub camera: CameraId,
    segmenter: Segmenter,
    models: Arc<ModelBank>,
    out: Inlet<Segmented>,
}

impl SegmentStage {
    pub fn new(
        camera: CameraId,
        config: SegmenterConfig,
        models: Arc<ModelBank>,
        out: Inlet<Segmented>,
    ) -> Result<Self, StageError> {
        let name = format!("segmenter-{camera}");
        Ok(Self {
            camera,
            segmenter: Segmenter::new(config).map_err(|e| stage_error(&name, e))?,
            models,
            out,
        })
    }
}

impl Stage for SegmentStage {
    type Input = Frame;

    fn process(&mut self, _index: usize, input: Tagged<Frame>) -> Result<(), StageError> {
        let name = || format!("segmenter-{}", self.camera);
        let frame = &input.value;
        let table = |class| {
            self.models.get(self.camera, class).ok_or_else(|| {
                stage_error(
                    &name(),
                    format!(
                        "no {} model loaded for the {} camera",
                        class.as_str(),
                        self.camera
                    ),
                )
            })
        };
        let (hand_table, object_table) = (table(ColourClass::Hand)?, table(ColourClass::Objects)?);
        let mut hands = Segmentation::default();
        let mut objects = Segmentation::default();
        // A frame of the wrong size or format is this frame's problem, not the stage's:
        // it is counted and skipped (the next frame may be fine).
        let outcome = self
            .segmenter
            .segment_into(
                &hand_table,
                frame.width,
                frame.height,
                frame.pixels(),
                &mut hands,
            )
            .and_then(|()| {
                self.segmenter.segment_into(
                    &object_table,
                    frame.width,
                    frame.height,
                    frame.pixels(),
                    &mut objects,
                )
            });
        if let Err(e) = outcome {
            tracing::warn!(camera = %self.camera, seq = frame.seq, error = %e, "frame skipped");
            return Ok(());
        }
        if self.segmenter.config().refine_pixels {
            refine(
                &mut hands,
                &hand_table,
                frame.width,
                frame.height,
                frame.pixels(),
            );
            refine(
                &mut objects,
                &object_table,
                frame.width,
                frame.height,
                frame.pixels(),
            );
        }
        self.out.offer(input.map(|frame| Segmented {
            frame,
            hands,
            objects,
        }));
        Ok(())
    }
}

/// One eye's tracked items, ready for the stereo matcher.
pub struct Tracked {
    pub camera: CameraId,
    pub t: SessionTime,
    pub items: Vec<StereoInput>,
}

/// 2-D region permanence for one camera (seed 2: "objecter"), and each hand
/// region's axis ends (the endpoint needs the region's pixels, which only this eye has).
pub struct ObjecterStage {
    camera: CameraId,
    hands: Objecter,
    objects: Objecter,
    endpoint: EndpointConfig,
    out: Inlet<Tracked>,
    feed: LiveFeed,
}

/// Hand and object track ids share one numbering per camera: hands count from here.
const HAND_TRACK_BASE: u32 = 1 << 20;

impl ObjecterStage {
    pub fn new(
        camera: CameraId,
        config: ObjecterConfig,
        endpoint: EndpointConfig,
        out: Inlet<Tracked>,
        feed: LiveFeed,
    ) -> Self {
        Self {
            camera,
            hands: Objecter::new(config.clone()),
            objects: Objecter::new(config),
            endpoint,
            out,
            feed,
        }
    }
}

impl Stage for ObjecterStage {
    type Input = Segmented;

    fn process(&mut self, _index: usize, input: Tagged<Segmented>) -> Result<(), StageError> {
        let name = format!("objecter-{}", self.camera);
        let s = &input.value;
        let t = s.frame.captured_at;
        let hand_tracks = self
            .hands
            .update(t, &s.hands.regions)
            .map_err(|e| stage_error(&name, e))?;
        let object_tracks = self
            .objects
            .update(t, &s.objects.regions)
            .map_err(|e| stage_error(&name, e))?;
        let mut items = Vec::with_capacity(hand_tracks.len() + object_tracks.len());
        let mut tips = Vec::new();
        // Tracks held while unseen carry a stale region: only what this frame shows is matched.
        for track in hand_tracks.iter().filter(|t| t.seen_now) {
            match hand_ends(
                &s.hands,
                &track.region,
                s.frame.width,
                s.frame.height,
                &self.endpoint,
            ) {
                Ok(ends) => {
                    if let Some(tip) = ends.from_border() {
                        tips.push(tip.tip);
                    }
                    items.push(StereoInput {
                        track: HAND_TRACK_BASE + track.id,
                        region: track.region.clone(),
                        hand: Some(ends),
                        first_seen: track.first_seen,
                    });
                }
                Err(e) => {
                    tracing::debug!(camera = %self.camera, error = %e, "hand region without ends")
                }
            }
        }
        for track in object_tracks.iter().filter(|t| t.seen_now) {
            items.push(StereoInput {
                track: track.id,
                region: track.region.clone(),
                hand: None,
                first_seen: track.first_seen,
            });
        }
        self.feed.publish_view(
            self.camera,
            CameraView {
                frame: s.frame.clone(),
                hand_regions: s.hands.regions.clone(),
                object_regions: s.objects.regions.clone(),
                hand_tips: tips,
            },
        );
        let camera = self.camera;
        self.out.offer(input.map(|_| Tracked { camera, t, items }));
        Ok(())
    }
}

/// Pairs left and right by capture time and matches them (seed 2.3 "stereobjecter").
pub struct StereoStage {
    matcher: StereoMatcher,
    tolerance: f64,
    pending: [Option<Tagged<Tracked>>; 2],
    out: Inlet<StereoPercepts>,
    stats: Arc<StageStats>,
}

impl StereoStage {
    pub fn new(
        matcher: StereoMatcher,
        pair_tolerance: Duration,
        out: Inlet<StereoPercepts>,
        stats: Arc<StageStats>,
    ) -> Self {
        Self {
            matcher,
            tolerance: pair_tolerance.as_secs_f64(),
            pending: [None, None],
            out,
            stats,
        }
    }
}

impl Stage for StereoStage {
    type Input = Tracked;

    fn process(&mut self, _index: usize, input: Tagged<Tracked>) -> Result<(), StageError> {
        let eye = match input.value.camera {
            CameraId::Left => 0,
            CameraId::Right => 1,
        };
        if self.pending[eye].replace(input).is_some() {
            // A newer frame of the same eye before its partner came: the older one is stale.
            self.stats.add_dropped(1);
        }
        let (Some(l), Some(r)) = (&self.pending[0], &self.pending[1]) else {
            return Ok(());
        };
        let (tl, tr) = (l.value.t.0, r.value.t.0);
        if (tl - tr).abs() > self.tolerance {
            // The older side has no partner any more: drop it and wait.
            let older = if tl < tr { 0 } else { 1 };
            self.pending[older] = None;
            self.stats.add_dropped(1);
            return Ok(());
        }
        let (Some(l), Some(r)) = (self.pending[0].take(), self.pending[1].take()) else {
            return Ok(());
        };
        let matcher = &self.matcher;
        let paired = l.join(r, |l, r| matcher.match_pair(l.t, &l.items, &r.items));
        let percepts = paired.transpose().map_err(|e| stage_error("stereo", e))?;
        self.out.offer(percepts);
        Ok(())
    }
}

/// The situation model (seed 2.3–2.4 "visor" + GSM). The model itself outlives the
/// stage (the API imagines objects into it), so a restart keeps what it knew.
pub struct SituationStage {
    model: Arc<Mutex<SituationModel>>,
    out: Inlet<SituationUpdate>,
}

impl SituationStage {
    pub fn new(model: Arc<Mutex<SituationModel>>, out: Inlet<SituationUpdate>) -> Self {
        Self { model, out }
    }
}

impl Stage for SituationStage {
    type Input = StereoPercepts;

    fn process(&mut self, _index: usize, input: Tagged<StereoPercepts>) -> Result<(), StageError> {
        let update = {
            let mut model = self.model.lock().unwrap_or_else(|p| p.into_inner());
            model.update(&input.value)
        };
        match update {
            Ok(update) => {
                self.out.offer(input.fork(update));
                Ok(())
            }
            // A percept the model refuses (bad numbers, time running back) is skipped.
            Err(e) => {
                tracing::warn!(error = %e, "percepts refused by the situation model");
                Ok(())
            }
        }
    }
}

/// Short-term memory (seed 2.4 "stm"): event detectors over moments, the store, and
/// the live feed for the API. The store outlives the stage.
pub struct MemoryStage {
    detector: EventDetector,
    store: Arc<Mutex<Store>>,
    rig: Rig,
    feed: LiveFeed,
    pipeline: Arc<StageStats>,
    last_flush: Instant,
    flush_every: Duration,
}

impl MemoryStage {
    pub fn new(
        detector: EventDetector,
        store: Arc<Mutex<Store>>,
        rig: Rig,
        feed: LiveFeed,
        pipeline: Arc<StageStats>,
        flush_every: Duration,
    ) -> Self {
        Self {
            detector,
            store,
            rig,
            feed,
            pipeline,
            last_flush: Instant::now(),
            flush_every,
        }
    }
}

impl Stage for MemoryStage {
    type Input = SituationUpdate;

    fn process(&mut self, _index: usize, input: Tagged<SituationUpdate>) -> Result<(), StageError> {
        let SituationUpdate { mut moment, mono } = input.value;
        // Every frame of a sighting, not only its first: the seen_by_one_eye detector
        // debounces over `appear_frames` and sends one notice per sighting itself.
        let mono: Vec<MonoObservation> = mono
            .iter()
            .filter_map(|n| {
                MonoObservation::from_sighting(&n.sighting(), &self.rig, Some(n.colour))
            })
            .collect();
        let drafts = self.detector.observe(&mut moment, &mono);
        let events = {
            let mut store = self.store.lock().unwrap_or_else(|p| p.into_inner());
            let events = store
                .append_events(&drafts)
                .map_err(|e| stage_error("memory", e))?;
            store
                .append_moment(&moment)
                .map_err(|e| stage_error("memory", e))?;
            if self.last_flush.elapsed() >= self.flush_every {
                store.flush().map_err(|e| stage_error("memory", e))?;
                self.last_flush = Instant::now();
            }
            events
        };
        for e in &events {
            metrics::counter!("ripley_events_total", "kind" => e.kind.as_str()).increment(1);
        }
        self.feed.publish_events(&events);
        self.feed.publish_moment(moment);
        // Capture to event: the whole pipeline's latency for this pair.
        self.pipeline.record(input.born.elapsed());
        Ok(())
    }
}

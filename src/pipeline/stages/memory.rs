//! The memory stage: event detectors over moments, the store, and the live feed.

use crate::head::HeadFeed;
use crate::memory::detectors::{EventDetector, EventDraft, MonoObservation};
use crate::memory::event::Event;
use crate::memory::store::{Store, StoreError};
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::live::LiveFeed;
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::model::SituationUpdate;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The one way events enter the store: stored, counted and sent to the stream. The
/// stream gets them under the store's lock, so events of two writers (the memory stage,
/// the link's watch) reach subscribers in the order of their ids.
#[derive(Clone)]
pub struct EventRecorder {
    store: Arc<Mutex<Store>>,
    feed: LiveFeed,
}

impl EventRecorder {
    /// Events into `store`, out on `feed`.
    pub fn new(store: Arc<Mutex<Store>>, feed: LiveFeed) -> Self {
        Self { store, feed }
    }

    /// Stores `drafts` and sends them out, then does `after` with the store (the
    /// moment they were detected in); the events that were stored.
    pub fn record(
        &self,
        drafts: &[EventDraft],
        after: impl FnOnce(&mut Store) -> Result<(), StoreError>,
    ) -> Result<Vec<Event>, StoreError> {
        let mut store = self.store.lock().unwrap_or_else(|p| p.into_inner());
        let events = store.append_events(drafts)?;
        for e in &events {
            metrics::counter!("ripley_events_total", "kind" => e.kind.as_str()).increment(1);
        }
        self.feed.publish_events(&events);
        after(&mut store)?;
        Ok(events)
    }
}

/// Short-term memory (seed 2.4 "stm"): event detectors over moments, the store, and
/// the live feed for the API. The store outlives the stage.
pub struct MemoryStage {
    detector: EventDetector,
    recorder: EventRecorder,
    /// The head's mount: the pose that brings a one-eye sighting into both eyes.
    head: Arc<HeadFeed>,
    feed: LiveFeed,
    pipeline: Arc<StageStats>,
    last_flush: Instant,
    flush_every: Duration,
}

impl MemoryStage {
    /// A memory stage over what outlives it (store, feed, figures).
    pub fn new(
        detector: EventDetector,
        store: Arc<Mutex<Store>>,
        head: Arc<HeadFeed>,
        feed: LiveFeed,
        pipeline: Arc<StageStats>,
        flush_every: Duration,
    ) -> Self {
        Self {
            detector,
            recorder: EventRecorder::new(store, feed.clone()),
            head,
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
        let SituationUpdate {
            mut moment,
            mono,
            head,
            rig,
            ..
        } = input.value;
        if head.uncertain {
            // The model did not take this pair in: no moment to detect events over.
            self.pipeline.record(input.born.elapsed());
            return Ok(());
        }
        // Every frame of a sighting, not only its first: the seen_by_one_eye detector
        // debounces over `appear_frames` and sends one notice per sighting itself.
        let mono: Vec<MonoObservation> = mono
            .iter()
            .filter_map(|n| {
                MonoObservation::from_sighting(&n.sighting(), &rig, Some(n.colour)).map(|o| {
                    let turn = self.head.pose_towards(o.position);
                    o.with_turn_head_to(turn)
                })
            })
            .collect();
        let drafts = self.detector.observe(&mut moment, &mono);
        let flush = self.last_flush.elapsed() >= self.flush_every;
        self.recorder
            .record(&drafts, |store| {
                store.append_moment(&moment)?;
                if flush {
                    store.flush()?;
                }
                Ok(())
            })
            .map_err(|e| StageError::new(names::MEMORY, e))?;
        if flush {
            self.last_flush = Instant::now();
        }
        self.feed.publish_moment(moment);
        // Capture to event: the whole pipeline's latency for this pair.
        self.pipeline.record(input.born.elapsed());
        Ok(())
    }
}

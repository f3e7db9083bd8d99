//! The memory stage: event detectors over moments, the store, and the live feed.

use crate::head::HeadFeed;
use crate::memory::detectors::{EventDetector, MonoObservation};
use crate::memory::store::Store;
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::live::LiveFeed;
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::model::SituationUpdate;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Short-term memory (seed 2.4 "stm"): event detectors over moments, the store, and
/// the live feed for the API. The store outlives the stage.
pub struct MemoryStage {
    detector: EventDetector,
    store: Arc<Mutex<Store>>,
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
            store,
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
        let events = {
            let mut store = self.store.lock().unwrap_or_else(|p| p.into_inner());
            let events = store
                .append_events(&drafts)
                .map_err(|e| StageError::new(names::MEMORY, e))?;
            store
                .append_moment(&moment)
                .map_err(|e| StageError::new(names::MEMORY, e))?;
            if self.last_flush.elapsed() >= self.flush_every {
                store
                    .flush()
                    .map_err(|e| StageError::new(names::MEMORY, e))?;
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

//! The objecter stage: 2-D region permanence for one camera, and each hand region's
//! axis ends.

use super::segment::Segmented;
use crate::frame::{CameraId, SessionTime};
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::live::{CameraView, LiveFeed};
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::situation::config::ObjecterConfig;
use crate::situation::objecter::{Objecter, without_hand_fringes, without_object_highlights};
use crate::vision::endpoint::{EndpointConfig, hand_ends};
use crate::vision::segmenter::Segmentation;
use crate::vision::stereo::StereoInput;
use std::sync::Arc;

/// One eye's tracked items, ready for the stereo matcher.
pub struct Tracked {
    /// Which eye.
    pub camera: CameraId,
    /// Capture time of the frame.
    pub t: SessionTime,
    /// The items seen in this frame, in track order.
    pub items: Vec<StereoInput>,
    /// The frame's object segmentation, whose regions the object items' labels name:
    /// the objects' silhouettes (shared, not copied).
    pub objects: Option<Arc<Segmentation>>,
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
    /// An objecter stage for `camera`, offering to `out` and showing each frame on `feed`.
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
        let name = names::objecter(self.camera);
        let s = &input.value;
        let t = s.frame.captured_at;
        let hand_tracks = self
            .hands
            .update(t, &without_object_highlights(&s.hands, &s.objects))
            .map_err(|e| StageError::new(&name, e))?;
        let object_tracks = self
            .objects
            .update(t, &without_hand_fringes(&s.objects, &s.hands))
            .map_err(|e| StageError::new(&name, e))?;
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
        let objects = Some(Arc::clone(&s.objects));
        self.out.offer(input.map(|_| Tracked {
            camera,
            t,
            items,
            objects,
        }));
        Ok(())
    }
}

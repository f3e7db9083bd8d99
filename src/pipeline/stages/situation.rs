//! The situation stage: stereo percepts into the situation model.

use super::hull::HullJob;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::situation::model::{SituationModel, SituationUpdate};
use crate::vision::percept::StereoPercepts;
use std::sync::{Arc, Mutex};

/// The situation model (seed 2.3–2.4 "visor" + GSM). The model itself outlives the
/// stage (the API imagines objects into it), so a restart keeps what it knew.
pub struct SituationStage {
    model: Arc<Mutex<SituationModel>>,
    out: Inlet<SituationUpdate>,
    /// The hull stage's input: the objects' views with their silhouettes (`None`: no
    /// hull stage, `shape.enabled = false`).
    shapes: Option<Inlet<HullJob>>,
}

impl SituationStage {
    /// A situation stage over the shared model, offering to `out` and the objects'
    /// views to `shapes` when there is a hull stage.
    pub fn new(
        model: Arc<Mutex<SituationModel>>,
        out: Inlet<SituationUpdate>,
        shapes: Option<Inlet<HullJob>>,
    ) -> Self {
        Self { model, out, shapes }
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
            Ok(mut update) => {
                // The views hold the segmentations: without a hull they go at once (in a
                // lossless run an offered job nobody takes would keep its credits).
                let views = std::mem::take(&mut update.shape_views);
                if let Some(shapes) = self.shapes.as_ref().filter(|_| !update.head.uncertain) {
                    let job = HullJob {
                        t: update.moment.t,
                        rig: update.rig.clone(),
                        views,
                        present: update.moment.objects.iter().map(|o| o.id).collect(),
                    };
                    shapes.offer(input.fork(job));
                }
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

//! The segmenter stage: each frame segmented with the hand and the object model of its
//! camera, refined to pixel level when configured.

use crate::frame::{CameraId, Frame};
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::vision::colour_model::ColourClass;
use crate::vision::model_bank::ModelBank;
use crate::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig, refine};
use std::sync::Arc;

/// A frame with both classes' segmentations.
pub struct Segmented {
    /// The frame segmented.
    pub frame: Frame,
    /// Its hand regions.
    pub hands: Segmentation,
    /// Its object regions.
    pub objects: Segmentation,
}

/// Segments each frame with the hand and the object model of its camera.
pub struct SegmentStage {
    /// Which eye.
    pub camera: CameraId,
    segmenter: Segmenter,
    models: Arc<ModelBank>,
    out: Inlet<Segmented>,
}

impl SegmentStage {
    /// A segmenter stage for `camera`; refuses a bad segmenter config.
    pub fn new(
        camera: CameraId,
        config: SegmenterConfig,
        models: Arc<ModelBank>,
        out: Inlet<Segmented>,
    ) -> Result<Self, StageError> {
        Ok(Self {
            camera,
            segmenter: Segmenter::new(config)
                .map_err(|e| StageError::new(names::segmenter(camera), e))?,
            models,
            out,
        })
    }
}

impl Stage for SegmentStage {
    type Input = Frame;

    fn process(&mut self, _index: usize, input: Tagged<Frame>) -> Result<(), StageError> {
        let frame = &input.value;
        let table = |class| {
            self.models
                .require(self.camera, class)
                .map_err(|e| StageError::new(names::segmenter(self.camera), e))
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

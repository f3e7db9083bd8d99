//! The segmenter stage: each frame segmented with the hand and the object model of its
//! camera, adapted to the table cloth this eye has learned (`vision::cloth_model`) and
//! refined to pixel level when configured.

use crate::frame::{CameraId, Frame};
use crate::pipeline::assemble::names;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Inlet, Stage, StageError};
use crate::vision::cloth_model::{ClothConfig, ClothModel};
use crate::vision::colour_model::ColourClass;
use crate::vision::decision_table::DecisionTable;
use crate::vision::model_bank::ModelBank;
use crate::vision::segmenter::{Segmentation, Segmenter, SegmenterConfig, refine};
use std::sync::Arc;

/// A frame with both classes' segmentations.
pub struct Segmented {
    /// The frame segmented.
    pub frame: Frame,
    /// Its hand regions.
    pub hands: Segmentation,
    /// Its object regions (shared on to the hull stage as the objects' silhouettes).
    pub objects: Arc<Segmentation>,
}

/// Segments each frame with the hand and the object model of its camera.
pub struct SegmentStage {
    /// Which eye.
    pub camera: CameraId,
    segmenter: Segmenter,
    models: Arc<ModelBank>,
    /// The cloth learned from this eye's frames, one per bins a channel of the tables
    /// in use (usually one); empty when adaptation is off.
    clothes: Vec<ClothModel>,
    /// The last adapted table per class (hand, objects), kept while neither the model's
    /// table nor the cloth changes.
    adapted: [Option<AdaptedTable>; 2],
    out: Inlet<Segmented>,
}

/// A model's table with the cloth made background.
struct AdaptedTable {
    model: Arc<DecisionTable>,
    cloth_generation: u64,
    table: Arc<DecisionTable>,
}

impl SegmentStage {
    /// A segmenter stage for `camera`; refuses a bad segmenter config.
    pub fn new(
        camera: CameraId,
        config: SegmenterConfig,
        models: Arc<ModelBank>,
        out: Inlet<Segmented>,
    ) -> Result<Self, StageError> {
        let name = names::segmenter(camera);
        config
            .cloth
            .validate()
            .map_err(|e| StageError::new(name.clone(), e))?;
        Ok(Self {
            camera,
            segmenter: Segmenter::new(config).map_err(|e| StageError::new(name, e))?,
            models,
            clothes: Vec::new(),
            adapted: [None, None],
            out,
        })
    }

    fn cloth_config(&self) -> &ClothConfig {
        &self.segmenter.config().cloth
    }

    /// Learns this eye's cloth from `frame`, in the bins of each table in use (a
    /// hot-swapped table of other bins starts a cloth of its own).
    fn learn_cloth(
        &mut self,
        frame: &Frame,
        models: &[Arc<DecisionTable>],
    ) -> Result<(), StageError> {
        self.clothes
            .retain(|cloth| models.iter().any(|m| m.bins() == cloth.bins()));
        for model in models {
            if !self.clothes.iter().any(|c| c.bins() == model.bins()) {
                let cloth = ClothModel::new(self.cloth_config().clone(), model.bits())
                    .map_err(|e| StageError::new(names::segmenter(self.camera), e))?;
                self.clothes.push(cloth);
            }
        }
        for cloth in &mut self.clothes {
            cloth.observe(frame.width, frame.pixels());
        }
        Ok(())
    }

    /// The table to segment `class` with: the model's, with this eye's cloth made
    /// background (rebuilt only when the model's table or the cloth changes).
    fn adapted(
        &mut self,
        class: ColourClass,
        model: Arc<DecisionTable>,
    ) -> Result<Arc<DecisionTable>, StageError> {
        let Some(cloth) = self.clothes.iter().find(|c| c.bins() == model.bins()) else {
            return Ok(model);
        };
        let slot = &mut self.adapted[usize::from(class == ColourClass::Objects)];
        if let Some(adapted) = slot
            .as_ref()
            .filter(|a| Arc::ptr_eq(&a.model, &model) && a.cloth_generation == cloth.generation())
        {
            return Ok(Arc::clone(&adapted.table));
        }
        let table = Arc::new(
            cloth
                .adapt(&model)
                .map_err(|e| StageError::new(names::segmenter(self.camera), e))?,
        );
        *slot = Some(AdaptedTable {
            model,
            cloth_generation: cloth.generation(),
            table: Arc::clone(&table),
        });
        Ok(table)
    }
}

impl Stage for SegmentStage {
    type Input = Frame;

    fn process(&mut self, _index: usize, input: Tagged<Frame>) -> Result<(), StageError> {
        let model = |class| {
            self.models
                .require(self.camera, class)
                .map_err(|e| StageError::new(names::segmenter(self.camera), e))
        };
        let (hand_model, object_model) = (model(ColourClass::Hand)?, model(ColourClass::Objects)?);
        let (hand_table, object_table) = if self.cloth_config().enabled {
            // Learnt before segmenting, so the first frame is already adapted.
            self.learn_cloth(
                &input.value,
                &[Arc::clone(&hand_model), Arc::clone(&object_model)],
            )?;
            (
                self.adapted(ColourClass::Hand, hand_model)?,
                self.adapted(ColourClass::Objects, object_model)?,
            )
        } else {
            (hand_model, object_model)
        };
        let frame = &input.value;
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
        let objects = Arc::new(objects);
        self.out.offer(input.map(|frame| Segmented {
            frame,
            hands,
            objects,
        }));
        Ok(())
    }
}

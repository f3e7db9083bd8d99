//! The hull stage: the objects' voxel models carved from their silhouettes, off the
//! hot path (its own actor, at its own rate: `situation::shape::CARVE_INTERVAL_S` per
//! object), into the shape book the situation model's words and the API read.

use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::pipeline::flow::Tagged;
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::situation::moment::ObjectId;
use crate::situation::shape::{ShapeBook, ShapeEstimator, ShapeView};
use crate::units::Meters;
use std::collections::HashSet;
use std::sync::Arc;

/// What one stereo pair gives the hull stage.
pub struct HullJob {
    /// Capture time of the pair.
    pub t: SessionTime,
    /// The rig at the head's pose for the pair.
    pub rig: Rig,
    /// Its views of the model's objects.
    pub views: Vec<ShapeView>,
    /// The objects in the model now: the others' shapes are forgotten.
    pub present: Vec<ObjectId>,
}

/// Carves the objects' hulls and publishes their shapes.
pub struct HullStage {
    estimator: ShapeEstimator,
    book: Arc<ShapeBook>,
}

impl HullStage {
    /// A hull stage for objects on the table plane `table_z`, publishing to `book`.
    pub fn new(table_z: Meters, book: Arc<ShapeBook>) -> Self {
        Self {
            estimator: ShapeEstimator::new(table_z),
            book,
        }
    }
}

impl Stage for HullStage {
    type Input = HullJob;

    fn process(&mut self, _index: usize, input: Tagged<HullJob>) -> Result<(), StageError> {
        let job = &input.value;
        for view in &job.views {
            if let Some(shape) = self.estimator.observe(job.t, &job.rig, view) {
                self.book.publish(view.id, shape);
            }
        }
        let present: HashSet<ObjectId> = job.present.iter().copied().collect();
        self.estimator.retain(|id| present.contains(&id));
        self.book.retain(|id| present.contains(&id));
        Ok(())
    }
}

//! The hull stage: the objects' voxel models carved from their silhouettes, off the
//! hot path, into the shape book the situation model's words and the API read. The
//! actor only hands each pair's views to the carver's own thread
//! ([`off_path`](crate::pipeline::off_path), at a lower priority than the hot path);
//! each object is carved there at most every `shape.carve_interval_s` of capture time.

use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::pipeline::assemble::names::HULL;
use crate::pipeline::flow::Tagged;
use crate::pipeline::off_path::{Handed, OffPathWorker};
use crate::pipeline::stage_shell::{Stage, StageError};
use crate::pipeline::stats::StageStats;
use crate::situation::moment::ObjectId;
use crate::situation::shape::{ShapeBook, ShapeConfig, ShapeEstimator, ShapeView};
use crate::units::Meters;
use std::collections::HashSet;
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::Instant;

/// The carver's figures per stereo pair it takes (most pairs carve nothing: each
/// object's interval has not passed).
pub const HULL_CARVER: &str = "hull-carver";
/// The carver's figures per object view carved: the hull's votes and three solid fits.
pub const HULL_CARVING: &str = "hull-carving";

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

/// Hands the pairs' views to the carver.
pub struct HullStage {
    carver: OffPathWorker<Tagged<HullJob>>,
    stats: Arc<StageStats>,
}

/// The figures the carver's thread keeps.
pub struct CarverStats {
    /// Per pair taken.
    pub per_pair: Arc<StageStats>,
    /// Per object view carved.
    pub per_carving: Arc<StageStats>,
}

impl HullStage {
    /// A hull stage for objects on the table plane `table_z`, carving as `config` says
    /// and publishing to `book`; the intake's skips go to `stats`, the carver's figures
    /// to `carver_stats`. A `lossless` stage waits for a busy carver instead of skipping
    /// the pair.
    pub fn new(
        table_z: Meters,
        config: ShapeConfig,
        lossless: bool,
        book: Arc<ShapeBook>,
        stats: Arc<StageStats>,
        carver_stats: CarverStats,
    ) -> Result<Self, StageError> {
        config.validate().map_err(|e| StageError::new(HULL, e))?;
        let carver = Carver {
            estimator: ShapeEstimator::new(table_z, config),
            book,
            stats: carver_stats,
        };
        let carver = OffPathWorker::spawn(HULL_CARVER, lossless, move |jobs| carver.run(jobs))
            .map_err(|e| StageError::new(HULL, e))?;
        Ok(Self { carver, stats })
    }
}

impl Stage for HullStage {
    type Input = HullJob;

    fn process(&mut self, _index: usize, input: Tagged<HullJob>) -> Result<(), StageError> {
        match self.carver.hand(input) {
            Ok(Handed::Taken) => Ok(()),
            Ok(Handed::Skipped) => {
                self.stats.add_dropped(1);
                Ok(())
            }
            Err(e) => Err(StageError::new(HULL, e)),
        }
    }
}

/// The thread the carving runs on.
struct Carver {
    estimator: ShapeEstimator,
    book: Arc<ShapeBook>,
    stats: CarverStats,
}

impl Carver {
    /// Ends when the intake (the sender) is dropped: stopped or restarted. Dropping each
    /// job here gives the cameras' credits back.
    fn run(mut self, jobs: Receiver<Tagged<HullJob>>) {
        while let Ok(input) = jobs.recv() {
            let started = Instant::now();
            let job = &input.value;
            for view in &job.views {
                let carving = Instant::now();
                if let Some(shape) = self.estimator.observe(job.t, &job.rig, view) {
                    self.stats.per_carving.record(carving.elapsed());
                    self.book.publish(view.id, shape);
                }
            }
            let present: HashSet<ObjectId> = job.present.iter().copied().collect();
            self.estimator.retain(|id| present.contains(&id));
            self.book.retain(|id| present.contains(&id));
            self.stats.per_pair.record(started.elapsed());
        }
    }
}

//! The pipeline's stages: thin shells that call the plain algorithm modules and pass
//! the results on, one file per stage in data-flow order. Each is a
//! [`Stage`](super::stage_shell::Stage) run by the
//! [`StageActor`](super::stage_shell::StageActor) shell; each is built anew (from what
//! outlives it: models, the situation model, the store) when the supervisor restarts it.

pub mod face;
pub mod hull;
mod memory;
mod objecter;
mod segment;
mod situation;
mod stereo;

pub use face::FaceStage;
pub use hull::{CarverStats, HullJob, HullStage};
pub use memory::{EventRecorder, MemoryStage};
pub use objecter::{ObjecterStage, Tracked};
pub use segment::{SegmentStage, Segmented};
pub use situation::SituationStage;
pub use stereo::StereoStage;

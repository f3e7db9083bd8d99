//! The port through which the API reaches into the running pipeline, for what only
//! the pipeline can do: swap a colour model without a restart, and put an imagined
//! object into the situation model. `pipeline::controls` implements these traits over
//! the running stages; the server holds them as trait objects so it never depends on
//! how the pipeline is built.

use crate::frame::CameraId;
use crate::situation::moment::ObjectState;
use crate::vision::decision_table::DecisionTable;

/// A control's refusal, in words for the client.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// The request cannot be carried out as asked (unknown class, words not
    /// understood, no such anchor object): the client can fix it (422).
    #[error("{0}")]
    Rejected(String),
    /// The pipeline could not do it now (stopped, restarting): try again later (503).
    #[error("{0}")]
    Unavailable(String),
}

/// Hot-swaps the colour models of the running segmenters.
pub trait ModelControl: Send + Sync {
    /// The model classes a camera's segmenter runs (`hand`, `objects`, ...).
    fn classes(&self, camera: CameraId) -> Vec<String>;

    /// Replaces the decision table of `class` on `camera`'s segmenter; the next frame
    /// is segmented with it.
    fn swap(&self, camera: CameraId, class: &str, table: DecisionTable)
    -> Result<(), ControlError>;
}

/// Writes to the situation model from outside the senses.
pub trait SceneControl: Send + Sync {
    /// Adds an object described in words ("a small red ball at the left"), flagged as
    /// imagined; a sensed object that matches it later replaces it.
    fn imagine(&self, description: &str) -> Result<ObjectState, ControlError>;
}

//! The running pipeline's side of the API's pipeline port
//! ([`crate::server::pipeline_port`]): hot-swapping colour models (online training,
//! seed 7) and imagining objects into the situation model.

use crate::ask::imagine::parse_imagined;
use crate::ask::memory::InMemory;
use crate::frame::CameraId;
use crate::pipeline::live::LiveView;
use crate::server::pipeline_port::{ControlError, ModelControl, SceneControl};
use crate::situation::model::{ImaginedObject, SituationModel};
use crate::situation::moment::{ColourName, ObjectState};
use crate::vision::colour_model::ColourClass;
use crate::vision::decision_table::DecisionTable;
use crate::vision::model_bank::ModelBank;
use std::sync::{Arc, Mutex};

/// Swaps the tables the segmenters read, from the next frame on.
pub struct BankControl {
    /// The bank the segmenters read.
    pub bank: Arc<ModelBank>,
}

impl ModelControl for BankControl {
    fn classes(&self, _camera: CameraId) -> Vec<String> {
        ColourClass::ALL
            .iter()
            .map(|c| c.as_str().to_string())
            .collect()
    }

    fn swap(
        &self,
        camera: CameraId,
        class: &str,
        table: DecisionTable,
    ) -> Result<(), ControlError> {
        let class: ColourClass = class.parse().map_err(ControlError::Rejected)?;
        self.bank.swap(camera, class, table);
        Ok(())
    }
}

/// Imagines described objects into the live situation model.
pub struct ModelSceneControl {
    /// The model the situation stage updates.
    pub model: Arc<Mutex<SituationModel>>,
    /// The scene now, for placements relative to what is seen.
    pub live: LiveView,
}

impl SceneControl for ModelSceneControl {
    fn imagine(&self, description: &str) -> Result<ObjectState, ControlError> {
        // Relative placements ("left of the green one") resolve against the scene now.
        let now = self.live.moment.borrow().as_ref().clone();
        let parsed = parse_imagined(description, &InMemory::new(now))
            .map_err(|e| ControlError::Rejected(e.to_string()))?;
        let imagined = ImaginedObject {
            colour: parsed.colour.unwrap_or(ColourName::Grey),
            size: parsed.size,
            shape: parsed.shape,
            at: [parsed.position.x, parsed.position.y],
        };
        let mut model = self.model.lock().unwrap_or_else(|p| p.into_inner());
        let id = model
            .imagine(&imagined)
            .map_err(|e| ControlError::Rejected(e.to_string()))?;
        model.moment().object(id).cloned().ok_or_else(|| {
            ControlError::Unavailable("the imagined object is not in the model".into())
        })
    }
}

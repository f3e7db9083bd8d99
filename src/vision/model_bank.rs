//! The decision tables the segmenters read, one per camera and class, swappable while
//! the pipeline runs (online training, seed 7): a swap takes effect from the next frame.

use crate::frame::CameraId;
use crate::vision::colour_model::ColourClass;
use crate::vision::decision_table::DecisionTable;
use std::collections::HashMap;
use std::sync::{Arc, RwLock};

/// A camera has no table for a class (the bank was not filled before the pipeline ran).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("no {} model loaded for the {camera} camera", class.as_str())]
pub struct MissingModel {
    pub camera: CameraId,
    pub class: ColourClass,
}

/// The decision tables in use, one per camera and class.
#[derive(Debug, Default)]
pub struct ModelBank {
    tables: RwLock<HashMap<(CameraId, ColourClass), Arc<DecisionTable>>>,
}

impl ModelBank {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Puts `table` in use for `camera` and `class` from the next frame on.
    pub fn swap(&self, camera: CameraId, class: ColourClass, table: DecisionTable) {
        self.tables
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .insert((camera, class), Arc::new(table));
    }

    pub fn get(&self, camera: CameraId, class: ColourClass) -> Option<Arc<DecisionTable>> {
        self.tables
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(&(camera, class))
            .cloned()
    }

    /// The table in use, or the error naming what is missing.
    pub fn require(
        &self,
        camera: CameraId,
        class: ColourClass,
    ) -> Result<Arc<DecisionTable>, MissingModel> {
        self.get(camera, class)
            .ok_or(MissingModel { camera, class })
    }

    /// Whether every camera has both classes' tables.
    pub fn complete(&self) -> bool {
        CameraId::BOTH
            .iter()
            .all(|&c| ColourClass::ALL.iter().all(|&k| self.get(c, k).is_some()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_camera_and_class_has_its_own_table_and_a_missing_one_is_named() {
        let bank = ModelBank::new();
        let missing = bank
            .require(CameraId::Right, ColourClass::Objects)
            .unwrap_err();
        assert_eq!(
            missing.to_string(),
            "no objects model loaded for the right camera"
        );
        let slots: Vec<(CameraId, ColourClass)> = CameraId::BOTH
            .into_iter()
            .flat_map(|c| ColourClass::ALL.map(|k| (c, k)))
            .collect();
        // A table told apart by its bins: 2, 4, 8, 16.
        for (n, &(camera, class)) in slots.iter().enumerate() {
            assert!(!bank.complete());
            let table = DecisionTable::from_fn(2 << n, |_, _, _| false).unwrap();
            bank.swap(camera, class, table);
        }
        assert!(bank.complete());
        for (n, &(camera, class)) in slots.iter().enumerate() {
            assert_eq!(bank.require(camera, class).unwrap().bins(), 2 << n);
        }
        bank.swap(
            CameraId::Left,
            ColourClass::Hand,
            DecisionTable::from_fn(32, |_, _, _| true).unwrap(),
        );
        assert_eq!(
            bank.require(CameraId::Left, ColourClass::Hand)
                .unwrap()
                .bins(),
            32
        );
    }
}

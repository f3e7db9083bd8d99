//! `[shape]`: the objects' voxel models (the hull stage, off the hot path).

use serde::{Deserialize, Serialize};

/// The finest voxel edge accepted, metres: a 7 cm object's grid is then some 40
/// million voxels, and every view projects each of them into both eyes.
pub const FINEST_VOXEL_M: f64 = 0.001;
/// The coarsest voxel edge accepted, metres (issue 13: "5 mm voxels or finer").
pub const COARSEST_VOXEL_M: f64 = 0.005;

/// `[shape]` in config: the objects' voxel models, carved from both eyes' silhouettes
/// off the hot path (docs/ARCHITECTURE.md "Shapes in 3-D").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShapeConfig {
    /// Build the voxel models at all (off: no hull stage; sizes and shapes come from the
    /// outlines alone).
    pub enabled: bool,
    /// Edge of the hull's voxels, metres (0.001 to 0.005: 5 mm or finer).
    pub voxel_m: f64,
    /// An object's hull is carved at most this often, seconds of capture time (the same
    /// in live and headless runs, so simulations stay deterministic).
    pub carve_interval_s: f64,
    /// Views carved into one standing's hull while the object stays still; after that
    /// its model is final until it moves (each view costs the carving and three solid
    /// fits). 0: no limit, every `carve_interval_s` while it stands.
    pub refine_views: u16,
    /// An object whose centre is this far (horizontally) from where its hull began has
    /// moved: its hull is rebuilt, metres.
    pub rebuild_after_m: f64,
}

impl Default for ShapeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            voxel_m: 0.0025,
            carve_interval_s: 0.25,
            refine_views: 0,
            rebuild_after_m: 0.01,
        }
    }
}

/// A `[shape]` setting out of range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("shape setting {key} = {value}: {why}")]
pub struct ShapeConfigError {
    /// The `[shape]` key.
    pub key: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

impl ShapeConfig {
    /// Refuses settings that would carve too coarse a grid for the 5 mm, one too
    /// fine to carve at all, or never rebuild.
    pub fn validate(&self) -> Result<(), ShapeConfigError> {
        let bad = |key, value: f64, why| Err(ShapeConfigError { key, value, why });
        if !(self.voxel_m.is_finite()
            && (FINEST_VOXEL_M..=COARSEST_VOXEL_M).contains(&self.voxel_m))
        {
            return bad(
                "shape.voxel_m",
                self.voxel_m,
                "must be 0.001 to 0.005 m (5 mm or finer)",
            );
        }
        if !(self.carve_interval_s.is_finite()
            && self.carve_interval_s >= 0.0
            && self.carve_interval_s <= 60.0)
        {
            return bad(
                "shape.carve_interval_s",
                self.carve_interval_s,
                "must be 0 to 60 s",
            );
        }
        if !(self.rebuild_after_m.is_finite()
            && self.rebuild_after_m > 0.0
            && self.rebuild_after_m <= 0.2)
        {
            return bad(
                "shape.rebuild_after_m",
                self.rebuild_after_m,
                "must be in (0, 0.2] m",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_each_bad_setting_names_its_key() {
        assert_eq!(ShapeConfig::default().validate(), Ok(()));
        let cases: [(&str, ShapeConfig); 6] = [
            (
                "shape.voxel_m",
                ShapeConfig {
                    voxel_m: 0.006,
                    ..ShapeConfig::default()
                },
            ),
            (
                "shape.voxel_m",
                ShapeConfig {
                    voxel_m: 0.0005,
                    ..ShapeConfig::default()
                },
            ),
            (
                "shape.voxel_m",
                ShapeConfig {
                    voxel_m: f64::NAN,
                    ..ShapeConfig::default()
                },
            ),
            (
                "shape.carve_interval_s",
                ShapeConfig {
                    carve_interval_s: -0.1,
                    ..ShapeConfig::default()
                },
            ),
            (
                "shape.rebuild_after_m",
                ShapeConfig {
                    rebuild_after_m: 0.0,
                    ..ShapeConfig::default()
                },
            ),
            (
                "shape.rebuild_after_m",
                ShapeConfig {
                    rebuild_after_m: f64::INFINITY,
                    ..ShapeConfig::default()
                },
            ),
        ];
        for (key, config) in cases {
            let error = config.validate().expect_err(key);
            assert_eq!(error.key, key);
            assert!(error.to_string().contains(key), "{error}");
        }
        // The bound itself is accepted.
        let coarsest = ShapeConfig {
            voxel_m: COARSEST_VOXEL_M,
            ..ShapeConfig::default()
        };
        assert_eq!(coarsest.validate(), Ok(()));
    }
}

//! The seed's vision algorithms as plain modules: no actors, no I/O.
//!
//! colour model → decision table (adapted to the learned table cloth) → segmenter (blocks, regions, ellipses) → hand
//! endpoint → stereo matching and triangulation → inclination.

pub mod cloth_model;
pub mod colour_model;
pub mod decision_table;
pub mod endpoint;
pub mod face;
pub mod inclination;
pub mod model_bank;
pub mod percept;
pub mod rectify;
pub mod region;
pub mod roc_plot;
pub mod segmenter;
pub mod skin_baseline;
pub mod stereo;
pub mod training;
pub mod triangulation;
pub mod tuning;

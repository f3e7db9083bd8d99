//! # ripley
//!
//! Stereo eyes and a short-term memory of what a human's hand does to objects, for a
//! table-top conversational robot: a rebuild of the 2006 MIT "Ripley the Robot" hand
//! pipeline (colour-model segmentation, object-level stereo, hand endpoint and depth,
//! situation model, event memory) as a Rust service.
//!
//! Layout (docs/ARCHITECTURE.md has the picture):
//! * [`units`], [`frame`], [`geometry`] — typed quantities, frames, the stereo rig.
//! * [`head`] — the moving head: pan/tilt about a neck, the timeline of pose samples.
//! * [`assignment`] — the gated optimal assignment stereo matching and tracking share.
//! * [`vision`] — colour models, segmenter, hand endpoint, stereo, inclination.
//! * [`camera`] — frame sources: synthetic stereo world, V4L, replay.
//! * [`situation`] — the situation model and its moments.
//! * [`memory`] — event detectors and the event/moment store.
//! * [`ask`] — questions in words and imagined objects: grammar, referents, answers.
//! * [`dashboard`] — the page at `/` and its routes: camera frames and overlays, state, figures.
//! * [`shipped`] — the shipped colour models and demo scenario, and where they are found.

pub mod ask;
pub mod assignment;
pub mod calibration;
pub mod camera;
pub mod config;
pub mod config_loader;
pub mod dashboard;
pub mod dataset;
pub mod evaluation;
pub mod frame;
pub mod geometry;
pub mod head;
pub mod lens;
pub mod memory;
pub mod pipeline;
pub mod runtime;
pub mod server;
pub mod shipped;
pub mod simulation;
pub mod situation;
pub mod units;
pub mod vision;

//! Short-term memory (seed 2.4, "stm"): event detectors over the history of moments,
//! and the store that keeps events and moments.

pub mod detectors;
pub mod event;
pub mod store;

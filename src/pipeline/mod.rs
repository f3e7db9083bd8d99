//! The seed system as supervised actors (ractor on tokio), after the data-flow
//! sketch of docs/ARCHITECTURE.md:
//!
//! camera ─Frame→ segmenter ─regions→ objecter ─tracks→ stereo matcher ─percepts→
//! situation model ─Moment→ memory (event detectors + store) ─Event→ API / streams
//!
//! Algorithms live in plain modules elsewhere; here are only the actor shells
//! ([`stage`]), flow control ([`flow`]), figures ([`stats`]) and supervision.

pub mod assemble;
pub mod camera_actor;
pub mod flow;
pub mod live;
pub mod stage;
pub mod stages;
pub mod stats;
pub mod supervisor;

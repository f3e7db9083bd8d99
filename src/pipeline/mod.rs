//! The seed system as supervised actors (ractor on tokio), after the data-flow
//! sketch of docs/ARCHITECTURE.md:
//!
//! camera ─Frame→ segmenter ─regions→ objecter ─tracks→ stereo matcher ─percepts→
//! situation model ─Moment→ memory (event detectors + store) ─Event→ API / streams
//!
//! Algorithms live in plain modules elsewhere; here are only the actor shells
//! ([`stage_shell`], [`camera_actor`]), the stages they run ([`stages`]), flow control
//! ([`flow`]), supervision ([`supervisor`]), figures ([`stats`]), the live view the API
//! reads ([`live`]), the wiring ([`assemble`]) and the API's controls over the running
//! pipeline ([`controls`]).

#![warn(missing_docs)]

pub mod assemble;
pub mod camera_actor;
pub mod controls;
pub mod flow;
pub mod live;
pub mod off_path;
pub mod pairing;
pub mod stage_shell;
pub mod stages;
pub mod stats;
pub mod supervisor;

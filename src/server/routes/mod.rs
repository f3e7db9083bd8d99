//! The HTTP routes, one file per API area. Every handler is annotated for the
//! OpenAPI document ([`super::openapi`]) and answers errors as [`super::error::ApiError`].

pub mod ask;
pub mod calibration;
pub mod dialogue;
pub mod events;
pub mod head;
pub mod health;
pub mod imagine;
pub mod query;
pub mod scene;
pub mod shape;
pub mod training;
pub mod triggers;

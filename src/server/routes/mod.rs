//! The HTTP routes, one file per API area. Every handler is annotated for the
//! OpenAPI document ([`super::openapi`]) and answers errors as [`super::error::ApiError`].

pub mod ask;
pub mod events;
pub mod health;
pub mod imagine;
pub mod scene;
pub mod training;

//! The OpenAPI document, generated from the handlers' annotations (utoipa), and the
//! JSON Schema of the stream's messages, generated from their types. Both are kept in
//! `api/`; `tests/api_specs.rs` fails when the committed files differ from these
//! (regenerate with `RIPLEY_BLESS=1 cargo test --test api_specs`).

use super::AppState;
use super::routes::{
    ask, calibration, events, head, health, imagine, query, scene, shape, training, triggers,
};
use super::stream;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "ripley",
        description = "Stereo eyes and a short-term memory of what a human's hand does to objects, for a table-top conversational robot. Events stream over the WebSocket /v1/stream (messages: api/stream.schema.json).",
        license(name = "MIT OR Apache-2.0"),
    ),
    modifiers(&BearerAuth),
    tags(
        (name = "health", description = "Liveness, readiness, metrics"),
        (name = "scene", description = "The situation model: now, in the past, imagined"),
        (name = "events", description = "The event memory"),
        (name = "ask", description = "Questions in words or as typed queries; conditional commands"),
        (name = "training", description = "Colour models tuned online"),
        (name = "calibration", description = "The stereo pair calibrated live from board views and swapped in"),
        (name = "stream", description = "Events over WebSocket"),
    )
)]
struct ApiDoc;

/// The bearer scheme: required when the server has a token (always off loopback).
struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        openapi.security = Some(vec![
            utoipa::openapi::security::SecurityRequirement::new("bearer", Vec::<String>::new()),
            utoipa::openapi::security::SecurityRequirement::default(),
        ]);
    }
}

/// Every HTTP route with its OpenAPI description.
pub fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(health::health))
        .routes(routes!(health::ready))
        .routes(routes!(health::metrics))
        .routes(routes!(scene::scene))
        .routes(routes!(scene::objects))
        .routes(routes!(scene::object))
        .routes(routes!(shape::object_shape))
        .routes(routes!(events::events))
        .routes(routes!(events::event))
        .routes(routes!(ask::ask))
        .routes(routes!(query::query))
        .routes(routes!(triggers::list, triggers::arm))
        .routes(routes!(triggers::disarm))
        .routes(routes!(imagine::imagine))
        .routes(routes!(head::get_head, head::put_head))
        .routes(routes!(training::status))
        .routes(routes!(training::sample, training::clear_samples))
        .routes(routes!(training::retrain))
        .routes(routes!(training::roc_png))
        .routes(routes!(calibration::status, calibration::act))
        .routes(routes!(stream::upgrade))
}

/// The OpenAPI document as pretty JSON, as committed in `api/openapi.json`.
pub fn openapi_json() -> String {
    let (_, mut doc) = api_router().split_for_parts();
    doc.info.version = env!("CARGO_PKG_VERSION").to_string();
    let mut text = doc
        .to_pretty_json()
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    text.push('\n');
    text
}

/// The JSON Schema (2020-12) of the stream's messages, as committed in
/// `api/stream.schema.json`: `$defs/ClientMessage` (what a client sends) and
/// `$defs/ServerMessage` (what it receives).
pub fn stream_schema() -> serde_json::Value {
    use utoipa::ToSchema;
    let mut schemas = Vec::new();
    <stream::ClientMessage as ToSchema>::schemas(&mut schemas);
    <stream::ServerMessage as ToSchema>::schemas(&mut schemas);
    let mut defs = serde_json::Map::new();
    for (name, schema) in schemas {
        defs.insert(name, serde_json::to_value(schema).unwrap_or_default());
    }
    for (name, schema) in [
        (
            "ClientMessage",
            <stream::ClientMessage as utoipa::PartialSchema>::schema(),
        ),
        (
            "ServerMessage",
            <stream::ServerMessage as utoipa::PartialSchema>::schema(),
        ),
    ] {
        defs.insert(
            name.to_string(),
            serde_json::to_value(schema).unwrap_or_default(),
        );
    }
    let mut doc = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://ripley.invalid/api/stream.schema.json",
        "title": "ripley /v1/stream messages",
        "description": "A client sends ClientMessage; the server sends ServerMessage. Generated from src/server/stream.rs.",
        "oneOf": [
            {"$ref": "#/$defs/ClientMessage"},
            {"$ref": "#/$defs/ServerMessage"}
        ],
        "$defs": defs,
    });
    rewrite_refs(&mut doc);
    doc
}

/// OpenAPI's `#/components/schemas/X` becomes JSON Schema's `#/$defs/X`.
fn rewrite_refs(value: &mut serde_json::Value) {
    match value {
        serde_json::Value::Object(map) => {
            for (key, v) in map.iter_mut() {
                if key == "$ref"
                    && let serde_json::Value::String(s) = v
                    && let Some(name) = s.strip_prefix("#/components/schemas/")
                {
                    *s = format!("#/$defs/{name}");
                } else {
                    rewrite_refs(v);
                }
            }
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(rewrite_refs),
        _ => {}
    }
}

/// The stream schema as pretty JSON, as committed.
pub fn stream_schema_json() -> String {
    let mut text = serde_json::to_string_pretty(&stream_schema()).unwrap_or_default();
    text.push('\n');
    text
}

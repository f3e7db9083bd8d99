//! The specs in `api/` must not drift from the code: they are generated from it, and
//! these tests fail when the committed files differ. Regenerate with
//! `RIPLEY_BLESS=1 cargo test --test api_specs`.

use ripley::server::openapi::{openapi_json, stream_schema_json};
use std::path::PathBuf;

fn check(relative: &str, generated: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative);
    if std::env::var_os("RIPLEY_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, generated).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or_else(
                || "at the end".to_string(),
                |i| format!("first at line {}", i + 1),
            );
        panic!(
            "{relative} differs from the one the code generates ({line}); \
             regenerate it with `RIPLEY_BLESS=1 cargo test --test api_specs` and commit it"
        );
    }
}

#[test]
fn openapi_json_is_generated_from_the_code() {
    check("api/openapi.json", &openapi_json());
}

#[test]
fn stream_schema_is_generated_from_the_code() {
    check("api/stream.schema.json", &stream_schema_json());
}

#[test]
fn the_openapi_document_lists_every_route() {
    let doc: serde_json::Value = serde_json::from_str(&openapi_json()).unwrap();
    for path in [
        "/v1/health",
        "/v1/ready",
        "/metrics",
        "/v1/scene",
        "/v1/objects",
        "/v1/objects/{id}",
        "/v1/events",
        "/v1/events/{id}",
        "/v1/imagine",
        "/v1/stream",
    ] {
        assert!(doc["paths"][path].is_object(), "{path} is missing");
    }
    assert_eq!(doc["openapi"], "3.1.0");
}

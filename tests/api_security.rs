//! The API under bad input and hostile clients, against a real server over real
//! sockets: every error is JSON (hyper's own replies included), the `Host` header is
//! checked against where the server listens, the bearer scheme is case-insensitive,
//! and a cross-origin page cannot post to it.

mod api_common;

use api_common::{TestServer, read_response};
use reqwest::StatusCode;
use ripley::server::ServerConfig;
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// `{"error": {"code", "message"}}` with both non-empty: (code, message).
fn error_of(body: &Value) -> (String, String) {
    let code = body["error"]["code"].as_str().unwrap_or_default();
    let message = body["error"]["message"].as_str().unwrap_or_default();
    assert!(
        !code.is_empty() && !message.is_empty(),
        "not an error body: {body}"
    );
    (code.to_string(), message.to_string())
}

/// Sends raw bytes on a fresh connection and reads the one reply.
async fn raw(server: &TestServer, request: &[u8]) -> (u16, String, Value) {
    let mut socket = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    // The server may answer and close before it has read everything (a head too large):
    // the reply is what counts.
    let _ = socket.write_all(request).await;
    read_response(&mut socket).await
}

#[tokio::test]
async fn bad_path_parameters_answer_json_naming_the_parameter() {
    let server = TestServer::start(ServerConfig::default()).await;
    let client = reqwest::Client::new();
    for (method, path, parameter) in [
        ("GET", "/v1/events/%ff", "id"),
        ("GET", "/v1/objects/%ff", "id"),
        ("GET", "/v1/cameras/%ff/frame.jpg", "camera"),
        ("GET", "/v1/cameras/%C3%28/overlay", "camera"),
        ("GET", "/v1/training/%ff/skin", "camera"),
        ("GET", "/v1/training/left/%fe/roc.png", "class"),
        ("DELETE", "/v1/training/left/%ff/samples", "class"),
        ("POST", "/v1/training/%ff/skin/samples", "camera"),
        ("POST", "/v1/training/left/%ff/retrain", "class"),
    ] {
        let response = client
            .request(method.parse().unwrap(), format!("{}{path}", server.base))
            .header("content-type", "application/json")
            .body("{}")
            .send()
            .await
            .unwrap();
        assert_eq!(
            response.status(),
            StatusCode::BAD_REQUEST,
            "{method} {path}"
        );
        assert_eq!(
            response.headers()["content-type"],
            "application/json",
            "{method} {path}"
        );
        let body: Value = response.json().await.unwrap();
        let (code, message) = error_of(&body);
        assert_eq!(code, "invalid_parameter", "{method} {path}: {body}");
        assert!(
            message.contains(&format!("'{parameter}'")),
            "{method} {path}: {message}"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn hypers_own_rejections_are_json_too() {
    let server = TestServer::start(ServerConfig::default()).await;
    let many_headers: String = (0..120).map(|i| format!("x-h{i}: v\r\n")).collect();
    let cases: Vec<(&str, Vec<u8>, u16, &str)> = vec![
        (
            "a request line that is not HTTP",
            b"NOT A REQUEST AT ALL\r\n\r\n".to_vec(),
            400,
            "bad_request",
        ),
        (
            "a header line without a colon",
            b"GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\nno colon here\r\n\r\n".to_vec(),
            400,
            "bad_request",
        ),
        (
            "more header fields than hyper takes",
            format!("GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\n{many_headers}\r\n")
                .into_bytes(),
            431,
            "headers_too_large",
        ),
        (
            "a head larger than hyper's buffer",
            format!(
                "GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\nx-big: {}\r\n\r\n",
                "a".repeat(600 * 1024)
            )
            .into_bytes(),
            431,
            "headers_too_large",
        ),
        (
            "a target longer than hyper reads",
            format!(
                "GET /v1/{} HTTP/1.1\r\nhost: 127.0.0.1\r\n\r\n",
                "a".repeat(70_000)
            )
            .into_bytes(),
            414,
            "uri_too_long",
        ),
    ];
    for (what, request, status, code) in cases {
        let (got, head, body) = raw(&server, &request).await;
        assert_eq!(got, status, "{what}: {head}");
        assert!(
            head.contains("content-type: application/json"),
            "{what}: {head}"
        );
        assert_eq!(error_of(&body).0, code, "{what}: {body}");
    }
    // Headers over server.max_header_bytes but within hyper's buffer: the route's own 431.
    let (got, _, body) = raw(
        &server,
        format!(
            "GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\nx-big: {}\r\n\r\n",
            "a".repeat(20 * 1024)
        )
        .as_bytes(),
    )
    .await;
    assert_eq!(got, 431);
    assert!(error_of(&body).1.contains("the limit is 16384"), "{body}");
    // A good request on a kept-alive connection after a good one is untouched.
    let mut socket = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    for _ in 0..2 {
        socket
            .write_all(b"GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\n\r\n")
            .await
            .unwrap();
        let (got, _, body) = read_response(&mut socket).await;
        assert_eq!((got, body["status"].as_str()), (200, Some("ok")));
    }
    let mut rest = Vec::new();
    socket
        .write_all(b"GET /v1/health HTTP/1.1\r\nhost: 127.0.0.1\r\nconnection: close\r\n\r\n")
        .await
        .unwrap();
    socket.read_to_end(&mut rest).await.unwrap();
    assert!(rest.starts_with(b"HTTP/1.1 200 OK"));
    server.stop().await;
}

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
        ("DELETE", "/v1/triggers/%ff", "id"),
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

/// One request on a fresh connection with `host` as its `Host` line (`None`: no line).
async fn with_host(server: &TestServer, version: &str, host: Option<&str>) -> (u16, Value) {
    let host_line = host.map(|h| format!("host: {h}\r\n")).unwrap_or_default();
    let request = format!("GET /v1/health {version}\r\n{host_line}connection: close\r\n\r\n");
    let (status, _, body) = raw(server, request.as_bytes()).await;
    (status, body)
}

#[tokio::test]
async fn only_requests_naming_this_server_are_answered() {
    let server = TestServer::start(ServerConfig {
        allowed_hosts: vec!["ripley.local".into()],
        ..ServerConfig::default()
    })
    .await;
    let port = server.addr.port();
    for host in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
        format!("ripley.local:{port}"),
        "ripley.local".to_string(),
    ] {
        let (status, body) = with_host(&server, "HTTP/1.1", Some(&host)).await;
        assert_eq!((status, &body["status"]), (200, &"ok".into()), "{host}");
    }
    // A page on a rebound name, another port, another machine's address.
    for host in [
        format!("rebind.evil.example:{port}"),
        format!("127.0.0.1:{}", port.wrapping_add(1)),
        format!("192.168.1.7:{port}"),
        "not a host".to_string(),
    ] {
        let (status, body) = with_host(&server, "HTTP/1.1", Some(&host)).await;
        assert_eq!(status, 421, "{host}: {body}");
        let (code, message) = error_of(&body);
        assert_eq!(code, "host_not_allowed");
        assert!(
            message.contains(&host) && message.contains("server.allowed_hosts"),
            "{message}"
        );
    }
    let (status, body) = with_host(&server, "HTTP/1.1", None).await;
    assert_eq!((status, error_of(&body).0.as_str()), (400, "missing_host"));
    let (status, _) = with_host(&server, "HTTP/1.0", None).await;
    assert_eq!(status, 200, "an HTTP/1.0 request without Host");
    // The WebSocket upgrade is checked too.
    let mut request =
        tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(
            server.ws.as_str(),
        )
        .unwrap();
    request.headers_mut().insert(
        "host",
        format!("rebind.evil.example:{port}").parse().unwrap(),
    );
    match tokio_tungstenite::connect_async(request).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 421)
        }
        other => panic!("a rebound upgrade was not refused: {other:?}"),
    }
    server.stop().await;
}

#[tokio::test]
async fn bad_allowed_hosts_are_refused_at_start() {
    let config = ServerConfig {
        allowed_hosts: vec!["http://ripley.local".into()],
        ..ServerConfig::default()
    };
    let message = config.validate().unwrap_err().to_string();
    assert!(
        message.contains("server.allowed_hosts") && message.contains("http://ripley.local"),
        "{message}"
    );
}

#[tokio::test]
async fn the_bearer_scheme_is_case_insensitive() {
    let server = TestServer::start(ServerConfig {
        token: Some("s3cret".into()),
        ..ServerConfig::default()
    })
    .await;
    let client = reqwest::Client::new();
    let url = format!("{}/v1/health", server.base);
    for (authorization, status) in [
        ("Bearer s3cret", 200),
        ("bearer s3cret", 200),
        ("BEARER s3cret", 200),
        ("bEaReR    s3cret", 200),
        ("Bearer s3cre", 401),
        ("Bearer s3cret s3cret", 401),
        ("Basic czNjcmV0", 401),
        ("s3cret", 401),
    ] {
        let response = client
            .get(&url)
            .header("authorization", authorization)
            .send()
            .await
            .unwrap();
        assert_eq!(response.status().as_u16(), status, "{authorization}");
        if status == 401 {
            let body: Value = response.json().await.unwrap();
            assert_eq!(error_of(&body).0, "unauthorized", "{authorization}");
        }
    }
    server.stop().await;
}

#[tokio::test]
async fn a_cross_origin_page_cannot_post_or_read() {
    let server = TestServer::start(ServerConfig {
        cors_origins: vec!["https://console.example".into()],
        ..ServerConfig::default()
    })
    .await;
    let client = reqwest::Client::new();
    // A form or fetch without preflight can only send text/plain, form or multipart
    // bodies: every POST takes JSON alone, so it is refused before it does anything.
    for (path, kind) in [
        ("/v1/imagine", "text/plain"),
        ("/v1/ask", "application/x-www-form-urlencoded"),
        (
            "/v1/training/left/skin/retrain",
            "multipart/form-data; boundary=x",
        ),
        ("/v1/training/left/skin/samples", "text/plain"),
    ] {
        let response = client
            .post(format!("{}{path}", server.base))
            .header("origin", "https://evil.example")
            .header("content-type", kind)
            .body(r#"{"question": "what did I touch"}"#)
            .send()
            .await
            .unwrap();
        assert_eq!(
            response.status(),
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "{path}"
        );
        assert!(
            response
                .headers()
                .get("access-control-allow-origin")
                .is_none(),
            "{path}"
        );
    }
    // The preflight a JSON POST needs is granted to the configured origin only.
    for (origin, granted) in [
        ("https://console.example", true),
        ("https://evil.example", false),
    ] {
        let response = client
            .request(reqwest::Method::OPTIONS, format!("{}/v1/ask", server.base))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "content-type")
            .send()
            .await
            .unwrap();
        let allowed = response
            .headers()
            .get("access-control-allow-origin")
            .map(|v| v.to_str().unwrap().to_string());
        assert_eq!(
            allowed.as_deref() == Some(origin),
            granted,
            "{origin}: {allowed:?}"
        );
    }
    server.stop().await;
}

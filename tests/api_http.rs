//! The HTTP API against a real server on an ephemeral port, with a real client; every
//! JSON response is checked against `api/openapi.json`.

mod api_common;
mod common;

use api_common::{TestServer, check_response, read_response};
use common::failing_checks;
use reqwest::StatusCode;
use ripley::server::ServerConfig;
use serde_json::{Value, json};

async fn get(server: &TestServer, path: &str) -> (StatusCode, Value) {
    let response = reqwest::get(format!("{}{path}", server.base))
        .await
        .unwrap();
    let status = response.status();
    let body = response.json::<Value>().await.unwrap();
    (status, body)
}

/// GETs `path` and checks the body against `template`'s documented response.
async fn get_checked(server: &TestServer, template: &str, path: &str) -> (StatusCode, Value) {
    let (status, body) = get(server, path).await;
    check_response("get", template, status.as_u16(), &body);
    (status, body)
}

fn code(body: &Value) -> &str {
    body["error"]["code"].as_str().unwrap_or("")
}

#[tokio::test]
async fn health_is_up_and_ready_says_why_not() {
    let server = TestServer::start(ServerConfig::default()).await;
    let (status, body) = get_checked(&server, "/v1/health", "/v1/health").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["status"], "ok");
    assert_eq!(body["session_start"], "2026-05-01T10:00:00.000Z");
    let (status, body) = get_checked(&server, "/v1/ready", "/v1/ready").await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(body["ready"], false);
    let failing = failing_checks(&body);
    assert_eq!(
        failing,
        ["camera_left", "camera_right", "percepts", "models"]
    );
    server.stop().await;
}

#[tokio::test]
async fn events_filter_and_page_in_a_stable_order() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let stored = server.generate(60);
    // Every event, three pages of 25, 25, 10: the same ids in the same order.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let path = match &cursor {
            Some(c) => format!("/v1/events?limit=25&cursor={c}"),
            None => "/v1/events?limit=25".to_string(),
        };
        let (status, body) = get_checked(&server, "/v1/events", &path).await;
        assert_eq!(status, StatusCode::OK);
        for e in body["events"].as_array().unwrap() {
            seen.push(e["id"].as_str().unwrap().to_string());
        }
        match body["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
    }
    let expected: Vec<String> = stored.iter().map(|e| e.id.to_string()).collect();
    assert_eq!(seen, expected);

    // Kinds and an object by id, newest first.
    let (_, body) = get_checked(
        &server,
        "/v1/events",
        "/v1/events?kind=touch_start,pick_up&object=obj-2&order=desc",
    )
    .await;
    let got: Vec<(String, String)> = body["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_string(),
                e["object"]["id"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let mut want: Vec<(String, String)> = stored
        .iter()
        .filter(|e| matches!(e.kind.as_str(), "touch_start" | "pick_up"))
        .filter(|e| e.object.as_ref().is_some_and(|o| o.id == "obj-2"))
        .map(|e| (e.kind.to_string(), "obj-2".to_string()))
        .collect();
    want.reverse();
    assert!(!want.is_empty());
    assert_eq!(got, want);

    // An object by description, and a time range in RFC 3339 and in session seconds.
    let (status, body) = get_checked(
        &server,
        "/v1/events",
        "/v1/events?object=the%20small%20green%20ball&kind=touch_start&since=2026-05-01T10:00:00Z&until=5",
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let events = body["events"].as_array().unwrap();
    assert_eq!(events.len(), 1, "{body}");
    assert_eq!(events[0]["object"]["color"], "green");
    assert_eq!(events[0]["time"], "2026-05-01T10:00:01.000Z");
    server.stop().await;
}

#[tokio::test]
async fn bad_event_queries_get_clear_4xx() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(5);
    for (path, status, want_code, needle) in [
        ("/v1/events?limit=0", 422, "bad_limit", "got 0"),
        ("/v1/events?limit=100000", 422, "bad_limit", "got 100000"),
        ("/v1/events?limit=-1", 400, "invalid_parameter", "limit"),
        ("/v1/events?limit=many", 400, "invalid_parameter", "limit"),
        (
            "/v1/events?kind=jumped",
            400,
            "invalid_parameter",
            "'jumped'",
        ),
        (
            "/v1/events?since=yesterday",
            400,
            "invalid_parameter",
            "since",
        ),
        ("/v1/events?until=NaN", 400, "invalid_parameter", "until"),
        (
            "/v1/events?since=10&until=2",
            422,
            "bad_time_range",
            "after until",
        ),
        ("/v1/events?cursor=42", 400, "invalid_parameter", "ev-N"),
        (
            "/v1/events?cursor=ev-99999999999999999999",
            400,
            "invalid_parameter",
            "ev-N",
        ),
        (
            "/v1/events?colour=green",
            400,
            "invalid_parameter",
            "colour",
        ),
        (
            "/v1/events?object=the%20shiny%20one",
            422,
            "bad_description",
            "'shiny'",
        ),
        ("/v1/events?object=purple", 404, "not_found", "purple"),
        ("/v1/events/ev-999", 404, "not_found", "ev-999"),
        ("/v1/events/17", 400, "invalid_parameter", "ev-N"),
    ] {
        let template = if path.starts_with("/v1/events/") {
            "/v1/events/{id}"
        } else {
            "/v1/events"
        };
        let (got, body) = get_checked(&server, template, path).await;
        assert_eq!(got.as_u16(), status, "{path}: {body}");
        assert_eq!(code(&body), want_code, "{path}: {body}");
        let message = body["error"]["message"].as_str().unwrap();
        assert!(
            message.contains(needle),
            "{path}: '{message}' lacks '{needle}'"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn an_ambiguous_description_lists_the_candidates() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(3);
    // Two of the three demo objects are not balls: "the one" fits... only a shape
    // shared by none; colour words pick one; a size shared by none finds nothing.
    let mut m = ripley::server::demo::moment(1.0);
    let mut twin = m.objects[0].clone();
    twin.id = ripley::situation::moment::ObjectId(9);
    m.objects.push(twin);
    server.feed.publish_moment(m);
    let (status, body) = get_checked(&server, "/v1/events", "/v1/events?object=green").await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert_eq!(code(&body), "ambiguous");
    let message = body["error"]["message"].as_str().unwrap();
    assert!(
        message.contains("obj-1") && message.contains("obj-9"),
        "{message}"
    );
    server.stop().await;
}

#[tokio::test]
async fn the_scene_now_and_as_it_was() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    let (status, body) = get_checked(&server, "/v1/scene", "/v1/scene?at=3").await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");
    server.generate(12);
    let (status, now) = get_checked(&server, "/v1/scene", "/v1/scene").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(now["source"], "live");
    assert_eq!(now["objects"].as_array().unwrap().len(), 3);
    assert_eq!(now["hands"][0]["id"], "hand-1");
    // At 1.2 s the hand touched obj-1 (the third step), as stored then.
    let (status, then) =
        get_checked(&server, "/v1/scene", "/v1/scene?at=2026-05-01T10:00:01.2Z").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(then["source"], "history");
    assert_eq!(then["t_s"], 1.0);
    assert_eq!(then["hands"][0]["touching"], json!(["obj-1"]));
    let (status, body) = get_checked(&server, "/v1/scene", "/v1/scene?at=noon").await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("at:")
    );

    let (status, objects) = get_checked(&server, "/v1/objects", "/v1/objects").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(objects["objects"][1]["colour"], "blue");
    let (status, one) = get_checked(&server, "/v1/objects/{id}", "/v1/objects/obj-3").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(one["shape"], "cylinder");
    let (status, _) = get_checked(&server, "/v1/objects/{id}", "/v1/objects/obj-7").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, _) = get_checked(&server, "/v1/objects/{id}", "/v1/objects/green").await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    server.stop().await;
}

#[tokio::test]
async fn bad_bodies_get_clear_4xx_and_no_route_is_json() {
    let server = TestServer::start(ServerConfig {
        max_body_bytes: 1024,
        ..ServerConfig::default()
    })
    .await;
    let client = reqwest::Client::new();
    let url = format!("{}/v1/imagine", server.base);
    for (body, content_type, status, want_code) in [
        (
            "{\"description\": ",
            "application/json",
            400,
            "malformed_json",
        ),
        (
            "{\"description\": \"a red ball\", \"colour\": 1}",
            "application/json",
            422,
            "invalid_body",
        ),
        (
            "{\"description\": 7}",
            "application/json",
            422,
            "invalid_body",
        ),
        ("{}", "application/json", 422, "invalid_body"),
        (
            "description=a red ball",
            "text/plain",
            415,
            "unsupported_media_type",
        ),
        (
            "{\"description\": \"   \"}",
            "application/json",
            422,
            "empty_description",
        ),
        (
            "{\"description\": \"a red ball\"}",
            "application/json",
            503,
            "no_situation_model",
        ),
    ] {
        let response = client
            .post(&url)
            .header("content-type", content_type)
            .body(body)
            .send()
            .await
            .unwrap();
        let got = response.status().as_u16();
        let json: Value = response.json().await.unwrap();
        check_response("post", "/v1/imagine", got, &json);
        assert_eq!((got, code(&json)), (status, want_code), "{body}: {json}");
    }
    let big = format!("{{\"description\": \"{}\"}}", "a".repeat(4096));
    let response = client
        .post(&url)
        .header("content-type", "application/json")
        .body(big)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::PAYLOAD_TOO_LARGE);
    let json: Value = response.json().await.unwrap();
    assert_eq!(code(&json), "body_too_large");

    let (status, body) = get(&server, "/v2/everything").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(code(&body), "not_found");
    let response = client
        .delete(format!("{}/v1/events", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::METHOD_NOT_ALLOWED);
    let json: Value = response.json().await.unwrap();
    assert_eq!(code(&json), "method_not_allowed");
    let response = client
        .get(format!("{}/v1/health", server.base))
        .header("x-padding", "p".repeat(20_000))
        .send()
        .await
        .unwrap();
    assert_eq!(
        response.status(),
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE
    );
    server.stop().await;
}

#[tokio::test]
async fn a_token_guards_every_route() {
    let server = TestServer::start(ServerConfig {
        token: Some("s3cret".into()),
        ..ServerConfig::default()
    })
    .await;
    let client = reqwest::Client::new();
    for path in [
        "/v1/health",
        "/v1/events",
        "/v1/scene",
        "/metrics",
        "/v1/stream",
    ] {
        let url = format!("{}{path}", server.base);
        let response = client.get(&url).send().await.unwrap();
        assert_eq!(response.status(), StatusCode::UNAUTHORIZED, "{path}");
        assert_eq!(response.headers()["www-authenticate"], "Bearer");
        let json: Value = response.json().await.unwrap();
        assert_eq!(code(&json), "unauthorized");
        let wrong = client.get(&url).bearer_auth("guess").send().await.unwrap();
        assert_eq!(wrong.status(), StatusCode::UNAUTHORIZED, "{path}");
    }
    let ok = client
        .get(format!("{}/v1/health", server.base))
        .bearer_auth("s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(ok.status(), StatusCode::OK);
    // The WebSocket needs it too.
    let mut request =
        tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(
            server.ws.as_str(),
        )
        .unwrap();
    assert!(
        tokio_tungstenite::connect_async(request.clone())
            .await
            .is_err()
    );
    request
        .headers_mut()
        .insert("authorization", "Bearer s3cret".parse().unwrap());
    assert!(tokio_tungstenite::connect_async(request).await.is_ok());
    server.stop().await;
}

#[tokio::test]
async fn serving_off_loopback_without_a_token_is_refused() {
    // Bound on every interface, but nothing is sent to it: serve refuses at once.
    let listener = tokio::net::TcpListener::bind("0.0.0.0:0").await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let start = chrono::Utc::now();
    let store = ripley::memory::store::Store::open(
        ripley::memory::store::StoreConfig {
            data_dir: dir.path().to_path_buf(),
            ..Default::default()
        },
        start,
    )
    .unwrap();
    let (_status, status_rx) = tokio::sync::watch::channel(Default::default());
    let (_feed, view) = ripley::pipeline::live::live_channel(
        Default::default(),
        status_rx,
        start,
        store.read().path().to_path_buf(),
    );
    let state =
        ripley::server::AppState::open(ServerConfig::default(), view, Default::default()).unwrap();
    let refused = ripley::server::serve(listener, state, async {}).await;
    let message = refused.unwrap_err().to_string();
    assert!(message.contains("without a bearer token"), "{message}");
}

#[tokio::test]
async fn metrics_show_events_by_kind_and_subscribers() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(16);
    let (_ws, _) = tokio_tungstenite::connect_async(server.ws.as_str())
        .await
        .unwrap();
    let response = reqwest::get(format!("{}/metrics", server.base))
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert!(
        response.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain")
    );
    let text = response.text().await.unwrap();
    // 16 events = two rounds of the eight steps: two touch_starts.
    assert!(
        text.contains("ripley_events_stored{kind=\"touch_start\"} 2\n"),
        "{text}"
    );
    assert!(
        text.contains("ripley_events_stored{kind=\"appeared\"} 0\n"),
        "{text}"
    );
    assert!(text.contains("ripley_stream_subscribers 1\n"), "{text}");
    server.stop().await;
}

#[tokio::test]
async fn ask_answers_from_the_store_and_says_what_it_did_not_understand() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    // Two rounds over the three objects: the green ball is touched at 1.0 s and 13.0 s.
    let stored = server.generate(48);
    let client = reqwest::Client::new();
    let url = format!("{}/v1/ask", server.base);
    let response = client
        .post(&url)
        .json(&json!({"question": "when did my hand touch the green one"}))
        .send()
        .await
        .unwrap();
    let status = response.status();
    let reply: Value = response.json().await.unwrap();
    check_response("post", "/v1/ask", status.as_u16(), &reply);
    assert_eq!(status, StatusCode::OK, "{reply}");
    let green_touches: Vec<&ripley::memory::event::Event> = stored
        .iter()
        .filter(|e| {
            e.kind.as_str() == "touch_start"
                && e.object.as_ref().and_then(|o| o.color.as_deref()) == Some("green")
        })
        .collect();
    let matched: Vec<&Value> = reply["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| &m["event"])
        .collect();
    assert_eq!(matched.len(), green_touches.len(), "{reply}");
    for (got, want) in matched.iter().zip(&green_touches) {
        assert_eq!(got["id"], want.id.to_string(), "{reply}");
        assert!((got["t_s"].as_f64().unwrap() - want.t_s).abs() < 0.2);
    }
    assert!(reply["answer"].as_str().unwrap().len() > 10, "{reply}");
    assert!(reply["confidence"].as_f64().unwrap() > 0.0);

    for (question, want_code) in [
        ("colorless green ideas sleep furiously", "not_understood"),
        ("   ", "empty_question"),
    ] {
        let response = client
            .post(&url)
            .json(&json!({"question": question}))
            .send()
            .await
            .unwrap();
        let status = response.status();
        let body: Value = response.json().await.unwrap();
        check_response("post", "/v1/ask", status.as_u16(), &body);
        assert_eq!(
            status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{question}: {body}"
        );
        assert_eq!(code(&body), want_code, "{body}");
    }
    server.stop().await;
}

/// `{"error": {"code", "message"}}` with both non-empty; returns the code.
fn error_code(body: &Value) -> String {
    let code = body["error"]["code"].as_str().unwrap_or_default();
    let message = body["error"]["message"].as_str().unwrap_or_default();
    assert!(
        !code.is_empty() && !message.is_empty(),
        "not an error body: {body}"
    );
    code.to_string()
}

#[tokio::test]
async fn every_error_the_server_gives_is_json_with_a_code_and_a_message() {
    use tokio::io::AsyncWriteExt;
    let server = TestServer::start(ServerConfig {
        max_body_bytes: 1024,
        request_timeout_ms: 300,
        ..ServerConfig::default()
    })
    .await;
    // 408: a body promised and never sent.
    let mut socket = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    socket
        .write_all(
            b"POST /v1/ask HTTP/1.1\r\nhost: 127.0.0.1\r\ncontent-type: application/json\r\n\
              content-length: 100\r\n\r\n{\"question\": ",
        )
        .await
        .unwrap();
    let began = std::time::Instant::now();
    let (status, _, body) = read_response(&mut socket).await;
    assert_eq!(
        (status, error_code(&body).as_str()),
        (408, "timeout"),
        "{body}"
    );
    assert!(began.elapsed() >= std::time::Duration::from_millis(250));
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("300 ms")
    );
    // The others, on /v1/ask: each status with its JSON body, over a real socket.
    let client = reqwest::Client::new();
    let ask = format!("{}/v1/ask", server.base);
    let big = format!("{{\"question\": \"{}\"}}", "a".repeat(4096));
    for (method, url, body, status, want) in [
        ("POST", ask.as_str(), big.as_str(), 413, "body_too_large"),
        (
            "POST",
            ask.as_str(),
            "{\"question\": ",
            400,
            "malformed_json",
        ),
        (
            "POST",
            ask.as_str(),
            "{\"question\": 7}",
            422,
            "invalid_body",
        ),
        (
            "POST",
            ask.as_str(),
            "{\"question\": \"x\", \"loud\": true}",
            422,
            "invalid_body",
        ),
        (
            "POST",
            ask.as_str(),
            "{\"question\": \"zorp blat\"}",
            422,
            "not_understood",
        ),
        ("GET", ask.as_str(), "", 405, "method_not_allowed"),
        (
            "PUT",
            &format!("{}/v1/scene", server.base),
            "",
            405,
            "method_not_allowed",
        ),
        (
            "GET",
            &format!("{}/v1/nothing/here", server.base),
            "",
            404,
            "not_found",
        ),
        (
            "GET",
            &format!("{}/v1/events?limit=zero", server.base),
            "",
            400,
            "invalid_parameter",
        ),
    ] {
        let response = client
            .request(method.parse().unwrap(), url)
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .unwrap();
        let got = response.status().as_u16();
        let json: Value = response
            .json()
            .await
            .unwrap_or_else(|e| panic!("{method} {url}: not JSON: {e}"));
        assert_eq!(
            (got, error_code(&json)),
            (status, want.to_string()),
            "{method} {url} {body:.40}"
        );
    }
    server.stop().await;
}

//! The dialogue over a real server and real sockets: `POST /v1/query` (the typed
//! query), `POST /v1/ask` parsing into the same query and echoing it, conversations
//! carrying "it", the 422 that names a word, and `/v1/triggers` with the trigger
//! message on `/v1/stream`. Replies are checked against `api/openapi.json`.
//!
//! The store holds the demo session (`server::demo`): per object in turn (green ball,
//! blue box, red cylinder), a pointing, a touch, a pick-up and a put-down.

mod api_common;

use api_common::{TestServer, check_response, check_server_message};
use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use ripley::server::ServerConfig;
use serde_json::{Value, json};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

async fn post(server: &TestServer, path: &str, body: Value) -> (StatusCode, Value) {
    let response = reqwest::Client::new()
        .post(format!("{}{path}", server.base))
        .json(&body)
        .send()
        .await
        .unwrap();
    let status = response.status();
    let body: Value = response.json().await.unwrap();
    check_response("post", path, status.as_u16(), &body);
    (status, body)
}

#[tokio::test]
async fn ask_is_the_typed_query_in_words() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    // Green: pointed at 0.0, touched 1.0, picked up 1.5, put down 2.5; blue from 4.0.
    server.generate(16);
    let typed = json!({"query": {
        "ask": "yes_no",
        "event": {"actor": "hand", "action": "pick_up", "target": {"colour": "green"}}
    }});
    let (status, by_query) = post(&server, "/v1/query", typed).await;
    assert_eq!(status, StatusCode::OK, "{by_query}");
    assert_eq!(by_query["value"], json!({"kind": "yes_no", "yes": true}));
    assert_eq!(by_query["matches"][0]["event"]["kind"], "pick_up");

    let (status, by_words) = post(
        &server,
        "/v1/ask",
        json!({"question": "Did you see me grab the green one?"}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{by_words}");
    assert_eq!(by_words["value"], by_query["value"]);
    assert_eq!(by_words["matches"], by_query["matches"]);
    // The echoed query, sent back as JSON, is answered the same.
    let echoed = by_words["understood"]["query"].clone();
    assert_eq!(echoed["ask"], "yes_no");
    let (_, again) = post(&server, "/v1/query", json!({"query": echoed})).await;
    assert_eq!(again["value"], by_words["value"]);
    assert_eq!(again["answer"], by_words["answer"]);

    // A denial rests on the memory having been searched: no event, a "no", and the
    // object it is about.
    let (_, no) = post(
        &server,
        "/v1/ask",
        json!({"question": "did I pick up the red cylinder"}),
    )
    .await;
    assert_eq!(no["value"], json!({"kind": "yes_no", "yes": false}));
    let matches = no["matches"].as_array().unwrap();
    assert_eq!(matches.len(), 1, "{matches:?}");
    assert!(matches[0]["object"].is_object(), "{matches:?}");
    assert!(matches[0]["event"].is_null(), "{matches:?}");
    server.stop().await;
}

#[tokio::test]
async fn a_conversation_carries_its_referent() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(16);
    let (_, first) = post(
        &server,
        "/v1/ask",
        json!({"question": "where is the blue box", "conversation": "table-1"}),
    )
    .await;
    assert_eq!(first["conversation"], "table-1");
    assert_eq!(first["value"]["object"], "obj-2");
    let (_, follow) = post(
        &server,
        "/v1/ask",
        json!({"question": "when did I touch it", "conversation": "table-1"}),
    )
    .await;
    assert_eq!(follow["value"]["kind"], "time", "{follow}");
    assert_eq!(follow["value"]["t_s"], 5.0, "the blue box's touch");
    // Another conversation has no "it" yet: it is asked which, not guessed.
    let (_, other) = post(
        &server,
        "/v1/ask",
        json!({"question": "when did I touch it", "conversation": "table-2"}),
    )
    .await;
    assert_eq!(other["outcome"], "clarify", "{other}");
    assert_eq!(other["matches"].as_array().unwrap().len(), 3);
    server.stop().await;
}

#[tokio::test]
async fn a_conversation_follows_up_its_last_question() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(16);
    let ask = |question: &str, conversation: Option<&str>| {
        let mut body = json!({ "question": question });
        if let Some(id) = conversation {
            body["conversation"] = json!(id);
        }
        body
    };
    let (status, first) = post(
        &server,
        "/v1/ask",
        ask("did I touch the blue box", Some("f-1")),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{first}");
    assert_eq!(first["value"]["yes"], true, "{first}");
    let (_, other) = post(&server, "/v1/ask", ask("and the green ball?", Some("f-1"))).await;
    assert_eq!(other["understood"]["query"]["ask"], "yes_no", "{other}");
    assert_eq!(
        other["understood"]["query"]["event"]["target"]["colour"], "green",
        "{other}"
    );
    assert_eq!(other["value"]["yes"], true, "{other}");
    let (_, when) = post(&server, "/v1/ask", ask("when?", Some("f-1"))).await;
    assert_eq!(when["value"]["kind"], "time", "{when}");
    // The query a follow-up was read as, sent typed, gives the same answer.
    let (_, typed) = post(
        &server,
        "/v1/query",
        json!({"query": when["understood"]["query"].clone()}),
    )
    .await;
    assert_eq!(typed["value"], when["value"]);
    // With no question before it, or no conversation at all, it is a 422 saying so.
    for conversation in [Some("f-2"), None] {
        let (status, body) = post(&server, "/v1/ask", ask("when?", conversation)).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(body["error"]["code"], "no_previous_question", "{body}");
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("follows up a previous question"),
            "{body}"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn words_not_understood_get_a_422_naming_them() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    server.generate(8);
    let (status, body) = post(
        &server,
        "/v1/ask",
        json!({"question": "did I tuoch the green one"}),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(body["error"]["code"], "not_understood");
    assert_eq!(body["error"]["word"], "tuoch");
    assert_eq!(body["error"]["position"], 3);
    assert_eq!(body["error"]["suggestion"], "touch");
    assert!(
        body["error"]["example"]
            .as_str()
            .unwrap()
            .starts_with("did I")
    );
    for (query, code) in [
        (json!({"query": {"ask": "guess"}}), "invalid_body"),
        (
            json!({"query": {"ask": "where", "time": {"kind": "ago", "seconds": -3}}}),
            "bad_query",
        ),
        (
            json!({"query": {"ask": "scene"}, "conversation": ""}),
            "bad_conversation",
        ),
    ] {
        let (status, body) = post(&server, "/v1/query", query.clone()).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{query}: {body}");
        assert_eq!(body["error"]["code"], code, "{body}");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_trigger_fires_once_to_every_subscriber() {
    let mut server = TestServer::start(ServerConfig::default()).await;
    // The scene holds the three objects; nothing about blue has happened yet.
    server.generate(8);
    let (status, armed) = post(
        &server,
        "/v1/ask",
        json!({"question": "When I touch the blue one, give me the red one"}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{armed}");
    let id = armed["value"]["trigger"].as_str().unwrap().to_owned();
    assert_eq!(armed["value"]["objects"], json!(["obj-3"]));
    assert!(
        armed["answer"].as_str().unwrap().contains("blue"),
        "{armed}"
    );
    let list = armed_triggers(&server).await;
    assert_eq!(list["triggers"][0]["id"], id.as_str());

    let mut sockets = Vec::new();
    for _ in 0..2 {
        let (mut socket, _) = tokio_tungstenite::connect_async(server.ws.as_str())
            .await
            .unwrap();
        socket
            .send(Message::text(
                json!({"type": "subscribe", "kinds": ["appeared"]}).to_string(),
            ))
            .await
            .unwrap();
        sockets.push(socket);
    }
    for socket in &mut sockets {
        assert_eq!(next_news(socket).await["type"], "subscribed");
    }
    // Blue's pointing (t 4.0 s) does not fire it; its touch (t 5.0 s) does.
    server.generate(4);
    for socket in &mut sockets {
        let fired = next_news(socket).await;
        assert_eq!(fired["type"], "trigger", "{fired}");
        assert_eq!(fired["fired"]["trigger"], id.as_str());
        assert_eq!(fired["fired"]["command"], "give me the red one");
        assert_eq!(fired["fired"]["objects"], json!(["obj-3"]));
        assert_eq!(fired["fired"]["event"], "ev-11");
    }
    let list = armed_triggers(&server).await;
    assert_eq!(list["triggers"], json!([]), "it fired once");

    // A standing trigger, armed as JSON, then disarmed.
    let (_, standing) = post(
        &server,
        "/v1/triggers",
        json!({"when": {"action": "point_at", "target": {"colour": "red"}},
               "then": {"words": "say hello"}, "repeat": true}),
    )
    .await;
    let standing = standing["value"]["trigger"].as_str().unwrap().to_owned();
    let client = reqwest::Client::new();
    let url = format!("{}/v1/triggers/{standing}", server.base);
    assert_eq!(
        client.delete(&url).send().await.unwrap().status(),
        StatusCode::NO_CONTENT
    );
    let gone = client.delete(&url).send().await.unwrap();
    assert_eq!(gone.status(), StatusCode::NOT_FOUND);
    server.stop().await;
}

/// `GET /v1/triggers`, checked against the spec.
async fn armed_triggers(server: &TestServer) -> Value {
    let response = reqwest::get(format!("{}/v1/triggers", server.base))
        .await
        .unwrap();
    let status = response.status().as_u16();
    let list: Value = response.json().await.unwrap();
    check_response("get", "/v1/triggers", status, &list);
    list
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// The next message that is not a heartbeat, checked against the stream schema.
async fn next_news(socket: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(Duration::from_secs(5), socket.next())
            .await
            .expect("no message in time")
            .expect("stream ended")
            .unwrap();
        if let Message::Text(text) = message {
            let value: Value = serde_json::from_str(text.as_str()).unwrap();
            check_server_message(&value);
            if value["type"] != "heartbeat" {
                return value;
            }
        }
    }
}

//! Online training over HTTP (seed 7) against a real server on an ephemeral port:
//! sample the live view, retrain, and the running segmenters' model bank holds the new
//! table — the segmenter finds what it could not before. Every JSON response is checked
//! against `api/openapi.json`.

mod api_common;

use api_common::{TestServer, check_response};
use reqwest::{Method, StatusCode};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::pipeline::controls::BankControl;
use ripley::pipeline::live::CameraView;
use ripley::server::{Controls, ServerConfig};
use ripley::vision::colour_model::{ColourClass, ColourModel, centre_rect};
use ripley::vision::decision_table::DecisionTable;
use ripley::vision::model_bank::ModelBank;
use ripley::vision::region::PixelBox;
use ripley::vision::segmenter::{Segmenter, SegmenterConfig};
use serde_json::{Value, json};
use std::sync::Arc;

const W: u32 = 720;
const H: u32 = 480;
const CLOTH: [u8; 3] = [28, 36, 84];
const SKIN: [u8; 3] = [210, 152, 128];

/// A navy cloth with a few levels of texture, and a skin-coloured patch over `patch`.
fn pixels(patch: Option<PixelBox>) -> Vec<u8> {
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            let base = match patch {
                Some(p) if p.contains(x, y) => SKIN,
                _ => CLOTH,
            };
            let wobble = ((x * 7 + y * 13) % 11) as u8;
            rgb.extend(base.iter().map(|&c| c.saturating_add(wobble)));
        }
    }
    rgb
}

fn publish(server: &TestServer, camera: CameraId, seq: u64, patch: Option<PixelBox>) {
    let frame = Frame::new(
        camera,
        seq,
        SessionTime(seq as f64 / 15.0),
        W,
        H,
        pixels(patch),
    )
    .expect("frame");
    server.feed.publish_view(
        camera,
        CameraView {
            frame,
            hand_regions: Vec::new(),
            object_regions: Vec::new(),
            hand_tips: Vec::new(),
        },
    );
}

/// A hand model that knows skin only as background: it finds no hand. (Its
/// foreground colour sits inside the colour cube: smoothing would lose mass at a face,
/// and the lighter histogram would then win every unseen colour.)
fn blind_table() -> DecisionTable {
    let mut m = ColourModel::new(32).expect("model");
    for _ in 0..100 {
        m.add_pixel(SKIN[0], SKIN[1], SKIN[2], false);
        m.add_pixel(120, 180, 60, true);
    }
    m.decision_table()
}

fn regions(table: &DecisionTable, patch: PixelBox) -> Vec<PixelBox> {
    let frame = Frame::new(
        CameraId::Left,
        0,
        SessionTime(0.0),
        W,
        H,
        pixels(Some(patch)),
    )
    .expect("frame");
    let mut segmenter = Segmenter::new(SegmenterConfig::default()).expect("segmenter");
    let seg = segmenter.segment(table, &frame).expect("segment");
    seg.regions.iter().map(|r| r.bbox).collect()
}

async fn call(
    server: &TestServer,
    method: Method,
    template: &str,
    path: &str,
    body: Option<Value>,
) -> (StatusCode, Value) {
    let client = reqwest::Client::new();
    let mut request = client.request(method.clone(), format!("{}{path}", server.base));
    if let Some(b) = body {
        request = request.json(&b);
    }
    let response = request.send().await.expect("request");
    let status = response.status();
    let body: Value = response.json().await.expect("JSON body");
    check_response(
        &method.as_str().to_lowercase(),
        template,
        status.as_u16(),
        &body,
    );
    (status, body)
}

/// POSTs `body` to `/v1/training/{camera_class}/samples` or `.../retrain` (by `template`).
async fn post(
    server: &TestServer,
    template: &str,
    camera_class: &str,
    body: Value,
) -> (StatusCode, Value) {
    let tail = template.rsplit('/').next().unwrap_or_default();
    let path = format!("/v1/training/{camera_class}/{tail}");
    call(server, Method::POST, template, &path, Some(body)).await
}

const SAMPLES: &str = "/v1/training/{camera}/{class}/samples";
const RETRAIN: &str = "/v1/training/{camera}/{class}/retrain";
const STATUS: &str = "/v1/training/{camera}/{class}";

fn code(body: &Value) -> &str {
    body["error"]["code"].as_str().unwrap_or("")
}

async fn start() -> (TestServer, Arc<ModelBank>, tempfile::TempDir) {
    let bank = ModelBank::new();
    for camera in CameraId::BOTH {
        for class in ColourClass::ALL {
            bank.swap(camera, class, blind_table());
        }
    }
    let models_dir = tempfile::tempdir().expect("models dir");
    let controls = Controls {
        models: Some(Arc::new(BankControl {
            bank: Arc::clone(&bank),
        })),
        models_dir: Some(models_dir.path().to_path_buf()),
        ..Controls::default()
    };
    let server = TestServer::start_with(ServerConfig::default(), controls).await;
    (server, bank, models_dir)
}

#[tokio::test]
async fn sample_retrain_and_the_running_model_is_swapped() {
    let (server, bank, models_dir) = start().await;
    let middle = centre_rect(W, H, 0.15);
    let moved = PixelBox {
        x: 100,
        y: 300,
        width: 90,
        height: 70,
    };
    assert!(regions(&bank.get(CameraId::Left, ColourClass::Hand).unwrap(), moved).is_empty());

    // Nothing retrained, nothing sampled, no frame yet.
    let (status, body) = call(&server, Method::GET, STATUS, "/v1/training/left/hand", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["foreground"]["samples"], 0);
    assert!(body["last_retrain"].is_null());
    let (status, body) = post(
        &server,
        SAMPLES,
        "left/hand",
        json!({"label": "foreground"}),
    )
    .await;
    assert_eq!(
        (status, code(&body)),
        (StatusCode::SERVICE_UNAVAILABLE, "no_frame")
    );
    let (status, body) = post(&server, RETRAIN, "left/hand", json!({})).await;
    assert_eq!(
        (status, code(&body)),
        (StatusCode::CONFLICT, "missing_samples")
    );
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("then the background")
    );

    // The seed's procedure: the hand in the middle, sample; away, sample the background.
    publish(&server, CameraId::Left, 1, Some(middle));
    let (status, body) = post(
        &server,
        SAMPLES,
        "left/hand",
        json!({"label": "foreground"}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(
        body["rect"],
        json!({"x": 306, "y": 204, "width": 108, "height": 72})
    );
    assert_eq!(body["frame_seq"], 1);
    assert_eq!(body["added"]["pixels"], 108 * 72);
    let (status, body) = post(&server, RETRAIN, "left/hand", json!({})).await;
    assert_eq!(
        (status, code(&body)),
        (StatusCode::CONFLICT, "missing_samples")
    );
    publish(&server, CameraId::Left, 2, None);
    let (status, body) = post(
        &server,
        SAMPLES,
        "left/hand",
        json!({"label": "background"}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(
        body["rect"],
        json!({"x": 0, "y": 0, "width": W, "height": H})
    );
    assert_eq!(body["status"]["background"]["pixels"], W * H);
    assert_eq!(body["status"]["foreground"]["samples"], 1);

    let (status, body) = post(&server, RETRAIN, "left/hand", json!({"save": true})).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let chosen = &body["retrain"]["chosen"];
    assert!(chosen["f1"].as_f64().unwrap() > 0.99, "{chosen}");
    assert_eq!(body["retrain"]["criterion"], "best_f1");
    assert_eq!(body["retrain"]["merged"], false);
    assert_eq!(body["sweep"].as_array().unwrap().len(), 7 * 42);
    assert_eq!(body["retrain"]["roc_png"], "/v1/training/left/hand/roc.png");

    // Swapped: the bank the segment stage reads now finds the hand wherever it is;
    // the other eye's model is untouched.
    let table = bank.get(CameraId::Left, ColourClass::Hand).unwrap();
    let found = regions(&table, moved);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].x.abs_diff(moved.x) <= 5 && found[0].y.abs_diff(moved.y) <= 5,
        "{found:?}"
    );
    assert!(
        regions(
            &bank.get(CameraId::Right, ColourClass::Hand).unwrap(),
            moved
        )
        .is_empty()
    );

    // Saved where the server loads models from, with its ROC beside it.
    let saved = models_dir.path().join("left-hand.rcm");
    assert_eq!(
        body["retrain"]["saved"]["model"],
        saved.display().to_string()
    );
    assert_eq!(ColourModel::load(&saved).unwrap().decision_table(), *table);
    assert!(models_dir.path().join("left-hand.rcm.roc.png").exists());
    let csv = std::fs::read_to_string(models_dir.path().join("left-hand.rcm.roc.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7 * 42 + 1);

    // The ROC plot is served.
    let response = reqwest::get(format!("{}/v1/training/left/hand/roc.png", server.base))
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(response.headers()["content-type"], "image/png");
    let png = response.bytes().await.unwrap();
    let image = image::load_from_memory(&png).expect("a PNG");
    assert_eq!((image.width(), image.height()), (960, 680));

    let (_, body) = call(&server, Method::GET, STATUS, "/v1/training/left/hand", None).await;
    assert_eq!(body["last_retrain"]["chosen"], *chosen);

    // Merging builds on the model in use: its counts plus the samples'.
    let (status, body) = post(
        &server,
        RETRAIN,
        "left/hand",
        json!({"merge": true, "fpr_max": 0.01}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["retrain"]["merged"], true);
    assert_eq!(body["retrain"]["criterion"], "best_tpr_under_fpr");
    assert!(body["retrain"]["chosen"]["fpr"].as_f64().unwrap() <= 0.01);
    assert!(body["retrain"]["saved"].is_null());

    // Reset: the samples go, the last retrain stays.
    let (status, body) = call(
        &server,
        Method::DELETE,
        SAMPLES,
        "/v1/training/left/hand/samples",
        None,
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["foreground"]["pixels"], 0);
    assert!(!body["last_retrain"].is_null());
    let (status, _) = post(&server, RETRAIN, "left/hand", json!({})).await;
    assert_eq!(status, StatusCode::CONFLICT);
    server.stop().await;
}

#[tokio::test]
async fn bad_training_requests_say_what_is_wrong() {
    let (server, _bank, _dir) = start().await;
    publish(&server, CameraId::Right, 1, None);
    let cases = [
        (
            "/v1/training/middle/hand/samples",
            json!({"label": "foreground"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown_camera",
        ),
        (
            "/v1/training/right/feet/samples",
            json!({"label": "foreground"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown_class",
        ),
        (
            "/v1/training/right/hand/samples",
            json!({"label": "foreground", "rect": {"x": 700, "y": 0, "width": 40, "height": 10}}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad_rect",
        ),
        (
            "/v1/training/right/hand/samples",
            json!({"label": "foreground", "rect": {"x": 0, "y": 0, "width": 0, "height": 10}}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad_rect",
        ),
        (
            "/v1/training/right/hand/samples",
            json!({"label": "background", "outside": true, "rect": {"x": 0, "y": 0, "width": W, "height": H}}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad_rect",
        ),
        (
            "/v1/training/right/hand/samples",
            json!({"label": "hand"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_body",
        ),
        (
            "/v1/training/right/hand/samples",
            json!({"label": "foreground", "colour": "red"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_body",
        ),
        (
            "/v1/training/right/hand/retrain",
            json!({"fpr_max": 2.0}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad_fpr_max",
        ),
    ];
    for (path, body, want, want_code) in cases {
        let template = if path.ends_with("retrain") {
            RETRAIN
        } else {
            SAMPLES
        };
        let (status, reply) = call(&server, Method::POST, template, path, Some(body.clone())).await;
        assert_eq!(
            (status, code(&reply)),
            (want, want_code),
            "{path} {body}: {reply}"
        );
        assert!(!reply["error"]["message"].as_str().unwrap().is_empty());
    }
    // Merging with a model file that is not there.
    for (label, rect) in [
        (
            "foreground",
            json!({"x": 0, "y": 0, "width": 100, "height": 100}),
        ),
        ("background", Value::Null),
    ] {
        let (status, _) = post(
            &server,
            SAMPLES,
            "right/objects",
            json!({"label": label, "rect": rect}),
        )
        .await;
        assert_eq!(status, StatusCode::OK);
    }
    let (status, body) = post(&server, RETRAIN, "right/objects", json!({"merge": true})).await;
    assert_eq!(
        (status, code(&body)),
        (StatusCode::CONFLICT, "no_model_files"),
        "{body}"
    );
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("right-objects.rcm"),
        "{body}"
    );
    // No retrain yet: no ROC.
    let response = reqwest::get(format!("{}/v1/training/right/objects/roc.png", server.base))
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::NOT_FOUND);
    let body: Value = response.json().await.unwrap();
    assert_eq!(code(&body), "no_roc");
    server.stop().await;

    // A server without a pipeline has no models to train.
    let bare = TestServer::start(ServerConfig::default()).await;
    let (status, body) = call(&bare, Method::GET, STATUS, "/v1/training/left/hand", None).await;
    assert_eq!(
        (status, code(&body)),
        (StatusCode::SERVICE_UNAVAILABLE, "no_models")
    );
    bare.stop().await;
}

//! The dashboard's routes over a real socket: a `LiveView` fed through its `LiveFeed`,
//! `dashboard::routes()` served on 127.0.0.1:0, fetched with reqwest.

use chrono::Utc;
use ripley::dashboard::{self, FRAME_SEQ_HEADER};
use ripley::frame::{CameraId, Frame, SessionTime};
use ripley::pipeline::live::{CameraView, LiveFeed, live_channel};
use ripley::pipeline::stats::StatsRegistry;
use ripley::pipeline::supervisor::SupervisorStatus;
use ripley::situation::moment::{
    ColourName, HandId, HandState, Moment, ObjectId, ObjectState, Presence, Shape, SizeClass,
};
use ripley::units::{Meters, PixelPoint, Rgb8, TablePoint};
use ripley::vision::region::{Ellipse, PixelBox, Region};
use serde_json::Value;
use std::time::Duration;
use tokio::sync::watch;

const WIDTH: u32 = 160;
const HEIGHT: u32 = 120;
const BACKGROUND: [u8; 3] = [40, 60, 80];
const TIP: PixelPoint = PixelPoint::new(100.0, 40.0);

struct Server {
    base: String,
    feed: LiveFeed,
    stats: StatsRegistry,
    _status: watch::Sender<SupervisorStatus>,
}

async fn start() -> Server {
    let stats = StatsRegistry::default();
    let (status_tx, status_rx) = watch::channel(SupervisorStatus {
        finished: vec!["camera-left".into()],
        failed: vec![],
        restarts: 2,
    });
    let (feed, view) = live_channel(stats.clone(), status_rx, Utc::now(), "unused.db".into());
    let app = dashboard::routes().with_state(view);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await });
    Server {
        base: format!("http://{addr}"),
        feed,
        stats,
        _status: status_tx,
    }
}

fn green_region() -> Region {
    Region {
        label: 1,
        area_px: 300,
        bbox: PixelBox {
            x: 20,
            y: 60,
            width: 30,
            height: 20,
        },
        ellipse: Ellipse {
            centre: PixelPoint::new(35.0, 70.0),
            major: 28.0,
            minor: 18.0,
            angle: 0.0,
        },
        mean_colour: Rgb8::new(0x2e, 0x9e, 0x4a),
    }
}

fn camera_view(camera: CameraId, seq: u64) -> CameraView {
    let pixels: Vec<u8> = BACKGROUND
        .iter()
        .copied()
        .cycle()
        .take((WIDTH * HEIGHT * 3) as usize)
        .collect();
    let frame = Frame::new(camera, seq, SessionTime(2.5), WIDTH, HEIGHT, pixels).unwrap();
    CameraView {
        frame,
        hand_regions: vec![Region {
            label: 2,
            mean_colour: Rgb8::new(220, 170, 140),
            ..green_region()
        }],
        object_regions: vec![green_region()],
        hand_tips: vec![TIP],
    }
}

fn moment() -> Moment {
    Moment {
        t: SessionTime(2.5),
        objects: vec![ObjectState {
            id: ObjectId(3),
            position: TablePoint::new(0.1, 0.05, 0.03),
            velocity: [0.0; 3],
            radius: Meters(0.03),
            mean_colour: Rgb8::new(0x2e, 0x9e, 0x4a),
            colour: ColourName::Green,
            colour_confidence: 0.9,
            size: SizeClass::Medium,
            shape: Shape::Ball,
            solid: Default::default(),
            presence: Presence::Occluded,
            moving: false,
            first_seen: SessionTime(0.0),
            last_seen: SessionTime(2.0),
        }],
        hands: vec![HandState {
            id: HandId(1),
            tip: TablePoint::new(0.1, 0.08, 0.05),
            direction: [0.0, -0.8, -0.6],
            finger_direction: None,
            inclination: 0.64,
            palm_half_width: None,
            velocity: [0.0; 3],
            moving: false,
            touching: vec![ObjectId(3)],
            pointing_at: None,
            first_seen: SessionTime(0.0),
            last_seen: SessionTime(2.0),
        }],
        human: None,
    }
}

async fn get(url: &str) -> reqwest::Response {
    reqwest::get(url).await.unwrap()
}

fn content_type(r: &reqwest::Response) -> String {
    r.headers()
        .get(reqwest::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned()
}

async fn error_code(r: reqwest::Response) -> (u16, String, String) {
    let status = r.status().as_u16();
    assert!(content_type(&r).starts_with("application/json"));
    let body: Value = r.json().await.unwrap();
    (
        status,
        body["error"]["code"].as_str().unwrap_or("").to_owned(),
        body["error"]["message"].as_str().unwrap_or("").to_owned(),
    )
}

#[tokio::test]
async fn page_and_assets_are_served_with_their_types() {
    let s = start().await;
    let page = get(&format!("{}/", s.base)).await;
    assert_eq!(page.status(), 200);
    assert_eq!(content_type(&page), "text/html; charset=utf-8");
    let html = page.text().await.unwrap();
    for id in [
        "camera-left",
        "camera-right",
        "top-view",
        "events",
        "ask-form",
        "train-panel",
        "stats",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "page lacks #{id}");
    }
    let js = get(&format!("{}/dashboard/app.js", s.base)).await;
    assert_eq!(content_type(&js), "text/javascript; charset=utf-8");
    let js = js.text().await.unwrap();
    assert!(js.contains("/v1/stream") && js.contains("/v1/ask") && js.contains("/v1/training"));
    let css = get(&format!("{}/dashboard/style.css", s.base)).await;
    assert_eq!(content_type(&css), "text/css; charset=utf-8");
}

#[tokio::test]
async fn frames_are_404_until_published_and_unknown_cameras_400() {
    let s = start().await;
    for path in ["frame.jpg", "overlay"] {
        let (status, code, message) =
            error_code(get(&format!("{}/v1/cameras/left/{path}", s.base)).await).await;
        assert_eq!((status, code.as_str()), (404, "no_frame"));
        assert_eq!(message, "camera left has delivered no frame yet");
        let (status, code, message) =
            error_code(get(&format!("{}/v1/cameras/middle/{path}", s.base)).await).await;
        assert_eq!((status, code.as_str()), (400, "unknown_camera"));
        assert!(message.contains("'middle'"), "{message}");
    }
}

#[tokio::test]
async fn latest_frame_is_a_jpeg_of_the_frame_with_optional_overlay() {
    let s = start().await;
    s.feed
        .publish_view(CameraId::Left, camera_view(CameraId::Left, 41));
    s.feed
        .publish_view(CameraId::Left, camera_view(CameraId::Left, 42));

    let r = get(&format!("{}/v1/cameras/left/frame.jpg", s.base)).await;
    assert_eq!(r.status(), 200);
    assert_eq!(content_type(&r), "image/jpeg");
    assert_eq!(r.headers()[FRAME_SEQ_HEADER], "42");
    assert_eq!(r.headers()[reqwest::header::CACHE_CONTROL], "no-store");
    let plain = image::load_from_memory(&r.bytes().await.unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!(plain.dimensions(), (WIDTH, HEIGHT));
    let at_tip = plain.get_pixel(TIP.x as u32, TIP.y as u32).0;
    assert!(
        at_tip
            .iter()
            .zip(BACKGROUND)
            .all(|(c, b)| c.abs_diff(b) <= 4),
        "plain frame altered at the tip: {at_tip:?}"
    );

    let r = get(&format!("{}/v1/cameras/left/frame.jpg?overlay=1", s.base)).await;
    let drawn = image::load_from_memory(&r.bytes().await.unwrap())
        .unwrap()
        .to_rgb8();
    let [red, green, blue] = drawn.get_pixel(TIP.x as u32, TIP.y as u32).0;
    assert!(
        red > 200 && green < 90 && blue < 120,
        "no tip marker: {red} {green} {blue}"
    );

    let (status, code, message) =
        error_code(get(&format!("{}/v1/cameras/left/frame.jpg?overlay=yes", s.base)).await).await;
    assert_eq!((status, code.as_str()), (400, "invalid_parameter"));
    assert!(message.contains("'yes'"), "{message}");
    let (status, _, _) =
        error_code(get(&format!("{}/v1/cameras/left/frame.jpg?zoom=2", s.base)).await).await;
    assert_eq!(status, 400);

    // The other eye has still delivered nothing.
    let r = get(&format!("{}/v1/cameras/right/frame.jpg", s.base)).await;
    assert_eq!(r.status(), 404);
}

#[tokio::test]
async fn overlay_json_describes_regions_and_tips() {
    let s = start().await;
    s.feed
        .publish_view(CameraId::Right, camera_view(CameraId::Right, 7));
    let r = get(&format!("{}/v1/cameras/right/overlay", s.base)).await;
    assert_eq!(r.status(), 200);
    assert!(content_type(&r).starts_with("application/json"));
    let o: Value = r.json().await.unwrap();
    assert_eq!(o["camera"], "right");
    assert_eq!(o["seq"], 7);
    assert_eq!(o["t_s"], 2.5);
    assert_eq!(
        (o["width"].as_u64(), o["height"].as_u64()),
        (Some(160), Some(120))
    );
    let regions = o["regions"].as_array().unwrap();
    assert_eq!(regions.len(), 2);
    assert_eq!(regions[0]["class"], "hand");
    assert_eq!(regions[1]["class"], "object");
    assert_eq!(regions[1]["colour_name"], "green");
    assert_eq!(regions[1]["mean_colour"], "#2e9e4a");
    assert_eq!(regions[1]["label"], 1);
    assert_eq!(regions[1]["bbox"]["width"], 30);
    assert_eq!(regions[1]["ellipse"]["centre"]["x"], 35.0);
    assert_eq!(regions[1]["ellipse"]["major"], 28.0);
    assert_eq!(o["hand_tips"][0]["x"], 100.0);
    assert_eq!(o["hand_tips"][0]["y"], 40.0);
}

#[tokio::test]
async fn state_carries_the_moment_figures_and_supervision() {
    let s = start().await;
    let stage = s.stats.stage("segmenter-left");
    stage.record(Duration::from_millis(4));
    stage.add_dropped(3);
    s.feed.publish_moment(moment());

    let r = get(&format!("{}/v1/dashboard/state", s.base)).await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()[reqwest::header::CACHE_CONTROL], "no-store");
    let state: Value = r.json().await.unwrap();
    assert!(chrono::DateTime::parse_from_rfc3339(state["session_start"].as_str().unwrap()).is_ok());
    let m = &state["moment"];
    assert_eq!(m["t"], 2.5);
    assert_eq!(m["objects"][0]["id"], "obj-3");
    assert_eq!(m["objects"][0]["presence"], "occluded");
    assert_eq!(m["objects"][0]["mean_colour"]["g"], 0x9e);
    assert_eq!(m["hands"][0]["touching"][0], "obj-3");
    let stages = state["stats"]["stages"].as_array().unwrap();
    assert_eq!(stages.len(), 1);
    assert_eq!(stages[0]["stage"], "segmenter-left");
    assert_eq!(stages[0]["processed"], 1);
    assert_eq!(stages[0]["dropped"], 3);
    assert_eq!(state["stats"]["supervision"]["finished"][0], "camera-left");
    assert_eq!(state["stats"]["supervision"]["restarts"], 2);

    let stats: Value = get(&format!("{}/v1/stats", s.base))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(stats, state["stats"]);
}

//! A head that moves (issue 13, point 1): objects keep their table coordinates while
//! the head turns, through the whole pipeline (the synthetic world renders each frame
//! from its scripted `[[head]]` pose and feeds that pose stream, as a motor controller
//! would); samples that arrive late, out of order or not at all; `PUT /v1/head` on a
//! real `ripley serve`. Truth comes from the scenario's geometry.

mod common;
mod served;

use common::simulate_with_shipped_config;
use ripley::camera::synthetic::Scenario;
use ripley::frame::{CameraId, SessionTime};
use ripley::geometry::{Rig, RigConfig};
use ripley::head::{HeadConfig, HeadFeed, HeadMount, HeadPose, HeadSample, PoseSource};
use ripley::memory::event::{EventKind, ThingKind};
use ripley::units::{Seconds, TablePoint};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::Path;

const OBJECTS: &str = r##"
[[objects]]
name = "red"
shape = "ball"
color = "#c8221e"
size_m = 0.06
at = [-0.09, 0.02]

[[objects]]
name = "green"
shape = "box"
color = "#2e9e4a"
size_m = 0.05
at = [0.0, 0.14]

[[objects]]
name = "blue"
shape = "cylinder"
color = "#2e52d4"
size_m = 0.05
at = [0.09, 0.03]
"##;

/// Writes a scenario of the three still objects with `head` keyframes.
fn scenario_file(dir: &Path, name: &str, duration_s: f64, head: &str) -> std::path::PathBuf {
    let text = format!(
        "name = \"{name}\"\nduration_s = {duration_s}\nfps = 15.0\nseed = 7\n{OBJECTS}\n{head}"
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("scenario written");
    path
}

/// What the geometry says: every object's centre in both eyes' images at every frame,
/// through the rig turned to the frame's scripted pose (the neck of the shipped config:
/// the middle eye).
fn assert_in_view_throughout(scenario: &Scenario) {
    let mount = HeadMount::new(Rig::from_config(&RigConfig::default()).unwrap(), None);
    for frame in 0..scenario.frame_count() {
        let state = scenario.state_at(scenario.frame_time(frame));
        let rig = mount.rig_at(state.head.expect("the scenario scripts the head"));
        for (object, placement) in scenario.objects.iter().zip(&state.objects) {
            for camera in CameraId::BOTH {
                let seen = rig
                    .project(camera, placement.centre)
                    .is_some_and(|px| rig.intrinsics.contains(px));
                assert!(
                    seen,
                    "{} leaves the {camera} eye at frame {frame}",
                    object.name
                );
            }
        }
    }
}

/// The scripted resting centre of every object, by name.
fn scripted_places(scenario: &Scenario) -> BTreeMap<String, TablePoint> {
    let state = scenario.state_at(Seconds(0.0));
    scenario
        .objects
        .iter()
        .zip(&state.objects)
        .map(|(o, p)| (o.name.clone(), p.centre))
        .collect()
}

/// Runs `path` and checks that the three objects were seen, never moved, kept their ids
/// and stayed within 1 cm of where the scenario put them in every stored moment.
fn assert_objects_stay_put(path: &Path, db: &Path) -> ripley::simulation::SimulationRun {
    let scenario = Scenario::load(path).expect("scenario loads");
    assert_in_view_throughout(&scenario);
    let places = scripted_places(&scenario);
    let run = simulate_with_shipped_config(path, db);
    let object_events: Vec<_> = run
        .events
        .iter()
        .filter(|e| e.subject.kind == ThingKind::Object)
        .collect();
    let moved: Vec<String> = object_events
        .iter()
        .filter(|e| {
            matches!(
                e.kind,
                EventKind::StartedMoving
                    | EventKind::StoppedMoving
                    | EventKind::MovingUp
                    | EventKind::MovingDown
                    | EventKind::Disappeared
            )
        })
        .map(|e| format!("{} {} at {:.2} s", e.kind.as_str(), e.subject.id, e.t_s))
        .collect();
    assert!(moved.is_empty(), "still objects made events: {moved:?}");
    let appeared = object_events
        .iter()
        .filter(|e| e.kind == EventKind::Appeared)
        .count();
    assert_eq!(appeared, 3, "each object appears once: {:?}", run.events);
    // Each model id is the scripted object nearest to it when first seen, and stays so.
    let mut named: BTreeMap<String, String> = BTreeMap::new();
    let mut worst = 0.0f64;
    for moment in &run.moments {
        for object in &moment.objects {
            let (name, place) = places
                .iter()
                .min_by(|a, b| {
                    a.1.distance(object.position)
                        .0
                        .total_cmp(&b.1.distance(object.position).0)
                })
                .expect("three places");
            let first = named
                .entry(object.id.to_string())
                .or_insert_with(|| name.clone());
            assert_eq!(first, name, "{} switched at {:.2} s", object.id, moment.t.0);
            let off = place.distance(object.position).0;
            worst = worst.max(off);
            assert!(
                off < 0.01,
                "{} ({name}) at {:?}, {:.1} cm from its place {:?}, at {:.2} s",
                object.id,
                object.position,
                off * 100.0,
                place,
                moment.t.0
            );
        }
    }
    assert_eq!(named.len(), 3, "three ids in all: {named:?}");
    eprintln!("worst table position error {:.2} cm", worst * 100.0);
    run
}

#[test]
fn turning_the_head_through_30_degrees_and_back_moves_no_object() {
    let dir = tempfile::tempdir().unwrap();
    // 15 deg/s, under the 20 deg/s limit: every pair is ranged while the head turns.
    let head = "
[[head]]
t = 0.0
[[head]]
t = 1.0
[[head]]
t = 2.0
pan_deg = 15.0
[[head]]
t = 4.0
pan_deg = -15.0
tilt_deg = 6.0
[[head]]
t = 6.0
pan_deg = 15.0
[[head]]
t = 7.0
pan_deg = 0.0
";
    let path = scenario_file(dir.path(), "head-turn", 8.0, head);
    // The turn matters: read with the rest rig, a point at 15° pan lands centimetres off.
    let mount = HeadMount::new(Rig::from_config(&RigConfig::default()).unwrap(), None);
    let turned = mount.rig_at(HeadPose::new(15.0, 0.0).unwrap());
    let p = TablePoint::new(0.0, 0.14, 0.025);
    let misread = mount.rest().head_to_table(turned.table_to_head(p));
    assert!(misread.distance(p).0 > 0.1, "{misread:?}");
    assert_objects_stay_put(&path, &dir.path().join("turn.db"));
}

#[test]
fn a_turn_faster_than_the_limit_is_uncertain_and_moves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // 75 deg/s through 15° and back: those pairs are uncertain and not taken in.
    let head = "
[[head]]
t = 0.0
[[head]]
t = 1.5
[[head]]
t = 1.7
pan_deg = -15.0
[[head]]
t = 3.0
pan_deg = -15.0
[[head]]
t = 3.2
pan_deg = 0.0
";
    let path = scenario_file(dir.path(), "fast-turn", 4.5, head);
    let run = assert_objects_stay_put(&path, &dir.path().join("fast.db"));
    // While uncertain the model takes nothing in: no moment is stored inside the turns.
    let during = |t: f64| (1.55..1.65).contains(&t) || (3.05..3.15).contains(&t);
    let inside: Vec<f64> = run
        .moments
        .iter()
        .map(|m| m.t.0)
        .filter(|&t| during(t))
        .collect();
    assert!(
        inside.is_empty(),
        "moments inside the fast turns: {inside:?}"
    );
}

fn sample(t: f64, pan: f64) -> HeadSample {
    HeadSample {
        t: SessionTime(t),
        pose: HeadPose::new(pan, 0.0).unwrap(),
    }
}

#[test]
fn late_out_of_order_and_missing_samples_hold_the_last_pose() {
    let rig = Rig::from_config(&RigConfig::default()).unwrap();
    let feed = HeadFeed::from_config(rig.clone(), &HeadConfig::default());
    // Before any sample: the fixed rig of the config.
    let (at, posed) = feed.frame_pose(SessionTime(0.0));
    assert_eq!((at.source, at.uncertain), (PoseSource::Default, false));
    assert_eq!(posed, rig);
    // A slow turn at 10 deg/s, its samples out of order.
    for &k in &[0usize, 2, 1, 4, 3] {
        feed.push(sample(k as f64 * 0.1, k as f64)).unwrap();
    }
    let (at, _) = feed.frame_pose(SessionTime(0.25));
    assert!((at.pose.pan_deg - 2.5).abs() < 1e-9, "{at:?}");
    assert!(!at.uncertain);
    assert_eq!(feed.status().out_of_order_samples, 2);
    // Samples stop: the last pose (4°) is held for every later frame.
    let (held, _) = feed.frame_pose(SessionTime(0.9));
    assert_eq!((held.pose.pan_deg, held.source), (4.0, PoseSource::Held));
    assert!(
        !held.uncertain,
        "a slow turn that stopped is a head at rest"
    );
    // A late sample (for 0.8 s, after the frame of 0.9 s) is counted and used from then on.
    feed.push(sample(0.8, 14.0)).unwrap();
    // (The 0 s sample was late too: it came after the frame of 0 s.)
    assert_eq!(feed.status().late_samples, 2);
    assert_eq!(
        feed.status().at.pose.pan_deg,
        4.0,
        "the frame keeps its pose"
    );
    // 4° → 14° in 0.4 s is 25 deg/s, over the 20 deg/s limit: a frame just after that
    // fast stretch's last sample is uncertain (the head may still be turning); later,
    // the pose is held as a head at rest.
    let (fast, _) = feed.frame_pose(SessionTime(0.95));
    assert_eq!(fast.pose.pan_deg, 14.0);
    assert!(fast.uncertain, "{fast:?}");
    let (settled, _) = feed.frame_pose(SessionTime(2.0));
    assert_eq!((settled.pose.pan_deg, settled.uncertain), (14.0, false));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn put_head_on_a_running_serve() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("serve.log");
    let served = served::Served::start(&dir.path().join("data"), &log);
    let client = reqwest::Client::new();
    let health = served::wait_for(&client, &format!("{}/v1/health", served.base), &log, |h| {
        h["head"]["frame_t_s"].is_number()
    })
    .await;
    assert_eq!(health["head"]["is_default"], json!(true), "{health}");
    assert_eq!(health["head"]["source"], json!("default"), "{health}");
    let put = |body: String| {
        let (client, url) = (client.clone(), format!("{}/v1/head", served.base));
        async move {
            let r = client
                .put(url)
                .header("content-type", "application/json")
                .body(body)
                .send()
                .await
                .expect("PUT answered");
            let status = r.status().as_u16();
            (status, r.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    // Good: now (no t_s), and an explicit time.
    let (status, body) = put(json!({"pan_deg": 12.0, "tilt_deg": -3.0}).to_string()).await;
    assert_eq!(status, 200, "{body}");
    let t_s = body["t_s"].as_f64().expect("the sample's time");
    assert!(t_s > 0.0, "{body}");
    let (status, body) =
        put(json!({"pan_deg": 12.0, "tilt_deg": -3.0, "t_s": t_s + 0.05}).to_string()).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["head"]["samples"], json!(2), "{body}");
    // The next frames are interpreted with it: health and scene say so.
    let health = served::wait_for(&client, &format!("{}/v1/health", served.base), &log, |h| {
        h["head"]["pan_deg"].as_f64() == Some(12.0)
    })
    .await;
    assert_eq!(health["head"]["is_default"], json!(false), "{health}");
    assert_eq!(health["head"]["tilt_deg"], json!(-3.0), "{health}");
    let scene = served::get(&client, &format!("{}/v1/scene", served.base))
        .await
        .expect("scene");
    assert_eq!(scene["head"]["pan_deg"], json!(12.0), "{scene}");
    // Bad bodies: each refused with its reason.
    let cases = [
        (
            json!({"pan_deg": 500.0, "tilt_deg": 0.0}).to_string(),
            422,
            "bad_pose",
            "pan_deg",
        ),
        (
            json!({"pan_deg": 0.0, "tilt_deg": -95.0}).to_string(),
            422,
            "bad_pose",
            "tilt_deg",
        ),
        (
            json!({"pan_deg": 0.0, "tilt_deg": 0.0, "t_s": 1.0e9}).to_string(),
            422,
            "bad_time",
            "t_s",
        ),
        (
            json!({"pan_deg": "left", "tilt_deg": 0.0}).to_string(),
            422,
            "",
            "pan_deg",
        ),
        (json!({"pan_deg": 0.0}).to_string(), 422, "", "tilt_deg"),
        (
            json!({"pan_deg": 0.0, "tilt_deg": 0.0, "roll_deg": 1.0}).to_string(),
            422,
            "",
            "roll_deg",
        ),
        ("{\"pan_deg\": 0.0,".to_string(), 400, "", ""),
    ];
    for (body, want, code, names) in cases {
        let (status, answer) = put(body.clone()).await;
        assert_eq!(status, want, "{body}: {answer}");
        let message = answer["error"]["message"].as_str().unwrap_or_default();
        if !code.is_empty() {
            assert_eq!(answer["error"]["code"], json!(code), "{body}: {answer}");
        }
        assert!(message.contains(names), "{body}: {answer}");
    }
    let head = served::get(&client, &format!("{}/v1/head", served.base))
        .await
        .expect("head");
    assert_eq!(
        head["samples"],
        json!(2),
        "refused samples are not taken: {head}"
    );
    // The stream takes the same sample as a `head` message; a bad one gets an error.
    use futures_util::{SinkExt, StreamExt};
    let ws = served.base.replace("http://", "ws://") + "/v1/stream";
    let (mut socket, _) = tokio_tungstenite::connect_async(&ws).await.expect("stream");
    let send = |v: Value| tokio_tungstenite::tungstenite::Message::text(v.to_string());
    socket
        .send(send(
            json!({"type": "head", "pan_deg": -5.0, "tilt_deg": 2.0}),
        ))
        .await
        .unwrap();
    socket
        .send(send(
            json!({"type": "head", "pan_deg": 999.0, "tilt_deg": 0.0}),
        ))
        .await
        .unwrap();
    let error = loop {
        let message = tokio::time::timeout(std::time::Duration::from_secs(10), socket.next())
            .await
            .expect("an answer")
            .expect("open")
            .expect("a message");
        let value: Value =
            serde_json::from_str(message.to_text().unwrap_or("null")).unwrap_or(Value::Null);
        if value["type"] == json!("error") {
            break value;
        }
    };
    assert_eq!(error["error"]["code"], json!("bad_pose"), "{error}");
    let head = served::wait_for(&client, &format!("{}/v1/head", served.base), &log, |h| {
        h["samples"] == json!(3)
    })
    .await;
    assert!(head["last_sample_t_s"].as_f64().unwrap() >= t_s, "{head}");
}

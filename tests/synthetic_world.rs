//! The synthetic world end to end: shipped scenarios against their own geometry,
//! determinism, occlusion, projection consistency, the camera source and `ripley render`.

use ripley::camera::CameraSource;
use ripley::camera::synthetic::truth::{check_expectations, describe_mismatch, scenario_truth};
use ripley::camera::synthetic::{
    CLASS_HAND, Scenario, ScenarioError, SyntheticCamera, SyntheticConfig, SyntheticWorld,
    object_class,
};
use ripley::frame::CameraId;
use ripley::geometry::{Rig, RigConfig};
use ripley::memory::event::EventKind;
use ripley::units::Seconds;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SHIPPED: [&str; 6] = [
    "demo",
    "touch",
    "pick-place",
    "near-miss",
    "occlusion",
    "one-eye",
];

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/scenarios")
        .join(format!("{name}.toml"))
}

fn load(name: &str) -> Arc<Scenario> {
    match Scenario::load(scenario_path(name)) {
        Ok(s) => Arc::new(s),
        Err(e) => panic!("{name}: {e}"),
    }
}

fn rig() -> Rig {
    Rig::from_config(&RigConfig::default()).expect("default rig")
}

/// Every authored time that is not the geometry's to half a frame, or event of a kind
/// the file names that no entry names: empty when the file's `[[expect]]` is its truth.
fn stale_expectations(path: &Path) -> Vec<String> {
    let scenario = Scenario::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        !scenario.expect.is_empty(),
        "{} has no [[expect]]",
        path.display()
    );
    let events = scenario_truth(&scenario, &rig());
    // The geometry's events fall on frame instants and the file keeps two decimals:
    // an authored time further than half a frame from its event was not read off the
    // geometry (the tests that score the detectors against it trust it as truth).
    let window = Seconds(0.5 / scenario.fps);
    check_expectations(&scenario, &events, window)
        .iter()
        .map(|m| describe_mismatch(&scenario, m))
        .collect()
}

fn assert_expectations_are_the_geometry(paths: impl IntoIterator<Item = PathBuf>) {
    let wrong: Vec<String> = paths
        .into_iter()
        .flat_map(|path| stale_expectations(&path))
        .collect();
    assert!(
        wrong.is_empty(),
        "{}\n(`ripley scenarios truth FILE` prints the geometry's events)",
        wrong.join("\n")
    );
}

#[test]
fn every_shipped_scenario_expects_what_its_geometry_implies_to_the_frame() {
    assert_expectations_are_the_geometry(SHIPPED.map(scenario_path));
}

/// The scenes of tests/unseen_scenes.rs are scored against their `[[expect]]` too.
#[test]
fn every_test_scene_expects_what_its_geometry_implies_to_the_frame() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    assert!(
        paths.len() >= 10,
        "tests/scenarios holds {} scenes",
        paths.len()
    );
    assert_expectations_are_the_geometry(paths);
}

#[test]
fn the_demo_tells_its_story() {
    let scenario = load("demo");
    let kinds: Vec<(EventKind, Option<&str>)> = scenario
        .expect
        .iter()
        .filter(|e| e.kind != EventKind::Appeared && e.kind != EventKind::Disappeared)
        .map(|e| {
            let object = e.object.map(|i| scenario.objects[i].name.as_str());
            (e.kind, object)
        })
        .collect();
    assert_eq!(
        kinds,
        vec![
            (EventKind::TouchStart, Some("green")),
            (EventKind::PickUp, Some("green")),
            (EventKind::PutDown, Some("green")),
            (EventKind::TouchEnd, Some("green")),
            (EventKind::PointingStart, Some("blue")),
            (EventKind::PointingEnd, Some("blue")),
        ]
    );
    let shapes: std::collections::HashSet<_> = scenario.objects.iter().map(|o| o.shape).collect();
    assert!(scenario.objects.len() >= 3 && shapes.len() >= 3);
    // The green ball ends up somewhere else.
    let end = scenario.object_at(0, scenario.duration).expect("green");
    assert!(end.centre.distance(scenario.objects[0].rest).0 > 0.1);
}

#[test]
fn near_misses_stay_three_centimetres_beyond_the_touch_threshold() {
    let scenario = load("near-miss");
    let events = scenario_truth(&scenario, &rig());
    // The clearance is the scenario's promise to the detectors: their tip-to-centre margin.
    let detectors = ripley::memory::detectors::EventsConfig::default();
    assert!(
        !events.iter().any(|e| e.kind == EventKind::TouchStart),
        "{events:#?}"
    );
    const REQUIRED_CLEARANCE_M: f64 = 0.03;
    const SAMPLES_PER_SECOND: f64 = 200.0;
    let samples = (scenario.duration.0 * SAMPLES_PER_SECOND) as u64;
    for (i, object) in scenario.objects.iter().enumerate() {
        let threshold = object.radius().0 + detectors.touch_margin;
        let closest = (0..=samples)
            .filter_map(|k| {
                let t = Seconds(k as f64 / SAMPLES_PER_SECOND);
                let tip = scenario.hand_at(t)?.tip;
                Some(tip.distance(scenario.object_at(i, t)?.centre).0)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            closest >= threshold + REQUIRED_CLEARANCE_M,
            "{}: closest {closest:.3} m, threshold {threshold:.3} m",
            object.name
        );
        // A near miss, not a far one.
        assert!(
            closest < threshold + 2.0 * REQUIRED_CLEARANCE_M + 0.02,
            "{}: {closest}",
            object.name
        );
    }
}

#[test]
fn same_seed_gives_identical_bytes_and_another_seed_does_not() {
    let scenario = load("touch");
    let config = SyntheticConfig::default();
    let frame = 50;
    let render = |s: Arc<Scenario>| {
        let mut world = SyntheticWorld::new(s, rig(), &config);
        world.render(frame).expect("render")
    };
    let a = render(Arc::clone(&scenario));
    let b = render(Arc::clone(&scenario));
    assert_eq!(a.left.frame.pixels(), b.left.frame.pixels());
    assert_eq!(a.right.frame.pixels(), b.right.frame.pixels());
    assert_eq!(a.left.classes, b.left.classes);
    let mut reseeded = (*scenario).clone();
    reseeded.seed += 1;
    let c = render(Arc::new(reseeded));
    assert_ne!(a.left.frame.pixels(), c.left.frame.pixels());
    // The seed changes the texture and the noise, not the geometry.
    assert_eq!(a.left.classes, c.left.classes);
    // And the two eyes differ (another viewpoint, the right one redder).
    assert_ne!(a.left.frame.pixels(), a.right.frame.pixels());
}

#[test]
fn the_right_camera_is_redder() {
    let scenario = load("demo");
    let mut world = SyntheticWorld::new(scenario, rig(), &SyntheticConfig::default());
    let view = world.render(0).expect("render");
    let red_share = |pixels: &[u8]| {
        let (r, total) = pixels.chunks_exact(3).fold((0u64, 0u64), |(r, t), p| {
            (
                r + p[0] as u64,
                t + p.iter().map(|&v| v as u64).sum::<u64>(),
            )
        });
        r as f64 / total as f64
    };
    assert!(red_share(view.right.frame.pixels()) > red_share(view.left.frame.pixels()) + 0.01);
}

#[test]
fn a_hand_above_an_object_hides_it_in_the_masks() {
    let scenario = load("occlusion");
    let green = object_class(scenario.object_index("green").expect("green"));
    let mut world = SyntheticWorld::new(Arc::clone(&scenario), rig(), &SyntheticConfig::default());
    let clear = world.render(0).expect("render");
    let hovering = world.render((4.0 * scenario.fps) as u64).expect("render");
    for camera in CameraId::BOTH {
        let visible = clear.eye(camera).count(green);
        let hidden = hovering.eye(camera).count(green);
        assert!(
            visible > 500,
            "{camera}: the ball shows only {visible} pixels"
        );
        assert!(
            (hidden as f64) < 0.2 * visible as f64,
            "{camera}: {hidden} of {visible} ball pixels still visible under the hand"
        );
        // Where the ball was, the hand is now.
        let both = clear
            .eye(camera)
            .classes
            .iter()
            .zip(&hovering.eye(camera).classes)
            .filter(|(a, b)| **a == green && **b == CLASS_HAND)
            .count();
        assert!(
            both as f64 > 0.8 * visible as f64,
            "{camera}: {both} of {visible}"
        );
        // The ball is still in the 3-D truth: occluded, not gone.
        assert!(!hovering.state.objects.is_empty());
    }
}

#[test]
fn true_centres_project_inside_their_masks() {
    let rig = rig();
    for name in SHIPPED {
        let scenario = load(name);
        let mut world = SyntheticWorld::new(
            Arc::clone(&scenario),
            rig.clone(),
            &SyntheticConfig::default(),
        );
        let count = scenario.frame_count();
        for frame in [0, count / 3, count / 2, 2 * count / 3] {
            let view = world.render(frame).expect("render");
            for (i, placement) in view.state.objects.iter().enumerate() {
                for camera in CameraId::BOTH {
                    let Some(px) = rig.project(camera, placement.centre) else {
                        continue;
                    };
                    if !rig.intrinsics.contains(px) {
                        continue;
                    }
                    let (x, y) = (px.x.round() as usize, px.y.round() as usize);
                    let width = rig.intrinsics.width as usize;
                    let class = view.eye(camera).classes[y * width + x];
                    // The centre is inside the object's outline; only the hand may cover it.
                    assert!(
                        class == object_class(i)
                            || (class == CLASS_HAND && view.state.hand.is_some()),
                        "{name} frame {frame} {camera}: centre of {} at {px:?} is class {class}",
                        scenario.objects[i].name
                    );
                    if frame == 0 && view.state.hand.is_none() {
                        assert_eq!(class, object_class(i));
                    }
                }
            }
        }
    }
}

#[test]
fn border_objects_are_seen_by_one_eye_only() {
    let scenario = load("one-eye");
    let mut world = SyntheticWorld::new(Arc::clone(&scenario), rig(), &SyntheticConfig::default());
    let view = world.render(0).expect("render");
    let class_of = |name: &str| object_class(scenario.object_index(name).expect("object"));
    assert!(view.left.count(class_of("far-left")) > 300);
    assert_eq!(view.right.count(class_of("far-left")), 0);
    assert!(view.right.count(class_of("far-right")) > 300);
    assert_eq!(view.left.count(class_of("far-right")), 0);
    assert!(
        view.left.count(class_of("middle")) > 300 && view.right.count(class_of("middle")) > 300
    );
}

#[test]
fn the_camera_source_plays_once_or_loops_with_time_running_on() {
    let scenario = load("touch");
    let total = scenario.frame_count();
    let mut camera = SyntheticCamera::new(
        Arc::clone(&scenario),
        rig(),
        SyntheticConfig::default(),
        CameraId::Right,
    );
    assert_eq!(camera.camera(), CameraId::Right);
    assert!(camera.describe().contains("touch.toml"));
    let mut delivered = 0u64;
    let mut last_time = -1.0;
    while let Some(frame) = camera.next_frame().expect("frame") {
        assert_eq!(frame.seq, delivered);
        assert_eq!(frame.camera, CameraId::Right);
        assert!(frame.captured_at.0 > last_time);
        last_time = frame.captured_at.0;
        delivered += 1;
    }
    assert_eq!(delivered, total);
    assert!(camera.next_frame().expect("end").is_none());

    let mut looping = SyntheticCamera::new(
        Arc::clone(&scenario),
        rig(),
        SyntheticConfig::default(),
        CameraId::Left,
    )
    .looping(true);
    let mut first = None;
    for k in 0..=total {
        let frame = looping
            .next_frame()
            .expect("frame")
            .expect("looping never ends");
        if k == 0 {
            first = Some(frame.pixels().to_vec());
        }
        if k == total {
            // The scene starts over, time runs on.
            assert!((frame.captured_at.0 - total as f64 / scenario.fps).abs() < 1e-9);
            let (state, _) = looping.last_truth().expect("truth");
            assert_eq!(state.t.0, 0.0);
            assert_eq!(
                first.as_deref().map(|p| p.len()),
                Some(frame.pixels().len())
            );
        }
    }
}

#[test]
fn a_missing_scenario_file_is_named() {
    let e = Scenario::load("/nonexistent/nowhere.toml").expect_err("missing file");
    assert!(matches!(e, ScenarioError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/nowhere.toml"), "{e}");
}

#[test]
fn render_command_lays_out_images_and_masks_for_training() {
    let out = tempfile::tempdir().expect("temp dir");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_ripley"))
        .args(["render", "--scenario"])
        .arg(scenario_path("touch"))
        .arg("--out")
        .arg(out.path())
        .args(["--frames", "3"])
        .output()
        .expect("run ripley render");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let total = load("touch").frame_count();
    let last = format!("{:04}.png", total - 1);
    for camera in ["left", "right"] {
        for sub in ["images", "masks-hand", "masks-objects", "classes"] {
            let dir = out.path().join(camera).join(sub);
            let mut names: Vec<String> = std::fs::read_dir(&dir)
                .expect("folder")
                .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            assert_eq!(
                names,
                vec![
                    "0000.png".to_string(),
                    format!("{:04}.png", (total - 1) / 2),
                    last.clone()
                ],
                "{}",
                dir.display()
            );
        }
        let image = image::open(out.path().join(camera).join("images/0000.png")).expect("png");
        assert_eq!((image.width(), image.height()), (720, 480));
        let mask = image::open(out.path().join(camera).join("masks-objects/0000.png"))
            .expect("png")
            .to_luma8();
        assert!(mask.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
        assert!(mask.pixels().any(|p| p.0[0] == 255));
    }
    let truth = std::fs::read_to_string(out.path().join("truth.jsonl")).expect("truth");
    assert_eq!(truth.lines().count(), 3);
    let first: serde_json::Value =
        serde_json::from_str(truth.lines().next().expect("line")).expect("json");
    assert_eq!(first["objects"][0]["name"], "red");
    assert!(out.path().join("events.json").exists());
}

#[test]
fn a_paced_camera_that_falls_behind_skips_to_the_frame_due_now() {
    let scenario = load("touch");
    let period = 1.0 / scenario.fps;
    let mut camera = SyntheticCamera::new(
        Arc::clone(&scenario),
        rig(),
        SyntheticConfig::default(),
        CameraId::Left,
    )
    .paced(true);
    let first = camera.next_frame().expect("frame").expect("a first frame");
    assert_eq!(first.captured_at.0, 0.0);
    // A consumer (or a renderer) busy for five frame periods: a camera does not queue
    // what it could not deliver; the next frame is the one due now.
    std::thread::sleep(std::time::Duration::from_secs_f64(5.0 * period));
    let next = camera.next_frame().expect("frame").expect("a next frame");
    let skipped_to = (next.captured_at.0 / period).round();
    assert!(
        skipped_to >= 5.0,
        "delivered frame {skipped_to} after 5 periods"
    );
    // On time again, it delivers frame after frame.
    let after = camera.next_frame().expect("frame").expect("a frame after");
    assert!(after.captured_at.0 > next.captured_at.0);
    assert!(after.captured_at.0 - next.captured_at.0 < 3.5 * period);
}

//! `ripley segment` agrees with the OpenCV peer (`shared/tools/peer_opencv_segmenter.py`)
//! region for region on the same frames and the same decision table: same count, same
//! areas and boxes, centroids and ellipses equal to rounding.
//!
//! Frames come from `shared/tools/make_scene_frames.py`, run into a temp dir; the peer
//! builds the decision table from the scene's histograms and dumps it (`--dump-lut`),
//! and `ripley segment` reads that very table. Needs `../shared/tools` and python3 with
//! numpy and OpenCV: skipped without them, required under CI (CI=true).

mod common;

use common::requirements::{require_python_modules, require_shared};
use common::run_ok;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const INSTALL_HINT: &str = "pip install numpy opencv-python-headless";
/// The JSON rounds lengths to 4 decimals: both sides compute the same exact moments.
const LENGTH_TOLERANCE: f64 = 2e-4;
/// The JSON rounds angles to 6 decimals.
const ANGLE_TOLERANCE: f64 = 2e-6;
/// Below this axis difference the ellipse is (nearly) a circle and its angle is noise.
const CIRCLE_AXIS_DIFFERENCE: f64 = 1e-3;

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad JSON in {}: {e}", path.display()))
}

fn number(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

/// Renders a scene, runs the peer and `ripley segment`, compares; returns the number
/// of regions compared.
fn compare_on_scene(tools: &Path, dir: &Path, seed: u32, foreground: &str) -> usize {
    let scene = dir.join(format!("scene-{seed}-{foreground}"));
    run_ok(
        Command::new("python3")
            .arg(tools.join("make_scene_frames.py"))
            .arg("--out")
            .arg(&scene)
            .args(["--count", "3", "--train-frames", "4", "--fg", foreground])
            .args(["--seed", &seed.to_string()]),
    );
    let lut = scene.join("lut.bin");
    let peer_json = scene.join("peer.json");
    run_ok(
        Command::new("python3")
            .arg(tools.join("peer_opencv_segmenter.py"))
            .arg("--frames")
            .arg(scene.join("frames"))
            .arg("--fg-hist")
            .arg(scene.join("fg_hist.u32"))
            .arg("--bg-hist")
            .arg(scene.join("bg_hist.u32"))
            .arg("--out")
            .arg(&peer_json)
            .arg("--dump-lut")
            .arg(&lut)
            .args(["--repeat", "1"]),
    );
    let ours_json = scene.join("ours.json");
    let stdout = run_ok(
        Command::new(env!("CARGO_BIN_EXE_ripley"))
            .arg("segment")
            .arg("--model")
            .arg(&lut)
            .arg("--frames")
            .arg(scene.join("frames"))
            .arg("--out")
            .arg(&ours_json)
            .args(["--repeat", "1"]),
    );
    let last = stdout.lines().last().unwrap_or_default();
    assert!(
        last.starts_with("ms_per_frame="),
        "last line must be the timing: {last:?}"
    );

    let (peer, ours) = (read_json(&peer_json), read_json(&ours_json));
    let peer_frames = peer["frames"].as_array().expect("peer frames");
    let our_frames = ours["frames"].as_array().expect("our frames");
    assert_eq!(peer_frames.len(), our_frames.len(), "frame counts");
    let mut compared = 0;
    for (p, o) in peer_frames.iter().zip(our_frames) {
        let name = p["frame"].as_str().unwrap_or_default();
        assert_eq!(p["frame"], o["frame"], "frames in the same order");
        let (pr, or) = (
            p["regions"].as_array().expect("peer regions"),
            o["regions"].as_array().expect("our regions"),
        );
        assert_eq!(pr.len(), or.len(), "{name}: region counts");
        for (a, b) in pr.iter().zip(or) {
            let at = format!("{name} region {}", a["label"]);
            assert_eq!(a["label"], b["label"], "{at}: label");
            assert_eq!(a["area_px"], b["area_px"], "{at}: area");
            assert_eq!(a["area_blocks"], b["area_blocks"], "{at}: area in blocks");
            assert_eq!(a["bbox"], b["bbox"], "{at}: bbox");
            for i in 0..2 {
                let (x, y) = (
                    number(&a["centroid"][i], "peer centroid"),
                    number(&b["centroid"][i], "our centroid"),
                );
                assert!(
                    (x - y).abs() <= LENGTH_TOLERANCE,
                    "{at}: centroid {x} vs {y}"
                );
            }
            let (ea, eb) = (&a["ellipse"], &b["ellipse"]);
            for key in ["cx", "cy", "major", "minor"] {
                let (x, y) = (number(&ea[key], key), number(&eb[key], key));
                assert!((x - y).abs() <= LENGTH_TOLERANCE, "{at}: {key} {x} vs {y}");
            }
            let (major, minor) = (number(&ea["major"], "major"), number(&ea["minor"], "minor"));
            if major - minor > CIRCLE_AXIS_DIFFERENCE {
                let (x, y) = (
                    number(&ea["angle_rad"], "angle"),
                    number(&eb["angle_rad"], "angle"),
                );
                assert!(
                    angle_difference(x, y) <= ANGLE_TOLERANCE,
                    "{at}: angle {x} vs {y}"
                );
            }
            compared += 1;
        }
    }
    compared
}

#[test]
fn regions_agree_with_the_opencv_peer() {
    let Some(tools) = require_shared("peer_agreement", "tools") else {
        return;
    };
    if !require_python_modules("peer_agreement", &["numpy", "cv2"], INSTALL_HINT) {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    // The hand alone (few, large regions), then hand and objects (more regions).
    let hand = compare_on_scene(&tools, dir.path(), 5, "hand");
    let all = compare_on_scene(&tools, dir.path(), 11, "all");
    assert!(
        hand >= 3,
        "the hand scene must give regions to compare, got {hand}"
    );
    assert!(
        all > hand,
        "hand + objects must give more regions ({all} vs {hand})"
    );
}

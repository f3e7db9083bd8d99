//! Depth accuracy on the synthetic world: scenes rendered by `SyntheticWorld`, segmented
//! by the real segmenter with the shipped colour models (`config/models/`), hands' ends
//! found by `hand_ends`, matched and ranged by `StereoMatcher::match_pair` (no objecter:
//! every region of the frame goes in), then compared with the scene's ground truth.
//!
//! Promises (the issue's): an object within 1 cm, the hand tip within 2 cm. The default
//! rig sees the table at 0.70–0.91 m from the eyes; the objects tested lie across that
//! whole span (their centres 0.72–0.90 m from the middle eye), since nothing nearer rests on the table.

mod common;

use common::perceive::{depth_scene_text, percepts};
use ripley::camera::synthetic::{Scenario, SceneState, SyntheticWorld};
use ripley::config::Config;
use ripley::geometry::Rig;
use ripley::units::HeadPoint;
use ripley::vision::percept::StereoPercepts;
use std::path::Path;
use std::sync::Arc;

/// The tolerances.
const OBJECT_TOLERANCE_M: f64 = 0.01;
const HAND_TIP_TOLERANCE_M: f64 = 0.02;

/// Renders frame 0 of `text`, segments and ranges it: the percepts and the truth.
fn perceive(text: &str) -> (Rig, StereoPercepts, SceneState) {
    let config = Config::load(Path::new("config/default.toml")).expect("shipped config");
    let rig = Rig::from_config(&config.rig).expect("default rig");
    let scenario = Arc::new(Scenario::parse(text, "depth").expect("scene parses"));
    let mut world = SyntheticWorld::new(scenario, rig.clone(), &config.cameras.synthetic);
    let view = world.render(0).expect("render");
    let percepts = percepts(&config, &view, &rig);
    (rig, percepts, view.state)
}

fn distance(a: HeadPoint, b: HeadPoint) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2) + (a.z - b.z).powi(2)).sqrt()
}

#[test]
fn objects_across_the_table_are_ranged_within_a_centimetre() {
    // Near edge to far edge of the working area, left, middle and right.
    let balls = [[-0.15, -0.12], [0.15, -0.05], [0.0, 0.06], [-0.12, 0.16]];
    // The hand far back, out of the objects' way.
    let (rig, percepts, state) = perceive(&depth_scene_text(
        "",
        &balls,
        [0.2, 0.38, 0.15],
        [0.22, 0.55, 0.21],
    ));
    let mut depths = Vec::new();
    for (i, placement) in state.objects.iter().enumerate() {
        // The matcher triangulates the two silhouettes' centres: the ball's centre.
        let truth = rig.table_to_head(placement.centre);
        let best = percepts
            .objects
            .iter()
            .map(|p| distance(p.position, truth))
            .fold(f64::INFINITY, f64::min);
        let depth = (truth.x * truth.x + truth.y * truth.y + truth.z * truth.z).sqrt();
        depths.push(depth);
        eprintln!("ball {i}: {depth:.3} m from the eyes, ranged {best:.4} m off");
        assert!(
            best <= OBJECT_TOLERANCE_M,
            "ball {i} at {depth:.3} m from the eyes: ranged {best:.4} m off ({} percepts)",
            percepts.objects.len()
        );
    }
    let (near, far) = (
        depths.iter().copied().fold(f64::INFINITY, f64::min),
        depths.iter().copied().fold(0.0, f64::max),
    );
    assert!(
        near < 0.75 && far > 0.85,
        "depths tested {near:.3}–{far:.3} m"
    );
}

#[test]
fn the_hand_tip_is_ranged_within_two_centimetres() {
    // Fingers along the image columns (reaching straight in) and sideways.
    let poses = [
        ([0.0, 0.10, 0.08], [0.02, 0.27, 0.14]),
        ([0.05, 0.20, 0.12], [0.07, 0.37, 0.18]),
        ([-0.05, 0.05, 0.10], [0.12, 0.12, 0.16]),
    ];
    for (tip, wrist) in poses {
        let (rig, percepts, state) = perceive(&depth_scene_text("", &[], tip, wrist));
        let truth = rig.table_to_head(state.hand.expect("the hand is in the scene").tip);
        let best = percepts
            .hands
            .iter()
            .map(|h| distance(h.tip, truth))
            .fold(f64::INFINITY, f64::min);
        eprintln!("tip {tip:?} wrist {wrist:?}: ranged {best:.4} m off");
        assert!(
            best <= HAND_TIP_TOLERANCE_M,
            "tip at {tip:?} (wrist {wrist:?}): ranged {best:.4} m off ({} hand percepts)",
            percepts.hands.len()
        );
    }
}

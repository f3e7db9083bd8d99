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

/// A pointing pose as the episode generator scripts one (`generator.rs`, `Action::Point`):
/// the tip `d` back from the target's centre along `along` and `rise` above it, aimed
/// at the centre, the wrist 16 cm back along the finger and 1 cm up.
fn pointing_pose(target: [f64; 3], along: [f64; 2], d: f64, rise: f64) -> ([f64; 3], [f64; 3]) {
    let n = along[0].hypot(along[1]);
    let (ax, ay) = (along[0] / n, along[1] / n);
    let tip = [target[0] - ax * d, target[1] - ay * d, target[2] + rise];
    let to = [target[0] - tip[0], target[1] - tip[1], target[2] - tip[2]];
    let m = (to[0] * to[0] + to[1] * to[1] + to[2] * to[2]).sqrt();
    let wrist = [
        tip[0] - to[0] / m * 0.16,
        tip[1] - to[1] / m * 0.16,
        tip[2] - to[2] / m * 0.16 + 0.01,
    ];
    (tip, wrist)
}

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let na = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    (dot / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The head-frame direction's two parts: its angle across the view (in the image
/// plane) and its slope in depth (out of it), degrees.
fn across_and_slope(d: [f64; 3]) -> (f64, f64) {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    (
        d[1].atan2(d[0]).to_degrees(),
        (d[2] / n).asin().to_degrees(),
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Issue 11's instrument: 20 pointing poses as the generator makes them, from the far
/// side (the human's, reaching towards the robot) and from the side, aimed at a 5 cm
/// ball, and the angle between the percept's hand direction and the scene's true
/// wrist → tip direction. The palm's axis (`direction`: tip − axis point) runs to the
/// palm's middle, beside the finger that lies along one edge of the palm; the finger's
/// own line (`finger_direction`) follows the finger across the view. A side approach's
/// image line runs along the epipolar rows, where stereo cannot see the slope in depth:
/// those keep the ranged slope's error.
#[test]
fn the_fingers_ray_follows_the_finger() {
    // (target x, y; along x, y; d, rise): the generator's ranges, spread over the table.
    let far = [
        ([-0.15, -0.08], [0.2, -1.0], 0.14, 0.08),
        ([-0.05, -0.06], [-0.25, -1.0], 0.18, 0.12),
        ([0.05, -0.09], [0.1, -1.0], 0.20, 0.07),
        ([0.16, -0.05], [-0.3, -1.0], 0.13, 0.10),
        ([0.0, 0.0], [0.0, -1.0], 0.16, 0.13),
        ([-0.18, 0.02], [0.3, -1.0], 0.15, 0.06),
        ([0.12, 0.03], [0.15, -1.0], 0.21, 0.09),
        ([-0.08, -0.11], [-0.1, -1.0], 0.12, 0.11),
        ([0.08, -0.12], [0.28, -1.0], 0.17, 0.14),
        ([-0.02, 0.04], [-0.2, -1.0], 0.19, 0.08),
    ];
    let side = [
        ([-0.15, -0.05], [1.0, 0.2], 0.15, 0.08),
        ([0.14, 0.0], [-1.0, -0.25], 0.18, 0.12),
        ([-0.10, 0.05], [1.0, -0.1], 0.20, 0.07),
        ([0.18, -0.08], [-1.0, 0.3], 0.13, 0.10),
        ([-0.05, -0.10], [1.0, 0.0], 0.16, 0.13),
        ([0.06, 0.08], [-1.0, 0.1], 0.14, 0.06),
        ([-0.17, 0.10], [1.0, -0.3], 0.21, 0.09),
        ([0.10, -0.12], [-1.0, -0.05], 0.12, 0.11),
        ([-0.02, -0.02], [1.0, 0.28], 0.17, 0.14),
        ([0.03, 0.02], [-1.0, -0.2], 0.19, 0.08),
    ];
    let mut palm_errors = Vec::new();
    let mut finger_errors = Vec::new();
    let mut far_finger = Vec::new();
    for (approach, poses) in [("far", &far), ("side", &side)] {
        for &(at, along, d, rise) in poses {
            let target = [at[0], at[1], 0.025];
            let (tip, wrist) = pointing_pose(target, along, d, rise);
            let (rig, percepts, state) = perceive(&depth_scene_text("", &[at], tip, wrist));
            let pose = state.hand.expect("the hand is in the scene");
            let (t, w) = (rig.table_to_head(pose.tip), rig.table_to_head(pose.wrist));
            let truth = [t.x - w.x, t.y - w.y, t.z - w.z];
            let Some(hand) = percepts
                .hands
                .iter()
                .min_by(|a, b| distance(a.tip, t).total_cmp(&distance(b.tip, t)))
            else {
                panic!("{approach} pose at {at:?}: no hand percept");
            };
            let palm = angle_deg(hand.direction, truth);
            let finger = hand.finger_direction.map(|f| angle_deg(f, truth));
            let (ta, ts) = across_and_slope(truth);
            let (pa, ps) = across_and_slope(hand.direction);
            let (fa, fs) = hand
                .finger_direction
                .map_or((f64::NAN, f64::NAN), across_and_slope);
            eprintln!(
                "{approach:4} at {at:?} along {along:?}: palm {palm:5.1}° (across {:+5.1}, slope {:+5.1}), \
                 finger {:5.1}° (across {:+5.1}, slope {:+5.1})",
                pa - ta,
                ps - ts,
                finger.unwrap_or(f64::NAN),
                fa - ta,
                fs - ts,
            );
            palm_errors.push(palm);
            let finger =
                finger.unwrap_or_else(|| panic!("{approach} pose at {at:?}: no finger line"));
            finger_errors.push(finger);
            if approach == "far" {
                far_finger.push(finger);
            }
        }
    }
    let (palm, finger) = (median(palm_errors), median(finger_errors));
    let far_worst = far_finger.iter().copied().fold(0.0, f64::max);
    eprintln!("median error: palm {palm:.1}°, finger {finger:.1}°; far side worst {far_worst:.1}°");
    assert!(finger < palm, "finger {finger:.1}° vs palm {palm:.1}°");
    // From the far side both eyes see the finger's line across their rows, and the ray
    // it casts passes within a 5 cm ball's radius at the 12–22 cm of the generator.
    assert!(far_worst < 5.0, "far side worst {far_worst:.1}°");
}

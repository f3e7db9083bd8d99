//! Generated episodes: scenario files sampled from a small grammar of what people do
//! at a table (docs/EVALUATION.md, "Generated episodes"). An episode is 1–6 objects
//! (colour, two close hues now and then, shape, size 3–9 cm, anywhere both eyes see),
//! one scripted hand action (touch from above, the side or the front; a quick tap; a
//! near miss; pick up, lift, carry and put down; a push along the table; pointing with
//! a dwell; a hand resting on the table; a hand hiding an object; an object carried out
//! of view and back), sometimes a second hand touching at the same time, and the
//! conditions (light, colour temperature, drift, camera tinges, noise, blur, cloth).
//!
//! Everything follows from the seed (ChaCha8): the same seed gives the same file.
//! The text is the scenario format itself, and every episode is parsed back before it
//! is handed out, so a generated file is a valid scenario by construction.

use super::render::object_solid;
use super::scenario::{Cloth, SceneObject, SolidShape};
use super::{Scenario, ScenarioError};
use crate::units::{Meters, Rgb8, TablePoint};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Frame rate of generated episodes (the shipped scenarios' rate).
pub const EPISODE_FPS: f64 = 15.0;
/// Fewest and most objects in an episode.
pub const OBJECT_COUNT: (usize, usize) = (1, 6);
/// Smallest and largest object size (diameter or edge), metres.
pub const OBJECT_SIZE_M: (f64, f64) = (0.03, 0.09);
/// The table area both eyes see (x, y), metres: the default rig's working area.
pub const VIEW_X_M: (f64, f64) = (-0.24, 0.24);
/// See [`VIEW_X_M`].
pub const VIEW_Y_M: (f64, f64) = (-0.14, 0.24);
/// Hand speeds of the scripted action, metres a second.
pub const SPEED_MPS: (f64, f64) = (0.05, 0.8);
/// How fast the hand comes in from out of view and leaves again, metres a second.
pub const TRANSIT_SPEED_MPS: f64 = 0.4;
/// Lift heights of a pick-up, metres.
pub const LIFT_M: (f64, f64) = (0.02, 0.25);
/// Carry distances along the table, metres.
pub const CARRY_M: (f64, f64) = (0.05, 0.35);
/// Push distances along the table, metres.
pub const PUSH_M: (f64, f64) = (0.05, 0.15);
/// Pointing dwells, seconds.
pub const DWELL_S: (f64, f64) = (0.5, 3.0);
/// Near-miss gaps between the fingertip and the object's surface, metres.
pub const NEAR_MISS_GAP_M: (f64, f64) = (0.02, 0.04);
/// Longest contact of a quick tap, seconds.
pub const TAP_MAX_S: f64 = 0.3;
/// Free space kept between objects' footprints, metres (room for a finger).
const OBJECT_CLEARANCE_M: f64 = 0.025;
/// How far before the contact the hand's final approach starts, metres.
const APPROACH_M: f64 = 0.12;
/// Where the fingertip waits out of view of both eyes: beyond the human's edge, high.
const OUT_OF_VIEW_Y_M: f64 = 0.62;
const OUT_OF_VIEW_Z_M: f64 = 0.26;
/// The fingertip's distance from a surface it touches, metres (on it, within rounding).
const CONTACT_GAP_M: f64 = 0.002;

/// The palette objects are drawn from: hues the shipped object models were trained on.
const PALETTE: [(&str, Rgb8); 6] = [
    ("red", Rgb8::new(0xc8, 0x32, 0x2d)),
    ("green", Rgb8::new(0x2e, 0x9e, 0x4a)),
    ("yellow", Rgb8::new(0xe3, 0xc2, 0x2a)),
    ("blue", Rgb8::new(0x3a, 0x78, 0xe0)),
    ("orange", Rgb8::new(0xe0, 0x7a, 0x1f)),
    ("purple", Rgb8::new(0x8a, 0x3f, 0xc0)),
];

/// Why episodes could not be generated or written.
#[derive(Debug, thiserror::Error)]
pub enum GeneratorError {
    /// A generated text did not parse: a defect of the generator, named by its seed.
    #[error("episode of seed {seed} is not a valid scenario: {source}")]
    Invalid {
        /// The episode's seed.
        seed: u64,
        /// The parser's complaint.
        source: ScenarioError,
    },
    /// The output folder or a file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
}

/// The actions of the grammar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Touch,
    Tap,
    NearMiss,
    PickPlace,
    Push,
    Point,
    Rest,
    Occlude,
    OutOfView,
}

impl Action {
    /// Every action, in the order they are sampled from.
    pub const ALL: [Action; 9] = [
        Action::Touch,
        Action::Tap,
        Action::NearMiss,
        Action::PickPlace,
        Action::Push,
        Action::Point,
        Action::Rest,
        Action::Occlude,
        Action::OutOfView,
    ];

    /// Its label in episode files.
    pub fn as_str(self) -> &'static str {
        match self {
            Action::Touch => "touch",
            Action::Tap => "tap",
            Action::NearMiss => "near_miss",
            Action::PickPlace => "pick_place",
            Action::Push => "push",
            Action::Point => "point",
            Action::Rest => "rest",
            Action::Occlude => "occlude",
            Action::OutOfView => "out_of_view",
        }
    }
}

/// Where a reaching hand comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Approach {
    Above,
    Side,
    Front,
}

impl Approach {
    fn as_str(self) -> &'static str {
        match self {
            Approach::Above => "above",
            Approach::Side => "side",
            Approach::Front => "front",
        }
    }

    /// Wrist relative to the tip for this approach (`side`: −1 from the left, +1 the right).
    fn wrist_offset(self, side: f64) -> Vector3<f64> {
        match self {
            Approach::Above => Vector3::new(0.0, 0.07, 0.15),
            Approach::Side => Vector3::new(0.16 * side, 0.04, 0.06),
            Approach::Front => Vector3::new(0.0, 0.16, 0.06),
        }
    }
}

/// One generated episode: its seed, file name and scenario text.
#[derive(Clone, Debug)]
pub struct Episode {
    /// The seed everything in it follows from (also the scenario's `seed`).
    pub seed: u64,
    /// `episode-<seed>.toml`.
    pub file_name: String,
    /// The scenario file's text.
    pub text: String,
    /// The parsed scenario.
    pub scenario: Scenario,
}

/// A pose of one hand: fingertip and wrist.
#[derive(Clone, Copy, Debug)]
struct Pose {
    tip: Vector3<f64>,
    wrist: Vector3<f64>,
}

impl Pose {
    fn new(tip: Vector3<f64>, wrist_offset: Vector3<f64>) -> Self {
        Pose {
            tip,
            wrist: tip + wrist_offset,
        }
    }

    fn shifted(self, by: Vector3<f64>) -> Self {
        Pose {
            tip: self.tip + by,
            wrist: self.wrist + by,
        }
    }

    fn direction(&self) -> Vector3<f64> {
        (self.tip - self.wrist).normalize()
    }

    /// The same hand drawn back along its finger by `distance`.
    fn backed(self, distance: f64) -> Self {
        self.shifted(-self.direction() * distance)
    }
}

/// One hand's keyframes as they are being scripted.
#[derive(Default)]
struct Track {
    t: f64,
    keys: Vec<(f64, Pose, Option<String>)>,
}

impl Track {
    fn starting(t: f64, pose: Pose) -> Self {
        Track {
            t,
            keys: vec![(t, pose, None)],
        }
    }

    fn last(&self) -> Option<Pose> {
        self.keys.last().map(|k| k.1)
    }

    /// Moves to `pose` at `speed` (of the fingertip); at least one frame.
    fn move_to(&mut self, pose: Pose, speed: f64) {
        let from = self.last().map_or(pose.tip, |p| p.tip);
        let span = ((pose.tip - from).norm() / speed).max(1.0 / EPISODE_FPS);
        self.t += span;
        self.keys.push((self.t, pose, None));
    }

    fn wait(&mut self, seconds: f64) {
        if let Some(pose) = self.last() {
            self.t += seconds.max(1.0 / EPISODE_FPS);
            self.keys.push((self.t, pose, None));
        }
    }

    /// Sets the grip at the last keyframe: `Some(name)` holds, `Some("")` lets go.
    fn grip(&mut self, holding: &str) {
        if let Some(k) = self.keys.last_mut() {
            k.2 = Some(holding.to_string());
        }
    }
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.random_range(lo..=hi)
}

/// Rotates a colour's hue by `degrees` (HSV), keeping saturation and value.
fn shift_hue(c: Rgb8, degrees: f64) -> Rgb8 {
    let [r, g, b] = [c.r, c.g, c.b].map(|v| f64::from(v) / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let hue = if delta <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / delta + 2.0)
    } else {
        60.0 * ((r - g) / delta + 4.0)
    };
    let h = (hue + degrees).rem_euclid(360.0) / 60.0;
    let x = delta * (1.0 - (h.rem_euclid(2.0) - 1.0).abs());
    let (r1, g1, b1) = match h as u32 {
        0 => (delta, x, 0.0),
        1 => (x, delta, 0.0),
        2 => (0.0, delta, x),
        3 => (0.0, x, delta),
        4 => (x, 0.0, delta),
        _ => (delta, 0.0, x),
    };
    let byte = |v: f64| ((v + min) * 255.0).round().clamp(0.0, 255.0) as u8;
    Rgb8::new(byte(r1), byte(g1), byte(b1))
}

fn footprint_clear(
    objects: &[SceneObject],
    shape: SolidShape,
    size: f64,
    x: f64,
    y: f64,
    skip: Option<usize>,
) -> bool {
    // Discs of the size's half-diagonal (boxes) keep the test simple and on the safe side.
    let reach = |shape: SolidShape, size: f64| {
        if shape == SolidShape::Box {
            size * std::f64::consts::FRAC_1_SQRT_2
        } else {
            size / 2.0
        }
    };
    objects.iter().enumerate().all(|(i, o)| {
        Some(i) == skip
            || (o.rest.x - x).hypot(o.rest.y - y)
                >= reach(o.shape, o.size.0) + reach(shape, size) + OBJECT_CLEARANCE_M
    })
}

fn in_view(x: f64, y: f64, margin: f64) -> bool {
    (VIEW_X_M.0 + margin..=VIEW_X_M.1 - margin).contains(&x)
        && (VIEW_Y_M.0 + margin..=VIEW_Y_M.1 - margin).contains(&y)
}

fn sample_objects(rng: &mut ChaCha8Rng) -> (Vec<SceneObject>, bool) {
    let wanted = rng.random_range(OBJECT_COUNT.0..=OBJECT_COUNT.1);
    let close_hues = wanted >= 2 && rng.random_bool(0.3);
    let mut objects: Vec<SceneObject> = Vec::new();
    let mut attempts = 0;
    while objects.len() < wanted && attempts < 400 {
        attempts += 1;
        let shape =
            [SolidShape::Ball, SolidShape::Box, SolidShape::Cylinder][rng.random_range(0..3)];
        let size = uniform(rng, OBJECT_SIZE_M);
        let half = size / 2.0;
        let x = uniform(rng, (VIEW_X_M.0 + half, VIEW_X_M.1 - half));
        let y = uniform(rng, (VIEW_Y_M.0 + half, VIEW_Y_M.1 - half));
        if !footprint_clear(&objects, shape, size, x, y, None) {
            continue;
        }
        let (word, colour) = if close_hues && objects.len() == 1 {
            // Two close hues in one scene: the second object is the first's hue, turned a little.
            let first = objects[0].color;
            let turn = uniform(rng, (12.0, 20.0)) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            ("close", shift_hue(first, turn))
        } else {
            PALETTE[rng.random_range(0..PALETTE.len())]
        };
        objects.push(SceneObject {
            name: format!("{word}-{}-{}", shape.as_str(), objects.len()),
            shape,
            color: colour,
            size: Meters(size),
            rest: TablePoint::new(x, y, half),
        });
    }
    (objects, close_hues)
}

/// Where the fingertip touches `object` coming along `direction`: its surface, a
/// hair's breadth before it (`gap` metres further back).
fn contact_tip(
    object: &SceneObject,
    centre: Vector3<f64>,
    direction: Vector3<f64>,
    gap: f64,
) -> Vector3<f64> {
    let (solid, _) = object_solid(object, centre.into());
    let start = centre - direction;
    let hit = solid
        .intersect(&start.into(), &direction)
        .unwrap_or(1.0 - object.radius().0);
    start + direction * (hit - gap)
}

fn out_of_view_pose(x: f64, side: f64) -> Pose {
    Pose::new(
        Vector3::new(x, OUT_OF_VIEW_Y_M, OUT_OF_VIEW_Z_M),
        Vector3::new(0.04 * side, 0.14, 0.05),
    )
}

/// What the grammar scripted: hands, slides, labels.
struct Script {
    first: Track,
    second: Option<Track>,
    slides: Vec<(usize, f64, f64, [f64; 2])>,
    labels: std::collections::BTreeMap<String, String>,
}

impl Script {
    fn label(&mut self, key: &str, value: impl ToString) {
        self.labels.insert(key.to_string(), value.to_string());
    }
}

/// Scripts one reach-and-touch (also a tap or a near miss) of `object` on `track`.
fn reach(
    track: &mut Track,
    object: &SceneObject,
    approach: Approach,
    side: f64,
    speed: f64,
    gap: f64,
    dwell: f64,
) {
    let offset = approach.wrist_offset(side);
    let dir = (-offset).normalize();
    let tip = contact_tip(object, object.rest.to_na().coords, dir, gap);
    let contact = Pose::new(tip, offset);
    let pre = contact.backed(APPROACH_M);
    track.move_to(pre, TRANSIT_SPEED_MPS);
    track.move_to(contact, speed);
    track.wait(dwell);
    track.move_to(pre, speed);
}

fn leave(track: &mut Track, side: f64) {
    let x = track.last().map_or(0.0, |p| p.tip.x);
    track.move_to(out_of_view_pose(x, side), TRANSIT_SPEED_MPS);
}

/// A free resting place for `index` at `distance` from where it is, if one is found.
fn free_place(
    rng: &mut ChaCha8Rng,
    objects: &[SceneObject],
    index: usize,
    distance: f64,
) -> Option<[f64; 2]> {
    let o = objects.get(index)?;
    for _ in 0..60 {
        let angle = uniform(rng, (0.0, std::f64::consts::TAU));
        let (x, y) = (
            o.rest.x + distance * angle.cos(),
            o.rest.y + distance * angle.sin(),
        );
        if in_view(x, y, o.radius().0 + 0.01)
            && footprint_clear(objects, o.shape, o.size.0, x, y, Some(index))
        {
            return Some([x, y]);
        }
    }
    None
}

fn script_action(
    rng: &mut ChaCha8Rng,
    objects: &[SceneObject],
    action: Action,
    script: &mut Script,
) -> Action {
    let target = rng.random_range(0..objects.len());
    let Some(object) = objects.get(target) else {
        return action;
    };
    let side = if object.rest.x >= 0.0 { 1.0 } else { -1.0 };
    let speed = uniform(rng, SPEED_MPS);
    let c = object.rest.to_na().coords;
    script.label("target", &object.name);
    let track = &mut script.first;
    match action {
        Action::Touch | Action::Tap | Action::NearMiss => {
            let approach =
                [Approach::Above, Approach::Side, Approach::Front][rng.random_range(0..3)];
            let (speed, gap, dwell) = match action {
                Action::Tap => {
                    // Contact is the dwell plus a centimetre each way at the speed: under TAP_MAX_S.
                    let speed = speed.max(0.25);
                    let dwell = uniform(rng, (0.0, TAP_MAX_S - 2.0 * 0.01 / speed - 0.1));
                    (speed, CONTACT_GAP_M, dwell)
                }
                Action::NearMiss => (
                    speed,
                    uniform(rng, NEAR_MISS_GAP_M),
                    uniform(rng, (0.2, 1.0)),
                ),
                _ => (speed, CONTACT_GAP_M, uniform(rng, (0.4, 1.5))),
            };
            script.label("approach", approach.as_str());
            script.label("speed_mps", format!("{speed:.3}"));
            reach(&mut script.first, object, approach, side, speed, gap, dwell);
            leave(&mut script.first, side);
        }
        Action::PickPlace | Action::OutOfView => {
            let lift = uniform(rng, LIFT_M);
            let carry = uniform(rng, CARRY_M);
            let Some(place) = free_place(rng, objects, target, carry)
                .or_else(|| free_place(rng, objects, target, CARRY_M.0))
            else {
                return script_action(rng, objects, Action::Touch, script);
            };
            let offset = Approach::Above.wrist_offset(side);
            let tip = contact_tip(object, c, Vector3::new(0.0, 0.0, -1.0), CONTACT_GAP_M);
            let grab = Pose::new(tip, offset);
            track.move_to(
                grab.shifted(Vector3::new(0.0, 0.0, APPROACH_M)),
                TRANSIT_SPEED_MPS,
            );
            track.move_to(grab, speed);
            track.wait(0.3);
            track.grip(&object.name);
            let up = Vector3::new(0.0, 0.0, lift);
            track.move_to(grab.shifted(up), speed);
            let moved = Vector3::new(place[0] - c.x, place[1] - c.y, 0.0);
            if action == Action::OutOfView {
                let away = Vector3::new(0.0, OUT_OF_VIEW_Y_M - tip.y, OUT_OF_VIEW_Z_M - tip.z);
                track.move_to(grab.shifted(away), speed.max(TRANSIT_SPEED_MPS));
                track.wait(uniform(rng, (0.8, 2.0)));
            }
            track.move_to(grab.shifted(up + moved), speed);
            track.move_to(grab.shifted(moved), speed);
            track.grip("");
            track.wait(0.2);
            track.move_to(
                grab.shifted(moved + Vector3::new(0.0, 0.0, APPROACH_M)),
                speed,
            );
            leave(track, side);
            script.label("speed_mps", format!("{speed:.3}"));
            script.label("lift_m", format!("{lift:.3}"));
            script.label("carry_m", format!("{:.3}", moved.norm()));
        }
        Action::Push => {
            let distance = uniform(rng, PUSH_M);
            // Towards the robot (from the front) or sideways towards the table's middle.
            let dirs = [Vector3::new(0.0, -1.0, 0.0), Vector3::new(-side, 0.0, 0.0)];
            let found = dirs.iter().find_map(|d| {
                let end = c + d * distance;
                (in_view(end.x, end.y, object.radius().0 + 0.01)
                    && footprint_clear(
                        objects,
                        object.shape,
                        object.size.0,
                        end.x,
                        end.y,
                        Some(target),
                    ))
                .then_some((*d, end))
            });
            let Some((dir, end)) = found else {
                return script_action(rng, objects, Action::Touch, script);
            };
            let height = (object.radius().0).max(0.012);
            let centre_line = Vector3::new(c.x, c.y, height);
            let tip = contact_tip(object, c, dir, CONTACT_GAP_M);
            let tip = Vector3::new(tip.x, tip.y, centre_line.z);
            let offset = -dir * 0.15 + Vector3::new(0.0, 0.0, 0.05) + Vector3::new(0.0, 0.04, 0.0);
            let contact = Pose::new(tip, offset);
            track.move_to(
                contact
                    .backed(APPROACH_M)
                    .shifted(Vector3::new(0.0, 0.0, 0.05)),
                TRANSIT_SPEED_MPS,
            );
            track.move_to(contact, speed.min(0.3));
            track.wait(0.2);
            let from = track.t;
            let pushed = end - c;
            track.move_to(contact.shifted(pushed), speed);
            script.slides.push((target, from, track.t, [end.x, end.y]));
            track.wait(0.3);
            track.move_to(
                contact
                    .shifted(pushed)
                    .backed(APPROACH_M)
                    .shifted(Vector3::new(0.0, 0.0, 0.06)),
                speed,
            );
            leave(track, side);
            script.label("speed_mps", format!("{speed:.3}"));
            script.label("push_m", format!("{distance:.3}"));
        }
        Action::Point => {
            let dwell = uniform(rng, DWELL_S);
            let mut pose = None;
            let mut from = "far";
            for _ in 0..40 {
                let from_side = rng.random_bool(0.5);
                let d = uniform(rng, (0.12, 0.22));
                let rise = uniform(rng, (0.06, 0.14));
                let along = if from_side {
                    Vector3::new(-side, uniform(rng, (-0.3, 0.3)), 0.0)
                } else {
                    Vector3::new(uniform(rng, (-0.3, 0.3)), -1.0, 0.0)
                }
                .normalize();
                let tip = c - along * d + Vector3::new(0.0, 0.0, rise);
                if !in_view(tip.x, tip.y, 0.02) {
                    continue;
                }
                let dir = (c - tip).normalize();
                pose = Some(Pose::new(tip, -dir * 0.16 + Vector3::new(0.0, 0.0, 0.01)));
                if from_side {
                    from = "side";
                }
                break;
            }
            let Some(pointing) = pose else {
                return script_action(rng, objects, Action::Touch, script);
            };
            track.move_to(
                pointing.backed(0.05).shifted(Vector3::new(0.0, 0.0, 0.05)),
                TRANSIT_SPEED_MPS,
            );
            track.move_to(pointing, speed.min(0.3));
            // Still for the dwell as the frames see it: velocities are frame differences,
            // so the first still frame comes a frame after the arrival.
            track.wait(dwell + 2.0 / EPISODE_FPS);
            leave(track, side);
            script.label("dwell_s", format!("{dwell:.2}"));
            // From the table's side the finger's image line runs along the eyes' rows.
            script.label("point_from", from);
        }
        Action::Rest => {
            let mut place = None;
            for _ in 0..60 {
                let angle = uniform(rng, (0.0, std::f64::consts::TAU));
                let d = object.radius().0 + uniform(rng, (0.05, 0.09));
                let tip = Vector3::new(c.x + d * angle.cos(), c.y + d * angle.sin(), 0.0105);
                let pose = Pose::new(tip, Vector3::new(0.02 * side, 0.16, 0.025));
                let clear = objects.iter().all(|o| {
                    let solid = object_solid(o, o.rest.to_na()).0;
                    [pose.tip, pose.wrist, (pose.tip + pose.wrist) / 2.0]
                        .iter()
                        .all(|p| solid.distance(&(*p).into()) > 0.05)
                });
                if clear && in_view(tip.x, tip.y, 0.02) {
                    place = Some(pose);
                    break;
                }
            }
            let Some(rest) = place else {
                return script_action(rng, objects, Action::Point, script);
            };
            track.move_to(
                rest.shifted(Vector3::new(0.0, 0.0, 0.08)),
                TRANSIT_SPEED_MPS,
            );
            track.move_to(rest, speed.min(0.3));
            let still = uniform(rng, (1.0, 3.0));
            track.wait(still);
            track.move_to(rest.shifted(Vector3::new(0.0, 0.0, 0.08)), speed.min(0.3));
            leave(track, side);
            script.label("rest_s", format!("{still:.2}"));
        }
        Action::Occlude => {
            let height = uniform(rng, (0.06, 0.12));
            // Tip ahead of the wrist and a little up, so that its ray meets nothing.
            let pose = Pose::new(
                Vector3::new(c.x, c.y - 0.02, 2.0 * object.radius().0 + height),
                Vector3::new(0.0, 0.16, -0.01),
            );
            track.move_to(pose, TRANSIT_SPEED_MPS.min(speed.max(0.2)));
            track.wait(uniform(rng, (1.0, 2.0)));
            leave(track, side);
            script.label("hover_m", format!("{height:.3}"));
        }
    }
    action
}

fn sample_conditions(rng: &mut ChaCha8Rng, script: &mut Script) -> String {
    let mut out = String::from("\n[conditions]\n");
    let default_light = rng.random_bool(0.4);
    let (light, temperature) = if default_light {
        (1.0, 6500.0)
    } else {
        (uniform(rng, (0.5, 1.6)), uniform(rng, (3000.0, 9000.0)))
    };
    let drift = if rng.random_bool(0.25) {
        uniform(rng, (-0.3, 0.3))
    } else {
        0.0
    };
    let tinge = |rng: &mut ChaCha8Rng| -> [f64; 3] {
        if rng.random_bool(0.4) {
            std::array::from_fn(|_| uniform(rng, (0.92, 1.08)))
        } else {
            [1.0; 3]
        }
    };
    let (left, right) = (tinge(rng), tinge(rng));
    let noise = if rng.random_bool(0.4) {
        Some(uniform(rng, (1.0, 8.0)))
    } else {
        None
    };
    let exposure = if rng.random_bool(0.2) {
        uniform(rng, (0.01, 0.04))
    } else {
        0.0
    };
    let cloth = match rng.random_range(0..10) {
        0..=5 => Cloth::Navy,
        6 | 7 => Cloth::Grey,
        _ => Cloth::DarkGreen,
    };
    let _ = writeln!(out, "light = {light:.3}");
    let _ = writeln!(out, "temperature_k = {temperature:.0}");
    let _ = writeln!(out, "drift = {drift:.3}");
    let fmt3 = |g: [f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", g[0], g[1], g[2]);
    let _ = writeln!(out, "left_tinge = {}", fmt3(left));
    let _ = writeln!(out, "right_tinge = {}", fmt3(right));
    if let Some(sigma) = noise {
        let _ = writeln!(out, "noise_sigma = {sigma:.2}");
    }
    let _ = writeln!(out, "exposure_s = {exposure:.3}");
    let _ = writeln!(out, "cloth = \"{}\"", cloth.as_str());
    script.label("tinged", left != [1.0; 3] || right != [1.0; 3]);
    script.label("noisy", noise.is_some());
    out
}

fn key_lines(out: &mut String, table: &str, track: &Track) {
    for (t, pose, grip) in &track.keys {
        let p = |v: Vector3<f64>| format!("[{:.4}, {:.4}, {:.4}]", v.x, v.y, v.z.max(0.0));
        let _ = write!(
            out,
            "\n[[{table}]]\nt = {t:.4}\ntip = {}\nwrist = {}\n",
            p(pose.tip),
            p(pose.wrist)
        );
        if let Some(g) = grip {
            let _ = writeln!(out, "holding = \"{g}\"");
        }
    }
}

/// The text of the episode of `seed`.
fn episode_text(seed: u64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (objects, close_hues) = sample_objects(&mut rng);
    let action = Action::ALL[rng.random_range(0..Action::ALL.len())];
    let first_side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let start = uniform(&mut rng, (0.2, 0.8));
    let mut script = Script {
        first: Track::starting(start, out_of_view_pose(0.1 * first_side, first_side)),
        second: None,
        slides: Vec::new(),
        labels: std::collections::BTreeMap::new(),
    };
    let done = script_action(&mut rng, &objects, action, &mut script);
    script.label("action", done.as_str());
    script.label("objects", objects.len());
    script.label("close_hues", close_hues);
    // A second hand touches another object at the same time, now and then.
    let two_hands = objects.len() >= 2 && rng.random_bool(0.2);
    if two_hands {
        let first_target = objects
            .iter()
            .position(|o| script.labels.get("target") == Some(&o.name));
        let other = (0..objects.len())
            .find(|i| Some(*i) != first_target)
            .unwrap_or(0);
        if let Some(object) = objects.get(other) {
            let side = if object.rest.x >= 0.0 { 1.0 } else { -1.0 };
            let mut track = Track::starting(
                start + uniform(&mut rng, (0.3, 1.2)),
                out_of_view_pose(0.2 * side, side),
            );
            let speed = uniform(&mut rng, (0.1, 0.4));
            reach(
                &mut track,
                object,
                Approach::Side,
                side,
                speed,
                CONTACT_GAP_M,
                uniform(&mut rng, (0.4, 1.2)),
            );
            leave(&mut track, side);
            script.label("second_target", &object.name);
            script.second = Some(track);
        }
    }
    script.label("two_hands", script.second.is_some());
    let conditions = sample_conditions(&mut rng, &mut script);
    let end = script
        .first
        .t
        .max(script.second.as_ref().map_or(0.0, |t| t.t));
    let duration = (end + 0.6).ceil();

    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Generated by `ripley scenarios generate` (seed {seed})."
    );
    let _ = writeln!(
        out,
        "name = \"episode-{seed}\"\nduration_s = {duration:.1}\nfps = {EPISODE_FPS:.1}\nseed = {seed}"
    );
    out.push_str("\n[labels]\n");
    for (k, v) in &script.labels {
        let _ = writeln!(out, "{k} = \"{v}\"");
    }
    out.push_str(&conditions);
    for o in &objects {
        let _ = write!(
            out,
            "\n[[objects]]\nname = \"{}\"\nshape = \"{}\"\ncolor = \"{}\"\nsize_m = {:.4}\nat = [{:.4}, {:.4}]\n",
            o.name,
            o.shape.as_str(),
            o.color.to_hex(),
            o.size.0,
            o.rest.x,
            o.rest.y
        );
    }
    key_lines(&mut out, "hand", &script.first);
    if let Some(second) = &script.second {
        key_lines(&mut out, "second_hand", second);
    }
    for (object, from, until, to) in &script.slides {
        let name = objects.get(*object).map_or("", |o| o.name.as_str());
        let _ = write!(
            out,
            "\n[[slide]]\nobject = \"{name}\"\nfrom_s = {from:.4}\nuntil_s = {until:.4}\nto = [{:.4}, {:.4}]\n",
            to[0], to[1]
        );
    }
    out
}

/// The episode of `seed`, parsed back.
pub fn generate_episode(seed: u64) -> Result<Episode, GeneratorError> {
    let text = episode_text(seed);
    let file_name = format!("episode-{seed}.toml");
    let scenario = Scenario::parse(&text, &file_name)
        .map_err(|source| GeneratorError::Invalid { seed, source })?;
    Ok(Episode {
        seed,
        file_name,
        text,
        scenario,
    })
}

/// The seeds of `count` episodes from `first`: consecutive.
pub fn episode_seeds(first: u64, count: usize) -> impl Iterator<Item = u64> {
    (0..count as u64).map(move |k| first.wrapping_add(k))
}

/// Writes the `count` episodes from seed `first` into `dir` (made if missing); returns their paths.
pub fn write_episodes(
    dir: &Path,
    first: u64,
    count: usize,
) -> Result<Vec<PathBuf>, GeneratorError> {
    std::fs::create_dir_all(dir).map_err(|source| GeneratorError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    episode_seeds(first, count)
        .map(|seed| {
            let episode = generate_episode(seed)?;
            let path = dir.join(&episode.file_name);
            std::fs::write(&path, &episode.text).map_err(|source| GeneratorError::Io {
                path: path.clone(),
                source,
            })?;
            Ok(path)
        })
        .collect()
}

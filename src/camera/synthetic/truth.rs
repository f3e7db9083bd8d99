//! Ground-truth events: what happens in a scenario by physical definitions
//! (docs/EVENTS.md, "Ground truth"), computed from its exact geometry at the cameras'
//! frame times. The definitions are the truth's own — surfaces within a centimetre,
//! an object off the table, a ray that meets a solid — and share no threshold with the
//! detectors, so a detector's wrong threshold shows up as an error instead of being
//! copied into the reference.
//!
//! Velocities are backward differences between consecutive frames; an event's time is
//! that of the first frame in which its condition held.

use super::hand::{Capsule, FOREARM_PIECES, hand_capsules};
use super::render::{Solid, object_solid};
use super::scenario::{Expectation, HandPose, HandSlot, Scenario, SceneState};
use crate::frame::CameraId;
use crate::geometry::Rig;
use crate::memory::event::EventKind;
use crate::units::{Seconds, TablePoint};
use nalgebra::{Point3, Vector3};
use serde::Serialize;

/// Surfaces closer than this touch, metres.
pub const TOUCH_GAP_M: f64 = 0.01;
/// A thing faster than this moves, metres a second.
pub const MOVING_SPEED_MPS: f64 = 0.01;
/// An object whose bottom is higher than this above the table has left it, metres (a
/// slack for rounding only: a resting object's bottom is on the table).
pub const LIFT_OFF_M: f64 = 0.002;
/// The shortest dwell that is pointing, seconds: the shortest pointing gesture the
/// episode grammar scripts.
pub const POINTING_DWELL_S: f64 = 0.5;
/// Points sampled along a hand capsule's axis when measuring its gap to a solid.
const CAPSULE_SAMPLES: usize = 9;

/// The physical definitions' constants (docs/EVENTS.md, "Ground truth"); the default is
/// the documented one, other values are for experiments with the definitions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthThresholds {
    /// [`TOUCH_GAP_M`].
    pub touch_gap_m: f64,
    /// [`MOVING_SPEED_MPS`].
    pub moving_speed_mps: f64,
    /// [`LIFT_OFF_M`].
    pub lift_off_m: f64,
    /// [`POINTING_DWELL_S`].
    pub pointing_dwell_s: f64,
}

impl Default for TruthThresholds {
    fn default() -> Self {
        Self {
            touch_gap_m: TOUCH_GAP_M,
            moving_speed_mps: MOVING_SPEED_MPS,
            lift_off_m: LIFT_OFF_M,
            pointing_dwell_s: POINTING_DWELL_S,
        }
    }
}

/// Frame times are sums of 1/fps: a dwell of exactly n frames must not miss by rounding.
const DWELL_EPSILON_S: f64 = 1e-9;

/// Who an event is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthSubject {
    /// The scenario's hand (`[[hand]]`).
    Hand,
    /// The second hand (`[[second_hand]]`).
    SecondHand,
    /// An object, by index into the scenario's objects.
    Object(usize),
}

impl TruthSubject {
    fn of(hand: HandSlot) -> Self {
        match hand {
            HandSlot::First => TruthSubject::Hand,
            HandSlot::Second => TruthSubject::SecondHand,
        }
    }

    /// Whether this is a hand.
    pub fn is_hand(self) -> bool {
        matches!(self, TruthSubject::Hand | TruthSubject::SecondHand)
    }
}

/// One ground-truth event.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TruthEvent {
    /// Time of the first frame in which the condition held.
    pub t: Seconds,
    /// That frame's index.
    pub frame: u64,
    /// The kind.
    pub kind: EventKind,
    /// What the event is about.
    pub subject: TruthSubject,
    /// The second thing, for touches, pick-ups, put-downs and pointing.
    pub object: Option<usize>,
}

impl TruthEvent {
    /// Whether an expectation about `object` (`None`: a hand alone) speaks of this event.
    pub fn involves(&self, object: Option<usize>) -> bool {
        match object {
            None => self.subject.is_hand() && self.object.is_none(),
            Some(i) => self.subject == TruthSubject::Object(i) || self.object == Some(i),
        }
    }

    /// The object the event is about: the second thing of a relation, else the subject.
    pub fn target(&self) -> Option<usize> {
        match (self.object, self.subject) {
            (Some(i), _) | (None, TruthSubject::Object(i)) => Some(i),
            _ => None,
        }
    }
}

/// Motion state of one thing.
#[derive(Default)]
struct Motion {
    previous: Option<TablePoint>,
    velocity: Option<Vector3<f64>>,
    moving: bool,
    vertical: i8,
}

impl Motion {
    fn step(&mut self, position: Option<TablePoint>, fps: f64) {
        self.velocity = match (self.previous, position) {
            (Some(p), Some(q)) => Some((q.to_na() - p.to_na()) * fps),
            _ => None,
        };
        if position.is_none() {
            // A thing out of sight has no motion: it starts afresh when it is back.
            self.moving = false;
            self.vertical = 0;
        }
        self.previous = position;
    }

    fn speed(&self) -> Option<f64> {
        self.velocity.map(|v| v.norm())
    }

    /// Movement events entered at this frame.
    fn events(&mut self, th: &TruthThresholds) -> Vec<EventKind> {
        let mut out = Vec::new();
        let Some(v) = self.velocity else {
            return out;
        };
        let moving = v.norm() > th.moving_speed_mps;
        if moving != self.moving {
            self.moving = moving;
            out.push(if moving {
                EventKind::StartedMoving
            } else {
                EventKind::StoppedMoving
            });
        }
        let vertical = if v.z > th.moving_speed_mps {
            1
        } else if v.z < -th.moving_speed_mps {
            -1
        } else {
            0
        };
        if vertical != self.vertical {
            match vertical {
                1 => out.push(EventKind::MovingUp),
                -1 => out.push(EventKind::MovingDown),
                _ => {}
            }
            self.vertical = vertical;
        }
        out
    }
}

fn seen_by(rig: &Rig, camera: CameraId, p: TablePoint) -> bool {
    rig.project(camera, p)
        .is_some_and(|px| rig.intrinsics.contains(px))
}

/// The hand's own surface: its capsules without the forearm.
fn hand_surface(pose: &HandPose, buffer: &mut Vec<Capsule>) {
    hand_capsules(pose, buffer);
    buffer.drain(..FOREARM_PIECES.min(buffer.len()));
}

/// The gap between the hand's surface and a solid, metres (0 when they overlap).
fn gap(hand: &[Capsule], solid: &Solid) -> f64 {
    hand.iter()
        .flat_map(|c| {
            (0..CAPSULE_SAMPLES).map(move |k| {
                let w = k as f64 / (CAPSULE_SAMPLES - 1) as f64;
                let p: Point3<f64> = c.a + (c.b - c.a) * w;
                (solid.distance(&p) - c.radius).max(0.0)
            })
        })
        .fold(f64::INFINITY, f64::min)
}

/// The hand's lowest surface point above the table, metres.
fn clearance_above_table(hand: &[Capsule]) -> f64 {
    hand.iter()
        .map(|c| c.a.z.min(c.b.z) - c.radius)
        .fold(f64::INFINITY, f64::min)
}

/// Per hand, what the truth follows from frame to frame.
#[derive(Default)]
struct HandTrack {
    visible: bool,
    motion: Motion,
    touching: Vec<bool>,
    pointing_at: Option<usize>,
    candidate: Option<(usize, (u64, Seconds))>,
}

/// The ground-truth events of `scenario` on the rig configured as `ideal` (`[rig]`),
/// seen through the scenario's `[lens]` if it has one, by the physical definitions'
/// thresholds. The one way the CLI, the evaluation and the tests take a scenario's truth,
/// so none of them can judge against a rig or a threshold the others do not.
pub fn scenario_truth(scenario: &Scenario, ideal: &Rig) -> Vec<TruthEvent> {
    ground_truth_events(
        scenario,
        &scenario.world_rig(ideal),
        &TruthThresholds::default(),
    )
}

/// The ground-truth events of `scenario` seen through `rig`, in time order. A
/// scenario that turns the head (`[[head]]`) is seen through the rig turned about the
/// middle eye to each frame's scripted pose.
pub fn ground_truth_events(
    scenario: &Scenario,
    rig: &Rig,
    th: &TruthThresholds,
) -> Vec<TruthEvent> {
    let mount = crate::head::HeadMount::new(rig.clone(), None);
    let n_objects = scenario.objects.len();
    let mut events = Vec::new();
    let slots = [HandSlot::First, HandSlot::Second];
    let mut hands: Vec<HandTrack> = slots
        .iter()
        .map(|_| HandTrack {
            touching: vec![false; n_objects],
            ..HandTrack::default()
        })
        .collect();
    // Per object: seen by both eyes, by one eye, its motion, lifted (by which hand).
    let mut both_eyes = vec![false; n_objects];
    let mut one_eye = vec![false; n_objects];
    let mut object_motion: Vec<Motion> = (0..n_objects).map(|_| Motion::default()).collect();
    let mut lifted: Vec<Option<HandSlot>> = vec![None; n_objects];
    let mut pair_touching = vec![vec![false; n_objects]; n_objects];
    let mut surface = Vec::new();

    for frame in 0..scenario.frame_count() {
        let t = scenario.frame_time(frame);
        let state: SceneState = scenario.state_at(t);
        let posed = state.head.map(|pose| mount.rig_at(pose));
        let rig = posed.as_ref().unwrap_or(rig);
        let now = (frame, t);
        let mut emit = |kind, subject, object, at: (u64, Seconds)| {
            events.push(TruthEvent {
                t: at.1,
                frame: at.0,
                kind,
                subject,
                object,
            });
        };
        let solids: Vec<Solid> = scenario
            .objects
            .iter()
            .zip(&state.objects)
            .map(|(o, p)| object_solid(o, p.centre.to_na()).0)
            .collect();

        // Objects: in view, motion, off the table.
        for (i, placement) in state.objects.iter().enumerate() {
            let eyes = CameraId::BOTH
                .iter()
                .filter(|&&c| seen_by(rig, c, placement.centre))
                .count();
            let subject = TruthSubject::Object(i);
            if let Some(seen) = both_eyes.get_mut(i)
                && *seen != (eyes == 2)
            {
                *seen = eyes == 2;
                let kind = if *seen {
                    EventKind::Appeared
                } else {
                    EventKind::Disappeared
                };
                emit(kind, subject, None, now);
            }
            if let Some(single) = one_eye.get_mut(i)
                && *single != (eyes == 1)
            {
                *single = eyes == 1;
                if *single {
                    emit(EventKind::SeenByOneEye, subject, None, now);
                }
            }
            let visible = eyes == 2;
            if let Some(m) = object_motion.get_mut(i) {
                m.step(visible.then_some(placement.centre), scenario.fps);
                for kind in m.events(th) {
                    emit(kind, subject, None, now);
                }
            }
            let size = scenario.objects.get(i).map_or(0.0, |o| o.size.0);
            let off_table = placement.centre.z - size / 2.0 > th.lift_off_m;
            if let Some(by) = lifted.get_mut(i) {
                match (*by, off_table, placement.held_by) {
                    (None, true, Some(hand)) => {
                        *by = Some(hand);
                        emit(EventKind::PickUp, TruthSubject::of(hand), Some(i), now);
                    }
                    (Some(hand), false, _) => {
                        *by = None;
                        emit(EventKind::PutDown, TruthSubject::of(hand), Some(i), now);
                    }
                    _ => {}
                }
            }
        }

        // Hands: in view, motion, touch, pointing.
        for (slot, track) in slots.iter().zip(hands.iter_mut()) {
            let pose = match slot {
                HandSlot::First => state.hand,
                HandSlot::Second => state.second_hand,
            };
            let subject = TruthSubject::of(*slot);
            let visible =
                pose.is_some_and(|h| CameraId::BOTH.iter().all(|&c| seen_by(rig, c, h.tip)));
            if visible != track.visible {
                track.visible = visible;
                let kind = if visible {
                    EventKind::Appeared
                } else {
                    EventKind::Disappeared
                };
                emit(kind, subject, None, now);
            }
            // Only what both eyes see can be seen to move, as for objects.
            track
                .motion
                .step(pose.filter(|_| visible).map(|h| h.tip), scenario.fps);
            for kind in track.motion.events(th) {
                emit(kind, subject, None, now);
            }
            match pose {
                Some(pose) => hand_surface(&pose, &mut surface),
                None => surface.clear(),
            }
            let gaps: Vec<f64> = solids
                .iter()
                .map(|solid| {
                    if surface.is_empty() {
                        f64::INFINITY
                    } else {
                        gap(&surface, solid)
                    }
                })
                .collect();
            for (i, (touching, g)) in track.touching.iter_mut().zip(&gaps).enumerate() {
                let touch = *g < th.touch_gap_m;
                if touch != *touching {
                    *touching = touch;
                    let kind = if touch {
                        EventKind::TouchStart
                    } else {
                        EventKind::TouchEnd
                    };
                    emit(kind, subject, Some(i), now);
                }
            }

            // Pointing: a still hand in the air, touching nothing, whose finger's ray
            // meets an object; the nearest such object along the ray.
            let target = pose.and_then(|pose| {
                let still = track
                    .motion
                    .speed()
                    .is_some_and(|s| s <= th.moving_speed_mps);
                let in_air = clearance_above_table(&surface) >= th.touch_gap_m
                    && gaps.iter().all(|g| *g >= th.touch_gap_m);
                if !(still && in_air) {
                    return None;
                }
                let origin = pose.tip.to_na();
                let dir = pose.direction();
                solids
                    .iter()
                    .enumerate()
                    .filter_map(|(i, solid)| solid.intersect(&origin, &dir).map(|d| (i, d)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(i, _)| i)
            });
            if target != track.candidate.map(|(i, _)| i) {
                track.candidate = target.map(|i| (i, now));
            }
            let confirmed = track
                .candidate
                .filter(|(_, since)| t.0 - since.1.0 >= th.pointing_dwell_s - DWELL_EPSILON_S);
            if let Some(old) = track.pointing_at
                && target != Some(old)
            {
                emit(EventKind::PointingEnd, subject, Some(old), now);
                track.pointing_at = None;
            }
            if let Some((new, since)) = confirmed
                && track.pointing_at != Some(new)
            {
                emit(EventKind::PointingStart, subject, Some(new), since);
                track.pointing_at = Some(new);
            }
        }

        // Objects touching objects: the gap between one's surface and the other's
        // (the second measured as the sphere of its size).
        for i in 0..n_objects {
            for j in i + 1..n_objects {
                let (Some(a), Some(b)) = (solids.get(i), state.objects.get(j)) else {
                    continue;
                };
                let Some(touching) = pair_touching.get_mut(i).and_then(|row| row.get_mut(j)) else {
                    continue;
                };
                let radius_b = scenario.objects.get(j).map_or(0.0, |o| o.radius().0);
                let touch = a.distance(&b.centre.to_na()) - radius_b < th.touch_gap_m;
                if touch != *touching {
                    *touching = touch;
                    let kind = if touch {
                        EventKind::TouchStart
                    } else {
                        EventKind::TouchEnd
                    };
                    emit(kind, TruthSubject::Object(i), Some(j), now);
                }
            }
        }
    }
    events.sort_by_key(|e| e.frame);
    events
}

/// A disagreement between authored expectations and the geometry's events.
#[derive(Clone, Debug, PartialEq)]
pub enum Mismatch {
    /// An `[[expect]]` entry with no ground-truth event of its kind and object within the tolerance.
    Unmatched(Expectation),
    /// A ground-truth event of a kind the scenario expects, which no entry accounts for.
    Unexpected(TruthEvent),
}

/// Checks `scenario`'s `[[expect]]` against `events` both ways, for the kinds it
/// names: every entry must have an event of the same kind and object within
/// `tolerance`, and every event of those kinds must be expected.
pub fn check_expectations(
    scenario: &Scenario,
    events: &[TruthEvent],
    tolerance: Seconds,
) -> Vec<Mismatch> {
    let kinds: Vec<EventKind> = scenario.expect.iter().map(|e| e.kind).collect();
    let relevant: Vec<&TruthEvent> = events.iter().filter(|e| kinds.contains(&e.kind)).collect();
    let mut used = vec![false; relevant.len()];
    let mut mismatches = Vec::new();
    for expectation in &scenario.expect {
        let best = relevant
            .iter()
            .enumerate()
            .filter(|(k, e)| {
                !used.get(*k).copied().unwrap_or(true)
                    && e.kind == expectation.kind
                    && e.involves(expectation.object)
                    && (e.t.0 - expectation.t.0).abs() <= tolerance.0
            })
            .min_by(|a, b| {
                (a.1.t.0 - expectation.t.0)
                    .abs()
                    .total_cmp(&(b.1.t.0 - expectation.t.0).abs())
            })
            .map(|(k, _)| k);
        match best.and_then(|k| used.get_mut(k)) {
            Some(slot) => *slot = true,
            None => mismatches.push(Mismatch::Unmatched(expectation.clone())),
        }
    }
    for (event, used) in relevant.iter().zip(&used) {
        if !used {
            mismatches.push(Mismatch::Unexpected((*event).clone()));
        }
    }
    mismatches
}

/// Describes a mismatch for a reader, naming objects by their scenario names.
pub fn describe_mismatch(scenario: &Scenario, mismatch: &Mismatch) -> String {
    let name = |i: usize| scenario.objects.get(i).map_or("?", |o| o.name.as_str());
    match mismatch {
        Mismatch::Unmatched(e) => format!(
            "{}:{}: expected {} of {} at {:.3} s, but the geometry has none within the tolerance",
            scenario.origin,
            e.line,
            e.kind,
            e.object.map_or("the hand", name),
            e.t.0
        ),
        Mismatch::Unexpected(e) => format!(
            "{}: the geometry has {} ({:?}{}) at {:.3} s that no [[expect]] names",
            scenario.origin,
            e.kind,
            e.subject,
            e.object
                .map(|o| format!(" / {}", name(o)))
                .unwrap_or_default(),
            e.t.0
        ),
    }
}

/// `events` as `[[expect]]` entries of a scenario file, two decimals of a second (under
/// half a frame at any frame rate the format accepts), objects by their names. Only the
/// `kinds` given are written, all when empty: a file's `[[expect]]` is checked both ways
/// for the kinds it names, so it may leave whole kinds out but no event of a kind it keeps.
pub fn expectations_toml(
    scenario: &Scenario,
    events: &[TruthEvent],
    kinds: &[EventKind],
) -> String {
    let mut out = String::new();
    for event in events
        .iter()
        .filter(|e| kinds.is_empty() || kinds.contains(&e.kind))
    {
        out.push_str(&format!(
            "[[expect]]\nt = {:.2}\nkind = \"{}\"\n",
            event.t.0, event.kind
        ));
        if let Some(object) = event.target().and_then(|i| scenario.objects.get(i)) {
            out.push_str(&format!("object = \"{}\"\n", object.name));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;

    const PICK: &str = r##"
name = "pick"
duration_s = 8.0
fps = 10.0
seed = 1

[[objects]]
name = "green"
shape = "ball"
color = "#2e9e4a"
size_m = 0.06
at = [0.0, 0.05]

[[objects]]
name = "blue"
shape = "box"
color = "#2f6fd6"
size_m = 0.05
at = [0.0, -0.10]

[[hand]]
t = 1.0
tip = [0.0, 0.25, 0.10]
wrist = [0.0, 0.43, 0.15]

[[hand]]
t = 2.0
tip = [0.0, 0.07, 0.06]
wrist = [0.0, 0.25, 0.11]
holding = "green"

[[hand]]
t = 3.0
tip = [0.0, 0.07, 0.16]
wrist = [0.0, 0.25, 0.21]

[[hand]]
t = 4.0
tip = [0.0, 0.07, 0.06]
wrist = [0.0, 0.25, 0.11]
holding = ""

[[hand]]
t = 5.0
tip = [0.0, 0.10, 0.12]
wrist = [0.0, 0.28, 0.17]

[[hand]]
t = 7.0
tip = [0.0, 0.10, 0.12]
wrist = [0.0, 0.28, 0.17]
"##;

    fn events_of(text: &str) -> (Scenario, Vec<TruthEvent>) {
        let s = Scenario::parse(text, "pick.toml").unwrap();
        let rig = Rig::from_config(&RigConfig::default()).unwrap();
        let events = ground_truth_events(&s, &rig, &TruthThresholds::default());
        (s, events)
    }

    fn times(events: &[TruthEvent], kind: EventKind) -> Vec<f64> {
        events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.t.0)
            .collect()
    }

    #[test]
    fn touch_pick_up_put_down_follow_the_definitions() {
        let (_, events) = events_of(PICK);
        // The hand's surface comes within a centimetre of green's on its way down to
        // t = 2 (the tip ends 0.6 cm from the ball's surface); blue is never touched.
        let touch: Vec<&TruthEvent> = events
            .iter()
            .filter(|e| e.kind == EventKind::TouchStart)
            .collect();
        assert_eq!(touch.len(), 1, "{events:#?}");
        assert_eq!(touch[0].object, Some(0));
        assert!(touch[0].t.0 > 1.7 && touch[0].t.0 <= 2.0, "{touch:?}");
        // Green leaves the table at the first frame after t = 2 (1 cm up at 2.1).
        assert_eq!(times(&events, EventKind::PickUp), vec![2.1]);
        // It rests again when it reaches the table at t = 4, not when it starts down at t = 3.
        assert_eq!(times(&events, EventKind::PutDown), vec![4.0]);
        // The hand leaves upward after letting go at t = 4: the touch ends on the way.
        let end = times(&events, EventKind::TouchEnd);
        assert_eq!(end.len(), 1);
        assert!(end[0] > 4.0 && end[0] < 5.0, "{end:?}");
        // The objects are seen from the first frame; the hand is gone after 7 s.
        assert_eq!(times(&events, EventKind::Appeared).first(), Some(&0.0));
        assert!(times(&events, EventKind::Disappeared).contains(&7.1));
        // Moving means faster than 1 cm/s: the hand starts at its first frame with a
        // velocity (1.1) and stops a frame after it arrives at t = 7's pose (5.1).
        let hand_moves: Vec<(EventKind, f64)> = events
            .iter()
            .filter(|e| e.subject == TruthSubject::Hand && e.object.is_none())
            .filter(|e| matches!(e.kind, EventKind::StartedMoving | EventKind::StoppedMoving))
            .map(|e| (e.kind, e.t.0))
            .collect();
        assert_eq!(hand_moves.first(), Some(&(EventKind::StartedMoving, 1.1)));
        assert_eq!(hand_moves.last(), Some(&(EventKind::StoppedMoving, 5.1)));
    }

    #[test]
    fn pointing_needs_the_ray_to_meet_the_object_for_the_dwell() {
        // PICK's last pose aims over blue's top: the ray passes 1.5 cm above it, no pointing.
        let (_, events) = events_of(PICK);
        assert!(
            times(&events, EventKind::PointingStart).is_empty(),
            "{events:#?}"
        );
        // Aimed at blue's centre from the same tip, it is pointing from the first still
        // frame (5.1), confirmed after the dwell, and ends when the hand leaves (7.1).
        let aimed = PICK.replace(
            "tip = [0.0, 0.10, 0.12]\nwrist = [0.0, 0.28, 0.17]",
            "tip = [0.0, 0.10, 0.12]\nwrist = [0.0, 0.28, 0.2055]",
        );
        assert_ne!(aimed, PICK);
        let (_, events) = events_of(&aimed);
        let starts: Vec<&TruthEvent> = events
            .iter()
            .filter(|e| e.kind == EventKind::PointingStart)
            .collect();
        assert_eq!(starts.len(), 1, "{events:#?}");
        assert_eq!(starts[0].object, Some(1));
        assert!((starts[0].t.0 - 5.1).abs() < 1e-9);
        assert_eq!(times(&events, EventKind::PointingEnd), vec![7.1]);
        // Held for less than the dwell it is not pointing.
        let brief = aimed.replacen("t = 7.0", "t = 5.5", 1);
        let (_, events) = events_of(&brief);
        assert!(times(&events, EventKind::PointingStart).is_empty());
    }

    #[test]
    fn a_hand_resting_on_the_table_points_at_nothing() {
        // The same aim, but the hand lies on the table: tip and palm within a centimetre of it.
        let resting = PICK.replace(
            "tip = [0.0, 0.10, 0.12]\nwrist = [0.0, 0.28, 0.17]",
            "tip = [0.0, 0.10, 0.012]\nwrist = [0.0, 0.28, 0.03]",
        );
        let (_, events) = events_of(&resting);
        assert!(
            times(&events, EventKind::PointingStart).is_empty(),
            "{events:#?}"
        );
    }

    #[test]
    fn expectations_are_checked_both_ways() {
        let with = |entries: &str| format!("{PICK}\n{entries}");
        let good = with("[[expect]]\nt = 2.1\nkind = \"pick_up\"\nobject = \"green\"\n");
        let (s, events) = events_of(&good);
        assert!(check_expectations(&s, &events, Seconds(0.1)).is_empty());

        let late = with("[[expect]]\nt = 2.5\nkind = \"pick_up\"\nobject = \"green\"\n");
        let (s, events) = events_of(&late);
        let m = check_expectations(&s, &events, Seconds(0.1));
        assert_eq!(m.len(), 2, "{m:?}");
        assert!(matches!(m[0], Mismatch::Unmatched(_)));
        assert!(matches!(m[1], Mismatch::Unexpected(_)));
        assert!(describe_mismatch(&s, &m[0]).contains("pick.toml:"));

        let wrong_object = with("[[expect]]\nt = 2.1\nkind = \"pick_up\"\nobject = \"blue\"\n");
        let (s, events) = events_of(&wrong_object);
        assert_eq!(check_expectations(&s, &events, Seconds(0.1)).len(), 2);
    }
}

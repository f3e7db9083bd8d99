//! Ground-truth events: what `docs/EVENTS.md`'s definitions say happens in a
//! scenario, computed from its exact geometry at the cameras' frame times. They make
//! the authored `[[expect]]` entries checkable ([`check_expectations`]) instead of
//! guessed, and give evaluation a reference that needs no vision.
//!
//! Velocities are backward differences between consecutive frames (what a causal
//! detector can know at a frame); an event's time is that of the first frame in
//! which its condition held.

use super::scenario::{Expectation, Scenario, SceneState};
use crate::frame::CameraId;
use crate::geometry::Rig;
use crate::memory::event::EventKind;
use crate::units::{Seconds, TablePoint};
use nalgebra::Vector3;
use serde::Serialize;

/// The ground truth is computed with the detectors' own thresholds (`[events]`,
/// docs/EVENTS.md): one definition serves the detectors, the truth and the shipped
/// scenarios' expectations, whose times assume the defaults.
pub type TruthThresholds = crate::memory::detectors::EventsConfig;

/// Frame times are sums of 1/fps: a dwell of exactly n frames must not miss by rounding.
const DWELL_EPSILON_S: f64 = 1e-9;

/// Who an event is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthSubject {
    /// The scenario's hand.
    Hand,
    /// An object, by index into the scenario's objects.
    Object(usize),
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
    /// Whether an expectation about `object` (`None`: the hand alone) speaks of this event.
    pub fn involves(&self, object: Option<usize>) -> bool {
        match object {
            None => self.subject == TruthSubject::Hand && self.object.is_none(),
            Some(i) => self.subject == TruthSubject::Object(i) || self.object == Some(i),
        }
    }
}

/// Debounced visibility: appeared after `appear_frames` seen, disappeared after
/// `disappear_s` unseen, each stamped with the first frame of its run.
#[derive(Default)]
struct Visibility {
    present: bool,
    run_start: Option<(u64, Seconds)>,
    run_frames: u32,
}

impl Visibility {
    /// Feeds one frame; returns the event and its first frame if one is confirmed.
    fn step(
        &mut self,
        seen: bool,
        frame: u64,
        t: Seconds,
        th: &TruthThresholds,
    ) -> Option<(EventKind, u64, Seconds)> {
        if seen == self.present {
            self.run_start = None;
            self.run_frames = 0;
            return None;
        }
        let (start_frame, start_t) = *self.run_start.get_or_insert((frame, t));
        self.run_frames += 1;
        let confirmed = if seen {
            self.run_frames >= th.appear_frames.max(1)
        } else {
            t.0 - start_t.0 >= th.disappear_s
        };
        if !confirmed {
            return None;
        }
        self.present = seen;
        self.run_start = None;
        self.run_frames = 0;
        let kind = if seen {
            EventKind::Appeared
        } else {
            EventKind::Disappeared
        };
        Some((kind, start_frame, start_t))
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
        self.previous = position;
    }

    fn vz(&self) -> f64 {
        self.velocity.map_or(0.0, |v| v.z)
    }

    fn speed(&self) -> Option<f64> {
        self.velocity.map(|v| v.norm())
    }

    /// Movement events entered at this frame.
    fn events(&mut self, th: &TruthThresholds) -> Vec<EventKind> {
        let mut out = Vec::new();
        let Some(speed) = self.speed() else {
            return out;
        };
        if !self.moving && speed > th.moving_speed {
            self.moving = true;
            out.push(EventKind::StartedMoving);
        } else if self.moving && speed < th.still_speed {
            self.moving = false;
            out.push(EventKind::StoppedMoving);
        }
        let vz = self.vz();
        let vertical = if vz > th.vertical_speed {
            1
        } else if vz < -th.vertical_speed {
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

/// The ground-truth events of `scenario` seen through `rig`, in time order.
pub fn ground_truth_events(
    scenario: &Scenario,
    rig: &Rig,
    th: &TruthThresholds,
) -> Vec<TruthEvent> {
    let n_objects = scenario.objects.len();
    let mut events = Vec::new();
    let mut hand_visibility = Visibility::default();
    let mut hand_motion = Motion::default();
    let mut object_visibility: Vec<Visibility> =
        (0..n_objects).map(|_| Visibility::default()).collect();
    let mut one_eye: Vec<(u32, bool)> = vec![(0, false); n_objects];
    let mut object_motion: Vec<Motion> = (0..n_objects).map(|_| Motion::default()).collect();
    let mut hand_touching = vec![false; n_objects];
    let mut picked = vec![false; n_objects];
    let mut lifted = vec![false; n_objects];
    let mut pair_touching = vec![vec![false; n_objects]; n_objects];
    let mut pointing_at: Option<usize> = None;
    let mut pointing_candidate: Option<(usize, (u64, Seconds))> = None;
    let radii: Vec<f64> = scenario.objects.iter().map(|o| o.radius().0).collect();
    let radius = |i: usize| radii.get(i).copied().unwrap_or(0.0);

    for frame in 0..scenario.frame_count() {
        let t = scenario.frame_time(frame);
        let state: SceneState = scenario.state_at(t);
        let mut emit = |kind, subject, object, at: (u64, Seconds)| {
            events.push(TruthEvent {
                t: at.1,
                frame: at.0,
                kind,
                subject,
                object,
            });
        };
        let now = (frame, t);

        // Appearance.
        let tip = state.hand.map(|h| h.tip);
        let hand_seen = tip.is_some_and(|p| CameraId::BOTH.iter().all(|&c| seen_by(rig, c, p)));
        if let Some((kind, f, at)) = hand_visibility.step(hand_seen, frame, t, th) {
            emit(kind, TruthSubject::Hand, None, (f, at));
        }
        for (i, placement) in state.objects.iter().enumerate() {
            let eyes = CameraId::BOTH
                .iter()
                .filter(|&&c| seen_by(rig, c, placement.centre))
                .count();
            if let Some(v) = object_visibility.get_mut(i)
                && let Some((kind, f, at)) = v.step(eyes == 2, frame, t, th)
            {
                emit(kind, TruthSubject::Object(i), None, (f, at));
            }
            if let Some((run, noticed)) = one_eye.get_mut(i) {
                if eyes == 1 {
                    *run += 1;
                    if !*noticed && *run >= th.appear_frames.max(1) {
                        *noticed = true;
                        let first = frame + 1 - u64::from(*run);
                        emit(
                            EventKind::SeenByOneEye,
                            TruthSubject::Object(i),
                            None,
                            (first, scenario.frame_time(first)),
                        );
                    }
                } else {
                    *run = 0;
                    *noticed = false;
                }
            }
        }

        // Motion.
        hand_motion.step(tip, scenario.fps);
        for kind in hand_motion.events(th) {
            emit(kind, TruthSubject::Hand, None, now);
        }
        for (i, placement) in state.objects.iter().enumerate() {
            if let Some(m) = object_motion.get_mut(i) {
                m.step(Some(placement.centre), scenario.fps);
                for kind in m.events(th) {
                    emit(kind, TruthSubject::Object(i), None, now);
                }
            }
        }

        // Touch, pick up, put down.
        for (i, placement) in state.objects.iter().enumerate() {
            let threshold = radius(i) + th.touch_margin;
            let distance = tip.map(|p| p.distance(placement.centre).0);
            let (Some(touching), Some(was_picked)) = (hand_touching.get_mut(i), picked.get_mut(i))
            else {
                continue;
            };
            match distance {
                Some(d) if !*touching && d < threshold => {
                    *touching = true;
                    emit(EventKind::TouchStart, TruthSubject::Hand, Some(i), now);
                }
                Some(d) if *touching && d > threshold + th.touch_hysteresis => {
                    *touching = false;
                    *was_picked = false;
                    emit(EventKind::TouchEnd, TruthSubject::Hand, Some(i), now);
                }
                None if *touching => {
                    *touching = false;
                    *was_picked = false;
                    emit(EventKind::TouchEnd, TruthSubject::Hand, Some(i), now);
                }
                _ => {}
            }
            let object_vz = object_motion.get(i).map_or(0.0, Motion::vz);
            let hand_vz = hand_motion.vz();
            if *touching
                && !*was_picked
                && hand_vz > th.vertical_speed
                && object_vz > th.vertical_speed
            {
                *was_picked = true;
                emit(EventKind::PickUp, TruthSubject::Hand, Some(i), now);
            } else if *touching && *was_picked {
                // Put down once it rests on the table again, not when the lowering starts.
                let rest = scenario.objects.get(i).map_or(0.0, |o| o.rest_height().0);
                let above_rest = placement.centre.z - rest;
                let lifted = lifted.get_mut(i).is_some_and(|l| {
                    *l |= above_rest > th.rest_height_m;
                    *l
                });
                if lifted && above_rest <= th.rest_height_m && object_vz.abs() <= th.vertical_speed
                {
                    *was_picked = false;
                    emit(EventKind::PutDown, TruthSubject::Hand, Some(i), now);
                }
            }
            if !*was_picked && let Some(l) = lifted.get_mut(i) {
                *l = false;
            }
        }
        for i in 0..n_objects {
            for j in i + 1..n_objects {
                let (Some(a), Some(b)) = (state.objects.get(i), state.objects.get(j)) else {
                    continue;
                };
                let Some(touching) = pair_touching.get_mut(i).and_then(|row| row.get_mut(j)) else {
                    continue;
                };
                let d = a.centre.distance(b.centre).0;
                let threshold = radius(i) + radius(j) + th.touch_margin;
                if !*touching && d < threshold {
                    *touching = true;
                    emit(EventKind::TouchStart, TruthSubject::Object(i), Some(j), now);
                } else if *touching && d > threshold + th.touch_hysteresis {
                    *touching = false;
                    emit(EventKind::TouchEnd, TruthSubject::Object(i), Some(j), now);
                }
            }
        }

        // Pointing.
        let target = state.hand.and_then(|hand| {
            let still = hand_motion.speed().is_some_and(|s| s < th.still_speed);
            if !still {
                return None;
            }
            let dir = hand.direction();
            state
                .objects
                .iter()
                .enumerate()
                .filter(|(i, _)| !hand_touching.get(*i).copied().unwrap_or(false))
                .filter_map(|(i, placement)| {
                    let v = placement.centre.to_na() - hand.tip.to_na();
                    let along = v.dot(&dir);
                    let off = (v - dir * along).norm();
                    (along > 0.0 && off < radius(i) + th.pointing_margin).then_some((i, along))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        });
        // A candidate target becomes the pointed-at one after the dwell, dated to the
        // dwell's first frame; losing the condition ends pointing at once.
        if target != pointing_candidate.map(|(i, _)| i) {
            pointing_candidate = target.map(|i| (i, now));
        }
        let confirmed = pointing_candidate
            .filter(|(_, since)| t.0 - since.1.0 >= th.pointing_dwell_s - DWELL_EPSILON_S);
        if let Some(old) = pointing_at
            && target != Some(old)
        {
            emit(EventKind::PointingEnd, TruthSubject::Hand, Some(old), now);
            pointing_at = None;
        }
        if let Some((new, since)) = confirmed
            && pointing_at != Some(new)
        {
            emit(
                EventKind::PointingStart,
                TruthSubject::Hand,
                Some(new),
                since,
            );
            pointing_at = Some(new);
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
            "{}:{}: expected {} of {} at {:.3} s, but the geometry has none within a frame",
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
        // Tip starts 0.209 m from green's centre, reaches 0.05 m at t = 2 (threshold 0.055):
        // distance(t) falls linearly, so the touch begins at the first frame below 0.055.
        let touch = times(&events, EventKind::TouchStart);
        assert_eq!(touch.len(), 1, "{events:#?}");
        assert!((touch[0] - 2.0).abs() < 0.11, "{touch:?}");
        // Both rise from t = 2: the first frame with upward velocity is 2.1.
        assert_eq!(times(&events, EventKind::PickUp), vec![2.1]);
        // Both go down from t = 3; the ball is on the table again, still, at 4.1.
        assert_eq!(times(&events, EventKind::PutDown), vec![4.1]);
        // The hand leaves upward after releasing at t = 4: the touch ends then.
        let end = times(&events, EventKind::TouchEnd);
        assert_eq!(end.len(), 1);
        assert!(end[0] > 4.0 && end[0] < 5.0, "{end:?}");
        // The hand comes in, is seen from the first frame, and leaves after 7 s.
        assert_eq!(times(&events, EventKind::Appeared).first(), Some(&0.0));
        assert!(times(&events, EventKind::Disappeared).contains(&7.1));
    }

    #[test]
    fn pointing_needs_a_still_hand_and_the_ray() {
        let (_, events) = events_of(PICK);
        // From t = 5 the hand holds still over the table, pointing along −y and down:
        // its ray passes over blue? From (0, 0.10, 0.12) along (0, −0.18, −0.05)/|…|,
        // at y = −0.10 the ray is at z ≈ 0.064, 0.039 above blue's centre: within
        // 0.025 + 0.03.
        let starts: Vec<&TruthEvent> = events
            .iter()
            .filter(|e| e.kind == EventKind::PointingStart)
            .collect();
        assert_eq!(starts.len(), 1, "{events:#?}");
        assert_eq!(starts[0].object, Some(1));
        assert!((starts[0].t.0 - 5.1).abs() < 1e-9);
        // It ends when the hand leaves the scene.
        assert_eq!(times(&events, EventKind::PointingEnd), vec![7.1]);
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

//! One episode scored: the detected events and moments of a run against the
//! episode's ground truth (`camera::synthetic::truth`) and its scripted geometry.
//! Plain functions, no I/O.

use crate::camera::synthetic::Scenario;
use crate::camera::synthetic::scenario::SolidShape;
use crate::camera::synthetic::truth::TruthEvent;
use crate::memory::event::{Event, EventKind, ThingKind};
use crate::simulation::{MATCH_WINDOW_S, NAME_RADIUS_M, event_target};
use crate::situation::moment::{Moment, Presence, Shape};
use crate::units::{Seconds, TablePoint};
use std::collections::BTreeMap;

/// The event kinds scored for precision, recall and timing: those the ground truth
/// defines physically (docs/EVENTS.md, "Ground truth").
pub const SCORED_KINDS: [EventKind; 8] = [
    EventKind::TouchStart,
    EventKind::TouchEnd,
    EventKind::PickUp,
    EventKind::PutDown,
    EventKind::PointingStart,
    EventKind::PointingEnd,
    EventKind::StartedMoving,
    EventKind::StoppedMoving,
];

/// Motion kinds: on an object that never moved, each is a phantom.
const MOTION_KINDS: [EventKind; 4] = [
    EventKind::StartedMoving,
    EventKind::StoppedMoving,
    EventKind::MovingUp,
    EventKind::MovingDown,
];

/// An object that stays within this of where it started never moved, metres.
pub const NEVER_MOVED_M: f64 = 0.01;
/// An event dated more than this before it was detected is dated wrongly, seconds.
pub const EARLY_DATING_S: f64 = 1.0;
/// A detected hand tip further than this from every true one is not that hand, metres.
pub const TIP_MATCH_M: f64 = 0.15;
/// Samples of the script per second when deciding whether an object ever moved.
const MOVED_SAMPLES_PER_S: f64 = 30.0;

/// Per kind: matched pairs, detections, truths, and the timing errors of the matches.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KindCounts {
    pub matched: usize,
    pub detected: usize,
    pub truth: usize,
    /// |t_detected − t_truth| of each matched pair, seconds, in no particular order.
    pub timing_s: Vec<f64>,
}

/// What went wrong, for the worst-case list.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Findings {
    /// Truth events nobody detected, as `kind target@t`.
    pub missed: Vec<String>,
    /// Detections no truth event explains.
    pub spurious: Vec<String>,
}

/// The score of one episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeScore {
    /// Per scored kind.
    pub kinds: BTreeMap<EventKind, KindCounts>,
    /// Times a true object's detected id changed between moments.
    pub id_switches: usize,
    /// `appeared` / `disappeared` of objects that no truth event explains.
    pub spurious_appearances: usize,
    /// Motion events of objects that never moved (or of no object at all).
    pub phantom_motion: usize,
    /// Events whose `t_s` lies more than [`EARLY_DATING_S`] before their `detected_s`.
    pub early_dated: usize,
    /// 3-D error of object centres, metres, one per matched object per moment.
    pub centre_error_m: Vec<f64>,
    /// 3-D error of hand tips, metres.
    pub tip_error_m: Vec<f64>,
    /// |detected size − true size| per matched object per moment, metres.
    pub size_error_m: Vec<f64>,
    /// The voxel models against the scenario's solids (docs/EVALUATION.md, "Shapes").
    pub shapes: ShapeCounts,
    /// What was missed and what was made up.
    pub findings: Findings,
}

/// The voxel models scored, per matched object per moment that has one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShapeCounts {
    /// Matched objects with a voxel model.
    pub scored: usize,
    /// Of those, how many had the true shape class.
    pub right: usize,
    /// The largest |extent − true extent| over x, y, z of each, metres.
    pub extent_error_m: Vec<f64>,
    /// Moments whose largest matched true object is at least [`BIGGEST_MARGIN_M`]
    /// bigger than the next, every matched object with a voxel model.
    pub biggest_cases: usize,
    /// Of those, how many the biggest by the model's size was the true biggest.
    pub biggest_right: usize,
}

impl ShapeCounts {
    /// Adds another's counts.
    pub fn add(&mut self, other: &ShapeCounts) {
        self.scored += other.scored;
        self.right += other.right;
        self.extent_error_m.extend(&other.extent_error_m);
        self.biggest_cases += other.biggest_cases;
        self.biggest_right += other.biggest_right;
    }
}

/// "Which one is the biggest" is scored where the true sizes differ by this, metres.
pub const BIGGEST_MARGIN_M: f64 = 0.015;

/// The shape class of a scenario solid.
fn true_shape(shape: SolidShape) -> Shape {
    match shape {
        SolidShape::Ball => Shape::Ball,
        SolidShape::Box => Shape::Box,
        SolidShape::Cylinder => Shape::Cylinder,
    }
}

/// `kind thing@t`: the thing by its scenario name, `hand`, or `nothing` (no scenario
/// object near where a detection placed it).
fn describe(scenario: &Scenario, kind: EventKind, target: Option<Option<usize>>, t: f64) -> String {
    let name = match target {
        Some(Some(i)) => scenario.objects.get(i).map_or("?", |o| o.name.as_str()),
        Some(None) => "hand",
        None => "nothing",
    };
    format!("{kind} {name}@{t:.2}")
}

/// Pairs detections with truths of one kind, nearest in time first, each used once,
/// within the match window and about the same thing.
fn match_kind(
    detected: &[(f64, Option<Option<usize>>)],
    truth: &[(f64, Option<usize>)],
) -> Vec<(usize, usize, f64)> {
    let mut pairs: Vec<(usize, usize, f64)> = detected
        .iter()
        .enumerate()
        .flat_map(|(d, (td, target))| {
            truth
                .iter()
                .enumerate()
                .filter_map(move |(k, (tt, object))| {
                    let dt = (td - tt).abs();
                    (*target == Some(*object) && dt <= MATCH_WINDOW_S).then_some((d, k, dt))
                })
        })
        .collect();
    pairs.sort_by(|a, b| a.2.total_cmp(&b.2));
    let (mut used_d, mut used_t) = (vec![false; detected.len()], vec![false; truth.len()]);
    let mut chosen = Vec::new();
    for (d, k, dt) in pairs {
        if used_d[d] || used_t[k] {
            continue;
        }
        used_d[d] = true;
        used_t[k] = true;
        chosen.push((d, k, dt));
    }
    chosen
}

/// Whether object `index` ever leaves where it started by more than [`NEVER_MOVED_M`].
fn ever_moved(scenario: &Scenario, index: usize) -> bool {
    let Some(start) = scenario.object_at(index, Seconds(0.0)) else {
        return false;
    };
    let samples = (scenario.duration.0 * MOVED_SAMPLES_PER_S).ceil() as u64;
    (0..=samples).any(|k| {
        let t = Seconds(k as f64 / MOVED_SAMPLES_PER_S);
        scenario
            .object_at(index, t)
            .is_some_and(|p| p.centre.distance(start.centre).0 > NEVER_MOVED_M)
    })
}

/// Scores one run of `scenario`: its detected `events` and stored `moments` against
/// the `truth` events.
pub fn score_episode(
    scenario: &Scenario,
    truth: &[TruthEvent],
    events: &[Event],
    moments: &[Moment],
) -> EpisodeScore {
    let mut score = EpisodeScore::default();
    for kind in SCORED_KINDS {
        let detected: Vec<(f64, Option<Option<usize>>)> = events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| (e.t_s, event_target(scenario, e)))
            .collect();
        let expected: Vec<(f64, Option<usize>)> = truth
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| (e.t.0, e.target()))
            .collect();
        let pairs = match_kind(&detected, &expected);
        let counts = KindCounts {
            matched: pairs.len(),
            detected: detected.len(),
            truth: expected.len(),
            timing_s: pairs.iter().map(|p| p.2).collect(),
        };
        for (d, (t, target)) in detected.iter().enumerate() {
            if !pairs.iter().any(|p| p.0 == d) {
                score
                    .findings
                    .spurious
                    .push(describe(scenario, kind, *target, *t));
            }
        }
        for (k, (t, target)) in expected.iter().enumerate() {
            if !pairs.iter().any(|p| p.1 == k) {
                score
                    .findings
                    .missed
                    .push(describe(scenario, kind, Some(*target), *t));
            }
        }
        score.kinds.insert(kind, counts);
    }

    // Appearances of objects: spurious when no truth appearance of that object is near.
    for kind in [EventKind::Appeared, EventKind::Disappeared] {
        let detected: Vec<(f64, Option<Option<usize>>)> = events
            .iter()
            .filter(|e| e.kind == kind && e.subject.kind == ThingKind::Object)
            .map(|e| (e.t_s, event_target(scenario, e)))
            .collect();
        let expected: Vec<(f64, Option<usize>)> = truth
            .iter()
            .filter(|e| e.kind == kind && !e.subject.is_hand())
            .map(|e| (e.t.0, e.target()))
            .collect();
        let pairs = match_kind(&detected, &expected);
        for (d, (t, target)) in detected.iter().enumerate() {
            if !pairs.iter().any(|p| p.0 == d) {
                score.spurious_appearances += 1;
                score
                    .findings
                    .spurious
                    .push(describe(scenario, kind, *target, *t));
            }
        }
    }

    let moved: Vec<bool> = (0..scenario.objects.len())
        .map(|i| ever_moved(scenario, i))
        .collect();
    for e in events {
        if e.detected_s - e.t_s > EARLY_DATING_S {
            score.early_dated += 1;
        }
        if MOTION_KINDS.contains(&e.kind) && e.subject.kind == ThingKind::Object {
            let phantom = match event_target(scenario, e).flatten() {
                Some(i) => !moved.get(i).copied().unwrap_or(false),
                None => true,
            };
            if phantom {
                score.phantom_motion += 1;
                score.findings.spurious.push(format!(
                    "phantom {}",
                    describe(scenario, e.kind, event_target(scenario, e), e.t_s)
                ));
            }
        }
    }

    score_moments(scenario, moments, &mut score);
    score
}

/// Identity, positions and sizes from the stored moments: each moment's sensed objects
/// are paired one to one with the true objects, nearest first.
fn score_moments(scenario: &Scenario, moments: &[Moment], score: &mut EpisodeScore) {
    let mut last_id: Vec<Option<u32>> = vec![None; scenario.objects.len()];
    for moment in moments {
        let state = scenario.state_at(Seconds(moment.t.0.clamp(0.0, scenario.duration.0)));
        let sensed: Vec<_> = moment
            .objects
            .iter()
            .filter(|o| o.presence == Presence::Seen)
            .collect();
        let sensed_centres: Vec<TablePoint> = sensed.iter().map(|o| o.position).collect();
        let true_centres: Vec<TablePoint> = state.objects.iter().map(|p| p.centre).collect();
        // (true size, sensed size) of the matched objects with a voxel model.
        let mut sizes: Vec<(f64, f64)> = Vec::new();
        let mut all_modelled = true;
        for (d, k) in pair_nearest(&sensed_centres, &true_centres) {
            let (Some(o), Some(p), Some(object)) =
                (sensed.get(d), state.objects.get(k), scenario.objects.get(k))
            else {
                continue;
            };
            if let Some(previous) = last_id.get_mut(k) {
                if previous.is_some_and(|id| id != o.id.0) {
                    score.id_switches += 1;
                }
                *previous = Some(o.id.0);
            }
            score.centre_error_m.push(o.position.distance(p.centre).0);
            score
                .size_error_m
                .push((2.0 * o.radius.0 - object.size.0).abs());
            // Every solid of the synthetic world is as tall and as deep as it is wide,
            // and its boxes are axis-aligned: the true extent is its size three times.
            match o.solid.extent_m {
                Some(extent) => {
                    let shapes = &mut score.shapes;
                    shapes.scored += 1;
                    shapes.right += usize::from(o.shape == true_shape(object.shape));
                    shapes.extent_error_m.push(
                        extent
                            .iter()
                            .map(|e| (e - object.size.0).abs())
                            .fold(0.0, f64::max),
                    );
                    sizes.push((object.size.0, o.size_m()));
                }
                None => all_modelled = false,
            }
        }
        if all_modelled && sizes.len() >= 2 {
            let mut by_truth = sizes.clone();
            by_truth.sort_by(|a, b| b.0.total_cmp(&a.0));
            if by_truth[0].0 - by_truth[1].0 >= BIGGEST_MARGIN_M {
                let sensed_biggest = sizes.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|s| s.0);
                score.shapes.biggest_cases += 1;
                score.shapes.biggest_right += usize::from(sensed_biggest == Some(by_truth[0].0));
            }
        }
        for hand in &moment.hands {
            let nearest = state
                .hands()
                .map(|h| h.tip.distance(hand.tip).0)
                .fold(f64::INFINITY, f64::min);
            if nearest <= TIP_MATCH_M {
                score.tip_error_m.push(nearest);
            }
        }
    }
}

/// Pairs sensed with true object centres one to one, nearest first, within
/// `NAME_RADIUS_M`. The distance is in 3-D: an object carried over another is a
/// different object, not a rival for the one it passes over.
fn pair_nearest(sensed: &[TablePoint], truth: &[TablePoint]) -> Vec<(usize, usize)> {
    let mut candidates: Vec<(usize, usize, f64)> = sensed
        .iter()
        .enumerate()
        .flat_map(|(d, s)| {
            truth.iter().enumerate().filter_map(move |(k, t)| {
                let apart = s.distance(*t).0;
                (apart <= NAME_RADIUS_M).then_some((d, k, apart))
            })
        })
        .collect();
    candidates.sort_by(|a, b| a.2.total_cmp(&b.2));
    let (mut used_d, mut used_k) = (vec![false; sensed.len()], vec![false; truth.len()]);
    let mut pairs = Vec::new();
    for (d, k, _) in candidates {
        if used_d[d] || used_k[k] {
            continue;
        }
        used_d[d] = true;
        used_k[k] = true;
        pairs.push((d, k));
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_takes_the_nearest_in_time_and_each_once() {
        let detected = [
            (1.0, Some(Some(0))),
            (1.1, Some(Some(0))),
            (3.0, Some(None)),
        ];
        let truth = [(1.08, Some(0)), (3.0, Some(1))];
        let pairs = match_kind(&detected, &truth);
        // The second detection is nearer to the truth; the third is about the hand, not object 1.
        assert_eq!(pairs.len(), 1);
        assert_eq!((pairs[0].0, pairs[0].1), (1, 0));
        assert!((pairs[0].2 - 0.02).abs() < 1e-9);
        // Outside the window nothing matches.
        assert!(match_kind(&[(2.0, Some(Some(0)))], &[(1.0, Some(0))]).is_empty());
    }

    #[test]
    fn a_carried_object_passing_over_a_resting_one_keeps_its_partner() {
        let resting = TablePoint::new(0.0, 0.10, 0.03);
        let carried = TablePoint::new(0.01, 0.10, 0.15);
        // Sensed in the other order, each a little off its truth.
        let sensed = [
            TablePoint::new(0.012, 0.101, 0.148),
            TablePoint::new(0.001, 0.099, 0.031),
        ];
        let pairs = pair_nearest(&sensed, &[resting, carried]);
        assert_eq!(pairs.len(), 2);
        assert!(
            pairs.contains(&(0, 1)) && pairs.contains(&(1, 0)),
            "{pairs:?}"
        );
        // Beyond the naming radius nothing pairs.
        let far = [TablePoint::new(1.0, 1.0, 0.0)];
        assert!(pair_nearest(&far, &[resting]).is_empty());
    }
}

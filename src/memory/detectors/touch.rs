//! touch_start / touch_end: {thing1} touches {thing2} (seed 4.5), hand–object and
//! object–object. A hand touches an object when the surface of its extended finger or
//! of its palm comes within `touch_margin` of the object's surface (docs/EVENTS.md):
//! the finger is a capsule whose far end is the measured tip, lying back along the
//! hand's direction ([`FINGER_LENGTH_M`], [`FINGER_RADIUS_M`]); the palm a sphere behind
//! the finger on the same axis, as wide as the hand's regions measured it there
//! (`HandState::palm_half_width`); the object the solid of its shape and radius
//! ([`object_gap`], measured by `situation::contact`, which says why the tip alone is not
//! the hand). Two objects touch when their centres are nearer than the sum of their
//! radii + `touch_margin`. A touch ends when that gap rises above the margin +
//! `touch_hysteresis`, except that a hand's touch of an object does not end while the
//! hand carries it: while the object is moving (an object does not move by itself, so
//! one that moves while the hand touches it is carried or pushed by that hand) or the
//! hand holds it (picked up, not yet put down). The carried object's centre is measured low while the hand hides its top, and
//! its measured speed dips now and then: either alone would end the touch mid-carry.
//!
//! A pair whose thing is missing from a moment keeps its state (a frame lost is not a
//! touch ended); when the thing disappears, its touches end at the time it went missing.
//! Except when a hand disappears while the object it touches has been unseen since
//! (carried out of view with it): that touch is held open, and when a hand touches the
//! object again, back in view under its id, it goes on as the same touch; if none does
//! within [`CARRIED_OUT_HOLD_S`], it ends when the hand went missing.

use super::composite::CompositeDetector;
use super::latch::{Confirm, Latch};
use super::motion::MotionDetector;
use super::{Dated, Drafts, EventsConfig, Sensed, ThingKey, hand_ref, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence, ThingRef};
use crate::situation::contact::{self, HandSurface, ObjectSolid};
use crate::situation::moment::{HandId, HandState, ObjectId, ObjectState};
use crate::units::Meters;
use nalgebra::Vector3;
use std::collections::BTreeMap;

pub use crate::situation::contact::{FINGER_LENGTH_M, FINGER_RADIUS_M, MAX_PALM_HALF_WIDTH_M};

/// The gap between a hand's finger and palm and an object's solid, metres (negative
/// when the measurements overlap): [`contact::hand_gap`] of the moment's hand and
/// object.
pub fn object_gap(hand: &HandState, object: &ObjectState) -> Meters {
    let surface = HandSurface {
        tip: hand.tip.to_na(),
        direction: Vector3::from(hand.direction),
        palm_half_width: hand.palm_half_width.map(|w| w.0),
    };
    let solid = ObjectSolid {
        centre: object.position.to_na(),
        radius: object.radius.0,
        shape: object.shape,
    };
    contact::hand_gap(&surface, &solid)
}

/// Thing 1 (a hand, or the object with the lower id) and thing 2 (an object).
pub type Pair = (ThingKey, ObjectId);

/// How long the touch of an object carried out of view is held open for a hand to
/// bring it back, seconds.
pub const CARRIED_OUT_HOLD_S: f64 = 10.0;

/// A touch held open while its object is out of view with the hand that carried it.
#[derive(Clone, Debug)]
struct CarriedOut {
    start: Dated,
    /// When the hand went missing: the touch's end, if it does not go on.
    left_at: SessionTime,
    last: Measured,
}

/// What one frame measured of a pair.
#[derive(Clone, Debug)]
struct Measured {
    subject: ThingRef,
    object: ThingRef,
    /// The gap between the two surfaces.
    distance: Meters,
    /// The gap below which they touch.
    threshold: Meters,
}

#[derive(Debug, Default)]
struct Contact {
    latch: Latch<Measured>,
    /// The touch_start in force.
    start: Option<Dated>,
    /// The latest measurement, to end the touch with if a thing disappears.
    last: Option<Measured>,
}

/// The touch detector.
#[derive(Debug, Default)]
pub struct TouchDetector {
    pairs: BTreeMap<Pair, Contact>,
    carried_out: BTreeMap<ObjectId, CarriedOut>,
}

impl TouchDetector {
    /// Feeds one moment, after the motion detector has seen it.
    pub(crate) fn observe(
        &mut self,
        sensed: &Sensed<'_>,
        cfg: &EventsConfig,
        motion: &MotionDetector,
        composite: &CompositeDetector,
        drafts: &mut Drafts,
    ) {
        let mut measured = Vec::new();
        for hand in sensed.hands {
            for object in &sensed.objects {
                measured.push((
                    (ThingKey::Hand(hand.id), object.id),
                    Measured {
                        subject: hand_ref(hand),
                        object: object_ref(object),
                        distance: object_gap(hand, object),
                        threshold: Meters(cfg.touch_margin),
                    },
                ));
            }
        }
        for (i, a) in sensed.objects.iter().enumerate() {
            for b in sensed.objects.iter().skip(i + 1) {
                let (first, second) = if a.id < b.id { (a, b) } else { (b, a) };
                measured.push((
                    (ThingKey::Object(first.id), second.id),
                    Measured {
                        subject: object_ref(first),
                        object: object_ref(second),
                        distance: first.position.distance(second.position)
                            - (first.radius + second.radius),
                        threshold: Meters(cfg.touch_margin),
                    },
                ));
            }
        }
        let hysteresis = Meters(cfg.touch_hysteresis);
        let confirm = Confirm::Frames(cfg.confirm_frames);
        for (pair, m) in measured {
            if !m.distance.0.is_finite() {
                continue;
            }
            let near = m.distance < m.threshold;
            let carried = match pair.0 {
                ThingKey::Hand(hand) => {
                    motion.is_moving(ThingKey::Object(pair.1)) || composite.holds(hand, pair.1)
                }
                ThingKey::Object(_) => false,
            };
            let far = m.distance > m.threshold + hysteresis && !carried;
            if !near && !self.pairs.contains_key(&pair) {
                continue;
            }
            let contact = self.pairs.entry(pair).or_default();
            contact.last = Some(m.clone());
            let Some(flip) = contact
                .latch
                .update(sensed.t, near, far, confirm, confirm, || m)
            else {
                continue;
            };
            if flip.active {
                let back = matches!(pair.0, ThingKey::Hand(_))
                    .then(|| self.carried_out.remove(&pair.1))
                    .flatten();
                contact.start = Some(match back {
                    // Brought back into view: the touch that left goes on.
                    Some(held) => held.start,
                    None => emit(
                        drafts,
                        EventKind::TouchStart,
                        flip.first,
                        flip.payload,
                        Meters(0.0),
                    ),
                });
            } else {
                contact.start = None;
                emit(
                    drafts,
                    EventKind::TouchEnd,
                    flip.first,
                    flip.payload,
                    hysteresis,
                );
            }
        }
        self.pairs
            .retain(|_, c| c.latch.is_active() || c.latch.is_pending());
        let expired: Vec<ObjectId> = self
            .carried_out
            .iter()
            .filter(|(_, held)| sensed.t.0 - held.left_at.0 > CARRIED_OUT_HOLD_S)
            .map(|(object, _)| *object)
            .collect();
        for object in expired {
            if let Some(held) = self.carried_out.remove(&object) {
                emit(
                    drafts,
                    EventKind::TouchEnd,
                    held.left_at,
                    held.last,
                    Meters(0.0),
                );
            }
        }
    }

    /// Ends the touches of a thing that left the model, dated to when it went missing;
    /// the touches of a hand that left, of objects unseen in `sensed` (carried out with
    /// it), are held open instead.
    pub(crate) fn forget(
        &mut self,
        key: ThingKey,
        since: SessionTime,
        sensed: &Sensed<'_>,
        drafts: &mut Drafts,
    ) {
        let involved: Vec<Pair> = self
            .pairs
            .keys()
            .filter(|(first, second)| *first == key || ThingKey::Object(*second) == key)
            .copied()
            .collect();
        for pair in involved {
            let Some(mut contact) = self.pairs.remove(&pair) else {
                continue;
            };
            let start = contact.start;
            if let (true, Some(last)) = (contact.latch.reset(), contact.last.take()) {
                let object_unseen = sensed
                    .object(pair.1)
                    .is_none_or(|o| !super::is_fresh(o, sensed.t));
                let hand_left = matches!(key, ThingKey::Hand(_));
                if let (true, true, Some(start)) = (hand_left, object_unseen, start) {
                    self.carried_out.insert(
                        pair.1,
                        CarriedOut {
                            start,
                            left_at: since,
                            last,
                        },
                    );
                    continue;
                }
                // No distance crossed the end threshold: the evidence is the last
                // measurement against the touch threshold itself.
                emit(drafts, EventKind::TouchEnd, since, last, Meters(0.0));
            }
        }
    }

    /// The objects a hand touches now.
    pub fn touched_by(&self, hand: HandId) -> Vec<ObjectId> {
        self.pairs
            .iter()
            .filter(|((first, _), c)| *first == ThingKey::Hand(hand) && c.latch.is_active())
            .map(|((_, object), _)| *object)
            .collect()
    }

    /// The touch_start in force between the two, if they touch.
    pub fn contact(&self, pair: Pair) -> Option<Dated> {
        self.pairs.get(&pair).and_then(|c| c.start)
    }

    /// Every pair touching now, with its touch_start.
    pub fn contacts(&self) -> impl Iterator<Item = (Pair, Dated)> + '_ {
        self.pairs
            .iter()
            .filter_map(|(pair, c)| c.start.map(|start| (*pair, start)))
    }
}

/// Records a touch draft; `extra` is what the compared threshold adds to the touch
/// threshold (the hysteresis, for an end).
fn emit(drafts: &mut Drafts, kind: EventKind, t: SessionTime, m: Measured, extra: Meters) -> Dated {
    let evidence = Evidence {
        distance_m: Some(m.distance.0),
        threshold_m: Some((m.threshold + extra).0),
        ..Evidence::default()
    };
    drafts.push(kind, t, m.subject, Some(m.object), evidence, Vec::new())
}

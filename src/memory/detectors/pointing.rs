//! pointing_start / pointing_end. A still hand (smoothed speed below `still_speed`)
//! points at the nearest object along the ray from its tip along its finger that the
//! ray passes within the object's radius + `pointing_margin` of, and that it does not
//! touch. A hand that touches any object points at nothing: a hand resting on the thing
//! it is about to lift is still and may well be aimed along the table at another one.
//! Nor does a hand resting on the table: its fingertip must be `pointing_min_height_m`
//! above it.
//! Pointing ends when that no longer holds.

use super::latch::{Confirm, Latch};
use super::motion::MotionDetector;
use super::touch::TouchDetector;
use super::{Drafts, EventsConfig, Sensed, ThingKey, hand_ref, norm, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence, ThingRef};
use crate::situation::moment::{HandId, HandState, ObjectId, ObjectState};
use std::collections::BTreeMap;

/// Where an object lies relative to a hand's pointing ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayOffset {
    /// Distance from the tip along the ray to the point nearest the object's centre, metres.
    pub along_m: f64,
    /// Distance from the object's centre to the ray, metres.
    pub off_m: f64,
}

/// The object's offset from the ray through the hand's tip along its finger (the
/// hand's `finger_direction`, else its `direction`); `None` when the object is behind
/// the tip or the direction is not a usable vector.
pub fn ray_offset(hand: &HandState, object: &ObjectState) -> Option<RayOffset> {
    let ray = hand.finger_direction.unwrap_or(hand.direction);
    let length = norm(ray);
    if !(length.is_finite() && length > f64::EPSILON) {
        return None;
    }
    let dir = ray.map(|c| c / length);
    let to_centre = [
        object.position.x - hand.tip.x,
        object.position.y - hand.tip.y,
        object.position.z - hand.tip.z,
    ];
    let along = to_centre[0] * dir[0] + to_centre[1] * dir[1] + to_centre[2] * dir[2];
    if along <= 0.0 {
        return None;
    }
    let across = [0, 1, 2].map(|i| to_centre[i] - along * dir[i]);
    Some(RayOffset {
        along_m: along,
        off_m: norm(across),
    })
}

#[derive(Clone, Debug)]
struct Measured {
    subject: ThingRef,
    object: ThingRef,
    off_m: Option<f64>,
    threshold_m: f64,
}

#[derive(Debug, Default)]
struct Aim {
    latch: Latch<Measured>,
    /// When the pointing in force began (to tell the newest target when two overlap).
    since: Option<SessionTime>,
    last: Option<Measured>,
}

/// The pointing detector.
#[derive(Debug, Default)]
pub struct PointingDetector {
    aims: BTreeMap<(HandId, ObjectId), Aim>,
}

impl PointingDetector {
    /// Feeds one moment; reads the hands' smoothed speeds and touches of this moment.
    pub(crate) fn observe(
        &mut self,
        sensed: &Sensed<'_>,
        cfg: &EventsConfig,
        motion: &MotionDetector,
        touch: &TouchDetector,
        drafts: &mut Drafts,
    ) {
        let confirm = Confirm::Frames(cfg.confirm_frames);
        // A hand slowing down on its way to a touch is briefly still and aimed at what it
        // reaches for: pointing must hold for `pointing_dwell_s` (longer than the frame
        // debounce) before it starts, dated to the start of the dwell.
        let dwell = Confirm::Duration(cfg.pointing_dwell_s);
        for hand in sensed.hands {
            let still = motion
                .speed(ThingKey::Hand(hand.id))
                .is_some_and(|s| s < cfg.still_speed);
            let free = touch.touched_by(hand.id).is_empty();
            let raised = hand.tip.z >= cfg.pointing_min_height_m;
            let offsets: Vec<(&ObjectState, Option<RayOffset>)> = sensed
                .objects
                .iter()
                .map(|o| (*o, ray_offset(hand, o)))
                .collect();
            let target = offsets
                .iter()
                .filter(|_| still && free && raised)
                .filter_map(|(o, off)| {
                    off.filter(|off| off.off_m < o.radius.0 + cfg.pointing_margin)
                        .map(|off| (o.id, off.along_m))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(id, _)| id);
            for (object, offset) in offsets {
                let key = (hand.id, object.id);
                let aimed = target == Some(object.id);
                if !aimed && !self.aims.contains_key(&key) {
                    continue;
                }
                let m = Measured {
                    subject: hand_ref(hand),
                    object: object_ref(object),
                    off_m: offset.map(|o| o.off_m),
                    threshold_m: object.radius.0 + cfg.pointing_margin,
                };
                let aim = self.aims.entry(key).or_default();
                aim.last = Some(m.clone());
                let Some(flip) = aim
                    .latch
                    .update(sensed.t, aimed, !aimed, dwell, confirm, || m)
                else {
                    continue;
                };
                let kind = if flip.active {
                    aim.since = Some(flip.first);
                    EventKind::PointingStart
                } else {
                    aim.since = None;
                    EventKind::PointingEnd
                };
                emit(drafts, kind, flip.first, flip.payload);
            }
        }
        self.aims
            .retain(|_, a| a.latch.is_active() || a.latch.is_pending());
    }

    /// Ends the pointing of (or at) a thing that left the model.
    pub(crate) fn forget(&mut self, key: ThingKey, since: SessionTime, drafts: &mut Drafts) {
        let involved: Vec<(HandId, ObjectId)> = self
            .aims
            .keys()
            .filter(|(hand, object)| {
                ThingKey::Hand(*hand) == key || ThingKey::Object(*object) == key
            })
            .copied()
            .collect();
        for pair in involved {
            let Some(mut aim) = self.aims.remove(&pair) else {
                continue;
            };
            if let (true, Some(last)) = (aim.latch.reset(), aim.last.take()) {
                emit(drafts, EventKind::PointingEnd, since, last);
            }
        }
    }

    /// The object a hand points at now (the newest, while one pointing hands over to
    /// the next).
    pub fn target_of(&self, hand: HandId) -> Option<ObjectId> {
        self.aims
            .iter()
            .filter(|((h, _), a)| *h == hand && a.latch.is_active())
            .max_by(|a, b| {
                let since = |aim: &Aim| aim.since.map_or(f64::NEG_INFINITY, |t| t.0);
                since(a.1).total_cmp(&since(b.1))
            })
            .map(|((_, object), _)| *object)
    }
}

fn emit(drafts: &mut Drafts, kind: EventKind, t: SessionTime, m: Measured) {
    let evidence = Evidence {
        distance_m: m.off_m,
        threshold_m: Some(m.threshold_m),
        ..Evidence::default()
    };
    drafts.push(kind, t, m.subject, Some(m.object), evidence, Vec::new());
}

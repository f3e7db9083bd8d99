//! pick_up / put_down: composite events built on the primary ones (seed 4.5). A hand
//! picks an object up when the two touch and both move up; after a pick-up, it puts
//! the object down when the two touch and both move down. A composite event is dated
//! to the first frame in which all its parts held: the latest of its parts' times.

use super::motion::MotionDetector;
use super::touch::TouchDetector;
use super::{Dated, Drafts, Sensed, ThingKey, hand_ref, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence};
use crate::situation::moment::{HandId, ObjectId};
use std::collections::BTreeMap;

/// The pick-up / put-down detector.
#[derive(Debug, Default)]
pub struct CompositeDetector {
    /// The pick_up in force for each hand–object pair that touches.
    held: BTreeMap<(HandId, ObjectId), Option<Dated>>,
}

impl CompositeDetector {
    /// Feeds one moment, after the primary detectors have seen it.
    pub(crate) fn observe(
        &mut self,
        sensed: &Sensed<'_>,
        motion: &MotionDetector,
        touch: &TouchDetector,
        drafts: &mut Drafts,
    ) {
        let mut touching = BTreeMap::new();
        for ((first, object_id), touch_start) in touch.contacts() {
            let ThingKey::Hand(hand_id) = first else {
                continue;
            };
            let pair = (hand_id, object_id);
            let picked = self.held.get(&pair).copied().flatten();
            touching.insert(pair, picked);
            let (Some(hand), Some(object)) = (sensed.hand(hand_id), sensed.object(object_id))
            else {
                continue;
            };
            let hand_key = ThingKey::Hand(hand_id);
            let object_key = ThingKey::Object(object_id);
            let parts = match picked {
                None => [motion.rising(hand_key), motion.rising(object_key)],
                Some(_) => [motion.falling(hand_key), motion.falling(object_key)],
            };
            let [Some(hand_part), Some(object_part)] = parts else {
                continue;
            };
            let mut from: Vec<Dated> = picked.into_iter().collect();
            from.extend([touch_start, hand_part, object_part]);
            let t = from
                .iter()
                .map(|d| d.t)
                .fold(SessionTime(f64::NEG_INFINITY), |a, b| {
                    if b.0 > a.0 { b } else { a }
                });
            let kind = if picked.is_none() {
                EventKind::PickUp
            } else {
                EventKind::PutDown
            };
            let evidence = Evidence {
                distance_m: Some(hand.tip.distance(object.position).0),
                vz_m_s: Some(object.velocity[2]),
                ..Evidence::default()
            };
            let event = drafts.push(
                kind,
                t,
                hand_ref(hand),
                Some(object_ref(object)),
                evidence,
                from.iter().map(|d| d.draft).collect(),
            );
            touching.insert(pair, (kind == EventKind::PickUp).then_some(event));
        }
        // A pair that stopped touching is no longer holding anything.
        self.held = touching;
    }

    /// Drops the pairs of a thing that left the model.
    pub(crate) fn forget(&mut self, key: ThingKey) {
        self.held.retain(|(hand, object), _| {
            ThingKey::Hand(*hand) != key && ThingKey::Object(*object) != key
        });
    }

    /// Whether the hand holds the object (picked up, not yet put down).
    pub fn holds(&self, hand: HandId, object: ObjectId) -> bool {
        self.held.get(&(hand, object)).is_some_and(Option::is_some)
    }
}

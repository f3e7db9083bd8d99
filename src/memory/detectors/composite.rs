//! pick_up / put_down: composite events built on the primary ones (seed 4.5). A hand
//! picks an object up when the two touch and both move up, or when, touching, the hand
//! moves up and the object is off the table: more than `rest_height_m` above where its
//! centre was when the touch began. (A fast lift hides the object under the fingers for
//! the frames it rises in; the model finds it again at its new height, with no velocity
//! to rise by.) After a pick-up, the hand
//! puts the object down when, still touching it, the object that was off the table
//! rests on it again: its centre within `rest_height_m` of its resting height for
//! `confirm_frames`. A hand that starts lowering what it carries has not put it down:
//! that is a carry that goes on until the object lands. An object that comes into view
//! high above the table and is touched by a hand at once was carried in by it: it is
//! held as if picked up, and put down when it lands. A composite event is dated to the first frame in which all
//! its parts held: the latest of its parts' times.

use super::latch::{Confirm, Latch};
use super::motion::MotionDetector;
use super::touch::TouchDetector;
use super::{Dated, Drafts, EventsConfig, Sensed, ThingKey, hand_ref, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence};
use crate::situation::moment::{HandId, ObjectId, ObjectState};
use std::collections::BTreeMap;

/// What a touching hand–object pair carries over from frame to frame.
#[derive(Debug, Default)]
struct Hold {
    /// The pick_up in force (picked up, not yet put down).
    picked: Option<Dated>,
    /// Whether the object has been off the table since the pick-up.
    lifted: bool,
    /// Before a pick-up: the height of the object's centre when this touch began (or
    /// when it was put down), metres...
    rest_z: Option<f64>,
    /// ...and the first frame of the run in which it has been more than
    /// `rest_height_m` above that: off the table.
    off_table_since: Option<SessionTime>,
    /// The hand put the object down in this touch. Its centre was measured low under
    /// the releasing hand and comes up as the hand leaves it: no sign of a lift, so
    /// only a rise of both (velocities) picks it up again in the same touch.
    put_down: bool,
    /// The debounce of "rests on the table again" while picked up.
    landing: Latch<()>,
}

/// The pick-up / put-down detector.
#[derive(Debug, Default)]
pub struct CompositeDetector {
    holds: BTreeMap<(HandId, ObjectId), Hold>,
}

/// An object that comes into view this far above its resting height, metres, and is
/// touched by a hand within [`CARRIED_IN_S`] of its first sighting, was brought in by
/// that hand (objects do not float): it is held, and put down when it lands, though
/// its pick-up happened where no eye saw it.
const CARRIED_IN_HEIGHT_M: f64 = 0.05;
/// See [`CARRIED_IN_HEIGHT_M`], seconds.
const CARRIED_IN_S: f64 = 1.0;

/// How far the object's centre is above its resting height, metres.
fn height_above_rest(object: &ObjectState) -> f64 {
    object.position.z - object.radius.0
}

impl CompositeDetector {
    /// Feeds one moment, after the primary detectors have seen it.
    pub(crate) fn observe(
        &mut self,
        sensed: &Sensed<'_>,
        cfg: &EventsConfig,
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
            let mut hold = self.holds.remove(&pair).unwrap_or_default();
            if let (Some(hand), Some(object)) = (sensed.hand(hand_id), sensed.object(object_id)) {
                let carried_in = hold.picked.is_none()
                    && height_above_rest(object) > CARRIED_IN_HEIGHT_M
                    && touch_start.t.0 - object.first_seen.0 <= CARRIED_IN_S;
                if carried_in {
                    hold.picked = Some(touch_start);
                    hold.lifted = true;
                }
                let object_key = ThingKey::Object(object_id);
                // Measured from where it rested in the hand, not from its radius: a
                // centre a few millimetres high is no lift.
                let rest_z = *hold.rest_z.get_or_insert(object.position.z);
                hold.off_table_since = (object.position.z - rest_z > cfg.rest_height_m)
                    .then(|| hold.off_table_since.unwrap_or(sensed.t));
                // The events it is built from, and when its own condition began.
                let parts: Option<(Vec<Dated>, SessionTime)> = match hold.picked {
                    None => match [
                        motion.rising(ThingKey::Hand(hand_id)),
                        motion.rising(object_key),
                    ] {
                        [Some(hand_part), Some(object_part)] => {
                            Some((vec![hand_part, object_part], object_part.t))
                        }
                        // Off the table with the rising hand, though the model gave it
                        // no rise: it came back from under the hand at its new height.
                        [Some(hand_part), None] if !hold.put_down => {
                            hold.off_table_since.map(|since| (vec![hand_part], since))
                        }
                        _ => None,
                    },
                    Some(picked) => {
                        let height = height_above_rest(object);
                        hold.lifted |= height > cfg.rest_height_m;
                        // Within the band it is on the table or a frame from it: it
                        // cannot sink below it. The smoothed vertical speed is no
                        // sign of rest here, as it lags a fast descent by 0.2–0.4 s.
                        let rests = hold.lifted && height <= cfg.rest_height_m;
                        let confirm = Confirm::Frames(cfg.confirm_frames);
                        hold.landing
                            .update(sensed.t, rests, !rests, confirm, confirm, || ())
                            .filter(|flip| flip.active)
                            .map(|flip| (vec![picked], flip.first))
                    }
                };
                if let Some((mut from, since)) = parts {
                    from.push(touch_start);
                    from.sort_by_key(|d| d.draft);
                    from.dedup_by_key(|d| d.draft);
                    let t = from
                        .iter()
                        .map(|d| d.t)
                        .fold(since, |a, b| if b.0 > a.0 { b } else { a });
                    let kind = if hold.picked.is_none() {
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
                    hold = Hold {
                        picked: (kind == EventKind::PickUp).then_some(event),
                        put_down: kind == EventKind::PutDown,
                        ..Hold::default()
                    };
                }
            }
            touching.insert(pair, hold);
        }
        // A pair that stopped touching is no longer holding anything.
        self.holds = touching;
    }

    /// Drops the pairs of a thing that left the model.
    pub(crate) fn forget(&mut self, key: ThingKey) {
        self.holds.retain(|(hand, object), _| {
            ThingKey::Hand(*hand) != key && ThingKey::Object(*object) != key
        });
    }

    /// Whether the hand holds the object (picked up, not yet put down).
    pub fn holds(&self, hand: HandId, object: ObjectId) -> bool {
        self.holds
            .get(&(hand, object))
            .is_some_and(|h| h.picked.is_some())
    }
}

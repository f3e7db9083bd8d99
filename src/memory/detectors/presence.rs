//! appeared / disappeared. A thing appears once it has been seen (by both eyes, so in
//! the 3-D model) for `appear_frames` consecutive frames; it disappears once it has
//! gone unseen for `disappear_s` and, for an object, no hand is over where it was.
//! An occluded object is kept, not lost (seed 7).

use super::latch::{Confirm, Latch};
use super::{Drafts, EventsConfig, FRESH_TOLERANCE_S, Sensed, ThingKey, hand_ref, object_ref};
use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence, ThingRef};
use crate::situation::moment::Presence;
use crate::units::{Meters, TablePoint};
use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, BTreeSet};

/// A hand's tip within this of an unseen object's footprint (its radius, on the table)
/// is over where it was, metres: the hand may hide it or have taken it, so it has not
/// disappeared. Wider than a touch: a hand hides what lies under its palm too.
const HAND_OVER_MARGIN_M: f64 = 0.025;

/// One thing the model has shown, with how it was when last seen.
#[derive(Debug)]
struct Tracked {
    latch: Latch<ThingRef>,
    last: ThingRef,
    /// An object's last centre and radius: where a hand would hide it.
    footprint: Option<(TablePoint, Meters)>,
}

/// The appeared / disappeared detector.
#[derive(Debug, Default)]
pub struct PresenceDetector {
    things: BTreeMap<ThingKey, Tracked>,
}

/// What one frame says about a thing.
struct Sighting {
    key: ThingKey,
    seen: bool,
    occluded: bool,
    now: Option<ThingRef>,
    footprint: Option<(TablePoint, Meters)>,
    /// When the thing was first seen, upstream confirmations included.
    first_seen: Option<SessionTime>,
}

impl PresenceDetector {
    /// Feeds one moment; returns the things that disappeared in it, each with the time
    /// of the first frame it was missing, so the other detectors end what involved them.
    pub(crate) fn observe(
        &mut self,
        sensed: &Sensed<'_>,
        cfg: &EventsConfig,
        drafts: &mut Drafts,
    ) -> Vec<(ThingKey, SessionTime)> {
        let mut sightings: Vec<Sighting> = Vec::new();
        for hand in sensed.hands {
            sightings.push(Sighting {
                key: ThingKey::Hand(hand.id),
                // A hand the model holds while unseen is not seen in this moment.
                seen: hand.last_seen.0 >= sensed.t.0 - FRESH_TOLERANCE_S,
                occluded: false,
                now: Some(hand_ref(hand)),
                footprint: None,
                first_seen: Some(hand.first_seen),
            });
        }
        for object in &sensed.objects {
            sightings.push(Sighting {
                key: ThingKey::Object(object.id),
                seen: object.presence == Presence::Seen,
                occluded: object.presence == Presence::Occluded,
                now: Some(object_ref(object)),
                footprint: Some((object.position, object.radius)),
                first_seen: Some(object.first_seen),
            });
        }
        let listed: BTreeSet<ThingKey> = sightings.iter().map(|s| s.key).collect();
        for (&key, tracked) in &self.things {
            if !listed.contains(&key) {
                sightings.push(Sighting {
                    key,
                    seen: false,
                    occluded: false,
                    now: None,
                    footprint: tracked.footprint,
                    first_seen: None,
                });
            }
        }

        let mut gone = Vec::new();
        for sighting in sightings {
            let hand_over = sighting.footprint.is_some_and(|(centre, radius)| {
                sensed.hands.iter().any(|h| {
                    let across =
                        ((h.tip.x - centre.x).powi(2) + (h.tip.y - centre.y).powi(2)).sqrt();
                    across < radius.0 + HAND_OVER_MARGIN_M
                })
            });
            let Some(tracked) = self.entry(&sighting) else {
                continue;
            };
            if let Some(now) = &sighting.now {
                tracked.last = now.clone();
            }
            if sighting.footprint.is_some() && sighting.now.is_some() {
                tracked.footprint = sighting.footprint;
            }
            let last = tracked.last.clone();
            let flip = tracked.latch.update(
                sensed.t,
                sighting.seen,
                !sighting.seen && !sighting.occluded && !hand_over,
                Confirm::Frames(cfg.appear_frames),
                Confirm::Duration(cfg.disappear_s),
                || last,
            );
            if let Some(flip) = flip {
                let (kind, t) = if flip.active {
                    // The model and the objecters confirmed the thing over frames before
                    // this run began: it was seen (by both eyes) since its first sighting.
                    let since = sighting
                        .first_seen
                        .filter(|s| s.0 < flip.first.0)
                        .unwrap_or(flip.first);
                    (EventKind::Appeared, since)
                } else {
                    gone.push((sighting.key, flip.first));
                    (EventKind::Disappeared, flip.first)
                };
                drafts.push(kind, t, flip.payload, None, Evidence::default(), Vec::new());
            }
        }
        // Forget what is out of the model and no longer pending either way.
        self.things
            .retain(|key, t| t.latch.is_active() || t.latch.is_pending() || listed.contains(key));
        gone
    }

    fn entry(&mut self, sighting: &Sighting) -> Option<&mut Tracked> {
        match self.things.entry(sighting.key) {
            Entry::Occupied(tracked) => Some(tracked.into_mut()),
            Entry::Vacant(slot) => Some(slot.insert(Tracked {
                latch: Latch::default(),
                last: sighting.now.clone()?,
                footprint: sighting.footprint,
            })),
        }
    }

    /// Whether the thing has appeared and not disappeared since.
    pub fn is_present(&self, key: ThingKey) -> bool {
        self.things.get(&key).is_some_and(|t| t.latch.is_active())
    }
}

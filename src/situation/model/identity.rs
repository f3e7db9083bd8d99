//! Which id an object entering the model takes: an imagined object's it fits, an
//! object's remembered from the previous session or that left the model earlier (where
//! it was, or anywhere when it alone has that colour, shape and size), or that of an object of its colour and size
//! that went unseen meanwhile (moved where no frame saw it go, or carried out from
//! under the hand that hid it).

use super::kinematics::Kinematics;
use super::objects::ModelObject;
use super::{ImaginedObject, PastSession, SituationError, SituationModel};
use crate::situation::attributes::{ColourGuess, ShapeGuess, delta_e, prototype};
use crate::situation::moment::{ColourName, ObjectId, Presence, Shape, SizeClass};
use crate::situation::track::TrackLife;
use crate::units::Rgb8;
use nalgebra::Point3;

/// Radius given to an imagined object of each size class, metres.
const IMAGINED_RADIUS_M: [(SizeClass, f64); 3] = [
    (SizeClass::Small, 0.02),
    (SizeClass::Medium, 0.03),
    (SizeClass::Large, 0.045),
];

/// Largest ratio of radii at which an object that went unseen and one that appeared
/// meanwhile can be the same object moved (a ball's measured radius varies ~20%).
const MOVED_UNSEEN_RADIUS_RATIO: f64 = 1.5;

/// Largest ratio of radii at which the one object lost in a hand and one entering near
/// that hand are the same: the first sight of an object through the fingers pairs
/// differently cut silhouettes in the two eyes, so its measured size is far off (a
/// 3.3 cm cylinder carried fast measured 5.2 cm); it keeps its size from before.
const CARRIED_OUT_RADIUS_RATIO: f64 = 2.0;

/// Largest ratio of radii at which an object of the previous session and one entering
/// the model elsewhere are the same size.
const REMEMBERED_RADIUS_RATIO: f64 = 1.3;

/// Largest CIEDE2000 difference of two mean colours that are one object's colour seen
/// twice, whatever their names: a colour near the boundary between two names (orange
/// and brown, yellow and orange) changes name with the light on it and with how much of
/// it shows (a box half out of view, a ball in the fingers' shadow) while its mean
/// colour moves a few units only; two objects of the scenes' close hues (12-20 degrees
/// apart) named differently differ by more.
const SAME_COLOUR_DELTA_E: f64 = 10.0;

/// What an object's colour is for telling whether it is another's: its name and the
/// mean colour it was named from.
#[derive(Clone, Copy, Debug)]
pub(super) struct Hue {
    pub(super) name: ColourName,
    pub(super) mean: Rgb8,
}

impl Hue {
    fn of(o: &ModelObject) -> Self {
        Self {
            name: o.colour.name,
            mean: o.mean_colour,
        }
    }

    /// The same colour: the same name, or mean colours too close to be two objects'.
    fn same_as(self, other: Self) -> bool {
        self.name == other.name || delta_e(self.mean, other.mean) <= SAME_COLOUR_DELTA_E
    }
}

/// An object of the previous session, waiting for a sensed object to take its id.
#[derive(Clone, Debug)]
pub(super) struct Remembered {
    pub(super) id: ObjectId,
    pub(super) colour: Hue,
    pub(super) shape: Shape,
    pub(super) radius: f64,
    pub(super) position: Point3<f64>,
    /// It left the model in this session (rather than being the previous session's).
    pub(super) gone: bool,
}

/// How many objects that left the model in this session are remembered for one that
/// enters to take their id; the oldest are forgotten first.
const GONE_REMEMBERED: usize = 32;

fn radius_ratio(a: f64, b: f64) -> f64 {
    (a / b).max(b / a)
}

impl SituationModel {
    /// Carries on from an earlier session of the same store: new ids start after the
    /// stored ones, and the previous session's last sensed objects are remembered, so a
    /// sensed object entering the model that fits one of them (its colour, within
    /// `imagined_match_radius_m` on the table) takes its id. Call before the first frame.
    pub fn resume(&mut self, past: &PastSession) {
        self.next_object_id = self.next_object_id.max(past.next_object_id).max(1);
        self.next_hand_id = self.next_hand_id.max(past.next_hand_id).max(1);
        self.remembered = past
            .last_moment
            .iter()
            .flat_map(|m| &m.objects)
            .filter(|o| o.presence != Presence::Imagined)
            .map(|o| Remembered {
                id: o.id,
                colour: Hue {
                    name: o.colour,
                    mean: o.mean_colour,
                },
                shape: o.shape,
                radius: o.radius.0,
                position: o.position.to_na(),
                gone: false,
            })
            .collect();
    }

    /// Objects that left the model (out of view, or unseen too long) are remembered as
    /// a previous session's are: one that enters again with their colour, where they
    /// were or alone of their colour, shape and size, is the same object and takes the
    /// id back (an object carried out of view and brought back).
    pub(super) fn remember_gone(&mut self, gone: Vec<ModelObject>) {
        let sensed = gone
            .into_iter()
            .filter(|o| o.presence != Presence::Imagined && o.life.is_confirmed());
        for o in sensed {
            self.remembered.retain(|r| r.id != o.id);
            self.remembered.push(Remembered {
                id: o.id,
                colour: Hue::of(&o),
                shape: o.shape.shape,
                radius: o.radius,
                position: o.kinematics.position,
                gone: true,
            });
        }
        while self.remembered.iter().filter(|r| r.gone).count() > GONE_REMEMBERED {
            if let Some(oldest) = self.remembered.iter().position(|r| r.gone) {
                self.remembered.remove(oldest);
            }
        }
    }

    /// Adds an object described in words. It lives in the model as `Imagined` until a
    /// sensed object of its colour (and shape, when both are known) enters the model
    /// within `imagined_match_radius_m` of it: that object then takes the imagined
    /// one's id, so what was said about it still refers to it.
    pub fn imagine(&mut self, description: &ImaginedObject) -> Result<ObjectId, SituationError> {
        let [x, y] = description.at;
        if !(x.is_finite() && y.is_finite()) {
            return Err(SituationError::BadDescription {
                problem: "position is not a finite number",
            });
        }
        let radius = IMAGINED_RADIUS_M
            .iter()
            .find(|(size, _)| *size == description.size)
            .map_or(IMAGINED_RADIUS_M[1].1, |(_, r)| *r);
        let t = self.last_time.unwrap_or_default();
        let id = self.new_object_id();
        let mean_colour = prototype(description.colour);
        self.objects.push(ModelObject {
            id,
            kinematics: Kinematics::new(Point3::new(x, y, self.config.table_z_m + radius), t),
            radius,
            mean_colour,
            colour: ColourGuess {
                name: description.colour,
                confidence: 1.0,
            },
            shape: ShapeGuess {
                shape: description.shape,
                confidence: 1.0,
            },
            presence: Presence::Imagined,
            life: TrackLife::confirmed(),
            first_seen: t,
            last_seen: t,
            carry_offset: None,
            in_contact: false,
        });
        Ok(id)
    }

    /// A sensed object just entered the model: if it fits an imagined one, it takes
    /// that one's id and the imagined one goes; else, if it fits an object remembered
    /// from the previous session, it takes that one's id.
    pub(super) fn take_known_id(&mut self, sensed_id: ObjectId) {
        let Some(sensed) = self.objects.iter().position(|o| o.id == sensed_id) else {
            return;
        };
        let object = &self.objects[sensed];
        let (position, colour, shape) = (
            object.kinematics.position,
            Hue::of(object),
            object.shape.shape,
        );
        let radius = self.config.imagined_match_radius_m;
        let fits = |c: Hue, s: Shape, p: Point3<f64>| {
            let shape_fits = s == Shape::Unknown || shape == Shape::Unknown || s == shape;
            let distance = horizontal_distance(p, position);
            (c.same_as(colour) && shape_fits && distance <= radius).then_some(distance)
        };
        let nearest = |found: &mut dyn Iterator<Item = (usize, f64)>| {
            found.min_by(|a, b| a.1.total_cmp(&b.1)).map(|(i, _)| i)
        };
        let imagined = nearest(&mut self.objects.iter().enumerate().filter_map(|(i, o)| {
            (o.presence == Presence::Imagined)
                .then(|| fits(Hue::of(o), o.shape.shape, o.kinematics.position))
                .flatten()
                .map(|d| (i, d))
        }));
        if let Some(imagined) = imagined {
            let id = self.objects[imagined].id;
            self.objects[sensed].id = id;
            self.objects.remove(imagined);
            return;
        }
        // Shape guesses of an object just entering the model still waver (a ball seen
        // for three frames may pass for a box): a remembered object is known by its
        // colour and place alone.
        let by_place =
            nearest(
                &mut self.remembered.iter().enumerate().filter_map(|(i, r)| {
                    fits(r.colour, Shape::Unknown, r.position).map(|d| (i, d))
                }),
            );
        // Elsewhere, it is known by its colour, shape and size, when it alone has them
        // and no object in the model could be it instead.
        let radius = object.radius;
        let alike = |c: Hue, s: Shape, r: f64| {
            c.same_as(colour)
                && (s == Shape::Unknown || shape == Shape::Unknown || s == shape)
                && radius_ratio(r, radius) <= REMEMBERED_RADIUS_RATIO
        };
        let anywhere = || {
            let mut matching = self
                .remembered
                .iter()
                .enumerate()
                .filter(|(_, r)| alike(r.colour, r.shape, r.radius));
            let only = matching.next().filter(|_| matching.next().is_none())?.0;
            let rival = self.objects.iter().enumerate().any(|(i, o)| {
                i != sensed
                    && o.presence != Presence::Imagined
                    && alike(Hue::of(o), o.shape.shape, o.radius)
            });
            (!rival).then_some(only)
        };
        if let Some(remembered) = by_place.or_else(anywhere) {
            let id = self.remembered.remove(remembered).id;
            // An id is never worn twice at once (an imagined object cannot hold an old one).
            if self.objects.iter().all(|o| o.id != id) {
                self.objects[sensed].id = id;
                return;
            }
        }
        // Moved while nobody saw it: an object of this colour and about this size that
        // went unseen (not hidden by a hand: that one is `Occluded` and stays put) while
        // this one appeared is the same object, somewhere else. Without this rule an
        // object moved fast, or the demo's loop putting the ball back, would become a
        // second object and make "the green one" ambiguous in every later question.
        // Carried out from under the hand: the only `Occluded` object of this colour and
        // size, lost while a hand carried it, is this object when it enters near a hand
        // (a ball carried high shows the eyes a silhouette cut by the fingers, and its
        // measured centre can jump beyond the tracking gate).
        let last_seen = object.last_seen;
        let near_hand = self.confirmed_hands().any(|h| {
            (h.kinematics.position - position).norm()
                <= radius + self.config.carry_distance_m + self.config.object_gate_m
        });
        let candidate = |o: &ModelObject| o.life.is_confirmed() && o.last_seen < last_seen;
        let unseen = self
            .objects
            .iter()
            .enumerate()
            .filter(|(i, o)| {
                *i != sensed
                    && o.presence == Presence::Seen
                    && candidate(o)
                    && Hue::of(o).same_as(colour)
                    && radius_ratio(o.radius, radius) <= MOVED_UNSEEN_RADIUS_RATIO
            })
            .max_by(|a, b| a.1.last_seen.0.total_cmp(&b.1.last_seen.0))
            .map(|(i, _)| i);
        // The one object lost in a hand is told by the colour gate that would have
        // followed it frame to frame: a ball in the fingers' shadow, or carried under
        // another light than it rested in, comes out of the hand a few names off (red
        // into orange, orange into brown).
        let colour_gate = self.config.object_max_colour_delta_e;
        let carried_out = || {
            let mut hidden = self.objects.iter().enumerate().filter(|(i, o)| {
                *i != sensed
                    && o.presence == Presence::Occluded
                    && o.carry_offset.is_some()
                    && candidate(o)
                    && delta_e(o.mean_colour, colour.mean) <= colour_gate
                    && radius_ratio(o.radius, radius) <= CARRIED_OUT_RADIUS_RATIO
            });
            let only = hidden.next().filter(|_| hidden.next().is_none())?.0;
            near_hand.then_some(only)
        };
        if let Some(moved) = unseen {
            self.continue_as(sensed, moved, false);
        } else if let Some(carried) = carried_out() {
            // Seen only through the fingers so far: its size and shape are the ones
            // measured before the hand closed on it.
            self.continue_as(sensed, carried, true);
        }
    }

    /// The sensed object at `sensed` is the object at `earlier`, which goes: it takes
    /// its id and first sighting (and, with `keep_looks`, its size and shape).
    fn continue_as(&mut self, sensed: usize, earlier: usize, keep_looks: bool) {
        let before = self.objects[earlier].clone();
        let object = &mut self.objects[sensed];
        object.id = before.id;
        object.first_seen = before.first_seen;
        if keep_looks {
            object.radius = before.radius;
            object.shape = before.shape;
        }
        self.objects.remove(earlier);
    }

    pub(super) fn new_object_id(&mut self) -> ObjectId {
        let id = ObjectId(self.next_object_id);
        self.next_object_id = self.next_object_id.wrapping_add(1).max(1);
        id
    }
}

fn horizontal_distance(a: Point3<f64>, b: Point3<f64>) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::situation::attributes::name_colour;

    fn hue(r: u8, g: u8, b: u8) -> Hue {
        let mean = Rgb8::new(r, g, b);
        Hue {
            name: name_colour(mean).name,
            mean,
        }
    }

    #[test]
    fn one_colour_across_a_name_boundary_is_the_same_and_close_hues_are_not() {
        // An orange box half out of view, named brown, and the same box back in view.
        let (leaving, back) = (hue(162, 85, 25), hue(174, 90, 22));
        assert_ne!(leaving.name, back.name);
        assert!(leaving.same_as(back));
        // Two objects of one scene, the second's hue turned 12-20 degrees from the
        // first's (generated episodes 127 and 131): one colour only where their names
        // already say so.
        for (a, b) in [
            (hue(0x2e, 0x9e, 0x4a), hue(0x2e, 0x9e, 0x6a)),
            (hue(0xe3, 0xc2, 0x2a), hue(0xe3, 0x8f, 0x2a)),
        ] {
            let difference = delta_e(a.mean, b.mean);
            assert_eq!(
                a.same_as(b),
                a.name == b.name,
                "{a:?} {b:?}: ΔE {difference}"
            );
        }
    }
}

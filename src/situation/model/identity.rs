//! Which id an object entering the model takes: an imagined object's it fits, an
//! object's remembered from the previous session, or that of an object of its colour
//! and size that went unseen meanwhile (moved where no frame saw it go).

use super::kinematics::Kinematics;
use super::objects::ModelObject;
use super::{ImaginedObject, PastSession, SituationError, SituationModel};
use crate::situation::attributes::{ColourGuess, ShapeGuess, prototype};
use crate::situation::moment::{ColourName, ObjectId, Presence, Shape, SizeClass};
use crate::situation::track::TrackLife;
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

/// An object of the previous session, waiting for a sensed object to take its id.
#[derive(Clone, Debug)]
pub(super) struct Remembered {
    pub(super) id: ObjectId,
    pub(super) colour: ColourName,
    pub(super) position: Point3<f64>,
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
                colour: o.colour,
                position: o.position.to_na(),
            })
            .collect();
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
            object.colour.name,
            object.shape.shape,
        );
        let radius = self.config.imagined_match_radius_m;
        let fits = |c: ColourName, s: Shape, p: Point3<f64>| {
            let shape_fits = s == Shape::Unknown || shape == Shape::Unknown || s == shape;
            let distance = horizontal_distance(p, position);
            (c == colour && shape_fits && distance <= radius).then_some(distance)
        };
        let nearest = |found: &mut dyn Iterator<Item = (usize, f64)>| {
            found.min_by(|a, b| a.1.total_cmp(&b.1)).map(|(i, _)| i)
        };
        let imagined = nearest(&mut self.objects.iter().enumerate().filter_map(|(i, o)| {
            (o.presence == Presence::Imagined)
                .then(|| fits(o.colour.name, o.shape.shape, o.kinematics.position))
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
        let remembered =
            nearest(
                &mut self.remembered.iter().enumerate().filter_map(|(i, r)| {
                    fits(r.colour, Shape::Unknown, r.position).map(|d| (i, d))
                }),
            );
        if let Some(remembered) = remembered {
            let id = self.remembered.swap_remove(remembered).id;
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
        let (radius, last_seen) = (object.radius, object.last_seen);
        let moved = self
            .objects
            .iter()
            .enumerate()
            .filter(|(i, o)| {
                *i != sensed
                    && o.presence == Presence::Seen
                    && o.life.is_confirmed()
                    && o.last_seen < last_seen
                    && o.colour.name == colour
                    && (o.radius / radius).max(radius / o.radius) <= MOVED_UNSEEN_RADIUS_RATIO
            })
            .max_by(|a, b| a.1.last_seen.0.total_cmp(&b.1.last_seen.0))
            .map(|(i, _)| i);
        if let Some(moved) = moved {
            let (id, first_seen) = (self.objects[moved].id, self.objects[moved].first_seen);
            self.objects[sensed].id = id;
            self.objects[sensed].first_seen = first_seen;
            self.objects.remove(moved);
        }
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

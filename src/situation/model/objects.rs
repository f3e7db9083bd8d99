//! Sensed objects in the model: measured from object percepts, rested on the table,
//! followed frame to frame by a gated assignment on position and colour, and held
//! (`Occluded`) while a hand hides them.
//!
//! An object does not move by itself. One resting on the table with no hand touching
//! it stays where it is even when a hand passes between it and the eyes: the hand
//! cuts its silhouette differently in each eye, and the point triangulated from the cut
//! silhouettes slides along the line of sight, centimetres off. Such a measurement is
//! matched to the object by its distance from that line of sight, and it neither moves
//! the object nor changes its size: only a hand in contact can displace it (its finger
//! or palm within `anchor_release_m` of its solid; a finger pointing over it is not).
//! Sizes are likewise taken only from views no hand cuts into.

use super::hands::segment_distance;
use super::kinematics::Kinematics;
use super::{SituationError, SituationModel, finite_head, seen_since};
use crate::assignment::assign;
use crate::frame::SessionTime;
use crate::situation::attributes::{
    ColourGuess, ShapeGuess, delta_e, guess_shape, name_colour, outline_width_factor,
};
use crate::situation::contact::{ObjectSolid, hand_gap};
use crate::situation::moment::{ObjectId, Presence};
use crate::situation::track::{TRACKING_GATE, TrackLife};
use crate::units::{HeadPoint, PixelPoint, Rgb8};
use crate::vision::percept::ObjectPercept;
use crate::vision::region::Ellipse;
use nalgebra::{Point3, Vector3};

/// Weight of the colour term against the position term in object matching.
const OBJECT_COLOUR_WEIGHT: f64 = 0.5;
/// How far inside the image border an outline must stay to count as whole, pixels
/// (about a segmenter block).
const OUTLINE_BORDER_PX: f64 = 5.0;
/// Where a hand's palm begins behind its tip, metres: what the fingers hold lies
/// within this of the tip, so only the body behind it can hold no object.
const FINGERS_LENGTH_M: f64 = 0.04;
/// A colour this near (CIEDE2000) to a hand's in the same pair is that hand's skin: the
/// light that moved the skin into the object colours moved the hand's own colour with
/// it. The objects' palette is saturated, skin is not: an orange ball and the skin
/// under a warm lamp lie 20 and more apart, two samples of the same skin under 5.
pub(super) const SKIN_MATCH_DELTA_E: f64 = 10.0;

#[derive(Clone, Debug)]
pub(super) struct ModelObject {
    pub(super) id: ObjectId,
    pub(super) kinematics: Kinematics,
    pub(super) radius: f64,
    pub(super) mean_colour: Rgb8,
    pub(super) colour: ColourGuess,
    pub(super) shape: ShapeGuess,
    pub(super) presence: Presence,
    pub(super) life: TrackLife,
    pub(super) first_seen: SessionTime,
    pub(super) last_seen: SessionTime,
    /// Where it sat relative to the tip of the hand within reach of it when last seen:
    /// hidden by that hand, it moves with it.
    pub(super) carry_offset: Option<Vector3<f64>>,
    /// A hand touched it and has stayed within reach since: that hand may be moving it,
    /// though a fast lift takes the tip out of contact in the frame it begins.
    pub(super) in_contact: bool,
}

/// An object percept in table coordinates.
pub(super) struct ObjectMeasurement {
    /// The 2-D tracks it was matched from, left and right.
    pub(super) tracks: (u32, u32),
    pub(super) centre: Point3<f64>,
    pub(super) radius: f64,
    pub(super) mean_colour: Rgb8,
    pub(super) shape: ShapeGuess,
    pub(super) first_seen: SessionTime,
    /// Its whole outline lies inside the image (one cut by the border is coming into or
    /// leaving the view, and is no sign of where it stands).
    pub(super) whole_in_view: bool,
}

/// How a hand stands to a model object in this frame.
#[derive(Clone, Copy, Debug, Default)]
struct HandNear {
    /// A hand's body or the line of sight to the object passes near it.
    hides: bool,
    /// A hand tip is within carrying distance of its surface.
    within_reach: bool,
    /// A hand's surface is near enough its solid to set it moving (`anchor_release_m`),
    /// or was and has stayed within reach since.
    in_contact: bool,
}

impl SituationModel {
    pub(super) fn measure_object(
        &self,
        index: usize,
        p: &ObjectPercept,
    ) -> Result<ObjectMeasurement, SituationError> {
        let bad = |problem| SituationError::BadPercept {
            kind: "object",
            index,
            problem,
        };
        if !finite_head(p.position) {
            return Err(bad("position is not a finite point"));
        }
        if !(p.radius.0.is_finite() && p.radius.0 > 0.0) {
            return Err(bad("radius is not a positive number"));
        }
        let centre = self.rig.head_to_table(p.position);
        let shape = guess_shape(&p.middle, p.bbox_fill);
        let outline = outline_width_factor(&self.rig, centre, p.radius * 2.0, shape.shape);
        Ok(ObjectMeasurement {
            centre: centre.to_na(),
            radius: p.radius.0 / outline,
            mean_colour: p.mean_colour,
            shape,
            first_seen: p.first_seen,
            tracks: (p.left_track, p.right_track),
            whole_in_view: self.outline_in_view(&p.middle),
        })
    }

    /// Rests an object on the table unless a hand may be carrying it (see the module doc).
    pub(super) fn rest_on_table(&self, mut m: ObjectMeasurement) -> ObjectMeasurement {
        let resting_z = self.config.table_z_m + m.radius;
        let lift = m.centre.z - resting_z;
        let free = !self.hand_within_reach(m.centre, m.radius);
        if free && lift <= self.config.rest_tolerance_m {
            m.centre.z = resting_z;
        } else if free && m.whole_in_view && !self.any_hand_hides(m.centre, m.radius) {
            // Nothing holds it up or hides it, so it stands on the table and was ranged
            // too near:
            // the direction from the eye to a silhouette's centre is sharp, its depth
            // is not (a box shows the two eyes different faces). Slide it out along
            // that ray until it rests, its radius growing with the distance, as the
            // same outline seen farther away is larger.
            let eye = self.eye();
            let ray = m.centre - eye;
            let scale = (self.config.table_z_m - eye.z) / (ray.z - m.radius);
            if scale.is_finite() && scale > 1.0 {
                m.centre = eye + ray * scale;
                m.radius *= scale;
            }
            m.centre.z = m.centre.z.max(self.config.table_z_m + m.radius);
        } else {
            m.centre.z = m.centre.z.max(resting_z);
        }
        m
    }

    /// Whether a confirmed hand comes between the middle eye and an object: its outline
    /// is then cut, and its centre and depth are no guide to where it stands.
    fn any_hand_hides(&self, centre: Point3<f64>, radius: f64) -> bool {
        let eye = self.eye();
        self.confirmed_hands()
            .any(|h| self.hand_hides(h, centre, radius, eye))
    }

    /// Whether an outline in the middle eye lies inside the image, a block's width from
    /// its border.
    fn outline_in_view(&self, outline: &Ellipse) -> bool {
        let reach = outline.major / 2.0 + OUTLINE_BORDER_PX;
        let c = outline.centre;
        [(-reach, 0.0), (reach, 0.0), (0.0, -reach), (0.0, reach)]
            .iter()
            .all(|&(dx, dy)| {
                self.rig
                    .intrinsics
                    .contains(PixelPoint::new(c.x + dx, c.y + dy))
            })
    }

    /// Whether a confirmed hand's tip is within carrying distance of an object's surface.
    pub(super) fn hand_within_reach(&self, centre: Point3<f64>, radius: f64) -> bool {
        self.confirmed_hands().any(|h| {
            (h.kinematics.position - centre).norm() <= radius + self.config.carry_distance_m
        })
    }

    /// Whether a confirmed hand's finger or palm is within `anchor_release_m` of an
    /// object's solid: the touch detector's measure of contact (`situation::contact`),
    /// not the tip's distance from the sphere of its radius, which a grasp from above
    /// holds farther from a box than a finger pointing over it.
    fn hand_in_contact(&self, o: &ModelObject) -> bool {
        let solid = ObjectSolid {
            centre: o.kinematics.position,
            radius: o.radius,
            shape: self.solid_shape(o),
        };
        self.confirmed_hands()
            .any(|h| hand_gap(&h.surface(), &solid).0 <= self.config.anchor_release_m)
    }

    /// Records, for every object seen in this frame, where it sits relative to the tip
    /// of a hand within reach of it (none when no hand is).
    fn note_carriers(&mut self, seen: &[bool]) {
        let offsets: Vec<Option<Vector3<f64>>> = self
            .objects
            .iter()
            .zip(seen)
            .map(|(o, &seen)| {
                let centre = o.kinematics.position;
                let reach = o.radius + self.config.carry_distance_m;
                seen.then(|| {
                    self.confirmed_hands()
                        .map(|h| centre - h.kinematics.position)
                        .filter(|offset| offset.norm() <= reach)
                        .min_by(|a, b| a.norm().total_cmp(&b.norm()))
                })
                .flatten()
            })
            .collect();
        for ((object, &seen), offset) in self.objects.iter_mut().zip(seen).zip(offsets) {
            if seen {
                object.carry_offset = offset;
            }
        }
    }

    /// Where an object that a hand was carrying when last seen is now, and its velocity:
    /// at its offset from the tip of the hand that best continues it.
    fn carried_to(&self, o: &ModelObject) -> Option<(Point3<f64>, Vector3<f64>)> {
        let offset = o.carry_offset?;
        self.confirmed_hands()
            .map(|h| (h.kinematics.position + offset, h.kinematics.velocity))
            .filter(|(p, _)| (p - o.kinematics.position).norm() <= self.config.object_gate_m)
            .min_by(|a, b| {
                let d = |p: &Point3<f64>| (p - o.kinematics.position).norm();
                d(&a.0).total_cmp(&d(&b.0))
            })
    }

    /// Whether an object stands higher above the table than a resting one can: something
    /// holds it up.
    pub(super) fn lifted(&self, o: &ModelObject) -> bool {
        let resting_z = self.config.table_z_m + o.radius;
        o.kinematics.position.z - resting_z > self.config.rest_tolerance_m
    }

    /// Where an object sits relative to the nearest hand's tip when, hidden, it can only
    /// be in that hand: it was moving or in the air, and an object neither moves nor
    /// stays up by itself. Such an object was seen with no hand beside it when it came
    /// back into view over the image border before the hand carrying it.
    fn taken_by_hand(&self, o: &ModelObject) -> Option<Vector3<f64>> {
        if o.carry_offset.is_some() || !(o.kinematics.moving || self.lifted(o)) {
            return None;
        }
        self.confirmed_hands()
            .map(|h| o.kinematics.position - h.kinematics.position)
            .min_by(|a, b| a.norm().total_cmp(&b.norm()))
    }

    /// The middle eye's position, table frame.
    pub(super) fn eye(&self) -> Point3<f64> {
        self.rig
            .head_to_table(HeadPoint::new(0.0, 0.0, 0.0))
            .to_na()
    }

    fn hands_near(&self, o: &ModelObject, eye: Point3<f64>) -> HandNear {
        let centre = o.kinematics.position;
        let within_reach = self.hand_within_reach(centre, o.radius);
        HandNear {
            hides: self
                .confirmed_hands()
                .any(|h| self.hand_hides(h, centre, o.radius, eye)),
            within_reach,
            in_contact: self.hand_in_contact(o) || (o.in_contact && within_reach),
        }
    }

    /// Whether an object stays put whatever this frame measures of it: it rests on the
    /// table, still, no hand touches it, and a hand cuts into its view.
    fn anchored(&self, o: &ModelObject, near: HandNear) -> bool {
        o.life.is_confirmed()
            && o.presence != Presence::Imagined
            && !o.kinematics.moving
            && !self.lifted(o)
            && near.hides
            && !near.in_contact
    }

    /// Matches this pair's measurements to the model's objects and updates them;
    /// returns, for each measurement that an object took, its index, that object's id
    /// and whether the view is clear for the hull (whole in the image, no hand near,
    /// not anchored).
    pub(super) fn update_objects(
        &mut self,
        t: SessionTime,
        measured: &[ObjectMeasurement],
        skin: &[Rgb8],
    ) -> Vec<(usize, ObjectId, bool)> {
        let rules = self.config.object_hysteresis();
        let eye = self.eye();
        let near: Vec<HandNear> = self
            .objects
            .iter()
            .map(|o| self.hands_near(o, eye))
            .collect();
        for (object, near) in self.objects.iter_mut().zip(&near) {
            object.in_contact = near.in_contact;
        }
        let anchored: Vec<bool> = self
            .objects
            .iter()
            .zip(&near)
            .map(|(o, &n)| self.anchored(o, n))
            .collect();
        // Where the anchored objects are, and their colours (the list changes below).
        let anchors: Vec<(Point3<f64>, Rgb8)> = self
            .objects
            .iter()
            .zip(&anchored)
            .filter(|(_, a)| **a)
            .map(|(o, _)| (o.kinematics.position, o.mean_colour))
            .collect();
        // Imagined objects are never matched frame to frame: they are replaced (below).
        let sensed: Vec<usize> = (0..self.objects.len())
            .filter(|&i| self.objects[i].presence != Presence::Imagined)
            .collect();
        let assignment = assign(
            measured.len(),
            sensed.len(),
            |r, c| {
                let index = sensed[c];
                self.object_cost(&measured[r], &self.objects[index], t, anchored[index], eye)
            },
            &TRACKING_GATE,
        );
        let mut hit = vec![false; self.objects.len()];
        let mut entered = Vec::new();
        let mut views = Vec::with_capacity(assignment.pairs.len());
        for &(r, c, _) in &assignment.pairs {
            let index = sensed[c];
            hit[index] = true;
            let m = &measured[r];
            let hand_near = near[index].hides || near[index].within_reach;
            views.push((
                r,
                self.objects[index].id,
                m.whole_in_view && !hand_near && !anchored[index],
            ));
            let config = &self.config;
            let object = &mut self.objects[index];
            if anchored[index] {
                // A cut silhouette: the object is where it was, still.
                object.kinematics.settle(t);
            } else if object.presence == Presence::Occluded {
                // Back from under the hand: where it is now says nothing of a velocity.
                object.kinematics = Kinematics::new(m.centre, t);
            } else {
                object.kinematics.correct(m.centre, t, config);
            }
            if !(near[index].hides || near[index].within_reach) {
                object.radius += (m.radius - object.radius) * config.radius_smoothing;
                object.shape = m.shape;
            }
            object.mean_colour = m.mean_colour;
            object.colour = name_colour(m.mean_colour);
            object.presence = Presence::Seen;
            object.last_seen = t;
            object.carry_offset = None;
            let was_confirmed = object.life.is_confirmed();
            object.life.hit(rules);
            if !was_confirmed && object.life.is_confirmed() {
                entered.push(object.id);
            }
        }
        self.note_carriers(&hit);
        let hidden: Vec<bool> = self
            .objects
            .iter()
            .zip(&near)
            .map(|(o, n)| o.life.is_confirmed() && n.hides)
            .collect();
        let carried: Vec<Option<(Point3<f64>, Vector3<f64>)>> =
            self.objects.iter().map(|o| self.carried_to(o)).collect();
        let taken: Vec<Option<Vector3<f64>>> = self
            .objects
            .iter()
            .zip(&hidden)
            .map(|(o, &hidden)| hidden.then(|| self.taken_by_hand(o)).flatten())
            .collect();
        for ((((object, &was_hit), &hidden), carried), taken) in self
            .objects
            .iter_mut()
            .zip(&hit)
            .zip(&hidden)
            .zip(carried)
            .zip(taken)
        {
            if was_hit || object.presence == Presence::Imagined {
                continue;
            }
            object.life.miss();
            if hidden {
                object.presence = Presence::Occluded;
                match carried {
                    // Hidden by the fingers that hold it: it goes where the hand goes.
                    Some((position, velocity)) => {
                        object.kinematics.position = position;
                        object.kinematics.velocity = velocity;
                        object.kinematics.updated = t;
                    }
                    None => {
                        object.carry_offset = object.carry_offset.or(taken);
                        object.kinematics.settle(t);
                    }
                }
                object.life.excuse();
            }
        }
        // An object not yet confirmed that was a hand's skin all along goes unreported.
        let hand_parts: Vec<ObjectId> = self
            .objects
            .iter()
            .filter(|o| {
                !o.life.is_confirmed()
                    && self.is_hand_skin(skin, o.kinematics.position, o.radius, o.mean_colour)
            })
            .map(|o| o.id)
            .collect();
        self.objects.retain(|o| !hand_parts.contains(&o.id));
        let (gone, kept): (Vec<ModelObject>, Vec<ModelObject>) = std::mem::take(&mut self.objects)
            .into_iter()
            .partition(|o| o.presence != Presence::Imagined && o.life.is_expired(rules));
        self.objects = kept;
        self.remember_gone(gone);
        for m in assignment.unpaired_rows.iter().map(|&r| &measured[r]) {
            if self.is_fragment_of_anchored(m, &anchors, eye)
                || self.is_hand_skin(skin, m.centre, m.radius, m.mean_colour)
            {
                continue;
            }
            let id = self.new_object_id();
            // Tracks that fed another 3-D object were born with that one: this object
            // begins now.
            let first_seen = if self.tracks_claimed(m.tracks.0, m.tracks.1) {
                t
            } else {
                seen_since(m.first_seen, t)
            };
            self.objects.push(ModelObject {
                id,
                kinematics: Kinematics::new(m.centre, t),
                radius: m.radius,
                mean_colour: m.mean_colour,
                colour: name_colour(m.mean_colour),
                shape: m.shape,
                presence: Presence::Seen,
                life: TrackLife::born(rules),
                first_seen,
                last_seen: t,
                carry_offset: None,
                in_contact: false,
            });
            if rules.confirm_frames <= 1 {
                entered.push(id);
            }
        }
        for id in entered {
            self.take_known_id(id);
        }
        views
    }

    /// Whether a percept no object took is a piece of an anchored object's silhouette (a
    /// hand in front can cut it in two): of its colour, on the line of sight to it.
    fn is_fragment_of_anchored(
        &self,
        m: &ObjectMeasurement,
        anchors: &[(Point3<f64>, Rgb8)],
        eye: Point3<f64>,
    ) -> bool {
        anchors.iter().any(|&(position, colour)| {
            delta_e(m.mean_colour, colour) <= self.config.object_max_colour_delta_e
                && line_of_sight_distance(eye, position, m.centre) <= self.config.object_gate_m
        })
    }

    /// Whether a thing is a hand's own skin that the object colours claimed (a warm light
    /// moves skin into an orange object's colours): of the colour of a hand seen in
    /// the same pair (`skin`), or off the table where a hand's palm would pass through it.
    /// Such a thing is never born as an object. A new object of a hand's colour is
    /// therefore reported only once no hand of that colour is in view.
    fn is_hand_skin(&self, skin: &[Rgb8], centre: Point3<f64>, radius: f64, colour: Rgb8) -> bool {
        skin.iter()
            .any(|&skin| delta_e(colour, skin) <= SKIN_MATCH_DELTA_E)
            || self.inside_a_hand(centre, radius)
    }

    /// Whether a thing off the table at `centre` would have a hand's palm pass through
    /// it: closer to the palm's axis (from behind the fingers to the wrist) than its own
    /// radius. No solid can be there, so it is the hand, ranged where the hand is. What
    /// a hand holds is at its fingers, outside the palm.
    fn inside_a_hand(&self, centre: Point3<f64>, radius: f64) -> bool {
        let off_table = centre.z - radius > self.config.table_z_m + self.config.rest_tolerance_m;
        off_table
            && self.hands.iter().any(|h| {
                let tip = h.kinematics.position;
                let palm = tip - h.direction * FINGERS_LENGTH_M;
                let wrist = tip - h.direction * self.config.hand_length_m;
                segment_distance(palm, wrist, centre, centre) < radius
            })
    }

    /// Normalised cost of a percept against a sensed model object, `None` outside a gate.
    /// An anchored object is measured by the percept's distance from the line of sight
    /// to it (see the module doc).
    fn object_cost(
        &self,
        m: &ObjectMeasurement,
        o: &ModelObject,
        t: SessionTime,
        anchored: bool,
        eye: Point3<f64>,
    ) -> Option<f64> {
        let off = if anchored {
            line_of_sight_distance(eye, o.kinematics.position, m.centre)
        } else {
            (m.centre - o.kinematics.predicted(t)).norm()
        };
        let distance = off / self.config.object_gate_m;
        let colour = delta_e(m.mean_colour, o.mean_colour) / self.config.object_max_colour_delta_e;
        if !(distance <= 1.0 && colour <= 1.0) {
            return None;
        }
        Some((distance + OBJECT_COLOUR_WEIGHT * colour) / (1.0 + OBJECT_COLOUR_WEIGHT))
    }
}

/// Distance of `p` from the ray from `eye` through `target` (from the eye on).
fn line_of_sight_distance(eye: Point3<f64>, target: Point3<f64>, p: Point3<f64>) -> f64 {
    let ray = target - eye;
    let length = ray.norm();
    if !(length.is_finite() && length > f64::EPSILON) {
        return (p - target).norm();
    }
    let along = (p - eye).dot(&ray) / length;
    (p - eye - ray * (along.max(0.0) / length)).norm()
}

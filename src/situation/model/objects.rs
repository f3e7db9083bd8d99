//! Sensed objects in the model: measured from object percepts, rested on the table,
//! followed frame to frame by a gated assignment on position and colour, and held
//! (`Occluded`) while a hand hides them.

use super::kinematics::Kinematics;
use super::{SituationError, SituationModel, finite_head, seen_since};
use crate::assignment::assign;
use crate::frame::SessionTime;
use crate::situation::attributes::{ColourGuess, ShapeGuess, delta_e, guess_shape, name_colour};
use crate::situation::moment::{ObjectId, Presence};
use crate::situation::track::{TRACKING_GATE, TrackLife};
use crate::units::{HeadPoint, Rgb8};
use crate::vision::percept::ObjectPercept;
use nalgebra::Point3;

/// Weight of the colour term against the position term in object matching.
const OBJECT_COLOUR_WEIGHT: f64 = 0.5;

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
}

/// An object percept in table coordinates.
pub(super) struct ObjectMeasurement {
    pub(super) centre: Point3<f64>,
    pub(super) radius: f64,
    pub(super) mean_colour: Rgb8,
    pub(super) shape: ShapeGuess,
    pub(super) first_seen: SessionTime,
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
        Ok(ObjectMeasurement {
            centre: self.rig.head_to_table(p.position).to_na(),
            radius: p.radius.0,
            mean_colour: p.mean_colour,
            shape: guess_shape(&p.middle, p.bbox_fill),
            first_seen: p.first_seen,
        })
    }

    /// Rests an object on the table unless a hand may be carrying it (see the module doc).
    pub(super) fn rest_on_table(&self, mut m: ObjectMeasurement) -> ObjectMeasurement {
        let resting_z = self.config.table_z_m + m.radius;
        let lift = m.centre.z - resting_z;
        let hand_near = self.confirmed_hands().any(|h| {
            (h.kinematics.position - m.centre).norm() <= m.radius + self.config.carry_distance_m
        });
        if lift <= self.config.rest_tolerance_m && !hand_near {
            m.centre.z = resting_z;
        } else {
            m.centre.z = m.centre.z.max(resting_z);
        }
        m
    }

    pub(super) fn update_objects(&mut self, t: SessionTime, measured: &[ObjectMeasurement]) {
        let rules = self.config.object_hysteresis();
        // Imagined objects are never matched frame to frame: they are replaced (below).
        let sensed: Vec<usize> = (0..self.objects.len())
            .filter(|&i| self.objects[i].presence != Presence::Imagined)
            .collect();
        let assignment = assign(
            measured.len(),
            sensed.len(),
            |r, c| self.object_cost(&measured[r], &self.objects[sensed[c]], t),
            &TRACKING_GATE,
        );
        let mut hit = vec![false; self.objects.len()];
        let mut entered = Vec::new();
        for &(r, c, _) in &assignment.pairs {
            let index = sensed[c];
            hit[index] = true;
            let m = &measured[r];
            let config = &self.config;
            let object = &mut self.objects[index];
            if object.presence == Presence::Occluded {
                // Back from under the hand: where it is now says nothing of a velocity.
                object.kinematics = Kinematics::new(m.centre, t);
            } else {
                object.kinematics.correct(m.centre, t, config);
            }
            object.radius += (m.radius - object.radius) * config.radius_smoothing;
            object.mean_colour = m.mean_colour;
            object.colour = name_colour(m.mean_colour);
            object.shape = m.shape;
            object.presence = Presence::Seen;
            object.last_seen = t;
            let was_confirmed = object.life.is_confirmed();
            object.life.hit(rules);
            if !was_confirmed && object.life.is_confirmed() {
                entered.push(object.id);
            }
        }
        let eye = self
            .rig
            .head_to_table(HeadPoint::new(0.0, 0.0, 0.0))
            .to_na();
        let hidden: Vec<bool> = self
            .objects
            .iter()
            .map(|o| {
                o.life.is_confirmed()
                    && self
                        .confirmed_hands()
                        .any(|h| self.hand_hides(h, o.kinematics.position, o.radius, eye))
            })
            .collect();
        for ((object, &was_hit), &hidden) in self.objects.iter_mut().zip(&hit).zip(&hidden) {
            if was_hit || object.presence == Presence::Imagined {
                continue;
            }
            object.life.miss();
            if hidden {
                object.presence = Presence::Occluded;
                object.kinematics.settle(t);
                object.life.excuse();
            }
        }
        self.objects
            .retain(|o| o.presence == Presence::Imagined || !o.life.is_expired(rules));
        for m in assignment.unpaired_rows.iter().map(|&r| &measured[r]) {
            let id = self.new_object_id();
            self.objects.push(ModelObject {
                id,
                kinematics: Kinematics::new(m.centre, t),
                radius: m.radius,
                mean_colour: m.mean_colour,
                colour: name_colour(m.mean_colour),
                shape: m.shape,
                presence: Presence::Seen,
                life: TrackLife::born(rules),
                first_seen: seen_since(m.first_seen, t),
                last_seen: t,
            });
            if rules.confirm_frames <= 1 {
                entered.push(id);
            }
        }
        for id in entered {
            self.take_known_id(id);
        }
    }

    /// Normalised cost of a percept against a sensed model object, `None` outside a gate.
    pub(super) fn object_cost(
        &self,
        m: &ObjectMeasurement,
        o: &ModelObject,
        t: SessionTime,
    ) -> Option<f64> {
        let distance = (m.centre - o.kinematics.predicted(t)).norm() / self.config.object_gate_m;
        let colour = delta_e(m.mean_colour, o.mean_colour) / self.config.object_max_colour_delta_e;
        if !(distance <= 1.0 && colour <= 1.0) {
            return None;
        }
        Some((distance + OBJECT_COLOUR_WEIGHT * colour) / (1.0 + OBJECT_COLOUR_WEIGHT))
    }
}

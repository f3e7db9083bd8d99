//! The situation model (seed 2.3 "visor", 2.4, 4.5): stereo percepts from the head
//! frame into table coordinates, 3-D object permanence, smoothed velocities, the
//! human's hands, occlusion by the hand (seed 7) and imagined objects. One call per
//! stereo pair gives one [`Moment`].
//!
//! Object centres: each eye's region is the object's silhouette, whose centre is (to
//! within millimetres for a round object) the projection of the object's centre, so the
//! point triangulated from the two region centres is the centre itself, not a point of
//! the visible surface (tests/depth_accuracy.rs measures it). An object whose bottom is
//! within `rest_tolerance_m` of the table, with no hand near
//! enough to carry it, rests on the table: its centre height is set to table height +
//! radius (this removes the depth noise, which on the default rig is mostly vertical).
//! A carried object keeps its measured height, but never sinks below the table.
//!
//! Identity: percepts are matched to model objects by an optimal assignment on the
//! distance to each object's predicted position (alpha-beta filter) and colour, both
//! gated. A moved or carried object is followed frame to frame and keeps its id; one
//! that goes unseen keeps it for `object_hold_frames`, or for as long as a hand hides
//! it (then it is `Occluded`). An object that enters while one of its colour and size
//! has gone unseen is that object, moved where no frame saw it go: it takes that id.
//!
//! Across a restart ([`SituationModel::resume`]): ids continue after the highest one
//! the store holds, so an id never names two things in one store file, and an object
//! that enters the model where the previous run last saw an object of its colour (and
//! shape) takes that object's id, as a sensed object takes an imagined one's: "the
//! green one" then means the same ball before and after the restart.

use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::situation::attributes::{
    ColourGuess, ShapeGuess, delta_e, guess_shape, name_colour, prototype, size_classes,
};
use crate::situation::config::SituationConfig;
use crate::situation::moment::{
    ColourName, HandId, HandState, Moment, ObjectId, ObjectState, Presence, Shape, SizeClass,
};
use crate::situation::track::{TrackLife, assign};
use crate::units::{HeadPoint, Meters, PixelPoint, Rgb8, TablePoint};
use crate::vision::percept::{HandPercept, MonoSighting, ObjectPercept, StereoPercepts};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// Bad input to the situation model.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SituationError {
    /// Stereo pairs must come in capture order.
    #[error("percepts at {now} s are older than the previous ones at {previous} s")]
    TimeWentBack { previous: f64, now: f64 },
    /// A percept whose numbers cannot be used; `index` is its place in its list.
    #[error("{kind} percept {index}: {problem}")]
    BadPercept {
        /// `object` or `hand`.
        kind: &'static str,
        /// Its place in its list.
        index: usize,
        /// What is wrong with it.
        problem: &'static str,
    },
    /// A description for `imagine` that cannot be placed.
    #[error("imagined object: {problem}")]
    BadDescription { problem: &'static str },
}

/// A description in words of an object that is not (yet) seen (`POST /v1/imagine`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImaginedObject {
    /// The colour said.
    pub colour: ColourName,
    /// The size said (it sets the imagined radius).
    pub size: SizeClass,
    /// `Unknown` when the description gives none.
    pub shape: Shape,
    /// Approximate place on the table (x, y), metres, table frame.
    pub at: [f64; 2],
}

/// Radius given to an imagined object of each size class, metres.
const IMAGINED_RADIUS_M: [(SizeClass, f64); 3] = [
    (SizeClass::Small, 0.02),
    (SizeClass::Medium, 0.03),
    (SizeClass::Large, 0.045),
];

/// Weight of the colour term against the position term in object matching.
/// Largest ratio of radii at which an object that went unseen and one that appeared
/// meanwhile can be the same object moved (a ball's measured radius varies ~20%).
const MOVED_UNSEEN_RADIUS_RATIO: f64 = 1.5;
const OBJECT_COLOUR_WEIGHT: f64 = 0.5;
/// Direction a hand is given when no percept says where it points: from the human's
/// side towards the robot.
const DEFAULT_HAND_DIRECTION: [f64; 3] = [0.0, -1.0, 0.0];
/// Shorter vectors than this have no direction.
const MIN_DIRECTION_NORM: f64 = 1e-9;

/// A region one eye sees and the other does not: it stays out of the 3-D model, and a
/// `seen_by_one_eye` notice can go out for it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonoNotice {
    /// The eye that sees it.
    pub camera: CameraId,
    /// The objecter's track id in that camera.
    pub track: u32,
    /// The region's centre in that eye, pixels.
    pub centre: PixelPoint,
    /// The region's mean colour.
    pub mean_colour: Rgb8,
    /// Its colour name, for the notice's words.
    pub colour: ColourName,
    /// The region's area in that eye, pixels.
    pub area_px: u32,
    /// A hand rather than an object.
    pub is_hand: bool,
    /// Capture time of the first frame that eye saw the region.
    pub first_seen: SessionTime,
    /// True on the first frame of this sighting (the track was not mono in the previous
    /// pair): the frame to send a notice for.
    pub new: bool,
}

impl MonoNotice {
    /// The sighting this notice was made from (what the `seen_by_one_eye` detector takes).
    pub fn sighting(&self) -> MonoSighting {
        MonoSighting {
            camera: self.camera,
            track: self.track,
            centre: self.centre,
            mean_colour: self.mean_colour,
            area_px: self.area_px,
            is_hand: self.is_hand,
            first_seen: self.first_seen,
        }
    }
}

/// What one stereo pair gives.
#[derive(Clone, Debug, PartialEq)]
pub struct SituationUpdate {
    /// The model now. `HandState.touching` and `pointing_at` are left empty: the event
    /// detectors' relations fill them.
    pub moment: Moment,
    /// This pair's one-eye sightings.
    pub mono: Vec<MonoNotice>,
}

/// Position and velocity smoothed by an alpha-beta filter, with `moving` decided with
/// hysteresis between a start and a stop speed.
#[derive(Clone, Debug)]
struct Kinematics {
    position: Point3<f64>,
    velocity: Vector3<f64>,
    moving: bool,
    /// Capture time of the last measurement taken in.
    updated: SessionTime,
}

impl Kinematics {
    fn new(position: Point3<f64>, t: SessionTime) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            moving: false,
            updated: t,
        }
    }

    fn predicted(&self, t: SessionTime) -> Point3<f64> {
        self.position + self.velocity * (t.0 - self.updated.0)
    }

    fn correct(&mut self, measured: Point3<f64>, t: SessionTime, config: &SituationConfig) {
        let dt = t.0 - self.updated.0;
        let predicted = self.predicted(t);
        let residual = measured - predicted;
        self.position = predicted + residual * config.smoothing_alpha;
        if dt > 0.0 {
            self.velocity += residual * (config.smoothing_beta / dt);
        }
        self.updated = t;
        let speed = self.velocity.norm();
        if speed > config.moving_start_m_s {
            self.moving = true;
        } else if speed < config.moving_stop_m_s {
            self.moving = false;
        }
    }

    /// Forget the motion: the thing is still (hidden under a hand) or was lost.
    fn settle(&mut self, t: SessionTime) {
        self.velocity = Vector3::zeros();
        self.moving = false;
        self.updated = t;
    }
}

#[derive(Clone, Debug)]
struct ModelObject {
    id: ObjectId,
    kinematics: Kinematics,
    radius: f64,
    mean_colour: Rgb8,
    colour: ColourGuess,
    shape: ShapeGuess,
    presence: Presence,
    life: TrackLife,
    first_seen: SessionTime,
    last_seen: SessionTime,
}

#[derive(Clone, Debug)]
struct ModelHand {
    id: HandId,
    kinematics: Kinematics,
    direction: Vector3<f64>,
    inclination: f64,
    life: TrackLife,
    first_seen: SessionTime,
    last_seen: SessionTime,
}

/// An object percept in table coordinates.
struct ObjectMeasurement {
    centre: Point3<f64>,
    radius: f64,
    mean_colour: Rgb8,
    shape: ShapeGuess,
    first_seen: SessionTime,
}

/// A hand percept in table coordinates.
struct HandMeasurement {
    tip: Point3<f64>,
    /// Unit vector towards the tip.
    direction: Vector3<f64>,
    /// Pitch below the horizontal, when the hand's axis was ranged.
    inclination: Option<f64>,
    first_seen: SessionTime,
}

/// What earlier sessions of the store leave to a new one (`Store::past_session`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PastSession {
    /// The last stored moment before this session began, on this session's clock.
    pub last_moment: Option<Moment>,
    /// The first object id no stored event or moment uses.
    pub next_object_id: u32,
    /// The first hand id no stored event or moment uses.
    pub next_hand_id: u32,
}

/// An object of the previous session, waiting for a sensed object to take its id.
#[derive(Clone, Debug)]
struct Remembered {
    id: ObjectId,
    colour: ColourName,
    position: Point3<f64>,
}

/// The grounded situation model: objects and hands in the table frame.
#[derive(Clone, Debug)]
pub struct SituationModel {
    rig: Rig,
    config: SituationConfig,
    objects: Vec<ModelObject>,
    hands: Vec<ModelHand>,
    /// Objects of the previous session not yet seen again (see [`Self::resume`]).
    remembered: Vec<Remembered>,
    next_object_id: u32,
    next_hand_id: u32,
    last_time: Option<SessionTime>,
    mono_before: HashSet<(CameraId, u32, bool)>,
}

impl SituationModel {
    /// An empty model for a rig. The config should have passed
    /// [`SituationConfig::validate`].
    pub fn new(rig: Rig, config: SituationConfig) -> Self {
        Self {
            rig,
            config,
            objects: Vec::new(),
            hands: Vec::new(),
            remembered: Vec::new(),
            next_object_id: 1,
            next_hand_id: 1,
            last_time: None,
            mono_before: HashSet::new(),
        }
    }

    /// Takes one stereo pair's percepts and returns the moment and the one-eye notices.
    /// Bad percepts refuse the whole pair (the model is left as it was).
    pub fn update(&mut self, percepts: &StereoPercepts) -> Result<SituationUpdate, SituationError> {
        let t = percepts.t;
        if !t.0.is_finite() {
            return Err(SituationError::TimeWentBack {
                previous: self.last_time.map_or(0.0, |p| p.0),
                now: t.0,
            });
        }
        if let Some(previous) = self.last_time
            && t.0 < previous.0
        {
            return Err(SituationError::TimeWentBack {
                previous: previous.0,
                now: t.0,
            });
        }
        let hands = percepts
            .hands
            .iter()
            .enumerate()
            .map(|(i, h)| self.measure_hand(i, h))
            .collect::<Result<Vec<_>, _>>()?;
        let objects = percepts
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| self.measure_object(i, o))
            .collect::<Result<Vec<_>, _>>()?;
        self.last_time = Some(t);
        self.update_hands(t, &hands);
        let objects: Vec<ObjectMeasurement> =
            objects.into_iter().map(|m| self.rest_on_table(m)).collect();
        self.update_objects(t, &objects);
        Ok(SituationUpdate {
            moment: self.moment(),
            mono: self.mono_notices(percepts),
        })
    }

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

    /// The model now, as a moment at the last percepts' time.
    pub fn moment(&self) -> Moment {
        let shown: Vec<&ModelObject> = self
            .objects
            .iter()
            .filter(|o| o.life.is_confirmed())
            .collect();
        let radii: Vec<Meters> = shown.iter().map(|o| Meters(o.radius)).collect();
        let sizes = size_classes(&radii);
        let mut objects: Vec<ObjectState> = shown
            .iter()
            .zip(sizes)
            .map(|(o, size)| ObjectState {
                id: o.id,
                position: TablePoint::from_na(o.kinematics.position),
                velocity: o.kinematics.velocity.into(),
                radius: Meters(o.radius),
                mean_colour: o.mean_colour,
                colour: o.colour.name,
                colour_confidence: o.colour.confidence,
                size,
                shape: o.shape.shape,
                presence: o.presence,
                moving: o.kinematics.moving,
                first_seen: o.first_seen,
                last_seen: o.last_seen,
            })
            .collect();
        objects.sort_by_key(|o| o.id);
        let mut hands: Vec<HandState> = self
            .hands
            .iter()
            .filter(|h| h.life.is_confirmed())
            .map(|h| HandState {
                id: h.id,
                tip: TablePoint::from_na(h.kinematics.position),
                direction: h.direction.into(),
                inclination: h.inclination,
                velocity: h.kinematics.velocity.into(),
                moving: h.kinematics.moving,
                touching: Vec::new(),
                pointing_at: None,
                first_seen: h.first_seen,
                last_seen: h.last_seen,
            })
            .collect();
        hands.sort_by_key(|h| h.id);
        Moment {
            t: self.last_time.unwrap_or_default(),
            objects,
            hands,
        }
    }

    fn measure_hand(
        &self,
        index: usize,
        p: &HandPercept,
    ) -> Result<HandMeasurement, SituationError> {
        let bad = |problem| SituationError::BadPercept {
            kind: "hand",
            index,
            problem,
        };
        if !finite_head(p.tip) {
            return Err(bad("tip is not a finite point"));
        }
        if !p.direction.iter().all(|v| v.is_finite()) {
            return Err(bad("direction is not a finite vector"));
        }
        let tip = self.rig.head_to_table(p.tip).to_na();
        let axis = match p.axis_point {
            Some(a) if !finite_head(a) => return Err(bad("axis point is not a finite point")),
            Some(a) => Some(self.rig.head_to_table(a).to_na()),
            None => None,
        };
        // With a ranged axis point the direction is a true 3-D one and gives the pitch;
        // without, the percept's direction is only known in the image, so it is laid
        // flat on the table and the pitch is left as it was.
        let ranged = axis.and_then(|a| unit(tip - a));
        let (direction, inclination) = match ranged {
            Some(d) => (d, Some((-d.z).clamp(-1.0, 1.0).asin())),
            None => {
                let d = self.rig.head_dir_to_table(Vector3::from(p.direction));
                let flat = unit(Vector3::new(d.x, d.y, 0.0))
                    .unwrap_or(Vector3::from(DEFAULT_HAND_DIRECTION));
                (flat, None)
            }
        };
        Ok(HandMeasurement {
            tip,
            direction,
            inclination,
            first_seen: p.first_seen,
        })
    }

    fn measure_object(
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
    fn rest_on_table(&self, mut m: ObjectMeasurement) -> ObjectMeasurement {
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

    fn confirmed_hands(&self) -> impl Iterator<Item = &ModelHand> {
        self.hands.iter().filter(|h| h.life.is_confirmed())
    }

    fn update_hands(&mut self, t: SessionTime, measured: &[HandMeasurement]) {
        let rules = self.config.hand_hysteresis();
        let gate = self.config.hand_gate_m;
        let pairs = assign(measured.len(), self.hands.len(), |r, c| {
            let predicted = self.hands[c].kinematics.predicted(t);
            Some((measured[r].tip - predicted).norm() / gate)
        });
        let mut taken = vec![false; measured.len()];
        let mut hit = vec![false; self.hands.len()];
        for &(r, c) in &pairs {
            taken[r] = true;
            hit[c] = true;
            let m = &measured[r];
            let hand = &mut self.hands[c];
            hand.kinematics.correct(m.tip, t, &self.config);
            let blended =
                hand.direction + (m.direction - hand.direction) * self.config.smoothing_alpha;
            hand.direction = unit(blended).unwrap_or(m.direction);
            if let Some(pitch) = m.inclination {
                hand.inclination += (pitch - hand.inclination) * self.config.smoothing_alpha;
            }
            hand.life.hit(rules);
            hand.last_seen = t;
        }
        for (hand, _) in self.hands.iter_mut().zip(&hit).filter(|(_, h)| !**h) {
            hand.life.miss();
        }
        self.hands.retain(|h| !h.life.is_expired(rules));
        for (m, _) in measured.iter().zip(&taken).filter(|(_, t)| !**t) {
            let id = HandId(self.next_hand_id);
            self.next_hand_id = self.next_hand_id.wrapping_add(1).max(1);
            self.hands.push(ModelHand {
                id,
                kinematics: Kinematics::new(m.tip, t),
                direction: m.direction,
                inclination: m.inclination.unwrap_or(0.0),
                life: TrackLife::born(rules),
                first_seen: seen_since(m.first_seen, t),
                last_seen: t,
            });
        }
    }

    fn update_objects(&mut self, t: SessionTime, measured: &[ObjectMeasurement]) {
        let rules = self.config.object_hysteresis();
        // Imagined objects are never matched frame to frame: they are replaced (below).
        let sensed: Vec<usize> = (0..self.objects.len())
            .filter(|&i| self.objects[i].presence != Presence::Imagined)
            .collect();
        let pairs = assign(measured.len(), sensed.len(), |r, c| {
            self.object_cost(&measured[r], &self.objects[sensed[c]], t)
        });
        let mut taken = vec![false; measured.len()];
        let mut hit = vec![false; self.objects.len()];
        let mut entered = Vec::new();
        for &(r, c) in &pairs {
            let index = sensed[c];
            taken[r] = true;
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
        for (m, _) in measured.iter().zip(&taken).filter(|(_, t)| !**t) {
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
    fn object_cost(&self, m: &ObjectMeasurement, o: &ModelObject, t: SessionTime) -> Option<f64> {
        let distance = (m.centre - o.kinematics.predicted(t)).norm() / self.config.object_gate_m;
        let colour = delta_e(m.mean_colour, o.mean_colour) / self.config.object_max_colour_delta_e;
        if !(distance <= 1.0 && colour <= 1.0) {
            return None;
        }
        Some((distance + OBJECT_COLOUR_WEIGHT * colour) / (1.0 + OBJECT_COLOUR_WEIGHT))
    }

    /// Whether a hand's body, or its tip, passes within the occlusion radius of the
    /// object or of the middle eye's line of sight to it.
    fn hand_hides(
        &self,
        hand: &ModelHand,
        centre: Point3<f64>,
        radius: f64,
        eye: Point3<f64>,
    ) -> bool {
        let tip = hand.kinematics.position;
        let wrist = tip - hand.direction * self.config.hand_length_m;
        segment_distance(tip, wrist, eye, centre) <= self.config.occlusion_radius_m + radius
    }

    /// A sensed object just entered the model: if it fits an imagined one, it takes
    /// that one's id and the imagined one goes; else, if it fits an object remembered
    /// from the previous session, it takes that one's id.
    fn take_known_id(&mut self, sensed_id: ObjectId) {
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

    fn new_object_id(&mut self) -> ObjectId {
        let id = ObjectId(self.next_object_id);
        self.next_object_id = self.next_object_id.wrapping_add(1).max(1);
        id
    }

    fn mono_notices(&mut self, percepts: &StereoPercepts) -> Vec<MonoNotice> {
        let now: HashSet<(CameraId, u32, bool)> = percepts
            .mono
            .iter()
            .map(|s| (s.camera, s.track, s.is_hand))
            .collect();
        let notices = percepts
            .mono
            .iter()
            .map(|s| MonoNotice {
                camera: s.camera,
                track: s.track,
                centre: s.centre,
                mean_colour: s.mean_colour,
                colour: name_colour(s.mean_colour).name,
                area_px: s.area_px,
                is_hand: s.is_hand,
                first_seen: s.first_seen,
                new: !self.mono_before.contains(&(s.camera, s.track, s.is_hand)),
            })
            .collect();
        self.mono_before = now;
        notices
    }
}

/// When a thing entering the model was first seen: its percept's first sighting, never
/// later than this frame.
fn seen_since(percept_first_seen: SessionTime, now: SessionTime) -> SessionTime {
    if percept_first_seen.0 <= now.0 {
        percept_first_seen
    } else {
        now
    }
}

fn finite_head(p: HeadPoint) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

fn unit(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let norm = v.norm();
    (norm.is_finite() && norm > MIN_DIRECTION_NORM).then(|| v / norm)
}

fn horizontal_distance(a: Point3<f64>, b: Point3<f64>) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

/// Shortest distance between segments `p1–q1` and `p2–q2` (Ericson, Real-Time
/// Collision Detection, 5.1.9).
fn segment_distance(p1: Point3<f64>, q1: Point3<f64>, p2: Point3<f64>, q2: Point3<f64>) -> f64 {
    const EPSILON: f64 = 1e-12;
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let (s, t) = if a <= EPSILON && e <= EPSILON {
        (0.0, 0.0)
    } else if a <= EPSILON {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPSILON {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPSILON {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;
    use crate::vision::region::Ellipse;
    use std::f64::consts::FRAC_PI_4;

    const FRAME_S: f64 = 1.0 / 15.0;
    const RED: Rgb8 = Rgb8::new(0xc8, 0x22, 0x1e);
    const GREEN: Rgb8 = Rgb8::new(0x2e, 0x9e, 0x4a);
    const BLUE: Rgb8 = Rgb8::new(0x2e, 0x52, 0xd4);

    fn rig() -> Rig {
        Rig::from_config(&RigConfig::default()).unwrap()
    }

    fn model() -> SituationModel {
        SituationModel::new(rig(), SituationConfig::default())
    }

    fn at(frame: u32) -> SessionTime {
        SessionTime(frame as f64 * FRAME_S)
    }

    /// What the stereo matcher reports for a ball of `radius` centred at `centre`: the
    /// triangulated silhouette centre, that is its centre, displaced along the viewing ray by
    /// `depth_error` (stereo noise is mostly in depth).
    fn ball(centre: TablePoint, radius: f64, colour: Rgb8, depth_error: f64) -> ObjectPercept {
        let r = rig();
        let eye = r.head_to_table(HeadPoint::new(0.0, 0.0, 0.0)).to_na();
        let ray = (centre.to_na() - eye).normalize();
        let ranged = centre.to_na() + ray * depth_error;
        ObjectPercept {
            left_track: 1,
            right_track: 1,
            position: r.table_to_head(TablePoint::from_na(ranged)),
            radius: Meters(radius),
            middle: Ellipse {
                centre: PixelPoint::new(360.0, 240.0),
                major: 40.0,
                minor: 40.0,
                angle: 0.0,
            },
            mean_colour: colour,
            area_px: 1250.0,
            bbox_fill: FRAC_PI_4,
            match_cost: 0.1,
            first_seen: SessionTime(0.0),
        }
    }

    /// A hand whose tip is at `tip`, pointing along `direction` (table frame).
    fn hand(tip: TablePoint, direction: Vector3<f64>) -> HandPercept {
        let r = rig();
        let d = direction.normalize();
        let axis = TablePoint::from_na(tip.to_na() - d * 0.08);
        let (tip_h, axis_h) = (r.table_to_head(tip), r.table_to_head(axis));
        let dir_h = (tip_h.to_na() - axis_h.to_na()).normalize();
        HandPercept {
            left_track: 1,
            right_track: 1,
            tip: tip_h,
            tip_left: r.project_head(CameraId::Left, tip_h).unwrap(),
            tip_right: r.project_head(CameraId::Right, tip_h).unwrap(),
            axis_point: Some(axis_h),
            direction: dir_h.into(),
            inclination: None,
            mean_colour: Rgb8::new(0xd0, 0xa0, 0x80),
            match_cost: 0.1,
            first_seen: SessionTime(0.0),
        }
    }

    fn pair(frame: u32, objects: Vec<ObjectPercept>, hands: Vec<HandPercept>) -> StereoPercepts {
        StereoPercepts {
            t: at(frame),
            objects,
            hands,
            mono: Vec::new(),
        }
    }

    /// A deterministic jitter in [-1, 1] (no RNG needed for a handful of values).
    fn wobble(frame: u32, phase: f64) -> f64 {
        (frame as f64 * 2.39 + phase).sin()
    }

    #[test]
    fn centre_is_the_triangulated_point_and_rests_on_the_table() {
        let mut m = model();
        let truth = TablePoint::new(0.1, 0.05, 0.03);
        let mut last = Moment::default();
        for frame in 0..6 {
            let noise = 0.008 * wobble(frame, 0.0);
            last = m
                .update(&pair(frame, vec![ball(truth, 0.03, RED, noise)], vec![]))
                .unwrap()
                .moment;
        }
        let o = &last.objects[0];
        assert!(
            (o.position.z - 0.03).abs() < 1e-9,
            "rests on the table: {:?}",
            o.position
        );
        let horizontal =
            ((o.position.x - truth.x).powi(2) + (o.position.y - truth.y).powi(2)).sqrt();
        assert!(
            horizontal < 0.006,
            "centre off by {horizontal} m: {:?}",
            o.position
        );
        assert_eq!(o.colour, ColourName::Red);
        assert_eq!(o.shape, Shape::Ball);
        assert_eq!(o.size, SizeClass::Medium);
    }

    #[test]
    fn ids_are_stable_under_jitter_and_still_objects_do_not_move() {
        let mut m = model();
        let (a, b) = (
            TablePoint::new(-0.1, 0.0, 0.03),
            TablePoint::new(0.05, 0.1, 0.02),
        );
        let mut ids = None;
        for frame in 0..40 {
            let jitter = |p: TablePoint, phase: f64| {
                TablePoint::new(
                    p.x + 0.006 * wobble(frame, phase),
                    p.y + 0.006 * wobble(frame, phase + 1.0),
                    p.z,
                )
            };
            let percepts = vec![
                ball(jitter(a, 0.0), 0.03, RED, 0.01 * wobble(frame, 2.0)),
                ball(jitter(b, 3.0), 0.02, GREEN, 0.01 * wobble(frame, 4.0)),
            ];
            let moment = m.update(&pair(frame, percepts, vec![])).unwrap().moment;
            if frame == 0 {
                assert!(
                    moment.objects.is_empty(),
                    "not confirmed on its first frame"
                );
                continue;
            }
            assert_eq!(moment.objects.len(), 2, "frame {frame}");
            let by_colour = |c| moment.objects.iter().find(|o| o.mean_colour == c).unwrap();
            let now = (by_colour(RED).id, by_colour(GREEN).id);
            assert_eq!(*ids.get_or_insert(now), now, "frame {frame}");
            assert!(
                moment.objects.iter().all(|o| !o.moving),
                "frame {frame}: {moment:?}"
            );
            assert_eq!(by_colour(RED).size, SizeClass::Large);
            assert_eq!(by_colour(GREEN).size, SizeClass::Small);
        }
    }

    #[test]
    fn a_one_frame_percept_never_enters_and_a_short_gap_keeps_the_object() {
        let mut m = model();
        let p = TablePoint::new(0.0, 0.05, 0.03);
        let ghost = TablePoint::new(0.2, -0.1, 0.03);
        for frame in 0..4 {
            let mut objects = vec![ball(p, 0.03, BLUE, 0.0)];
            if frame == 2 {
                objects.push(ball(ghost, 0.03, GREEN, 0.0));
            }
            let moment = m.update(&pair(frame, objects, vec![])).unwrap().moment;
            assert!(moment.objects.len() <= 1, "frame {frame}");
        }
        let id = m.moment().objects[0].id;
        let hold = SituationConfig::default().object_hold_frames;
        for frame in 4..4 + hold {
            let moment = m.update(&pair(frame, vec![], vec![])).unwrap().moment;
            assert_eq!(moment.objects.len(), 1, "held at frame {frame}");
            assert_eq!(moment.objects[0].presence, Presence::Seen);
        }
        let back = m
            .update(&pair(4 + hold, vec![ball(p, 0.03, BLUE, 0.0)], vec![]))
            .unwrap();
        assert_eq!(back.moment.objects[0].id, id);
        // No hand near: longer than the hold, and it is gone.
        for frame in 5 + hold..6 + 2 * hold {
            m.update(&pair(frame, vec![], vec![])).unwrap();
        }
        assert!(m.moment().objects.is_empty());
    }

    #[test]
    fn an_object_moved_while_unseen_keeps_its_id_and_another_colour_does_not_take_it() {
        let mut m = model();
        let (here, there) = (
            TablePoint::new(-0.1, 0.0, 0.03),
            TablePoint::new(0.15, 0.1, 0.03),
        );
        let red = TablePoint::new(0.0, 0.15, 0.03);
        for frame in 0..5 {
            m.update(&pair(frame, vec![ball(here, 0.03, GREEN, 0.0)], vec![]))
                .unwrap();
        }
        let green = m.moment().objects[0].id;
        // The ball is gone from `here` and shows up `there` (beyond the frame-to-frame
        // gate), while a red ball enters too.
        for frame in 5..12 {
            let objects = vec![ball(there, 0.03, GREEN, 0.0), ball(red, 0.03, RED, 0.0)];
            m.update(&pair(frame, objects, vec![])).unwrap();
        }
        let moment = m.moment();
        assert_eq!(moment.objects.len(), 2, "{:?}", moment.objects);
        let moved = moment
            .objects
            .iter()
            .find(|o| o.id == green)
            .expect("the green ball keeps its id");
        assert!(
            (moved.position.x - there.x).abs() < 0.01,
            "{:?}",
            moved.position
        );
        assert!(moment.objects.iter().any(|o| o.id != green));
    }

    #[test]
    fn an_object_under_the_hand_is_occluded_not_gone_and_seen_again_with_its_id() {
        let mut m = model();
        let p = TablePoint::new(0.05, 0.05, 0.03);
        let far_hand = hand(
            TablePoint::new(0.2, 0.3, 0.12),
            Vector3::new(0.0, -1.0, -0.3),
        );
        let over = hand(
            TablePoint::new(0.05, 0.03, 0.09),
            Vector3::new(0.0, -1.0, -0.4),
        );
        for frame in 0..5 {
            m.update(&pair(
                frame,
                vec![ball(p, 0.03, RED, 0.0)],
                vec![far_hand.clone()],
            ))
            .unwrap();
        }
        let id = m.moment().objects[0].id;
        // The hand comes over the object and stays there far longer than the hold.
        for frame in 5..40 {
            let moment = m
                .update(&pair(frame, vec![], vec![over.clone()]))
                .unwrap()
                .moment;
            assert_eq!(moment.objects.len(), 1, "frame {frame}");
            let o = &moment.objects[0];
            assert_eq!(o.id, id, "frame {frame}");
            // The hand jumped in from afar: it is a new hand, confirmed on its second frame.
            if frame > 5 {
                assert_eq!(o.presence, Presence::Occluded, "frame {frame}");
            }
            assert!(!o.moving);
        }
        let seen = m
            .update(&pair(
                40,
                vec![ball(p, 0.03, RED, 0.0)],
                vec![far_hand.clone()],
            ))
            .unwrap()
            .moment;
        assert_eq!(
            (seen.objects[0].id, seen.objects[0].presence),
            (id, Presence::Seen)
        );
        // An object that vanishes while the only hand is elsewhere is not occluded.
        for frame in 41..60 {
            m.update(&pair(frame, vec![], vec![far_hand.clone()]))
                .unwrap();
        }
        assert!(m.moment().objects.is_empty());
    }

    #[test]
    fn a_carried_object_keeps_its_id_moves_and_is_lifted() {
        let mut m = model();
        let start = TablePoint::new(-0.05, 0.05, 0.03);
        let down = Vector3::new(0.0, -1.0, -0.5);
        for frame in 0..5 {
            let tip = TablePoint::new(start.x, start.y + 0.02, start.z + 0.03);
            m.update(&pair(
                frame,
                vec![ball(start, 0.03, GREEN, 0.0)],
                vec![hand(tip, down)],
            ))
            .unwrap();
        }
        let id = m.moment().objects[0].id;
        // Lifted and carried at 0.15 m/s up and 0.3 m/s to the right.
        let mut last = Moment::default();
        for step in 1..=15 {
            let frame = 4 + step;
            let s = step as f64 * FRAME_S;
            let centre = TablePoint::new(start.x + 0.3 * s, start.y, start.z + 0.15 * s);
            let tip = TablePoint::new(centre.x, centre.y + 0.02, centre.z + 0.03);
            last = m
                .update(&pair(
                    frame,
                    vec![ball(centre, 0.03, GREEN, 0.0)],
                    vec![hand(tip, down)],
                ))
                .unwrap()
                .moment;
            assert_eq!(last.objects.len(), 1);
            assert_eq!(last.objects[0].id, id, "step {step}");
        }
        let o = &last.objects[0];
        assert!(o.moving);
        assert!(o.position.z > 0.1, "lifted: {:?}", o.position);
        assert!((o.velocity[0] - 0.3).abs() < 0.05, "{:?}", o.velocity);
        assert!((o.velocity[2] - 0.15).abs() < 0.05, "{:?}", o.velocity);
        let h = &last.hands[0];
        assert!(h.moving);
        assert!((h.velocity[0] - 0.3).abs() < 0.05, "{:?}", h.velocity);
    }

    #[test]
    fn hands_get_their_own_ids_direction_and_inclination() {
        let mut m = model();
        // Pointing 30° down towards the robot; the other one level, to the left.
        let pitch = 30.0_f64.to_radians();
        let down = Vector3::new(0.0, -pitch.cos(), -pitch.sin());
        let level = Vector3::new(-1.0, 0.0, 0.0);
        let mut last = Moment::default();
        for frame in 0..4 {
            last = m
                .update(&pair(
                    frame,
                    vec![],
                    vec![
                        hand(TablePoint::new(0.1, 0.2, 0.1), down),
                        hand(TablePoint::new(-0.15, 0.15, 0.08), level),
                    ],
                ))
                .unwrap()
                .moment;
        }
        assert_eq!(last.hands.len(), 2);
        assert_ne!(last.hands[0].id, last.hands[1].id);
        let pointing = last.hands.iter().find(|h| h.tip.x > 0.0).unwrap();
        let flat = last.hands.iter().find(|h| h.tip.x < 0.0).unwrap();
        assert!(
            (pointing.inclination - pitch).abs() < 1e-6,
            "{}",
            pointing.inclination
        );
        assert!(flat.inclination.abs() < 1e-6);
        assert!((Vector3::from(pointing.direction) - down).norm() < 1e-6);
        assert!((pointing.tip.y - 0.2).abs() < 1e-9);
        assert!(pointing.touching.is_empty() && pointing.pointing_at.is_none());
    }

    #[test]
    fn one_eye_sightings_stay_out_of_the_model_and_are_reported_once_as_new() {
        let mut m = model();
        let sighting = MonoSighting {
            camera: CameraId::Left,
            track: 4,
            centre: PixelPoint::new(20.0, 200.0),
            mean_colour: BLUE,
            area_px: 900,
            is_hand: false,
            first_seen: SessionTime(0.0),
        };
        for frame in 0..5 {
            let mut percepts = pair(frame, vec![], vec![]);
            percepts.mono.push(sighting.clone());
            let update = m.update(&percepts).unwrap();
            assert!(update.moment.objects.is_empty());
            assert_eq!(update.mono.len(), 1);
            assert_eq!(update.mono[0].new, frame == 0, "frame {frame}");
            assert_eq!(update.mono[0].colour, ColourName::Blue);
            assert_eq!(update.mono[0].sighting(), sighting);
        }
        assert!(m.update(&pair(5, vec![], vec![])).unwrap().mono.is_empty());
    }

    #[test]
    fn an_imagined_object_is_replaced_by_a_matching_sensed_one() {
        let mut m = model();
        let red_ball = ImaginedObject {
            colour: ColourName::Red,
            size: SizeClass::Medium,
            shape: Shape::Ball,
            at: [0.1, 0.0],
        };
        let id = m.imagine(&red_ball).unwrap();
        let moment = m.moment();
        assert_eq!(moment.objects.len(), 1);
        assert_eq!(moment.objects[0].presence, Presence::Imagined);
        assert_eq!(moment.objects[0].colour, ColourName::Red);
        // A green object near it does not replace it; a red one does, taking its id.
        let green = ball(TablePoint::new(0.11, 0.01, 0.03), 0.03, GREEN, 0.0);
        let red = ball(TablePoint::new(0.0, 0.1, 0.03), 0.03, RED, 0.0);
        for frame in 0..2 {
            m.update(&pair(frame, vec![green.clone()], vec![])).unwrap();
        }
        assert!(
            m.moment()
                .objects
                .iter()
                .any(|o| o.id == id && o.presence == Presence::Imagined)
        );
        let near_red = ball(TablePoint::new(0.13, 0.03, 0.03), 0.03, RED, 0.0);
        let mut last = Moment::default();
        for frame in 2..5 {
            last = m
                .update(&pair(frame, vec![green.clone(), near_red.clone()], vec![]))
                .unwrap()
                .moment;
        }
        assert_eq!(last.objects.len(), 2, "{last:?}");
        let sensed = last.object(id).unwrap();
        assert_eq!(sensed.presence, Presence::Seen);
        assert!((sensed.position.x - 0.13).abs() < 0.01);
        // A red object far from the described place is another object.
        let other = m
            .imagine(&ImaginedObject {
                at: [-0.2, 0.2],
                ..red_ball
            })
            .unwrap();
        for frame in 5..8 {
            m.update(&pair(
                frame,
                vec![green.clone(), near_red.clone(), red.clone()],
                vec![],
            ))
            .unwrap();
        }
        let moment = m.moment();
        assert_eq!(moment.object(other).unwrap().presence, Presence::Imagined);
        assert_eq!(moment.objects.len(), 4);
    }

    #[test]
    fn after_a_restart_remembered_objects_keep_their_ids_and_new_ids_are_fresh() {
        // The previous run: a red and a green ball, ids up to 7 used, hands up to 3.
        let mut before = model();
        let red_at = TablePoint::new(0.1, 0.0, 0.03);
        let green_at = TablePoint::new(-0.1, 0.05, 0.03);
        let mut last = Moment::default();
        for frame in 0..4 {
            last = before
                .update(&pair(
                    frame,
                    vec![
                        ball(red_at, 0.03, RED, 0.0),
                        ball(green_at, 0.03, GREEN, 0.0),
                    ],
                    vec![],
                ))
                .unwrap()
                .moment;
        }
        assert_eq!(last.objects.len(), 2);
        let mut m = model();
        m.resume(&PastSession {
            last_moment: Some(last.clone()),
            next_object_id: 8,
            next_hand_id: 4,
        });
        // This run: the red ball was nudged 4 cm, the green one is gone, a new red
        // ball lies far away, and a hand comes in.
        let nudged = ball(TablePoint::new(0.14, 0.0, 0.03), 0.03, RED, 0.0);
        let far_red = ball(TablePoint::new(-0.2, 0.2, 0.03), 0.03, RED, 0.0);
        let tip = TablePoint::new(0.0, 0.2, 0.1);
        let mut now = Moment::default();
        for frame in 0..4 {
            now = m
                .update(&pair(
                    frame,
                    vec![nudged.clone(), far_red.clone()],
                    vec![hand(tip, Vector3::new(0.0, -1.0, -0.3))],
                ))
                .unwrap()
                .moment;
        }
        let red_before = last.objects.iter().find(|o| o.colour == ColourName::Red);
        let red_now = now
            .objects
            .iter()
            .find(|o| (o.position.x - 0.14).abs() < 0.01)
            .unwrap();
        assert_eq!(Some(red_now.id), red_before.map(|o| o.id), "{now:?}");
        let far = now.objects.iter().find(|o| o.position.x < -0.15).unwrap();
        assert!(far.id.0 >= 8, "a new object gets a fresh id: {:?}", far.id);
        assert_eq!(now.hands[0].id, HandId(4), "a new hand gets a fresh id");
    }

    #[test]
    fn bad_input_is_refused_with_a_clear_error() {
        let mut m = model();
        m.update(&pair(5, vec![], vec![])).unwrap();
        let err = m.update(&pair(4, vec![], vec![])).unwrap_err();
        assert!(err.to_string().contains("older than the previous"), "{err}");
        let mut broken = ball(TablePoint::new(0.0, 0.0, 0.03), 0.03, RED, 0.0);
        broken.position.z = f64::NAN;
        let err = m.update(&pair(6, vec![broken], vec![])).unwrap_err();
        assert_eq!(
            err.to_string(),
            "object percept 0: position is not a finite point"
        );
        let mut broken = ball(TablePoint::new(0.0, 0.0, 0.03), 0.03, RED, 0.0);
        broken.radius = Meters(-0.01);
        assert!(m.update(&pair(6, vec![broken], vec![])).is_err());
        let mut bad_hand = hand(TablePoint::new(0.0, 0.2, 0.1), Vector3::new(0.0, -1.0, 0.0));
        bad_hand.direction = [f64::INFINITY, 0.0, 0.0];
        assert!(m.update(&pair(6, vec![], vec![bad_hand])).is_err());
        assert!(
            m.imagine(&ImaginedObject {
                colour: ColourName::Red,
                size: SizeClass::Small,
                shape: Shape::Unknown,
                at: [f64::NAN, 0.0],
            })
            .is_err()
        );
    }

    #[test]
    fn segment_distance_cases() {
        let cases = [
            // Crossing at right angles 1 apart.
            (
                [-1.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, -1.0, 1.0],
                [0.0, 1.0, 1.0],
                1.0,
            ),
            // Parallel, offset.
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 2.0, 0.0],
                [1.0, 2.0, 0.0],
                2.0,
            ),
            // End to end.
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [3.0, 0.0, 0.0],
                [4.0, 0.0, 0.0],
                2.0,
            ),
            // A degenerate segment (a point).
            (
                [0.5, 1.0, 0.0],
                [0.5, 1.0, 0.0],
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                1.0,
            ),
        ];
        let p = |[x, y, z]: [f64; 3]| Point3::new(x, y, z);
        for (p1, q1, p2, q2, expected) in cases {
            let d = segment_distance(p(p1), p(q1), p(p2), p(q2));
            assert!(
                (d - expected).abs() < 1e-12,
                "{p1:?}-{q1:?} to {p2:?}-{q2:?}: {d}"
            );
        }
    }
}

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
//! A carried object keeps its measured height, but never sinks below the table. One
//! measured higher with no hand near enough to hold it up, none hiding it and its
//! outline whole in the image, was ranged too near: it is moved out along the middle
//! eye's ray through it until it rests on the table.
//!
//! Identity: percepts are matched to model objects by an optimal assignment on the
//! distance to each object's predicted position (alpha-beta filter) and colour, both
//! gated. A moved or carried object is followed frame to frame and keeps its id; one
//! that goes unseen keeps it for `object_hold_frames`, or for as long as a hand hides
//! it (then it is `Occluded`). An object that enters while one of its colour and size
//! has gone unseen is that object, moved where no frame saw it go: it takes that id;
//! so does one that enters near a hand while the only object of about its colour and
//! size is hidden by the hand that carried it (carried out from under the fingers;
//! within the frame-to-frame colour gate, and it keeps its size from before). "Its
//! colour" is its colour name or a mean colour within a few ΔE: a colour on the boundary
//! of two names flips between them with the light and with how much of it shows. A carried
//! object hidden by the fingers holding it moves with the hand, at the offset from the
//! tip it was last seen at; one hidden while moving or in the air with no hand seen
//! beside it (back in view over the image border before the hand that carries it) is
//! in the nearest hand, at its offset from that hand's tip when hidden.
//!
//! Skin is no object: under a light the colour models were not trained in (a warm lamp),
//! the object colours claim parts of the hand and forearm, and stereo ranges them as
//! orange things in the air. A percept no object takes is not born, and one not yet
//! confirmed is dropped, when it has the colour of a hand seen in the same pair (within
//! `SKIN_MATCH_DELTA_E`) or lies off the table where a hand's palm would pass through it.
//! A new object of a hand's own colour is reported once no such hand is in view.
//!
//! Dating: a thing entering the model was first seen when its 2-D tracks were born,
//! unless those tracks fed a 3-D object before (then it begins in this frame); a
//! one-eye sighting likewise begins when its region was born, or, for a region that
//! was part of a 3-D object, in the first pair it was seen by one eye only.
//!
//! Across a restart ([`SituationModel::resume`]): ids continue after the highest one
//! the store holds, so an id never names two things in one store file, and an object
//! that enters the model where the previous run last saw an object of its colour takes
//! that object's id, as a sensed object takes an imagined one's; elsewhere, it takes it
//! when it alone has that object's colour, shape and size and nothing else in the model
//! could be it: "the green one" then means the same ball before and after the restart,
//! even if it was moved while the service was down. An object that leaves the model
//! (carried out of view, unseen too long) is remembered the same way, so it takes its
//! id back when it comes into view again.

mod hands;
mod identity;
mod kinematics;
mod objects;
#[cfg(test)]
mod tests;

use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::head::HeadAt;
use crate::situation::attributes::{name_colour, size_class};
use crate::situation::config::SituationConfig;
use crate::situation::human::{FaceSighting, HumanConfig, HumanTracker};
use crate::situation::moment::{
    ColourName, HandState, Moment, ObjectState, Presence, Shape, SizeClass,
};
use crate::situation::shape::{ShapeBook, ShapeView, SolidMeasure};
use crate::units::{HeadPoint, Meters, PixelPoint, Rgb8, TablePoint};
use crate::vision::percept::{MonoSighting, StereoPercepts};
use hands::ModelHand;
use identity::Remembered;
use objects::{ModelObject, ObjectMeasurement};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::sync::Arc;

/// Pairs at most this much older than the previous ones are out of order and refused;
/// further back, the source restarted or its clock jumped, seconds.
const MAX_REORDER_S: f64 = 1.0;
/// A 2-D track absent from the percepts for longer than this is gone (the objecters
/// hold an unseen track a few frames), so its record can be forgotten, seconds.
const TRACK_RECORD_S: f64 = 2.0;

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
    /// The head's pose this pair was interpreted with. When it is `uncertain` the model
    /// did not take the pair in: `moment` is the model as it was, and `mono` is empty.
    pub head: HeadAt,
    /// The rig at that pose (what turns this pair's one-eye sightings into rays).
    pub rig: Rig,
    /// The model now. `HandState.touching` and `pointing_at` are left empty: the event
    /// detectors' relations fill them.
    pub moment: Moment,
    /// This pair's one-eye sightings.
    pub mono: Vec<MonoNotice>,
    /// This pair's views of the model's confirmed objects with their silhouettes, for
    /// the hull stage (src/situation/shape).
    pub shape_views: Vec<ShapeView>,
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

/// The grounded situation model: objects and hands in the table frame.
#[derive(Clone, Debug)]
pub struct SituationModel {
    /// The rig of the pair being taken in: the head at that pair's pose.
    rig: Rig,
    /// The rig at the head's rest pose, for pairs that carry none.
    rest_rig: Rig,
    config: SituationConfig,
    objects: Vec<ModelObject>,
    hands: Vec<ModelHand>,
    /// Objects of the previous session not yet seen again (see [`Self::resume`]).
    remembered: Vec<Remembered>,
    next_object_id: u32,
    next_hand_id: u32,
    last_time: Option<SessionTime>,
    /// The one-eye sightings of the previous pair, with when each began to be one-eyed.
    mono_since: HashMap<(CameraId, u32, bool), SessionTime>,
    /// 2-D tracks (per eye) that have fed a 3-D object and are still seen: their birth
    /// is that object's, not the birth of whatever they feed next.
    claimed_tracks: HashSet<(CameraId, u32)>,
    /// When each 2-D track was last part of a pair's percepts (in stereo, as a hand or
    /// seen by one eye): a track seen before began nothing new by its birth.
    reported_tracks: HashMap<(CameraId, u32), SessionTime>,
    /// The human across the table, from the face stage's sightings.
    human: HumanTracker,
    /// The objects' shapes from their voxel models (the hull stage writes them): the
    /// shape and size words come from here once an object has one.
    shapes: Arc<ShapeBook>,
}

impl SituationModel {
    /// An empty model for a rig. The config should have passed
    /// [`SituationConfig::validate`].
    pub fn new(rig: Rig, config: SituationConfig) -> Self {
        Self {
            rest_rig: rig.clone(),
            rig,
            config,
            objects: Vec::new(),
            hands: Vec::new(),
            remembered: Vec::new(),
            next_object_id: 1,
            next_hand_id: 1,
            last_time: None,
            mono_since: HashMap::new(),
            claimed_tracks: HashSet::new(),
            reported_tracks: HashMap::new(),
            human: HumanTracker::new(HumanConfig::default()),
            shapes: Arc::default(),
        }
    }

    /// The same model with `[human]` settings (they should have passed
    /// [`HumanConfig::validate`]).
    pub fn with_human(mut self, config: HumanConfig) -> Self {
        self.human = HumanTracker::new(config);
        self
    }

    /// Takes one face sighting of the face stage (off the hot path, a few a second):
    /// the human appears, moves or leaves in the next moment.
    pub fn observe_faces(&mut self, sighting: &FaceSighting) {
        self.human.observe(sighting);
    }

    /// The table plane's height, table frame.
    pub fn table_z(&self) -> Meters {
        Meters(self.config.table_z_m)
    }

    /// The book of the objects' shapes this model reads (the hull stage writes it, the
    /// API serves it).
    pub fn shape_book(&self) -> Arc<ShapeBook> {
        Arc::clone(&self.shapes)
    }

    /// Forgets the timeline (tracks, their times), keeping what a restart keeps.
    fn restart_timeline(&mut self) {
        tracing::warn!(
            previous_s = self.last_time.map(|t| t.0),
            "percept time jumped back: the situation model starts a new timeline"
        );
        let past = PastSession {
            last_moment: Some(self.moment()),
            next_object_id: self.next_object_id,
            next_hand_id: self.next_hand_id,
        };
        let human = self.human.clone();
        let shapes = Arc::clone(&self.shapes);
        *self = Self::new(self.rest_rig.clone(), self.config.clone());
        self.human = human;
        self.shapes = shapes;
        self.resume(&past);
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
            if previous.0 - t.0 <= MAX_REORDER_S {
                return Err(SituationError::TimeWentBack {
                    previous: previous.0,
                    now: t.0,
                });
            }
            // A source that restarted (at t = 0) or whose clock jumped: every later
            // pair would be "too old" for ever. Start a new timeline, as a restarted
            // process does: things seen again where they were keep their ids.
            self.restart_timeline();
        }
        // Head-frame points go into the table frame with the head as it was then.
        self.rig = percepts
            .rig
            .clone()
            .unwrap_or_else(|| self.rest_rig.clone());
        if percepts.head.uncertain {
            // The head turned too fast to range with: the pair is not taken in, so
            // nothing moves, appears or goes missing because of it (docs/EVENTS.md).
            return Ok(SituationUpdate {
                head: percepts.head,
                rig: self.rig.clone(),
                moment: self.moment(),
                mono: Vec::new(),
                shape_views: Vec::new(),
            });
        }
        let hands = percepts
            .hands
            .iter()
            .enumerate()
            .map(|(i, h)| self.measure_hand(i, h))
            .collect::<Result<Vec<_>, _>>()?;
        // A skin region where the face stage found a face is that face (or its neck and
        // hair), not a hand; nor is anything else there an object on the table.
        let hands: Vec<_> = hands
            .into_iter()
            .filter(|h| !self.human.is_face(TablePoint::from_na(h.tip), t))
            .collect();
        let objects = percepts
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| self.measure_object(i, o))
            .collect::<Result<Vec<_>, _>>()?;
        let objects: Vec<ObjectMeasurement> = objects
            .into_iter()
            .filter(|o| !self.human.is_face(TablePoint::from_na(o.centre), t))
            .collect();
        self.last_time = Some(t);
        self.update_hands(t, &hands);
        let objects: Vec<ObjectMeasurement> =
            objects.into_iter().map(|m| self.rest_on_table(m)).collect();
        // The skin as this light shows it (see `objects::SKIN_MATCH_DELTA_E`).
        let skin: Vec<Rgb8> = hands.iter().map(|h| h.mean_colour).collect();
        let taken = self.update_objects(t, &objects, &skin);
        let shape_views = self.shape_views(percepts, &taken);
        let mono = self.mono_notices(percepts);
        self.claim_tracks(percepts);
        self.record_tracks(percepts);
        Ok(SituationUpdate {
            head: percepts.head,
            rig: self.rig.clone(),
            moment: self.moment(),
            mono,
            shape_views,
        })
    }

    /// The views of confirmed objects this pair gives the hull stage: each object a
    /// percept with silhouettes went to (`taken`: percept index, object id, clear).
    fn shape_views(
        &self,
        percepts: &StereoPercepts,
        taken: &[(usize, crate::situation::moment::ObjectId, bool)],
    ) -> Vec<ShapeView> {
        taken
            .iter()
            .filter_map(|&(r, id, clear)| {
                let silhouettes = percepts.objects.get(r)?.silhouettes.clone()?;
                // An object that took a known id on entering this pair shows from the next.
                let object = self.objects.iter().find(|o| o.id == id)?;
                object.life.is_confirmed().then(|| ShapeView {
                    id,
                    silhouettes,
                    centre: TablePoint::from_na(object.kinematics.position),
                    radius: Meters(object.radius),
                    clear,
                    moving: object.kinematics.moving,
                })
            })
            .collect()
    }

    /// An object's shape: its voxel model's once there is one, its outline's before.
    fn solid_shape(&self, o: &ModelObject) -> Shape {
        self.shapes
            .get(o.id)
            .map_or(o.shape.shape, |hull| hull.shape)
    }

    /// The model now, as a moment at the last percepts' time.
    pub fn moment(&self) -> Moment {
        let now = self.last_time.unwrap_or_default();
        // A hand that has left the view is held in the model for its hold frames (what it
        // carried out is found again through it) but is not in the moment.
        let hands_in_view: Vec<&ModelHand> = self
            .confirmed_hands()
            .filter(|h| !self.left_the_view(h, now))
            .collect();
        let eye = self.eye();
        // Occluded is "a hand is over where it was". An object the model holds as
        // occluded that no hand in the moment hides (one carried out of view by a hand
        // that left it, or one lost under a hand that has since moved off) is shown as
        // any object missing from the latest pair is (seen, last seen when it was), so it
        // disappears from when it was last seen.
        let presence = |o: &ModelObject| match o.presence {
            Presence::Occluded
                if !hands_in_view
                    .iter()
                    .any(|h| self.hand_hides(h, o.kinematics.position, o.radius, eye)) =>
            {
                Presence::Seen
            }
            shown => shown,
        };
        let shown: Vec<&ModelObject> = self
            .objects
            .iter()
            .filter(|o| o.life.is_confirmed())
            .collect();
        let mut objects: Vec<ObjectState> = shown
            .iter()
            .map(|o| {
                // The voxel model's shape and size once there is one; the outline's before.
                let hull = self.shapes.get(o.id);
                let (shape, solid) = match &hull {
                    Some(h) => (h.shape, h.measure()),
                    None => (
                        o.shape.shape,
                        SolidMeasure {
                            shape_confidence: o.shape.confidence,
                            ..SolidMeasure::default()
                        },
                    ),
                };
                let width = solid.size_m.unwrap_or(2.0 * o.radius);
                (o, shape, solid, width)
            })
            .map(|(o, shape, solid, width)| ObjectState {
                id: o.id,
                position: TablePoint::from_na(o.kinematics.position),
                velocity: o.kinematics.velocity.into(),
                radius: Meters(o.radius),
                mean_colour: o.mean_colour,
                colour: o.colour.name,
                colour_confidence: o.colour.confidence,
                size: size_class(Meters(width / 2.0)),
                shape,
                solid,
                presence: presence(o),
                moving: o.kinematics.moving,
                first_seen: o.first_seen,
                last_seen: o.last_seen,
            })
            .collect();
        objects.sort_by_key(|o| o.id);
        let mut hands: Vec<HandState> = hands_in_view
            .iter()
            .map(|h| HandState {
                id: h.id,
                tip: TablePoint::from_na(h.kinematics.position),
                direction: h.direction.into(),
                finger_direction: Some(h.finger_direction.into()),
                inclination: h.inclination,
                palm_half_width: h.palm_half_width.map(Meters),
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
            human: self.human.state().cloned(),
        }
    }

    /// This pair's one-eye sightings, each dated to when it began to be seen by one eye
    /// only: its region's first frame when this is the first pair its track is in,
    /// else the first pair of this unbroken run of one-eyed pairs (a region that was
    /// part of a 3-D object, or that flickered in and out of the percepts, was not
    /// one-eyed all along since its birth).
    fn mono_notices(&mut self, percepts: &StereoPercepts) -> Vec<MonoNotice> {
        let t = percepts.t;
        let mut since_now = HashMap::with_capacity(percepts.mono.len());
        let notices = percepts
            .mono
            .iter()
            .map(|s| {
                let key = (s.camera, s.track, s.is_hand);
                let before = self.mono_since.get(&key).copied();
                let since = before.unwrap_or_else(|| {
                    if self.reported_tracks.contains_key(&(s.camera, s.track)) {
                        t
                    } else {
                        seen_since(s.first_seen, t)
                    }
                });
                since_now.insert(key, since);
                MonoNotice {
                    camera: s.camera,
                    track: s.track,
                    centre: s.centre,
                    mean_colour: s.mean_colour,
                    colour: name_colour(s.mean_colour).name,
                    area_px: s.area_px,
                    is_hand: s.is_hand,
                    first_seen: since,
                    new: before.is_none(),
                }
            })
            .collect();
        self.mono_since = since_now;
        notices
    }

    /// Keeps the tracks that fed a 3-D object while they are still seen (in stereo or by
    /// one eye), and adds this pair's.
    fn claim_tracks(&mut self, percepts: &StereoPercepts) {
        let seen: HashSet<(CameraId, u32)> = percepts
            .objects
            .iter()
            .flat_map(|o| {
                [
                    (CameraId::Left, o.left_track),
                    (CameraId::Right, o.right_track),
                ]
            })
            .chain(percepts.mono.iter().map(|m| (m.camera, m.track)))
            .collect();
        self.claimed_tracks.retain(|k| seen.contains(k));
        self.claimed_tracks
            .extend(percepts.objects.iter().flat_map(|o| {
                [
                    (CameraId::Left, o.left_track),
                    (CameraId::Right, o.right_track),
                ]
            }));
    }

    /// Notes every 2-D track of this pair, and forgets those long gone.
    fn record_tracks(&mut self, percepts: &StereoPercepts) {
        let t = percepts.t;
        let stereo = percepts
            .objects
            .iter()
            .map(|o| (o.left_track, o.right_track))
            .chain(percepts.hands.iter().map(|h| (h.left_track, h.right_track)))
            .flat_map(|(l, r)| [(CameraId::Left, l), (CameraId::Right, r)]);
        let mono = percepts.mono.iter().map(|m| (m.camera, m.track));
        for key in stereo.chain(mono) {
            self.reported_tracks.insert(key, t);
        }
        self.reported_tracks
            .retain(|_, last| t.0 - last.0 <= TRACK_RECORD_S);
    }

    /// Whether either of a percept's tracks fed a 3-D object before this pair.
    fn tracks_claimed(&self, left_track: u32, right_track: u32) -> bool {
        self.claimed_tracks.contains(&(CameraId::Left, left_track))
            || self
                .claimed_tracks
                .contains(&(CameraId::Right, right_track))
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

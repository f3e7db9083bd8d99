//! Event detectors (seed 2.4, 4.5, 5.4): they read one [`Moment`] at a time and turn
//! the history into [`EventDraft`]s, following docs/EVENTS.md.
//!
//! One file per family: [`presence`] (appeared / disappeared), [`motion`] (started /
//! stopped moving, moving up / down), [`touch`] ({thing1} touches {thing2}),
//! [`pointing`], [`composite`] (pick up / put down, built on the primary events) and
//! [`mono`] (seen by one eye), [`human`] (the human appeared / left). All of them debounce through [`latch`], which dates every
//! event to the first frame in which its condition held.
//!
//! Event ids belong to the store: a draft carries a [`DraftId`] instead, and composite
//! drafts name the drafts they were built from; the store turns both into
//! [`EventId`](crate::memory::event::EventId)s when it appends them.

pub mod composite;
pub mod human;
pub mod latch;
pub mod mono;
pub mod motion;
pub mod pointing;
pub mod presence;
pub mod touch;

use crate::frame::SessionTime;
use crate::memory::event::{EventKind, Evidence, ThingKind, ThingRef};
use crate::situation::moment::{HandId, HandState, Moment, ObjectId, ObjectState, Presence};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use thiserror::Error;

pub use mono::MonoObservation;

/// Default `pointing_dwell_s`, shared with the ground truth (`TruthThresholds`).
pub const POINTING_DWELL_S: f64 = 0.3;

/// `[events]` in config: the thresholds of docs/EVENTS.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EventsConfig {
    /// Consecutive frames a thing must be seen (by both eyes) before it appears; also
    /// how long a region must be seen by one eye before a seen_by_one_eye notice.
    pub appear_frames: u32,
    /// Seconds a thing must go unseen (and, for an object, with no hand over where it
    /// was) before it disappears.
    pub disappear_s: f64,
    /// Smoothed speed above which a still thing starts moving, metres a second.
    pub moving_speed: f64,
    /// Smoothed speed below which a moving thing stops, metres a second; also the
    /// most a pointing hand may move.
    pub still_speed: f64,
    /// Vertical velocity beyond which a thing is moving up (+) or down (−), metres a second.
    pub vertical_speed: f64,
    /// The largest gap between two surfaces that is a touch, metres: a hand's finger and
    /// an object's solid, or two objects' spheres (their radii).
    pub touch_margin: f64,
    /// How far beyond the touch margin the gap must rise to end a touch, metres.
    pub touch_hysteresis: f64,
    /// Added to the object radius to decide that the pointing ray meets it, metres.
    pub pointing_margin: f64,
    /// How far above its resting height (its radius, over the table) an object's centre
    /// may be and still be on the table again, for a put-down, metres.
    pub rest_height_m: f64,
    /// Seconds the pointing condition must hold before pointing starts: a hand slowing
    /// down on its way to a touch is briefly still and aimed at its goal.
    pub pointing_dwell_s: f64,
    /// How high above the table the fingertip must be for the hand to point, metres: a
    /// hand resting on the table (its tip about a finger's thickness up) points at
    /// nothing, however its finger is aimed.
    pub pointing_min_height_m: f64,
    /// Consecutive frames a movement, touch or pointing condition must hold (or stop
    /// holding) before it is believed: one-frame flicker makes no event.
    pub confirm_frames: u32,
    /// Frames over which velocities are averaged into the smoothed speed.
    pub speed_window_frames: u32,
    /// A moving hand's brief halt: its smoothed speed dips to under this share of its
    /// fastest in the `halt_window_s` before (0 turns the rule off)...
    pub halt_ratio: f64,
    /// ...and under this speed, metres a second, and rises again.
    pub halt_speed: f64,
    /// The seconds before a dip whose fastest speed it is compared with.
    pub halt_window_s: f64,
}

impl Default for EventsConfig {
    fn default() -> Self {
        Self {
            appear_frames: 2,
            disappear_s: 0.5,
            moving_speed: 0.08,
            still_speed: 0.03,
            vertical_speed: 0.04,
            touch_margin: 0.01,
            touch_hysteresis: 0.01,
            pointing_margin: 0.03,
            rest_height_m: 0.015,
            pointing_dwell_s: POINTING_DWELL_S,
            pointing_min_height_m: 0.025,
            confirm_frames: 2,
            speed_window_frames: 1,
            halt_ratio: 0.3,
            halt_speed: 0.1,
            halt_window_s: 0.5,
        }
    }
}

/// A bad `[events]` value, naming its key.
#[derive(Debug, Error, PartialEq)]
pub enum EventsConfigError {
    /// The key and what is wrong with its value.
    #[error("events.{key}: {problem}")]
    Invalid {
        /// The config key under `[events]`.
        key: &'static str,
        /// What is wrong, with the value found.
        problem: String,
    },
}

/// The most frames any debounce or smoothing may span: more would make events lag by
/// seconds at the usual 15 fps.
const MAX_FRAMES: u32 = 120;

impl EventsConfig {
    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), EventsConfigError> {
        let bad = |key, problem: String| Err(EventsConfigError::Invalid { key, problem });
        for (key, frames) in [
            ("appear_frames", self.appear_frames),
            ("confirm_frames", self.confirm_frames),
            ("speed_window_frames", self.speed_window_frames),
        ] {
            if !(1..=MAX_FRAMES).contains(&frames) {
                return bad(
                    key,
                    format!("must be 1 to {MAX_FRAMES} frames, got {frames}"),
                );
            }
        }
        for (key, value) in [
            ("disappear_s", self.disappear_s),
            ("moving_speed", self.moving_speed),
            ("still_speed", self.still_speed),
            ("vertical_speed", self.vertical_speed),
            ("touch_margin", self.touch_margin),
            ("touch_hysteresis", self.touch_hysteresis),
            ("pointing_margin", self.pointing_margin),
            ("rest_height_m", self.rest_height_m),
            ("pointing_dwell_s", self.pointing_dwell_s),
            ("pointing_min_height_m", self.pointing_min_height_m),
            ("halt_speed", self.halt_speed),
            ("halt_window_s", self.halt_window_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(key, format!("must be a finite number ≥ 0, got {value}"));
            }
        }
        if !(0.0..=1.0).contains(&self.halt_ratio) {
            return bad(
                "halt_ratio",
                format!("must be 0 to 1, got {}", self.halt_ratio),
            );
        }
        if self.still_speed > self.moving_speed {
            return bad(
                "still_speed",
                format!(
                    "must not exceed moving_speed ({}), got {}",
                    self.moving_speed, self.still_speed
                ),
            );
        }
        Ok(())
    }
}

/// A detector-side name for an event not yet stored. Unique within the process, so
/// a restarted detector never reuses one the store still remembers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DraftId(pub u64);

static NEXT_DRAFT: AtomicU64 = AtomicU64::new(1);

impl DraftId {
    fn next() -> Self {
        DraftId(NEXT_DRAFT.fetch_add(1, Ordering::Relaxed))
    }
}

/// An event as a detector reports it, before the store gives it an id and a wall time.
#[derive(Clone, Debug, PartialEq)]
pub struct EventDraft {
    /// The detector's name for it, which composite drafts refer to.
    pub draft: DraftId,
    /// What happened.
    pub kind: EventKind,
    /// Capture time of the first frame in which the condition held.
    pub t: SessionTime,
    /// Capture time of the frame that confirmed it.
    pub detected: SessionTime,
    /// Thing 1: the hand or object the event is about.
    pub subject: ThingRef,
    /// Thing 2, for touch, pointing, pick up and put down.
    pub object: Option<ThingRef>,
    /// The measured quantities; `from_events` stays empty here (see `from`).
    pub evidence: Evidence,
    /// The drafts a composite event was built from.
    pub from: Vec<DraftId>,
}

impl EventDraft {
    /// A draft under a new name, detected at `detected`.
    pub fn new(
        kind: EventKind,
        t: SessionTime,
        detected: SessionTime,
        subject: ThingRef,
        object: Option<ThingRef>,
        evidence: Evidence,
        from: Vec<DraftId>,
    ) -> Self {
        EventDraft {
            draft: DraftId::next(),
            kind,
            t,
            detected,
            subject,
            object,
            evidence,
            from,
        }
    }
}

/// A primary or composite event that is in force now, with when it began: what the
/// composite detector builds on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dated {
    /// The draft that started it.
    pub draft: DraftId,
    /// Its time (first frame).
    pub t: SessionTime,
}

/// A hand or an object of the model: the key every per-thing state is kept under.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ThingKey {
    /// A human hand.
    Hand(HandId),
    /// An object on (or above) the table.
    Object(ObjectId),
}

/// The drafts of one frame, in the order detectors confirmed them (a composite after
/// the primaries it names).
pub(crate) struct Drafts {
    now: SessionTime,
    out: Vec<EventDraft>,
}

impl Drafts {
    fn new(now: SessionTime) -> Self {
        Self {
            now,
            out: Vec::new(),
        }
    }

    /// Records one draft and returns its id.
    pub(crate) fn push(
        &mut self,
        kind: EventKind,
        t: SessionTime,
        subject: ThingRef,
        object: Option<ThingRef>,
        evidence: Evidence,
        from: Vec<DraftId>,
    ) -> Dated {
        let draft = EventDraft::new(kind, t, self.now, subject, object, evidence, from);
        let dated = Dated {
            draft: draft.draft,
            t,
        };
        self.out.push(draft);
        dated
    }
}

/// How far a `last_seen` may lag the moment's time and still count as seen in it
/// (the pair's two capture times differ by less than this).
pub(crate) const FRESH_TOLERANCE_S: f64 = 1e-3;

/// What the detectors may look at in one moment: every hand, and the objects that are
/// sensed (seen now, or occluded under a hand). Imagined objects make no sensed events;
/// an object the model still lists as seen but whose `last_seen` is older than this
/// moment was not seen in it.
pub(crate) struct Sensed<'a> {
    pub t: SessionTime,
    pub hands: &'a [HandState],
    pub objects: Vec<&'a ObjectState>,
}

impl<'a> Sensed<'a> {
    fn new(moment: &'a Moment) -> Self {
        let objects = moment
            .objects
            .iter()
            .filter(|o| match o.presence {
                Presence::Seen => is_fresh(o, moment.t),
                Presence::Occluded => true,
                Presence::Imagined => false,
            })
            .collect();
        Self {
            t: moment.t,
            hands: &moment.hands,
            objects,
        }
    }

    pub fn object(&self, id: ObjectId) -> Option<&'a ObjectState> {
        self.objects.iter().copied().find(|o| o.id == id)
    }

    pub fn hand(&self, id: HandId) -> Option<&'a HandState> {
        self.hands.iter().find(|h| h.id == id)
    }

    /// The objects whose velocity was measured in this moment (seen, not occluded).
    pub fn seen_objects(&self) -> impl Iterator<Item = &'a ObjectState> + '_ {
        self.objects
            .iter()
            .copied()
            .filter(|o| o.presence == Presence::Seen)
    }
}

fn is_fresh(object: &ObjectState, now: SessionTime) -> bool {
    object.last_seen.0 >= now.0 - FRESH_TOLERANCE_S
}

/// How an event names an object: its attributes as they are in this moment.
pub fn object_ref(object: &ObjectState) -> ThingRef {
    ThingRef {
        id: object.id.to_string(),
        kind: ThingKind::Object,
        color: Some(object.colour.as_str().to_string()),
        size: Some(object.size.as_str().to_string()),
        shape: Some(object.shape.as_str().to_string()),
        position: [object.position.x, object.position.y, object.position.z],
    }
}

/// How an event names a hand: by its fingertip.
pub fn hand_ref(hand: &HandState) -> ThingRef {
    ThingRef {
        id: hand.id.to_string(),
        kind: ThingKind::Hand,
        color: None,
        size: None,
        shape: None,
        position: [hand.tip.x, hand.tip.y, hand.tip.z],
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// All detector families over one stream of moments.
pub struct EventDetector {
    config: EventsConfig,
    presence: presence::PresenceDetector,
    motion: motion::MotionDetector,
    touch: touch::TouchDetector,
    pointing: pointing::PointingDetector,
    composite: composite::CompositeDetector,
    mono: mono::MonoDetector,
    human: human::HumanDetector,
}

impl EventDetector {
    /// A detector with validated thresholds.
    pub fn new(config: EventsConfig) -> Result<Self, EventsConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            presence: Default::default(),
            motion: Default::default(),
            touch: Default::default(),
            pointing: Default::default(),
            composite: Default::default(),
            mono: Default::default(),
            human: Default::default(),
        })
    }

    /// The thresholds in force.
    pub fn config(&self) -> &EventsConfig {
        &self.config
    }

    /// Runs every detector over one moment (moments in capture order; `mono` are the
    /// sightings one eye alone made in the same stereo pair), returns the events
    /// confirmed in it and fills the moment's relations: which objects each hand
    /// touches and what it points at.
    pub fn observe(&mut self, moment: &mut Moment, mono: &[MonoObservation]) -> Vec<EventDraft> {
        let mut drafts = Drafts::new(moment.t);
        {
            let sensed = Sensed::new(moment);
            let cfg = &self.config;
            let gone = self.presence.observe(&sensed, cfg, &mut drafts);
            for (key, since) in gone {
                self.motion.forget(key);
                self.touch.forget(key, since, &sensed, &mut drafts);
                self.pointing.forget(key, since, &mut drafts);
                self.composite.forget(key);
            }
            self.motion.observe(&sensed, cfg, &mut drafts);
            // The composite detector's holds are the previous frame's: it builds on touches.
            self.touch
                .observe(&sensed, cfg, &self.motion, &self.composite, &mut drafts);
            self.pointing
                .observe(&sensed, cfg, &self.motion, &self.touch, &mut drafts);
            self.composite
                .observe(&sensed, cfg, &self.motion, &self.touch, &mut drafts);
            self.mono.observe(moment.t, mono, cfg, &mut drafts);
            self.human.observe(moment.human.as_ref(), &mut drafts);
        }
        for hand in &mut moment.hands {
            hand.touching = self.touch.touched_by(hand.id);
            hand.pointing_at = self.pointing.target_of(hand.id);
        }
        drafts.out
    }
}

#[cfg(test)]
mod tests;

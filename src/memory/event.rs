//! Events: what the short-term memory turns the history of moments into (seed 2.4).
//! The JSON form is the contract with clients (`ripley simulate`, the API, the stream).

use crate::frame::SessionTime;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Event kinds, snake_case on the wire.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    Appeared,
    Disappeared,
    StartedMoving,
    StoppedMoving,
    MovingUp,
    MovingDown,
    TouchStart,
    TouchEnd,
    PickUp,
    PutDown,
    PointingStart,
    PointingEnd,
    /// An object is seen by one eye only: a behaviour module may turn the head (seed 7).
    SeenByOneEye,
    /// A human's face was seen across the table (the human entered the model).
    HumanAppeared,
    /// The human's face went unseen where it should have been seen (the human left).
    HumanLeft,
    /// The memory of a split pipeline heard no percepts from the robot's eyes for
    /// `link.stale_after_ms` (or, restarted, learnt from the eyes that it was gone).
    LinkLost,
    /// Percepts from the eyes arrive again after a `link_lost`.
    LinkRestored,
}

impl EventKind {
    pub const ALL: [EventKind; 17] = [
        EventKind::Appeared,
        EventKind::Disappeared,
        EventKind::StartedMoving,
        EventKind::StoppedMoving,
        EventKind::MovingUp,
        EventKind::MovingDown,
        EventKind::TouchStart,
        EventKind::TouchEnd,
        EventKind::PickUp,
        EventKind::PutDown,
        EventKind::PointingStart,
        EventKind::PointingEnd,
        EventKind::SeenByOneEye,
        EventKind::HumanAppeared,
        EventKind::HumanLeft,
        EventKind::LinkLost,
        EventKind::LinkRestored,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Appeared => "appeared",
            EventKind::Disappeared => "disappeared",
            EventKind::StartedMoving => "started_moving",
            EventKind::StoppedMoving => "stopped_moving",
            EventKind::MovingUp => "moving_up",
            EventKind::MovingDown => "moving_down",
            EventKind::TouchStart => "touch_start",
            EventKind::TouchEnd => "touch_end",
            EventKind::PickUp => "pick_up",
            EventKind::PutDown => "put_down",
            EventKind::PointingStart => "pointing_start",
            EventKind::PointingEnd => "pointing_end",
            EventKind::SeenByOneEye => "seen_by_one_eye",
            EventKind::HumanAppeared => "human_appeared",
            EventKind::HumanLeft => "human_left",
            EventKind::LinkLost => "link_lost",
            EventKind::LinkRestored => "link_restored",
        }
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for EventKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        EventKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| format!("unknown event kind '{s}'"))
    }
}

/// Event identity: increasing in the order events are stored. On the wire `"ev-N"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, utoipa::ToSchema)]
#[schema(value_type = String, pattern = "^ev-[0-9]+$", example = "ev-42")]
pub struct EventId(pub u64);

impl fmt::Display for EventId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ev-{}", self.0)
    }
}

impl std::str::FromStr for EventId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        s.strip_prefix("ev-")
            .and_then(|n| n.parse().ok())
            .map(EventId)
            .ok_or_else(|| format!("'{s}' is not an event id of the form ev-N"))
    }
}

impl Serialize for EventId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for EventId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// What an event is about: a hand or an object, with the attributes a dialogue needs
/// to speak of it, as they were when the event happened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ThingRef {
    /// `hand-N`, `obj-N`, `human` or `eyes`; a seen_by_one_eye notice names a region not yet in the 3-D
    /// model `mono-<camera>-<track>`.
    pub id: String,
    /// `hand` or `object`.
    pub kind: ThingKind,
    /// Colour name (objects).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub color: Option<String>,
    /// Size class (objects).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub size: Option<String>,
    /// Shape guess (objects).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub shape: Option<String>,
    /// Position in the table frame, metres.
    pub position: [f64; 3],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ThingKind {
    Hand,
    Object,
    /// The human across the table (`human`), at their head.
    Human,
    /// The robot's eyes (`eyes`) across a split pipeline's link, at the head's neck.
    Eyes,
}

/// Why the detector fired: the measured quantities behind the event.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Evidence {
    /// Distance between subject and object, metres (touch, pointing).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub distance_m: Option<f64>,
    /// The threshold it was compared with, metres.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub threshold_m: Option<f64>,
    /// Subject's speed, metres a second (movement events).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub speed_m_s: Option<f64>,
    /// Vertical velocity, metres a second (moving up/down, pick up, put down).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub vz_m_s: Option<f64>,
    /// Ids of the primary events a composite one was built from.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub from_events: Vec<EventId>,
    /// For seen_by_one_eye: which eye saw it.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub camera: Option<String>,
    /// For seen_by_one_eye: the head pose (pan and tilt about the neck) that puts the
    /// thing on the middle eye's axis, where both eyes see it (seed 7).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub turn_head_to: Option<crate::head::HeadPose>,
    /// For link_restored: the capture time the memory did not see, seconds (its `t_s`
    /// minus the `link_lost`'s; percepts held up and delivered late leave it short).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gap_s: Option<f64>,
}

/// One event, as stored and as sent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Event {
    pub id: EventId,
    /// Capture time of the first frame in which the event's condition held, seconds
    /// since the session started.
    pub t_s: f64,
    /// The same instant, RFC 3339 (UTC).
    pub time: String,
    pub kind: EventKind,
    pub subject: ThingRef,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub object: Option<ThingRef>,
    pub evidence: Evidence,
    /// When the detector confirmed it (debouncing), seconds since the session started;
    /// `detected_s − t_s` is the detection delay.
    pub detected_s: f64,
}

impl Event {
    pub fn at(&self) -> SessionTime {
        SessionTime(self.t_s)
    }
}

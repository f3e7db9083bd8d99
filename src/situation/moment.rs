//! A *moment*: one snapshot of the grounded situation model (seed 2.4). Moments
//! build the history; event detectors read them; the API serves them as the scene.

use crate::frame::SessionTime;
use crate::situation::human::HumanState;
use crate::situation::shape::SolidMeasure;
use crate::units::{Meters, Rgb8, TablePoint};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Identity of an object in the 3-D model, stable across frames (object permanence).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, utoipa::ToSchema)]
#[schema(value_type = String, pattern = "^obj-[0-9]+$", example = "obj-3")]
pub struct ObjectId(pub u32);

/// Identity of a human hand in the model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, utoipa::ToSchema)]
#[schema(value_type = String, pattern = "^hand-[0-9]+$", example = "hand-1")]
pub struct HandId(pub u32);

macro_rules! prefixed_id {
    ($t:ident, $prefix:literal) => {
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, concat!($prefix, "{}"), self.0)
            }
        }
        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                s.strip_prefix($prefix)
                    .and_then(|n| n.parse().ok())
                    .map($t)
                    .ok_or_else(|| {
                        format!(concat!("'{}' is not an id of the form ", $prefix, "N"), s)
                    })
            }
        }
        impl Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}
prefixed_id!(ObjectId, "obj-");
prefixed_id!(HandId, "hand-");

/// Basic colour terms a dialogue uses, decided in a perceptual colour space.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ColourName {
    Red,
    Orange,
    Yellow,
    Green,
    Blue,
    Purple,
    Pink,
    Brown,
    White,
    Grey,
    Black,
}

impl ColourName {
    pub const ALL: [ColourName; 11] = [
        ColourName::Red,
        ColourName::Orange,
        ColourName::Yellow,
        ColourName::Green,
        ColourName::Blue,
        ColourName::Purple,
        ColourName::Pink,
        ColourName::Brown,
        ColourName::White,
        ColourName::Grey,
        ColourName::Black,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ColourName::Red => "red",
            ColourName::Orange => "orange",
            ColourName::Yellow => "yellow",
            ColourName::Green => "green",
            ColourName::Blue => "blue",
            ColourName::Purple => "purple",
            ColourName::Pink => "pink",
            ColourName::Brown => "brown",
            ColourName::White => "white",
            ColourName::Grey => "grey",
            ColourName::Black => "black",
        }
    }
}

/// Size relative to the other objects on the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SizeClass {
    Small,
    Medium,
    Large,
}

impl SizeClass {
    pub fn as_str(self) -> &'static str {
        match self {
            SizeClass::Small => "small",
            SizeClass::Medium => "medium",
            SizeClass::Large => "large",
        }
    }
}

/// An object's shape: from its voxel model once it has one (src/situation/shape),
/// before that a guess from its image outline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    Ball,
    Box,
    Cylinder,
    /// The voxel model fits none of the solids (src/situation/shape).
    Other,
    Unknown,
}

impl Shape {
    pub fn as_str(self) -> &'static str {
        match self {
            Shape::Ball => "ball",
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
            Shape::Other => "other",
            Shape::Unknown => "unknown",
        }
    }
}

/// How the model knows of an object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Presence {
    /// Seen by both eyes in the latest frames.
    Seen,
    /// Not seen now, but a hand is over where it was: kept, not gone (seed 7).
    Occluded,
    /// Described in words (`POST /v1/imagine`), never sensed.
    Imagined,
}

/// One object of the situation model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ObjectState {
    pub id: ObjectId,
    /// Centre of the object, table frame.
    pub position: TablePoint,
    /// Velocity, metres a second, table frame.
    pub velocity: [f64; 3],
    /// Radius of the sphere that stands for it (seed 2.1: ellipses become spherical blobs).
    pub radius: Meters,
    pub mean_colour: Rgb8,
    pub colour: ColourName,
    /// How sure the colour name is, 0..1 (low on a borderline hue).
    pub colour_confidence: f64,
    pub size: SizeClass,
    pub shape: Shape,
    /// From the object's voxel model: extent, volume, size, and how sure `shape` is.
    #[serde(flatten)]
    pub solid: SolidMeasure,
    pub presence: Presence,
    pub moving: bool,
    pub first_seen: SessionTime,
    pub last_seen: SessionTime,
}

impl ObjectState {
    /// Its size as the size words take it, metres: the voxel model's when it has one,
    /// else the width its outlines give (twice the radius).
    pub fn size_m(&self) -> f64 {
        self.solid.size_m.unwrap_or(2.0 * self.radius.0)
    }
}

/// One human hand of the situation model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HandState {
    pub id: HandId,
    /// The fingertip (the region endpoint, seed 4.3), table frame.
    pub tip: TablePoint,
    /// Unit vector from the wrist side towards the tip, table frame: the palm's axis,
    /// which contact and occlusion use.
    pub direction: [f64; 3],
    /// Unit vector along the extended finger towards the tip, table frame: the ray a
    /// pointing finger casts, which the pointing detector follows (`direction` when
    /// absent, as in moments stored before it was measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finger_direction: Option<[f64; 3]>,
    /// Pitch of the hand below the horizontal, radians (positive = pointing down).
    pub inclination: f64,
    /// Half the hand's width across its axis behind the finger (the palm's), metres,
    /// measured from its regions in both eyes; absent until measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub palm_half_width: Option<Meters>,
    pub velocity: [f64; 3],
    pub moving: bool,
    /// Objects the hand touches now.
    pub touching: Vec<ObjectId>,
    /// The object the hand points at now, if any.
    pub pointing_at: Option<ObjectId>,
    /// Capture time of the first frame the hand was seen (before any confirmation).
    #[serde(default)]
    pub first_seen: SessionTime,
    /// Capture time of the latest frame the hand was seen; older than the moment while
    /// the model holds an unseen hand.
    #[serde(default)]
    pub last_seen: SessionTime,
}

/// A snapshot of the situation model at one capture time.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Moment {
    pub t: SessionTime,
    pub objects: Vec<ObjectState>,
    pub hands: Vec<HandState>,
    /// The human across the table, once a face has been seen this session (present or
    /// not, head position, side of the table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub human: Option<HumanState>,
}

impl Moment {
    pub fn object(&self, id: ObjectId) -> Option<&ObjectState> {
        self.objects.iter().find(|o| o.id == id)
    }

    pub fn hand(&self, id: HandId) -> Option<&HandState> {
        self.hands.iter().find(|h| h.id == id)
    }

    /// The same moment with every time moved by `dt` seconds: a moment of an earlier
    /// session put on the clock of the current one.
    pub fn shifted(mut self, dt: f64) -> Self {
        if dt == 0.0 {
            return self;
        }
        let shift = |t: &mut SessionTime| t.0 += dt;
        shift(&mut self.t);
        for o in &mut self.objects {
            shift(&mut o.first_seen);
            shift(&mut o.last_seen);
        }
        for h in &mut self.hands {
            shift(&mut h.first_seen);
            shift(&mut h.last_seen);
        }
        self.human = self.human.map(|h| h.shifted(dt));
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_as_strings() {
        let id: ObjectId = "obj-7".parse().unwrap();
        assert_eq!(id, ObjectId(7));
        assert_eq!(serde_json::to_string(&id).unwrap(), "\"obj-7\"");
        assert_eq!(
            serde_json::from_str::<HandId>("\"hand-2\"").unwrap(),
            HandId(2)
        );
        assert!("obj7".parse::<ObjectId>().is_err());
    }
}

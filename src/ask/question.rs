//! What a question means, as types: the typed query a dialogue system may send as
//! JSON (`POST /v1/query`) and that English is parsed into (`POST /v1/ask`). A query
//! says what is asked ([`Asked`]), about which happening ([`EventPattern`]: who did
//! what to which object) and which objects ([`ReferentDescription`]: colour, size,
//! shape, relation, superlative, history and ordinal, pronoun), over which time
//! ([`TimeSpec`]: now, a moment in the past, before or after a happening, a span).
//!
//! Left and right: the robot sits at −y and the human at +y, facing each other, so
//! their lefts are opposite. A bare "left" is the human's (the speaker's) left, as is
//! "my left"; "your left" is the robot's. The robot answers in the same frame
//! ("on your left"), and every reply says so in its `understood` value.

use crate::memory::event::EventKind;
use crate::situation::moment::{ColourName, Shape, SizeClass};
use serde::{Deserialize, Serialize};
use std::fmt;
use utoipa::ToSchema;

/// The sentence explaining the left/right convention, carried in every reply.
pub const LEFT_RIGHT_CONVENTION: &str = "left and right are as you (the human, across the table from me) see \
     the table, unless you say 'your left': your left is my right";

/// Whose left and right a side word means.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Viewer {
    /// The human, at +y facing the robot: their left is table +x.
    Human,
    /// The robot, at −y facing the human: its left is table −x.
    Robot,
}

/// Left or right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// Left.
    Left,
    /// Right.
    Right,
}

/// A side as seen by one viewer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LateralSide {
    /// Left or right.
    pub side: Side,
    /// Whose (default: the human's).
    #[serde(default = "human")]
    pub viewer: Viewer,
}

fn human() -> Viewer {
    Viewer::Human
}

impl LateralSide {
    /// +1 when this side is towards table +x, −1 towards −x.
    pub fn table_x_sign(self) -> f64 {
        match (self.side, self.viewer) {
            (Side::Left, Viewer::Human) | (Side::Right, Viewer::Robot) => 1.0,
            (Side::Right, Viewer::Human) | (Side::Left, Viewer::Robot) => -1.0,
        }
    }

    /// "your left", "my right": the robot speaks, so the human's side is "your".
    pub fn words(self) -> String {
        let side = match self.side {
            Side::Left => "left",
            Side::Right => "right",
        };
        match self.viewer {
            Viewer::Human => format!("your {side}"),
            Viewer::Robot => format!("my {side}"),
        }
    }
}

/// What "nearest to …" measures from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Landmark {
    /// The human's side of the table (+y): "nearest to me".
    Human,
    /// The robot's side of the table (−y): "closest to you".
    Robot,
    /// The human's fingertip: "nearest my hand".
    Hand,
}

/// A spatial relation to something else. Asked for one object it picks the best
/// fit; asked for a set ("what is on my left") it filters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Relation {
    /// On that side of the anchor (one: the nearest such).
    SideOf {
        /// Which side.
        side: LateralSide,
        /// The object it is beside.
        #[schema(no_recursion)]
        anchor: Box<ReferentDescription>,
    },
    /// Near the anchor ("next to", "beside"; one: the nearest to it).
    Near {
        /// The object it is next to.
        #[schema(no_recursion)]
        anchor: Box<ReferentDescription>,
    },
    /// On that side of the table ("on my left"; one: the outermost there).
    OnSide {
        /// Which side.
        side: LateralSide,
    },
    /// In front of the anchor or behind it, as the human sees the table (one: the
    /// nearest such).
    DepthOf {
        /// In front or behind.
        depth: Depth,
        /// The object it is in front of or behind.
        #[schema(no_recursion)]
        anchor: Box<ReferentDescription>,
    },
}

/// In front of or behind, as the human sees the table: "in front of the red one" is
/// between it and the human (towards +y), "behind" it is beyond it (towards −y).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Depth {
    /// Nearer the human.
    InFront,
    /// Farther from the human.
    Behind,
}

impl Depth {
    /// +1 when this is towards table +y (the human), −1 towards −y (the robot).
    pub fn table_y_sign(self) -> f64 {
        match self {
            Depth::InFront => 1.0,
            Depth::Behind => -1.0,
        }
    }
}

/// A superlative: the one object that is most so.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Superlative {
    /// The biggest.
    Largest,
    /// The smallest.
    Smallest,
    /// The nearest to a landmark.
    Nearest {
        /// What distance is measured from.
        landmark: Landmark,
    },
    /// The farthest from a landmark.
    Farthest {
        /// What distance is measured from.
        landmark: Landmark,
    },
    /// The farthest towards a side ("the leftmost").
    Outermost {
        /// Which side.
        side: LateralSide,
    },
}

/// Something the hand (or an object) does, as questions name it.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// touch / tap / poke.
    Touch,
    /// pick up / lift / grab / take / raise.
    PickUp,
    /// put down / set down / place / drop / put back.
    PutDown,
    /// point at / show / indicate.
    PointAt,
    /// move / push / slide: an object picked up, or set moving.
    Move,
    /// hold / carry: from a pick-up to the put-down.
    Hold,
    /// start moving.
    StartMoving,
    /// stop moving.
    StopMoving,
    /// appear.
    Appear,
    /// disappear.
    Disappear,
}

/// Whether an event's object (the second thing) or its subject is what an action is
/// done to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The event's object: a touch's, a pick-up's.
    Object,
    /// The event's subject: an object that appeared, or started moving.
    Subject,
}

impl Action {
    /// The events that record the action (its start, for an action that lasts), with
    /// the role of the thing it is done to.
    pub fn events(self) -> &'static [(EventKind, Role)] {
        match self {
            Action::Touch => &[(EventKind::TouchStart, Role::Object)],
            Action::PickUp | Action::Hold => &[(EventKind::PickUp, Role::Object)],
            Action::PutDown => &[(EventKind::PutDown, Role::Object)],
            Action::PointAt => &[(EventKind::PointingStart, Role::Object)],
            Action::Move => &[
                (EventKind::PickUp, Role::Object),
                (EventKind::StartedMoving, Role::Subject),
            ],
            Action::StartMoving => &[(EventKind::StartedMoving, Role::Subject)],
            Action::StopMoving => &[(EventKind::StoppedMoving, Role::Subject)],
            Action::Appear => &[(EventKind::Appeared, Role::Subject)],
            Action::Disappear => &[(EventKind::Disappeared, Role::Subject)],
        }
    }

    /// The event kinds of [`Self::events`].
    pub fn event_kinds(self) -> Vec<EventKind> {
        self.events().iter().map(|(k, _)| *k).collect()
    }

    /// The event that ends an occurrence begun by `start`, for durations.
    pub fn end_of(start: EventKind) -> Option<EventKind> {
        match start {
            EventKind::TouchStart => Some(EventKind::TouchEnd),
            EventKind::PickUp => Some(EventKind::PutDown),
            EventKind::PointingStart => Some(EventKind::PointingEnd),
            EventKind::StartedMoving => Some(EventKind::StoppedMoving),
            _ => None,
        }
    }

    /// Whether it lasts, with an event that ends it (a touch, a hold, a pointing).
    pub fn lasts(self) -> bool {
        self.events()
            .iter()
            .all(|(kind, _)| Action::end_of(*kind).is_some())
    }

    /// Whether the hand does it to an object (and so a question can name one).
    pub fn takes_object(self) -> bool {
        matches!(
            self,
            Action::Touch
                | Action::PickUp
                | Action::PutDown
                | Action::PointAt
                | Action::Move
                | Action::Hold
        )
    }

    /// The past tense, for replies ("picked up").
    pub fn past(self) -> &'static str {
        match self {
            Action::Touch => "touched",
            Action::PickUp => "picked up",
            Action::PutDown => "put down",
            Action::PointAt => "pointed at",
            Action::Move => "moved",
            Action::Hold => "held",
            Action::StartMoving => "started moving",
            Action::StopMoving => "stopped moving",
            Action::Appear => "appeared",
            Action::Disappear => "disappeared",
        }
    }

    /// The action an event records, if it is one a question can name.
    pub fn of_event(kind: EventKind) -> Option<Action> {
        [
            Action::Touch,
            Action::PickUp,
            Action::PutDown,
            Action::PointAt,
            Action::StartMoving,
            Action::StopMoving,
            Action::Appear,
            Action::Disappear,
        ]
        .into_iter()
        .find(|a| a.events().first().is_some_and(|(k, _)| *k == kind))
    }
}

/// Which of several past occurrences, in time order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Which {
    /// The most recent ("the one I touched last", and the default).
    #[default]
    Last,
    /// The earliest ("the one I touched first").
    First,
    /// The n-th, counting from 1 ("the one I touched second").
    Nth(u32),
}

/// Before or after.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Sequence {
    /// Just before.
    Before,
    /// Just after.
    After,
}

/// "before the red one": just before (or after) the same action on another object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HistoryAnchor {
    /// Before or after.
    pub sequence: Sequence,
    /// The object of the anchoring action.
    #[schema(no_recursion)]
    pub object: Box<ReferentDescription>,
}

/// "the one I touched last": an object picked by the hand's history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct History {
    /// What the hand did to it.
    pub action: Action,
    /// Which occurrence (default: the last).
    #[serde(default)]
    pub which: Which,
    /// Just before / after the same action on another object.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub anchor: Option<HistoryAnchor>,
}

/// A description of objects, as the question gave it. Empty fields do not restrict.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReferentDescription {
    /// Colour word.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub colour: Option<ColourName>,
    /// Size word.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub size: Option<SizeClass>,
    /// Shape noun.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub shape: Option<Shape>,
    /// Spatial relation.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub relation: Option<Relation>,
    /// "the biggest", "the leftmost", "the nearest to me".
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub superlative: Option<Superlative>,
    /// "the one I touched first": history and ordinal.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub history: Option<History>,
    /// "it", "that one": the object the conversation last spoke of.
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub pronoun: bool,
    /// "anything else", "the other one": not these.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    #[schema(no_recursion)]
    pub except: Option<Box<ReferentDescription>>,
}

impl ReferentDescription {
    /// The referent "it".
    pub fn it() -> Self {
        Self {
            pronoun: true,
            ..Self::default()
        }
    }

    /// Whether the description names colour, size or shape.
    pub fn has_attributes(&self) -> bool {
        self.colour.is_some() || self.size.is_some() || self.shape.is_some()
    }

    /// Whether the description restricts at all ("anything" does not).
    pub fn is_any(&self) -> bool {
        !(self.has_attributes()
            || self.relation.is_some()
            || self.superlative.is_some()
            || self.history.is_some()
            || self.pronoun
            || self.except.is_some())
    }

    /// "small red ball", "red one", "one": the attribute words and the noun.
    pub fn attribute_words(&self) -> String {
        let mut words: Vec<&str> = Vec::new();
        if let Some(size) = self.size {
            words.push(size_word(size));
        }
        if let Some(colour) = self.colour {
            words.push(colour.as_str());
        }
        words.push(self.shape.map_or("one", shape_noun));
        words.join(" ")
    }
}

/// The word a speaker uses for a size class, in the robot's replies.
pub fn size_word(size: SizeClass) -> &'static str {
    match size {
        SizeClass::Small => "small",
        SizeClass::Medium => "medium-sized",
        SizeClass::Large => "big",
    }
}

/// The noun for a shape, in the robot's replies ("object" when the shape is unknown).
pub fn shape_noun(shape: Shape) -> &'static str {
    match shape {
        Shape::Ball => "ball",
        Shape::Box => "box",
        Shape::Cylinder => "cylinder",
        Shape::Other | Shape::Unknown => "object",
    }
}

fn landmark_words(landmark: Landmark) -> &'static str {
    match landmark {
        Landmark::Human => "you",
        Landmark::Robot => "me",
        Landmark::Hand => "your hand",
    }
}

impl fmt::Display for ReferentDescription {
    /// The description in the robot's words ("the biggest red ball you touched
    /// first"), for the `understood` value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.pronoun && !self.has_attributes() {
            return f.write_str("it");
        }
        f.write_str("the ")?;
        match self.superlative {
            Some(Superlative::Largest) => f.write_str("biggest ")?,
            Some(Superlative::Smallest) => f.write_str("smallest ")?,
            _ => {}
        }
        f.write_str(&self.attribute_words())?;
        match self.superlative {
            Some(Superlative::Nearest { landmark }) => {
                write!(f, " nearest to {}", landmark_words(landmark))?
            }
            Some(Superlative::Farthest { landmark }) => {
                write!(f, " farthest from {}", landmark_words(landmark))?
            }
            Some(Superlative::Outermost { side }) => write!(f, " farthest to {}", side.words())?,
            _ => {}
        }
        match &self.relation {
            Some(Relation::SideOf { side, anchor }) => {
                write!(f, " to {} of {anchor}", side.words())?
            }
            Some(Relation::Near { anchor }) => write!(f, " next to {anchor}")?,
            Some(Relation::OnSide { side }) => write!(f, " on {}", side.words())?,
            Some(Relation::DepthOf { depth, anchor }) => match depth {
                Depth::InFront => write!(f, " in front of {anchor}")?,
                Depth::Behind => write!(f, " behind {anchor}")?,
            },
            None => {}
        }
        if let Some(history) = &self.history {
            write!(f, " you {}", history.action.past())?;
            match (&history.anchor, history.which) {
                (Some(anchor), _) => {
                    let word = match anchor.sequence {
                        Sequence::Before => "before",
                        Sequence::After => "after",
                    };
                    write!(f, " {word} {}", anchor.object)?
                }
                (None, Which::Last) => f.write_str(" last")?,
                (None, Which::First) => f.write_str(" first")?,
                (None, Which::Nth(n)) => write!(f, " {}", ordinal_word(n))?,
            }
        }
        if let Some(except) = &self.except {
            write!(f, " other than {except}")?;
        }
        Ok(())
    }
}

/// "bigger", "closer to you", "farther to your left": a comparison's measure in the
/// robot's words.
pub fn comparative_words(more: Superlative) -> String {
    match more {
        Superlative::Largest => "bigger".to_owned(),
        Superlative::Smallest => "smaller".to_owned(),
        Superlative::Nearest { landmark } => format!("closer to {}", landmark_words(landmark)),
        Superlative::Farthest { landmark } => {
            format!("farther from {}", landmark_words(landmark))
        }
        Superlative::Outermost { side } => format!("farther to {}", side.words()),
    }
}

/// "second", "third", … for replies.
pub fn ordinal_word(n: u32) -> String {
    match n {
        1 => "first".to_owned(),
        2 => "second".to_owned(),
        3 => "third".to_owned(),
        4 => "fourth".to_owned(),
        5 => "fifth".to_owned(),
        n => format!("{n}th"),
    }
}

/// Who acts in a happening.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Actor {
    /// The human's hand ("I", "my hand").
    #[default]
    Hand,
    /// Anyone or anything ("has the red box been moved").
    Anyone,
    /// An object ("when did the blue one appear").
    Object(ReferentDescription),
}

/// A happening: who did what, to which object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EventPattern {
    /// Who acted (default: the hand).
    #[serde(default)]
    pub actor: Actor,
    /// What was done.
    pub action: Action,
    /// To which object (absent: any).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub target: Option<ReferentDescription>,
    /// Its start or its end, for a happening that lasts ("when did I stop touching").
    #[serde(default, skip_serializing_if = "Phase::is_start")]
    pub phase: Phase,
    /// Which one of its occurrences, in time order ("when did I first touch it", "the
    /// second time I picked it up"); absent: any (and for a time, the latest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occurrence: Option<Which>,
}

/// Which end of a lasting happening is meant: "when did I touch" and "when did I
/// start touching" ask for its start, "when did I stop touching" for its end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The event that begins it (a touch's `touch_start`).
    #[default]
    Start,
    /// The event that ends it (a touch's `touch_end`, a hold's `put_down`).
    End,
}

impl Phase {
    /// Whether this is the default, the start.
    pub fn is_start(&self) -> bool {
        *self == Phase::Start
    }
}

impl EventPattern {
    /// The events that record this happening's phase, with the role of the thing it
    /// is done to.
    pub fn events(&self) -> Vec<(EventKind, Role)> {
        self.action
            .events()
            .iter()
            .filter_map(|(kind, role)| match self.phase {
                Phase::Start => Some((*kind, *role)),
                Phase::End => Action::end_of(*kind).map(|end| (end, *role)),
            })
            .collect()
    }

    /// The event kinds of [`Self::events`].
    pub fn event_kinds(&self) -> Vec<EventKind> {
        self.events().iter().map(|(k, _)| *k).collect()
    }

    /// The past tense of its phase, for replies ("touched", "stopped touching").
    pub fn past(&self) -> String {
        match self.phase {
            Phase::Start => self.action.past().to_owned(),
            Phase::End => format!("stopped {}", super::speech::gerund(self.action)),
        }
    }
}

/// When a question looks.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TimeSpec {
    /// The natural time of the question: now for "where is", "am I holding"; the
    /// whole memory for "did I", "when did".
    #[default]
    Default,
    /// The present moment.
    Now,
    /// The start of the memory ("at the start").
    Start,
    /// A moment this many seconds before now ("ten seconds ago").
    Ago {
        /// Seconds before now.
        seconds: f64,
    },
    /// The last this many seconds ("in the last minute", "recently").
    Within {
        /// Seconds before now.
        seconds: f64,
    },
    /// Just before a happening ("before I picked up the red one").
    Before {
        /// The happening (its latest occurrence).
        #[schema(no_recursion)]
        event: Box<EventPattern>,
    },
    /// Just after a happening ("after I touched the green one").
    After {
        /// The happening (its latest occurrence).
        #[schema(no_recursion)]
        event: Box<EventPattern>,
    },
}

/// What is asked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Asked {
    /// Yes or no: did a happening occur, does a state hold, is there such an object.
    YesNo,
    /// Which object: identified by the referent, or the objects of a happening.
    Which,
    /// When a happening was.
    When,
    /// Where an object is or was (or where a happening left it).
    Where,
    /// How long a happening lasted.
    HowLong,
    /// How many objects (or occurrences).
    HowMany,
    /// An attribute of an object: colour, shape or size.
    Attribute,
    /// What happened: the hand's steps, or what happened to an object.
    WhatHappened,
    /// What the hand is doing now.
    Doing,
    /// What is on the table (optionally: only what fits the referent).
    Scene,
}

/// The attribute an attribute question asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Attribute {
    /// Its colour name.
    Colour,
    /// Its shape.
    Shape,
    /// Its size class.
    Size,
}

/// What a count counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CountOf {
    /// Objects ("how many red things", "how many did I touch").
    #[default]
    Objects,
    /// Occurrences of a happening ("how often did I touch it").
    Times,
}

/// A question as a typed query: what is asked, about which happening and objects,
/// over which time. `POST /v1/query` takes it as JSON; `POST /v1/ask` parses English
/// into it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Query {
    /// What is asked.
    pub ask: Asked,
    /// The happening asked about (did, when, how long, which did I …).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub event: Option<EventPattern>,
    /// The objects asked about (where, which, what colour, how many, is there).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub referent: Option<ReferentDescription>,
    /// For `attribute`: which one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub attribute: Option<Attribute>,
    /// For `how_many`: objects or occurrences.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub count: Option<CountOf>,
    /// For a `yes_no` about an object: what to check it against ("is the ball red",
    /// "is it on my left", "is the red one the biggest").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub predicate: Option<ReferentDescription>,
    /// For a `yes_no` about an object: whether it is more so than another ("is the
    /// red one bigger than the blue one", "is it closer to me than the ball").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub compare: Option<Comparison>,
    /// For `which` and `how_many` about a happening: the objects it did *not* happen
    /// to ("which ones haven't I touched").
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub negated: bool,
    /// When.
    #[serde(default, skip_serializing_if = "TimeSpec::is_default")]
    pub time: TimeSpec,
}

/// "bigger than the blue one": the measure (as the superlative that would pick the
/// winner) and the object compared with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// More so in this sense: `largest` for "bigger", `nearest` for "closer to me", …
    pub more: Superlative,
    /// The other object.
    pub than: ReferentDescription,
}

impl TimeSpec {
    fn is_default(&self) -> bool {
        *self == TimeSpec::Default
    }
}

impl Query {
    /// A query asking `ask`, with nothing else said.
    pub fn new(ask: Asked) -> Self {
        Self {
            ask,
            event: None,
            referent: None,
            attribute: None,
            count: None,
            predicate: None,
            compare: None,
            negated: false,
            time: TimeSpec::Default,
        }
    }

    /// With the happening.
    pub fn event(mut self, event: EventPattern) -> Self {
        self.event = Some(event);
        self
    }

    /// With the referent.
    pub fn referent(mut self, referent: ReferentDescription) -> Self {
        self.referent = Some(referent);
        self
    }

    /// With the time.
    pub fn at(mut self, time: TimeSpec) -> Self {
        self.time = time;
        self
    }
}

/// What a conditional command asks the robot to do: the words, and the objects they name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CommandWords {
    /// The command as said ("give me the red one").
    pub words: String,
    /// The objects it names.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<ReferentDescription>,
}

/// "When I touch the blue one, give me the red one": a happening to wait for and what
/// to do then.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TriggerRequest {
    /// What to wait for.
    pub when: EventPattern,
    /// What to do.
    pub then: CommandWords,
    /// Fire every time ("whenever"), not only once.
    #[serde(default)]
    pub repeat: bool,
}

/// A question that only makes sense after another ("and the yellow one?", "when?",
/// "how long for?"): what it changes of the conversation's previous question.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FollowUp {
    /// The new question kind ("when?", "where to?"), if it asks a different one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ask: Option<Asked>,
    /// For a new `how_many`: objects or occurrences ("how many times?").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub count: Option<CountOf>,
    /// The object it asks about instead ("and the yellow one?").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub referent: Option<ReferentDescription>,
    /// Whether words marked it as a follow-up ("and", "what about", "same for"): a
    /// bare "the red one?" is one only when it answers a clarifying question.
    #[serde(default)]
    pub marked: bool,
    /// "where to?": the place the happening left its object, not where it began.
    #[serde(default)]
    pub destination: bool,
}

/// What a sentence was understood as: a question, a follow-up to the previous one, or
/// a conditional command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Utterance {
    /// A question.
    Question(Query),
    /// A follow-up, to be read against the conversation's previous question.
    FollowUp(FollowUp),
    /// A conditional command.
    Trigger(TriggerRequest),
}

//! What a question means, as types: the actions, referents (colour, size, shape,
//! relation, history) and the kinds of question, independent of the words that said it.
//!
//! Left and right: the robot sits at −y and the human at +y, facing each other, so
//! their lefts are opposite. A bare "left" is the human's (the speaker's) left, as is
//! "my left"; "your left" is the robot's. The robot answers in the same frame
//! ("on your left"), and every reply says so in its `understood` value.

use super::lexicon;
use crate::memory::event::EventKind;
use crate::situation::moment::{ColourName, Shape, SizeClass};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The sentence explaining the left/right convention, carried in every reply.
pub const LEFT_RIGHT_CONVENTION: &str =
    "left and right are as you (the human) see the table, unless you say 'your left'";

/// Whose left and right a side word means.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Viewer {
    /// The human, at +y facing the robot: their left is table +x.
    Human,
    /// The robot, at −y facing the human: its left is table −x.
    Robot,
}

/// Left or right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// Left.
    Left,
    /// Right.
    Right,
}

/// A side as seen by one viewer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LateralSide {
    /// Left or right.
    pub side: Side,
    /// Whose.
    pub viewer: Viewer,
}

impl LateralSide {
    /// +1 when this side is towards table +x, −1 towards −x.
    pub fn table_x_sign(self) -> f64 {
        match (self.side, self.viewer) {
            (Side::Left, Viewer::Human) | (Side::Right, Viewer::Robot) => 1.0,
            (Side::Right, Viewer::Human) | (Side::Left, Viewer::Robot) => -1.0,
        }
    }

    fn words(self) -> String {
        let side = match self.side {
            Side::Left => "left",
            Side::Right => "right",
        };
        // The robot speaks: the human's side is "your", its own is "my".
        match self.viewer {
            Viewer::Human => format!("your {side}"),
            Viewer::Robot => format!("my {side}"),
        }
    }
}

/// What "nearest to …" measures from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Landmark {
    /// The human's side of the table (+y): "nearest to me".
    Human,
    /// The robot's side of the table (−y): "closest to you".
    Robot,
    /// The human's fingertip: "nearest my hand".
    Hand,
}

/// A spatial relation that picks one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Relation {
    /// The nearest object on that side of the anchor.
    SideOf {
        /// Which side.
        side: LateralSide,
        /// The object it is beside.
        anchor: Box<ReferentDescription>,
    },
    /// The object nearest the anchor ("next to", "beside").
    Near {
        /// The object it is next to.
        anchor: Box<ReferentDescription>,
    },
    /// The object nearest a landmark.
    Nearest {
        /// What distance is measured from.
        landmark: Landmark,
    },
    /// The object farthest towards a side ("the one on the left").
    Outermost {
        /// Which side.
        side: LateralSide,
    },
}

/// Something the hand (or an object) does, as the questions name it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// touch / touched / touching.
    Touch,
    /// pick up / lift / grab.
    PickUp,
    /// put down / set down / drop.
    PutDown,
    /// point at / to.
    PointAt,
    /// start moving.
    StartMoving,
    /// stop moving.
    StopMoving,
    /// appear.
    Appear,
    /// disappear.
    Disappear,
}

impl Action {
    /// The event that records this action.
    pub fn event_kind(self) -> EventKind {
        match self {
            Action::Touch => EventKind::TouchStart,
            Action::PickUp => EventKind::PickUp,
            Action::PutDown => EventKind::PutDown,
            Action::PointAt => EventKind::PointingStart,
            Action::StartMoving => EventKind::StartedMoving,
            Action::StopMoving => EventKind::StoppedMoving,
            Action::Appear => EventKind::Appeared,
            Action::Disappear => EventKind::Disappeared,
        }
    }

    /// Whether the action is done to an object (and so can name one).
    pub fn takes_object(self) -> bool {
        matches!(
            self,
            Action::Touch | Action::PickUp | Action::PutDown | Action::PointAt
        )
    }

    /// The past tense, for replies ("picked up").
    pub fn past(self) -> &'static str {
        match self {
            Action::Touch => "touched",
            Action::PickUp => "picked up",
            Action::PutDown => "put down",
            Action::PointAt => "pointed at",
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
        .find(|a| a.event_kind() == kind)
    }
}

/// Which of several past occurrences.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Which {
    /// The most recent ("the one I touched last", and the default).
    #[default]
    Last,
    /// The earliest ("the one I touched first").
    First,
}

/// Before or after.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sequence {
    /// Just before.
    Before,
    /// Just after.
    After,
}

/// "before the red one": a time relative to the hand's (latest) action on an object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeAnchor {
    /// Before or after.
    pub sequence: Sequence,
    /// The object of the anchoring action.
    pub referent: Box<ReferentDescription>,
}

/// "the one I touched last": an object picked by the hand's history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct History {
    /// What the hand did to it.
    pub action: Action,
    /// Which occurrence, when there is no anchor.
    pub which: Which,
    /// Just before / after the same action on another object.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub anchor: Option<TimeAnchor>,
}

/// A description of one object, as the question gave it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    /// History clause.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub history: Option<History>,
}

impl ReferentDescription {
    /// Whether the description names colour, size or shape.
    pub fn has_attributes(&self) -> bool {
        self.colour.is_some() || self.size.is_some() || self.shape.is_some()
    }

    /// "small red ball", "red one", "one": the attribute words and the noun.
    fn attribute_words(&self) -> String {
        let mut words: Vec<&str> = Vec::new();
        if let Some(size) = self.size {
            words.push(lexicon::size_word(size));
        }
        if let Some(colour) = self.colour {
            words.push(colour.as_str());
        }
        words.push(self.shape.map_or("one", lexicon::shape_noun));
        words.join(" ")
    }
}

impl fmt::Display for ReferentDescription {
    /// The description in the robot's words ("the small red ball to your left of
    /// the green one"), for the `understood` value.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the {}", self.attribute_words())?;
        match &self.relation {
            Some(Relation::SideOf { side, anchor }) => {
                write!(f, " to {} of {anchor}", side.words())?
            }
            Some(Relation::Near { anchor }) => write!(f, " next to {anchor}")?,
            Some(Relation::Nearest { landmark }) => f.write_str(match landmark {
                Landmark::Human => " nearest to you",
                Landmark::Robot => " nearest to me",
                Landmark::Hand => " nearest to your hand",
            })?,
            Some(Relation::Outermost { side }) => write!(f, " farthest to {}", side.words())?,
            None => {}
        }
        if let Some(history) = &self.history {
            write!(f, " you {}", history.action.past())?;
            match &history.anchor {
                Some(anchor) => {
                    write!(f, " {} {}", sequence_word(anchor.sequence), anchor.referent)?
                }
                None => f.write_str(match history.which {
                    Which::Last => " last",
                    Which::First => " first",
                })?,
            }
        }
        Ok(())
    }
}

/// "before" / "after".
pub fn sequence_word(sequence: Sequence) -> &'static str {
    match sequence {
        Sequence::Before => "before",
        Sequence::After => "after",
    }
}

/// Who a question is about.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Actor {
    /// The human's hand ("I", "my hand").
    Hand,
    /// An object.
    Object(ReferentDescription),
}

/// A parsed question.
#[derive(Clone, Debug, PartialEq)]
pub enum Question {
    /// "when did my hand touch the green one", "when did the blue one appear".
    When {
        /// Who acted.
        actor: Actor,
        /// What they did.
        action: Action,
        /// To which object, if the action takes one and the question named it.
        target: Option<ReferentDescription>,
    },
    /// "what did I pick up", "what did I touch after the green one".
    WhatDid {
        /// What the hand did.
        action: Action,
        /// Just before / after the same action on another object.
        anchor: Option<TimeAnchor>,
    },
    /// "what did I do": the hand's actions in order, as steps to imitate.
    WhatDidIDo,
    /// "where is the red one".
    Where {
        /// The object asked about.
        target: ReferentDescription,
    },
    /// "what is my hand touching".
    WhatTouching,
    /// "what am I pointing at".
    WhatPointing,
    /// "is my hand moving", "is the red one moving".
    IsMoving {
        /// Whose motion.
        actor: Actor,
    },
    /// "how many objects are there", "how many red balls do you see".
    HowMany {
        /// Which objects to count (an empty description counts all).
        filter: ReferentDescription,
    },
    /// "what do you see", "what is on the table".
    WhatDoYouSee,
}

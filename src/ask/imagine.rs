//! Imagined objects (`POST /v1/imagine {"description": "a small red ball at the left"}`):
//! a description in words, parsed with the question grammar's noun phrases and
//! places, into what the situation model needs to add an object it has not sensed.

use super::grammar::{GrammarError, ParseError, Parser, Phrase};
use super::lexicon::LexiconError;
use super::memory::{Memory, MemoryError};
use super::question::{Action, Landmark, LateralSide, Relation, Side, Superlative, Viewer};
use super::referent::{Resolution, Resolver};
use super::speech;
use crate::situation::moment::{ColourName, Shape, SizeClass};
use crate::units::{Meters, Rgb8, TablePoint};
use serde::{Deserialize, Serialize};

/// Radius given to an imagined small object, metres.
pub const SMALL_RADIUS_M: f64 = 0.02;
/// Radius given to an imagined object of no stated size, metres.
pub const MEDIUM_RADIUS_M: f64 = 0.03;
/// Radius given to an imagined big object, metres.
pub const LARGE_RADIUS_M: f64 = 0.045;
/// How far to the side "at the left" puts an object, table x in metres.
pub const SIDE_OFFSET_M: f64 = 0.15;
/// Table y of the middle of the working area (|x| ≤ 0.25, −0.15 ≤ y ≤ 0.25), metres.
pub const MIDDLE_Y_M: f64 = 0.05;
/// Table y of "near me" (the human, at +y), metres.
pub const NEAR_HUMAN_PLACE_Y_M: f64 = 0.18;
/// Table y of "near you" (the robot, at −y), metres.
pub const NEAR_ROBOT_PLACE_Y_M: f64 = -0.08;
/// Distance from an anchor object for "left of the green one", "next to …", metres.
pub const BESIDE_OFFSET_M: f64 = 0.10;

/// Why a description could not become an imagined object.
#[derive(Debug, thiserror::Error)]
pub enum ImagineError {
    /// The words were not understood (the API maps it to 422).
    #[error(transparent)]
    NotUnderstood(#[from] Box<ParseError>),
    /// The place names an object that is not there, or not only one ("next to the
    /// green one" with two green objects); the sentence says which.
    #[error("cannot place \"{description}\": {problem}")]
    Anchor {
        /// The description as given.
        description: String,
        /// What went wrong with the anchor object, for speech.
        problem: String,
    },
    /// The memory could not be read.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The lexicon file is broken (a build defect).
    #[error(transparent)]
    Lexicon(&'static LexiconError),
}

impl From<GrammarError> for ImagineError {
    fn from(e: GrammarError) -> Self {
        match e {
            GrammarError::NotUnderstood(p) => ImagineError::NotUnderstood(p),
            GrammarError::Lexicon(l) => ImagineError::Lexicon(l),
        }
    }
}

/// Where on the table the words put the object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Placement {
    /// No place given: the middle of the working area.
    Unspecified,
    /// A rough region of the table.
    Region {
        /// "at the left" (as the human sees it) / "at the right"; none for the middle.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        lateral: Option<LateralSide>,
        /// Towards the human or the robot; none for the middle.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        towards: Option<Viewer>,
    },
    /// Beside an object of the model.
    Relative {
        /// The relation to it.
        relation: Relation,
        /// The anchor object's id.
        anchor: String,
    },
}

/// What the situation model's `imagine(...)` needs: the object's attributes and a
/// place on the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImaginedObject {
    /// The colour named, if any.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub colour: Option<ColourName>,
    /// A typical sRGB colour for the name, for drawing and for colour matching.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_colour: Option<Rgb8>,
    /// The size named (medium when none).
    pub size: SizeClass,
    /// The shape named (unknown when none).
    pub shape: Shape,
    /// A radius for the size class.
    pub radius: Meters,
    /// Centre of the object resting on the table, table frame.
    pub position: TablePoint,
    /// How the place was given.
    pub placement: Placement,
    /// The object in words, for the reply ("a small red ball on your left").
    pub words: String,
}

/// A typical sRGB colour for each colour name.
pub fn prototype_colour(colour: ColourName) -> Rgb8 {
    match colour {
        ColourName::Red => Rgb8::new(0xd6, 0x28, 0x28),
        ColourName::Orange => Rgb8::new(0xf2, 0x8c, 0x28),
        ColourName::Yellow => Rgb8::new(0xf2, 0xd0, 0x2b),
        ColourName::Green => Rgb8::new(0x2e, 0x9e, 0x4a),
        ColourName::Blue => Rgb8::new(0x2a, 0x5b, 0xd7),
        ColourName::Purple => Rgb8::new(0x7b, 0x3f, 0xa0),
        ColourName::Pink => Rgb8::new(0xe8, 0x7e, 0xa1),
        ColourName::Brown => Rgb8::new(0x8b, 0x5a, 0x2b),
        ColourName::White => Rgb8::new(0xf0, 0xf0, 0xf0),
        ColourName::Grey => Rgb8::new(0x80, 0x80, 0x80),
        ColourName::Black => Rgb8::new(0x20, 0x20, 0x20),
    }
}

/// The radius an imagined object of a size class gets.
pub fn radius_of(size: SizeClass) -> Meters {
    Meters(match size {
        SizeClass::Small => SMALL_RADIUS_M,
        SizeClass::Medium => MEDIUM_RADIUS_M,
        SizeClass::Large => LARGE_RADIUS_M,
    })
}

/// Parses "a small red ball at the left", "a big blue box next to the green one",
/// "imagine a yellow cylinder in the middle near you". Places relative to objects
/// are resolved against the memory's present moment.
pub fn parse_imagined(
    description: &str,
    memory: &dyn Memory,
) -> Result<ImaginedObject, ImagineError> {
    let mut parser = Parser::new(description)?;
    let words = parser
        .parse_imagined()
        .map_err(|p| Box::new(parser.error(p)))?;
    let ImaginedWords { noun, place } = words;
    let size = noun.size.unwrap_or(SizeClass::Medium);
    let shape = noun.shape.unwrap_or(Shape::Unknown);
    let radius = radius_of(size);
    let (position, placement) = match place {
        PlaceWords::Region { lateral, towards } => {
            let x = lateral.map_or(0.0, |side| side.table_x_sign() * SIDE_OFFSET_M);
            let y = match towards {
                Some(Viewer::Human) => NEAR_HUMAN_PLACE_Y_M,
                Some(Viewer::Robot) => NEAR_ROBOT_PLACE_Y_M,
                None => MIDDLE_Y_M,
            };
            let placement = if lateral.is_none() && towards.is_none() {
                Placement::Unspecified
            } else {
                Placement::Region { lateral, towards }
            };
            (TablePoint::new(x, y, radius.0), placement)
        }
        PlaceWords::Relative(relation) => {
            let anchor_description = match &relation {
                Relation::SideOf { anchor, .. }
                | Relation::Near { anchor }
                | Relation::DepthOf { anchor, .. } => anchor,
                Relation::OnSide { .. } => {
                    return Err(ImagineError::Anchor {
                        description: description.to_owned(),
                        problem: "a place needs an object to be beside".to_owned(),
                    });
                }
            };
            let now = memory.now()?;
            let anchor = match Resolver::new(memory, &now, &[]).resolve(anchor_description)? {
                Resolution::Found(found) => found.object,
                Resolution::NotFound(sentence) => {
                    return Err(ImagineError::Anchor {
                        description: description.to_owned(),
                        problem: sentence,
                    });
                }
                Resolution::Ambiguous(candidates) | Resolution::NoAntecedent(candidates) => {
                    let objects: Vec<_> = candidates.iter().map(|c| &c.object).collect();
                    return Err(ImagineError::Anchor {
                        description: description.to_owned(),
                        problem: format!(
                            "do you mean {}?",
                            speech::join(&speech::distinct_phrases(&objects), "or")
                        ),
                    });
                }
            };
            let (dx, dy) = match &relation {
                Relation::SideOf { side, .. } => (side.table_x_sign() * BESIDE_OFFSET_M, 0.0),
                Relation::DepthOf { depth, .. } => (0.0, depth.table_y_sign() * BESIDE_OFFSET_M),
                // "next to": on whichever side leaves more of the table.
                _ if anchor.position.x > 0.0 => (-BESIDE_OFFSET_M, 0.0),
                _ => (BESIDE_OFFSET_M, 0.0),
            };
            let at = TablePoint::new(anchor.position.x + dx, anchor.position.y + dy, radius.0);
            (
                at,
                Placement::Relative {
                    relation,
                    anchor: anchor.id.to_string(),
                },
            )
        }
    };
    let noun_words = format!(
        "{}{}",
        noun.colour
            .map(|c| format!("{} ", c.as_str()))
            .unwrap_or_default(),
        super::question::shape_noun(shape)
    );
    let noun_words = match noun.size {
        Some(size) => format!("{} {noun_words}", super::question::size_word(size)),
        None => noun_words,
    };
    let words = format!(
        "{} {}",
        speech::indefinite(&noun_words),
        speech::location_phrase(position)
    );
    Ok(ImaginedObject {
        colour: noun.colour,
        mean_colour: noun.colour.map(prototype_colour),
        size,
        shape,
        radius,
        position,
        placement,
        words,
    })
}

/// The parsed words of a description.
struct ImaginedWords {
    noun: super::question::ReferentDescription,
    place: PlaceWords,
}

enum PlaceWords {
    Region {
        lateral: Option<LateralSide>,
        towards: Option<Viewer>,
    },
    Relative(Relation),
}

impl Parser {
    fn parse_imagined(&mut self) -> super::grammar::Parse<ImaginedWords> {
        while self.eat_any(&["imagine", "pretend", "add", "please", "suppose"])
            || self.eat_verb(Action::PutDown)
            || self.eat_seq(&["there", "is"])
            || self.eat_seq(&["that", "there", "is"])
        {}
        let noun = self.noun_phrase()?.description;
        if !noun.has_attributes() {
            return Err(self.expected("what the object looks like (a colour, size or shape)"));
        }
        let mut lateral = None;
        let mut towards = None;
        let mut relative = None;
        loop {
            if self.eat_seq(&["in", "the", "middle"])
                || self.eat_seq(&["in", "the", "centre"])
                || self.eat_seq(&["in", "the", "center"])
            {
                self.eat_seq(&["of", "the", "table"]);
                continue;
            }
            match self.relation_phrase()? {
                Some(Phrase::Relation(Relation::OnSide { side })) => lateral = Some(side),
                Some(Phrase::Relation(relation)) => relative = Some(relation),
                Some(Phrase::Superlative(Superlative::Nearest { landmark })) => {
                    towards = Some(match landmark {
                        Landmark::Robot => Viewer::Robot,
                        _ => Viewer::Human,
                    })
                }
                Some(Phrase::Superlative(Superlative::Outermost { side })) => lateral = Some(side),
                Some(Phrase::Superlative(_)) => {
                    return Err(self
                        .expected("a place ('at the left', 'near me', 'next to the green one')"));
                }
                None => {
                    // A bare "left"/"right" ("a red ball left").
                    if self.eat("left") {
                        lateral = Some(LateralSide {
                            side: Side::Left,
                            viewer: Viewer::Human,
                        });
                    } else if self.eat("right") {
                        lateral = Some(LateralSide {
                            side: Side::Right,
                            viewer: Viewer::Human,
                        });
                    } else {
                        break;
                    }
                }
            }
        }
        self.finish()?;
        let place = match relative {
            Some(relation) => PlaceWords::Relative(relation),
            None => PlaceWords::Region { lateral, towards },
        };
        Ok(ImaginedWords { noun, place })
    }
}

//! Objects named by description instead of id ("green", "the small blue ball"): the
//! words of a colour, a size class and a shape, matched against the situation model
//! (to find ids) or against an event's things (stream filters, which must also match
//! objects that appear later).

use super::error::ApiError;
use crate::memory::event::{Event, ThingKind, ThingRef};
use crate::situation::moment::{ColourName, Moment, ObjectState, Shape, SizeClass};

/// Words a description may carry that name nothing ("the", "one", "object").
const FILLER_WORDS: [&str; 10] = [
    "the", "a", "an", "one", "object", "thing", "this", "that", "my", "block",
];

/// What a description asks of an object; absent attributes do not filter.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Description {
    /// The colour named.
    pub colour: Option<ColourName>,
    /// The size class named.
    pub size: Option<SizeClass>,
    /// The shape named.
    pub shape: Option<Shape>,
}

fn colour_word(word: &str) -> Option<ColourName> {
    match word {
        "gray" => Some(ColourName::Grey),
        "violet" => Some(ColourName::Purple),
        _ => ColourName::ALL.into_iter().find(|c| c.as_str() == word),
    }
}

fn size_word(word: &str) -> Option<SizeClass> {
    match word {
        "small" | "little" | "tiny" => Some(SizeClass::Small),
        "medium" | "middle-sized" => Some(SizeClass::Medium),
        "large" | "big" => Some(SizeClass::Large),
        _ => None,
    }
}

fn shape_word(word: &str) -> Option<Shape> {
    match word {
        "ball" | "balls" | "sphere" => Some(Shape::Ball),
        "box" | "cube" | "boxes" => Some(Shape::Box),
        "cylinder" | "can" | "cup" => Some(Shape::Cylinder),
        _ => None,
    }
}

impl Description {
    /// Parses a description; a word that is not a colour, size or shape is named in
    /// the error.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut description = Description::default();
        let words: Vec<String> = text
            .split(|c: char| !(c.is_alphanumeric() || c == '-'))
            .filter(|w| !w.is_empty())
            .map(str::to_lowercase)
            .collect();
        for word in &words {
            if FILLER_WORDS.contains(&word.as_str()) {
                continue;
            }
            if let Some(c) = colour_word(word) {
                description.colour = Some(c);
            } else if let Some(s) = size_word(word) {
                description.size = Some(s);
            } else if let Some(s) = shape_word(word) {
                description.shape = Some(s);
            } else {
                return Err(format!(
                    "'{word}' in \"{text}\" is not a colour, size or shape word (e.g. \"the small blue ball\")"
                ));
            }
        }
        if description == Description::default() {
            return Err(format!(
                "\"{text}\" names no colour, size or shape (e.g. \"green\", \"the small blue ball\")"
            ));
        }
        Ok(description)
    }

    /// Whether an object of the model fits.
    pub fn fits_object(&self, object: &ObjectState) -> bool {
        self.colour.is_none_or(|c| c == object.colour)
            && self.size.is_none_or(|s| s == object.size)
            && self.shape.is_none_or(|s| s == object.shape)
    }

    /// Whether an event's thing fits (as the thing was when the event happened).
    pub fn fits_thing(&self, thing: &ThingRef) -> bool {
        let word_fits = |want: Option<&'static str>, have: &Option<String>| {
            want.is_none_or(|w| have.as_deref() == Some(w))
        };
        thing.kind == ThingKind::Object
            && word_fits(self.colour.map(ColourName::as_str), &thing.color)
            && word_fits(self.size.map(SizeClass::as_str), &thing.size)
            && word_fits(self.shape.map(Shape::as_str), &thing.shape)
    }
}

/// A thing named in a filter: by id, or by description.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ThingSelector {
    /// `obj-3`, `hand-1`, `mono-left-2`: exactly that thing.
    Id(String),
    /// Any object the description fits.
    Described(Description),
}

/// Whether `text` has the form of a thing id rather than words.
fn looks_like_id(text: &str) -> bool {
    ["obj-", "hand-", "mono-"].iter().any(|p| {
        text.strip_prefix(p)
            .is_some_and(|rest| !rest.is_empty() && !rest.contains(char::is_whitespace))
    })
}

impl ThingSelector {
    /// Parses the value of filter `name` (an id or a description).
    pub fn parse(name: &str, text: &str) -> Result<Self, ApiError> {
        let text = text.trim();
        if looks_like_id(text) {
            return Ok(ThingSelector::Id(text.to_string()));
        }
        Description::parse(text)
            .map(ThingSelector::Described)
            .map_err(|problem| {
                ApiError::unprocessable("bad_description", format!("{name}: {problem}"))
            })
    }

    /// Whether an event's thing is selected.
    pub fn selects(&self, thing: &ThingRef) -> bool {
        match self {
            ThingSelector::Id(id) => thing.id == *id,
            ThingSelector::Described(d) => d.fits_thing(thing),
        }
    }

    /// Resolves to one id with the model now: a description must fit exactly one
    /// object (else 404 naming the description, or 409 listing the candidates).
    pub fn resolve_now(&self, name: &str, text: &str, moment: &Moment) -> Result<String, ApiError> {
        let description = match self {
            ThingSelector::Id(id) => return Ok(id.clone()),
            ThingSelector::Described(d) => d,
        };
        let fitting: Vec<&ObjectState> = moment
            .objects
            .iter()
            .filter(|o| description.fits_object(o))
            .collect();
        match fitting.as_slice() {
            [one] => Ok(one.id.to_string()),
            [] => Err(ApiError::not_found(format!(
                "{name}: no object in the scene now is \"{text}\""
            ))),
            many => Err(ApiError::new(
                axum::http::StatusCode::CONFLICT,
                "ambiguous",
                format!(
                    "{name}: \"{text}\" fits {} objects: {}; name one by id",
                    many.len(),
                    many.iter()
                        .map(|o| format!(
                            "{} ({} {} {})",
                            o.id,
                            o.size.as_str(),
                            o.colour.as_str(),
                            o.shape.as_str()
                        ))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    }
}

/// Whether an event passes a subject and an object selector (absent ones pass).
pub fn event_selected(
    event: &Event,
    subject: Option<&ThingSelector>,
    object: Option<&ThingSelector>,
) -> bool {
    subject.is_none_or(|s| s.selects(&event.subject))
        && object.is_none_or(|o| event.object.as_ref().is_some_and(|thing| o.selects(thing)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thing(colour: &str, size: &str, shape: &str) -> ThingRef {
        ThingRef {
            id: "obj-1".into(),
            kind: ThingKind::Object,
            color: Some(colour.into()),
            size: Some(size.into()),
            shape: Some(shape.into()),
            position: [0.0; 3],
        }
    }

    #[test]
    fn descriptions_parse_and_fit() {
        let d = Description::parse("the small blue ball").unwrap();
        assert_eq!(d.colour, Some(ColourName::Blue));
        assert_eq!(d.size, Some(SizeClass::Small));
        assert_eq!(d.shape, Some(Shape::Ball));
        assert!(d.fits_thing(&thing("blue", "small", "ball")));
        assert!(!d.fits_thing(&thing("blue", "large", "ball")));
        let green = Description::parse("Green").unwrap();
        assert!(green.fits_thing(&thing("green", "large", "box")));
        assert!(!green.fits_thing(&thing("red", "large", "box")));
    }

    #[test]
    fn unknown_words_are_named() {
        let e = Description::parse("the shiny ball").unwrap_err();
        assert!(e.contains("'shiny'"), "{e}");
        assert!(Description::parse("the one").is_err());
    }

    #[test]
    fn ids_are_not_descriptions() {
        assert_eq!(
            ThingSelector::parse("object", "obj-3").unwrap(),
            ThingSelector::Id("obj-3".into())
        );
        assert!(matches!(
            ThingSelector::parse("object", "green").unwrap(),
            ThingSelector::Described(_)
        ));
        let e = ThingSelector::parse("object", "obj-").unwrap_err();
        assert_eq!(e.status, axum::http::StatusCode::UNPROCESSABLE_ENTITY);
    }
}

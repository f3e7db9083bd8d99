//! Objects only one eye sees. The situation model holds an object only once both
//! eyes see it, so a region near an image border that one eye alone sees is not in
//! it; the memory keeps a `seen_by_one_eye` notice for it instead (docs/EVENTS.md),
//! with the eye, the colour when it could be named, and where the eye's ray meets
//! the table. A question about such a thing ("is there a yellow one", "how many
//! things do you see") is answered from those notices, honestly: what the eye saw,
//! that it is one eye only, and so that where it is, its shape and size are unknown.

use super::lexicon::named;
use super::question::{ReferentDescription, Relation};
use super::speech;
use crate::frame::CameraId;
use crate::memory::event::Event;
use crate::memory::store::time_then_id;
use crate::situation::moment::ColourName;

/// How many of the latest notices a question reads.
pub const NOTICES_READ: usize = 32;
/// How sure an answer about a one-eye sighting is when everything asked of it is
/// known (its colour, its side of the table): no depth, so no place and no size.
pub const ONE_EYE_CONFIDENCE: f64 = 0.6;
/// How sure it is when the question names a shape or size one eye cannot tell.
pub const ONE_EYE_UNSURE_CONFIDENCE: f64 = 0.4;

/// A region one eye sees that the 3-D model does not hold, as its latest notice
/// tells it.
#[derive(Clone, Debug, PartialEq)]
pub struct Sighting {
    /// The `seen_by_one_eye` notice.
    pub notice: Event,
    /// The eye that saw it.
    pub eye: Option<CameraId>,
    /// Its colour, when it was named.
    pub colour: Option<ColourName>,
}

impl Sighting {
    /// "something yellow", "something" (colour unknown).
    pub fn what(&self) -> String {
        match self.colour {
            Some(colour) => format!("something {}", colour.as_str()),
            None => "something".to_owned(),
        }
    }

    /// "with my left eye".
    pub fn eye_words(&self) -> String {
        match self.eye {
            Some(eye) => format!("with my {eye} eye"),
            None => "with one eye".to_owned(),
        }
    }
}

/// The distinct one-eye regions `notices` tell of: the latest notice for each eye
/// and colour, leaving out a colour an object of the model has (`modelled`: the
/// region may be that object, seen by both eyes since).
pub fn sightings(notices: &[Event], modelled: &[ColourName]) -> Vec<Sighting> {
    let mut latest_first: Vec<&Event> = notices.iter().collect();
    latest_first.sort_by(|a, b| time_then_id(b, a));
    let mut found: Vec<Sighting> = Vec::new();
    for notice in latest_first {
        let eye = notice
            .evidence
            .camera
            .as_deref()
            .and_then(|c| c.parse::<CameraId>().ok());
        let colour = notice
            .subject
            .color
            .as_deref()
            .and_then(named::<ColourName>);
        let in_model = colour.is_some_and(|c| modelled.contains(&c));
        let known = found.iter().any(|s| s.eye == eye && s.colour == colour);
        if !in_model && !known {
            found.push(Sighting {
                notice: notice.clone(),
                eye,
                colour,
            });
        }
    }
    found.sort_by(|a, b| time_then_id(&a.notice, &b.notice));
    found
}

/// How well a sighting may be what a description describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Fit {
    /// It may be, but the description names a shape or size one eye cannot tell.
    Unsure,
    /// Everything the description says is known of it and fits.
    Fits,
}

/// Whether `sighting` may be what `description` describes: `None` when it cannot be
/// (another colour, another side, or a description by history, rank or pronoun,
/// which only objects of the model have).
pub fn fit(sighting: &Sighting, description: &ReferentDescription) -> Option<Fit> {
    if description.pronoun
        || description.history.is_some()
        || description.superlative.is_some()
        || description.except.is_some()
    {
        return None;
    }
    match &description.relation {
        None => {}
        Some(Relation::OnSide { side }) => {
            let x = sighting.notice.subject.position[0];
            if x * side.table_x_sign() <= 0.0 {
                return None;
            }
        }
        Some(_) => return None,
    }
    if let Some(colour) = description.colour
        && sighting.colour != Some(colour)
    {
        return None;
    }
    if description.shape.is_some() || description.size.is_some() {
        Some(Fit::Unsure)
    } else {
        Some(Fit::Fits)
    }
}

/// The sightings a description may mean, with how sure that is (the least sure fit).
pub fn fitting<'s>(
    sightings: &'s [Sighting],
    description: &ReferentDescription,
) -> (Vec<&'s Sighting>, f64) {
    let mut confidence = ONE_EYE_CONFIDENCE;
    let fitting = sightings
        .iter()
        .filter(|s| match fit(s, description) {
            Some(Fit::Fits) => true,
            Some(Fit::Unsure) => {
                confidence = ONE_EYE_UNSURE_CONFIDENCE;
                true
            }
            None => false,
        })
        .collect();
    (fitting, confidence)
}

/// "something yellow with my left eye and something green with my right eye".
pub fn listed(sightings: &[&Sighting]) -> String {
    let items: Vec<String> = sightings
        .iter()
        .map(|s| format!("{} {}", s.what(), s.eye_words()))
        .collect();
    speech::join(&items, "and")
}

/// "I see something yellow with my left eye only, so I can't tell where it is or
/// what shape it is." (`saw`: "see", or "saw" for the past.)
pub fn sentence(sightings: &[&Sighting], saw: &str) -> String {
    let (it, is) = if sightings.len() == 1 {
        ("it", "is")
    } else {
        ("they", "are")
    };
    format!(
        "I {saw} {} only, so I can't tell where {it} {is} or what shape {it} {is}.",
        listed(sightings)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::event::{EventId, EventKind, Evidence, ThingKind, ThingRef};
    use crate::situation::moment::Shape;

    fn notice(id: u64, t: f64, eye: &str, colour: &str, x: f64) -> Event {
        Event {
            id: EventId(id),
            t_s: t,
            time: String::new(),
            kind: EventKind::SeenByOneEye,
            subject: ThingRef {
                id: format!("mono-{eye}-{id}"),
                kind: ThingKind::Object,
                color: Some(colour.to_owned()),
                size: None,
                shape: None,
                position: [x, 0.05, 0.0],
            },
            object: None,
            evidence: Evidence {
                camera: Some(eye.to_owned()),
                ..Evidence::default()
            },
            detected_s: t,
        }
    }

    fn described(colour: Option<ColourName>, shape: Option<Shape>) -> ReferentDescription {
        ReferentDescription {
            colour,
            shape,
            ..ReferentDescription::default()
        }
    }

    #[test]
    fn one_sighting_per_eye_and_colour_and_none_the_model_has() {
        let notices = [
            notice(1, 0.0, "left", "yellow", -0.6),
            notice(2, 0.0, "right", "green", 0.6),
            notice(3, 4.0, "left", "yellow", -0.6),
            notice(4, 1.0, "right", "red", 0.5),
        ];
        let found = sightings(&notices, &[ColourName::Red]);
        let ids: Vec<u64> = found.iter().map(|s| s.notice.id.0).collect();
        assert_eq!(
            ids,
            [2, 3],
            "the latest yellow one, the green one; red is modelled"
        );
        assert_eq!(found[1].eye, Some(CameraId::Left));
        assert_eq!(
            sentence(&[&found[1]], "see"),
            "I see something yellow with my left eye only, so I can't tell where it is or \
             what shape it is."
        );
    }

    #[test]
    fn a_sighting_fits_by_colour_and_side_and_is_unsure_of_shape() {
        let found = sightings(&[notice(1, 0.0, "left", "yellow", -0.6)], &[]);
        let yellow = &found[0];
        assert_eq!(
            fit(yellow, &described(Some(ColourName::Yellow), None)),
            Some(Fit::Fits)
        );
        assert_eq!(
            fit(
                yellow,
                &described(Some(ColourName::Yellow), Some(Shape::Ball))
            ),
            Some(Fit::Unsure)
        );
        assert_eq!(fit(yellow, &described(Some(ColourName::Green), None)), None);
        assert_eq!(fit(yellow, &ReferentDescription::it()), None);
        let side = |side| ReferentDescription {
            relation: Some(Relation::OnSide {
                side: crate::ask::question::LateralSide {
                    side,
                    viewer: crate::ask::question::Viewer::Human,
                },
            }),
            ..ReferentDescription::default()
        };
        // x < 0 is the human's right.
        assert_eq!(
            fit(yellow, &side(crate::ask::question::Side::Right)),
            Some(Fit::Fits)
        );
        assert_eq!(fit(yellow, &side(crate::ask::question::Side::Left)), None);
    }
}

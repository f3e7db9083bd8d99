//! Words for replies: objects, places, times and how sure the robot is, in sentences
//! a speech synthesiser can say.

use super::question::{Action, shape_noun, size_word};
use crate::frame::SessionTime;
use crate::memory::event::{Event, ThingKind, ThingRef};
use crate::situation::moment::{ObjectState, Shape, SizeClass};
use crate::units::TablePoint;

/// Table x beyond which an object is on one side rather than in the middle, metres.
pub const LATERAL_BAND_M: f64 = 0.06;
/// Table y beyond which an object is near the human (who sits at +y), metres.
pub const NEAR_HUMAN_Y_M: f64 = 0.12;
/// Table y below which an object is near the robot (which sits at −y), metres.
pub const NEAR_ROBOT_Y_M: f64 = -0.04;
/// Height of an object's bottom above the table beyond which it is lifted, metres.
pub const LIFTED_M: f64 = 0.03;
/// Confidence from which the robot speaks without a hedge.
pub const SURE: f64 = 0.8;
/// Confidence from which the robot says "probably"; below it, "I think".
pub const PROBABLE: f64 = 0.55;
/// Events at most this old are "just now", seconds.
pub const JUST_NOW_S: f64 = 2.0;
/// Events at most this old are counted in seconds.
pub const SECONDS_SPAN_S: f64 = 90.0;
/// Events at most this old are counted in minutes; older ones get a clock time.
pub const MINUTES_SPAN_S: f64 = 3600.0;

/// How the robot says what it is unsure of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hedge {
    /// No hedge.
    Sure,
    /// "Probably …".
    Probably,
    /// "I think …".
    Think,
}

impl Hedge {
    /// The hedge for a confidence in 0..1.
    pub fn of(confidence: f64) -> Hedge {
        if confidence >= SURE {
            Hedge::Sure
        } else if confidence >= PROBABLE {
            Hedge::Probably
        } else {
            Hedge::Think
        }
    }

    /// `sentence`, hedged.
    pub fn apply(self, sentence: &str) -> String {
        let body = lower_first(sentence);
        match self {
            Hedge::Sure => capitalise(sentence),
            Hedge::Probably => format!("Probably {body}"),
            Hedge::Think => format!("I think {body}"),
        }
    }
}

/// The sentence with its first letter upper-cased.
pub fn capitalise(sentence: &str) -> String {
    let mut chars = sentence.chars();
    match chars.next() {
        Some(first) => first.to_uppercase().chain(chars).collect(),
        None => String::new(),
    }
}

/// The sentence with its first letter lower-cased, unless it opens with "I".
fn lower_first(sentence: &str) -> String {
    if sentence.starts_with("I ") {
        return sentence.to_owned();
    }
    let mut chars = sentence.chars();
    match chars.next() {
        Some(first) => first.to_lowercase().chain(chars).collect(),
        None => String::new(),
    }
}

/// "-ing" forms, for "I don't remember you touching the green ball".
pub fn gerund(action: Action) -> &'static str {
    match action {
        Action::Touch => "touching",
        Action::PickUp => "picking up",
        Action::PutDown => "putting down",
        Action::PointAt => "pointing at",
        Action::Move => "moving",
        Action::Hold => "holding",
        Action::StartMoving => "starting to move",
        Action::StopMoving => "stopping",
        Action::Appear => "appearing",
        Action::Disappear => "disappearing",
    }
}

/// The bare verb, for "I haven't seen you pick up the green ball".
pub fn infinitive(action: Action) -> &'static str {
    match action {
        Action::Touch => "touch",
        Action::PickUp => "pick up",
        Action::PutDown => "put down",
        Action::PointAt => "point at",
        Action::Move => "move",
        Action::Hold => "hold",
        Action::StartMoving => "start moving",
        Action::StopMoving => "stop moving",
        Action::Appear => "appear",
        Action::Disappear => "disappear",
    }
}

/// A span of seconds for speech: "half a second", "3.2 seconds", "a minute", "2 minutes".
pub fn seconds_phrase(seconds: f64) -> String {
    if seconds < 0.75 {
        "less than a second".to_owned()
    } else if seconds < 1.5 {
        "about a second".to_owned()
    } else if seconds < 10.0 {
        format!("{:.1} seconds", seconds)
    } else if seconds < 90.0 {
        format!("{} seconds", seconds.round())
    } else {
        format!("{} minutes", (seconds / 60.0).round())
    }
}

fn noun_words(size: SizeClass, colour: &str, shape: Shape) -> String {
    format!("{} {colour} {}", size_word(size), shape_noun(shape))
}

/// "small red ball".
pub fn object_noun(object: &ObjectState) -> String {
    noun_words(object.size, object.colour.as_str(), object.shape)
}

/// "the small red ball".
pub fn object_phrase(object: &ObjectState) -> String {
    format!("the {}", object_noun(object))
}

/// "a small red ball" / "an orange box".
pub fn indefinite(noun: &str) -> String {
    let article = if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {noun}")
}

/// How an event's subject or object is spoken of, from the attributes it carried
/// when the event happened: "your hand", "the small red ball".
pub fn thing_phrase(thing: &ThingRef) -> String {
    if thing.kind == ThingKind::Hand {
        return "your hand".to_owned();
    }
    let size = match thing.size.as_deref() {
        Some("small") => "small ",
        Some("medium") => "medium-sized ",
        Some("large") => "big ",
        _ => "",
    };
    let colour = thing
        .color
        .as_deref()
        .map(|c| format!("{c} "))
        .unwrap_or_default();
    let shape = thing
        .shape
        .as_deref()
        .filter(|shape| matches!(*shape, "ball" | "box" | "cylinder"))
        .unwrap_or("object");
    format!("the {size}{colour}{shape}")
}

/// Where a point of the table is, as the human sees it: "on your left, near you".
pub fn location_phrase(at: TablePoint) -> String {
    // The human faces the robot: their left is table +x.
    let lateral = if at.x > LATERAL_BAND_M {
        Some("on your left")
    } else if at.x < -LATERAL_BAND_M {
        Some("on your right")
    } else {
        None
    };
    let depth = if at.y > NEAR_HUMAN_Y_M {
        Some("near you")
    } else if at.y < NEAR_ROBOT_Y_M {
        Some("near me")
    } else {
        None
    };
    match (lateral, depth) {
        (Some(l), Some(d)) => format!("{l}, {d}"),
        (Some(l), None) => l.to_owned(),
        (None, Some(d)) => format!("in the middle, {d}"),
        (None, None) => "in the middle of the table".to_owned(),
    }
}

/// Whether the object is held above the table.
pub fn is_lifted(object: &ObjectState) -> bool {
    object.position.z - object.radius.0 > LIFTED_M
}

/// Phrases for several objects that tell them apart: the attributes, and where
/// each is when two share the same attributes.
pub fn distinct_phrases(objects: &[&ObjectState]) -> Vec<String> {
    let plain: Vec<String> = objects.iter().map(|o| object_phrase(o)).collect();
    plain
        .iter()
        .zip(objects)
        .map(|(phrase, object)| {
            if plain.iter().filter(|p| *p == phrase).count() > 1 {
                format!("{phrase} {}", location_phrase(object.position))
            } else {
                phrase.clone()
            }
        })
        .collect()
}

/// "a", "a and b", "a, b and c" (or with "or").
pub fn join(items: &[String], conjunction: &str) -> String {
    match items {
        [] => String::new(),
        [only] => only.clone(),
        [init @ .., last] => format!("{} {conjunction} {last}", init.join(", ")),
    }
}

/// Small counts in words, for speech.
pub fn number_word(n: usize) -> String {
    const WORDS: [&str; 13] = [
        "no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
        "eleven", "twelve",
    ];
    WORDS
        .get(n)
        .map_or_else(|| n.to_string(), |w| (*w).to_owned())
}

/// When an event happened, for speech: "just now", "12 seconds ago", "3 minutes ago",
/// or the clock time ("at 10:42:13") for older ones.
pub fn time_phrase(event: &Event, now: SessionTime) -> String {
    let age = now.seconds() - event.t_s;
    if age < JUST_NOW_S {
        "just now".to_owned()
    } else if age < SECONDS_SPAN_S {
        format!("{} seconds ago", age.round())
    } else if age < MINUTES_SPAN_S {
        let minutes = (age / 60.0).round();
        if minutes <= 1.0 {
            "a minute ago".to_owned()
        } else {
            format!("{minutes} minutes ago")
        }
    } else {
        match chrono::DateTime::parse_from_rfc3339(&event.time) {
            Ok(at) => format!("at {}", at.format("%H:%M:%S")),
            Err(_) => format!("{} hours ago", (age / MINUTES_SPAN_S).round()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hedges_follow_confidence() {
        assert_eq!(
            Hedge::of(0.95).apply("the ball is here."),
            "The ball is here."
        );
        assert_eq!(
            Hedge::of(0.7).apply("The ball is here."),
            "Probably the ball is here."
        );
        assert_eq!(
            Hedge::of(0.3).apply("The ball is here."),
            "I think the ball is here."
        );
        assert_eq!(Hedge::of(0.3).apply("I see it."), "I think I see it.");
    }

    #[test]
    fn places_are_said_from_the_humans_side() {
        assert_eq!(
            location_phrase(TablePoint::new(0.15, 0.2, 0.0)),
            "on your left, near you"
        );
        assert_eq!(
            location_phrase(TablePoint::new(-0.15, 0.0, 0.0)),
            "on your right"
        );
        assert_eq!(
            location_phrase(TablePoint::new(0.0, -0.1, 0.0)),
            "in the middle, near me"
        );
        assert_eq!(
            location_phrase(TablePoint::new(0.0, 0.05, 0.0)),
            "in the middle of the table"
        );
    }

    #[test]
    fn lists_and_numbers_read_naturally() {
        let items = ["a".to_owned(), "b".to_owned(), "c".to_owned()];
        assert_eq!(join(&items, "and"), "a, b and c");
        assert_eq!(join(&items[..2], "or"), "a or b");
        assert_eq!(number_word(3), "three");
        assert_eq!(number_word(40), "40");
        assert_eq!(indefinite("orange box"), "an orange box");
    }
}

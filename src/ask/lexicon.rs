//! The words the grammar knows: normalising a sentence into tokens, and the word
//! classes (colour, size, shape, object nouns) shared by questions and descriptions.

use crate::situation::moment::{ColourName, Shape, SizeClass};

/// Lower-cases, expands the contractions a spoken question carries ("what's",
/// "I'm", "haven't"), and splits into words; punctuation other than the hyphen of
/// a compound ("medium-sized") separates words and is dropped.
pub fn tokens(text: &str) -> Vec<String> {
    let lower = text.to_lowercase().replace(['’', '‘'], "'");
    let expanded = lower
        .replace("can't", "can not")
        .replace("won't", "will not")
        .replace("n't", " not")
        .replace("'m", " am")
        .replace("'re", " are")
        .replace("'ve", " have")
        .replace("'s", " is");
    expanded
        .split(|c: char| !(c.is_alphanumeric() || c == '-'))
        .map(|w| w.trim_matches('-'))
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

/// The colour a word names.
pub fn colour(word: &str) -> Option<ColourName> {
    Some(match word {
        "red" => ColourName::Red,
        "orange" => ColourName::Orange,
        "yellow" => ColourName::Yellow,
        "green" => ColourName::Green,
        "blue" => ColourName::Blue,
        "purple" | "violet" => ColourName::Purple,
        "pink" => ColourName::Pink,
        "brown" => ColourName::Brown,
        "white" => ColourName::White,
        "grey" | "gray" => ColourName::Grey,
        "black" => ColourName::Black,
        _ => return None,
    })
}

/// The size class a word names.
pub fn size(word: &str) -> Option<SizeClass> {
    Some(match word {
        "small" | "little" | "tiny" | "smaller" => SizeClass::Small,
        "medium" | "medium-sized" | "middle-sized" | "mid-sized" => SizeClass::Medium,
        "big" | "large" | "huge" | "bigger" | "larger" => SizeClass::Large,
        _ => return None,
    })
}

/// The shape a noun names (singular or plural). A square or cube is a box, a sphere
/// a ball, a can a cylinder: the shape classes the situation model tells apart.
pub fn shape(word: &str) -> Option<Shape> {
    Some(match word {
        "ball" | "balls" | "sphere" | "spheres" => Shape::Ball,
        "box" | "boxes" | "cube" | "cubes" | "square" | "squares" | "block" | "blocks" => {
            Shape::Box
        }
        "can" | "cans" | "cylinder" | "cylinders" | "tin" | "tins" => Shape::Cylinder,
        _ => return None,
    })
}

/// Nouns that stand for any object ("the green one", "how many objects").
pub fn is_object_noun(word: &str) -> bool {
    matches!(
        word,
        "one"
            | "ones"
            | "object"
            | "objects"
            | "thing"
            | "things"
            | "toy"
            | "toys"
            | "item"
            | "items"
    )
}

/// Articles and demonstratives that open a noun phrase and add nothing to it.
pub fn is_determiner(word: &str) -> bool {
    matches!(
        word,
        "the" | "a" | "an" | "that" | "this" | "those" | "these"
    )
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
        Shape::Unknown => "object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contractions_and_punctuation_are_normalised() {
        assert_eq!(
            tokens("Where's the RED one?"),
            ["where", "is", "the", "red", "one"]
        );
        assert_eq!(
            tokens("What... am I touching?!"),
            ["what", "am", "i", "touching"]
        );
        assert_eq!(tokens("I'm, can't"), ["i", "am", "can", "not"]);
        assert_eq!(
            tokens("the medium-sized, green ball"),
            ["the", "medium-sized", "green", "ball"]
        );
        assert_eq!(tokens("I haven’t"), ["i", "have", "not"]);
        assert!(tokens("  ?! ").is_empty());
    }

    #[test]
    fn synonyms_map_to_the_model_classes() {
        assert_eq!(shape("square"), Some(Shape::Box));
        assert_eq!(shape("cube"), Some(Shape::Box));
        assert_eq!(shape("sphere"), Some(Shape::Ball));
        assert_eq!(shape("can"), Some(Shape::Cylinder));
        assert_eq!(shape("green"), None);
        assert_eq!(size("little"), Some(SizeClass::Small));
        assert_eq!(size("large"), Some(SizeClass::Large));
        assert_eq!(colour("gray"), Some(ColourName::Grey));
        assert_eq!(colour("ball"), None);
    }
}

//! The words the grammar knows, as data ([`lexicon.toml`](../../src/ask/lexicon.toml)):
//! normalising a sentence into words, rewriting phrasings into shorter forms, and
//! reading each phrase as a typed [`Word`] (a verb's action, a colour, a shape, …).
//! The grammar sees only these words; synonyms live in the file, not in code.

use super::question::{Action, Attribute};
use crate::situation::moment::{ColourName, Shape, SizeClass};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::LazyLock;

/// The lexicon file, compiled in.
const LEXICON_TOML: &str = include_str!("lexicon.toml");
/// Words shorter than this are never corrected as slips ("on" is one edit from "in").
const MIN_CORRECTED_LEN: usize = 4;
/// Shorter still, a word may be read as a content word one slip away ("bal" → "ball"),
/// never as a function word.
const MIN_CONTENT_CORRECTED_LEN: usize = 3;

/// A superlative word.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuperlativeWord {
    /// biggest, largest.
    Biggest,
    /// smallest, tiniest.
    Smallest,
    /// nearest, closest.
    Nearest,
    /// farthest, furthest.
    Farthest,
    /// leftmost.
    Leftmost,
    /// rightmost.
    Rightmost,
}

/// An ordinal word.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrdinalWord {
    /// first, earliest.
    First,
    /// second.
    Second,
    /// third.
    Third,
    /// fourth.
    Fourth,
    /// fifth.
    Fifth,
    /// last, latest.
    Last,
}

/// A time unit, in seconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// One second.
    Second,
    /// Sixty seconds.
    Minute,
    /// An hour.
    Hour,
}

impl Unit {
    /// Seconds in one unit.
    pub fn seconds(self) -> f64 {
        match self {
            Unit::Second => 1.0,
            Unit::Minute => 60.0,
            Unit::Hour => 3600.0,
        }
    }
}

/// What a phrase means to the grammar.
#[derive(Clone, Debug, PartialEq)]
pub enum Word {
    /// A word the lexicon has no class for ("when", "is", "of"): the grammar reads it as is.
    Plain(String),
    /// A verb.
    Verb(Action),
    /// A colour.
    Colour(ColourName),
    /// A shape noun.
    Shape(Shape),
    /// A size word.
    Size(SizeClass),
    /// A noun standing for any object.
    Noun,
    /// An attribute noun ("colour").
    Attribute(Attribute),
    /// A superlative.
    Superlative(SuperlativeWord),
    /// An ordinal.
    Ordinal(OrdinalWord),
    /// A span of time ("ten seconds", "a minute"), seconds.
    Duration(f64),
    /// "it", "that one".
    Pronoun,
    /// "anything", "something".
    Anything,
    /// "and", "what about", "same for": what opens a follow-up to the previous question.
    FollowUp,
}

/// One word of a sentence as the grammar reads it, with the words it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    /// What it means.
    pub word: Word,
    /// The speaker's words it stands for.
    pub source: String,
    /// Where they began in the sentence, counting words from 1.
    pub position: usize,
}

impl Token {
    /// The plain word, if it is one.
    pub fn plain(&self) -> Option<&str> {
        match &self.word {
            Word::Plain(w) => Some(w),
            _ => None,
        }
    }
}

/// Why the lexicon file could not be read (a build defect, caught by its test).
#[derive(Debug, thiserror::Error)]
pub enum LexiconError {
    /// The TOML does not parse into the sections.
    #[error("src/ask/lexicon.toml: {0}")]
    Toml(#[from] toml::de::Error),
    /// A number section key that is not a number.
    #[error("src/ask/lexicon.toml: [numbers] key '{0}' is not a number")]
    Number(String),
    /// A section key that names nothing the grammar knows (a colour, shape, …).
    #[error("src/ask/lexicon.toml: key '{0}' names no class of its section")]
    Key(String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LexiconFile {
    rewrite: BTreeMap<String, String>,
    verbs: BTreeMap<Action, Vec<String>>,
    particles: WordList,
    colours: BTreeMap<String, Vec<String>>,
    shapes: BTreeMap<String, Vec<String>>,
    sizes: BTreeMap<String, Vec<String>>,
    nouns: BTreeMap<String, Vec<String>>,
    attributes: BTreeMap<String, Vec<String>>,
    superlatives: BTreeMap<String, Vec<String>>,
    ordinals: BTreeMap<String, Vec<String>>,
    numbers: BTreeMap<String, Vec<String>>,
    units: BTreeMap<String, Vec<String>>,
    pronouns: BTreeMap<String, Vec<String>>,
    determiners: WordList,
    anything: BTreeMap<String, Vec<String>>,
    follow_ups: WordList,
    tags: WordList,
    fillers: Fillers,
}

/// Words that add nothing to a question: politeness, hesitation, emphasis.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Fillers {
    /// Dropped wherever they occur ("please", "hey ripley", "at any point").
    anywhere: Vec<String>,
    /// Skipped where a question opens ("and", "um", "so").
    opening: Vec<String>,
    /// Skipped where a question closes ("then", "yet", "earlier").
    closing: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WordList {
    words: Vec<String>,
}

/// Phrases keyed by their first word, longest first.
struct Phrasebook<T> {
    by_first: HashMap<String, Vec<(Vec<String>, T)>>,
}

impl<T: Clone> Phrasebook<T> {
    fn new() -> Self {
        Self {
            by_first: HashMap::new(),
        }
    }

    fn insert(&mut self, phrase: &str, value: T) {
        let words = tokens(phrase);
        let Some(first) = words.first().cloned() else {
            return;
        };
        let entries = self.by_first.entry(first).or_default();
        entries.push((words, value));
        entries.sort_by_key(|(w, _)| std::cmp::Reverse(w.len()));
    }

    /// The longest phrase starting at `words[at]`: its value and length.
    fn longest(&self, words: &[String], at: usize) -> Option<(T, usize)> {
        let entries = self.by_first.get(words.get(at)?)?;
        entries.iter().find_map(|(phrase, value)| {
            let fits = words.len() >= at + phrase.len()
                && phrase.iter().zip(&words[at..]).all(|(a, b)| a == b);
            fits.then(|| (value.clone(), phrase.len()))
        })
    }

    fn phrases(&self) -> impl Iterator<Item = String> + '_ {
        self.by_first
            .values()
            .flatten()
            .map(|(words, _)| words.join(" "))
    }
}

/// Phrases of plain words (fillers, question tags), longest first: the grammar
/// matches them on the words that follow where it is.
struct PlainPhrases(Vec<Vec<String>>);

impl PlainPhrases {
    fn new(phrases: &[String]) -> Self {
        let mut phrases: Vec<Vec<String>> = phrases.iter().map(|p| tokens(p)).collect();
        phrases.sort_by_key(|p| std::cmp::Reverse(p.len()));
        Self(phrases)
    }

    /// How many of `ahead`'s first words the longest phrase that opens it covers.
    fn opening(&self, ahead: &[&str]) -> usize {
        self.0
            .iter()
            .find(|p| p.len() <= ahead.len() && p.iter().zip(ahead).all(|(a, b)| a == b))
            .map_or(0, Vec::len)
    }

    fn words(&self) -> impl Iterator<Item = &String> {
        self.0.iter().flatten()
    }
}

/// The lexicon, read from [`LEXICON_TOML`].
pub struct Lexicon {
    rewrites: Phrasebook<Vec<String>>,
    words: Phrasebook<Word>,
    numbers: Phrasebook<f64>,
    units: Phrasebook<Unit>,
    particles: HashSet<String>,
    determiners: HashSet<String>,
    opening: PlainPhrases,
    closing: PlainPhrases,
    tags: PlainPhrases,
    /// Every word the lexicon and the grammar know, for "did you mean …".
    known: Vec<String>,
    /// Every single word that may appear in a question the grammar reads (the words
    /// of every phrase, rewrite and filler): a word outside it is a slip or unknown.
    vocabulary: HashSet<String>,
    /// The words of the classed phrases (verbs, colours, shapes, …): what a slip is
    /// first read as, before the function words of rewrites and the grammar.
    content: HashSet<String>,
}

/// Words the grammar itself reads (question words, auxiliaries, prepositions): known,
/// so they are offered as suggestions too.
pub const GRAMMAR_WORDS: &[&str] = &[
    "when",
    "whenever",
    "what",
    "which",
    "where",
    "how",
    "long",
    "many",
    "often",
    "did",
    "do",
    "does",
    "have",
    "has",
    "had",
    "was",
    "were",
    "is",
    "am",
    "are",
    "be",
    "i",
    "you",
    "me",
    "my",
    "your",
    "there",
    "left",
    "right",
    "of",
    "on",
    "to",
    "near",
    "before",
    "after",
    "ago",
    "start",
    "started",
    "begin",
    "begun",
    "now",
    "recently",
    "last",
    "in",
    "the",
    "doing",
    "done",
    "see",
    "happened",
    "happening",
    "moving",
    "still",
    "holding",
    "else",
    "except",
    "been",
    "being",
    "times",
    "time",
    "if",
    "once",
    "soon",
    "as",
    "every",
    "give",
    "bring",
    "hand",
    "pass",
    "fetch",
    "then",
    "at",
    "from",
    "it",
    "who",
    "whether",
    "not",
    "never",
    "than",
    "by",
    "anyone",
    "anybody",
    "someone",
    "somebody",
    "other",
    "another",
    "all",
    "them",
    "during",
    "within",
    "over",
    "past",
    "since",
    "for",
    "back",
    "out",
    "earlier",
    "just",
    "ever",
    "already",
    "also",
    "really",
    "actually",
    "get",
    "got",
    "gotten",
    "can",
    "and",
    "second",
    "seconds",
    "minute",
    "minutes",
    "hour",
    "hours",
    "centre",
    "center",
    "middle",
    "table",
    "imagine",
    "behind",
    "front",
    "pretend",
    "suppose",
    "add",
    "or",
    "kind",
    "description",
];

impl Lexicon {
    fn load() -> Result<Self, LexiconError> {
        let file: LexiconFile = toml::from_str(LEXICON_TOML)?;
        let mut rewrites = Phrasebook::new();
        for (phrase, replacement) in &file.rewrite {
            rewrites.insert(phrase, tokens(replacement));
        }
        for phrase in &file.fillers.anywhere {
            rewrites.insert(phrase, Vec::new());
        }
        let mut words = Phrasebook::new();
        for (action, phrases) in &file.verbs {
            for p in phrases {
                words.insert(p, Word::Verb(*action));
            }
        }
        let mut classed = |section: &BTreeMap<String, Vec<String>>,
                           word: &dyn Fn(&str) -> Option<Word>|
         -> Result<(), LexiconError> {
            for (key, phrases) in section {
                let value = word(key).ok_or_else(|| LexiconError::Key(key.clone()))?;
                for p in phrases {
                    words.insert(p, value.clone());
                }
            }
            Ok(())
        };
        classed(&file.colours, &|k| named(k).map(Word::Colour))?;
        classed(&file.shapes, &|k| named(k).map(Word::Shape))?;
        classed(&file.sizes, &|k| named(k).map(Word::Size))?;
        classed(&file.nouns, &|_| Some(Word::Noun))?;
        classed(&file.attributes, &|k| named(k).map(Word::Attribute))?;
        classed(&file.superlatives, &|k| named(k).map(Word::Superlative))?;
        classed(&file.ordinals, &|k| named(k).map(Word::Ordinal))?;
        classed(&file.pronouns, &|_| Some(Word::Pronoun))?;
        classed(&file.anything, &|_| Some(Word::Anything))?;
        for p in &file.follow_ups.words {
            words.insert(p, Word::FollowUp);
        }
        let mut numbers = Phrasebook::new();
        for (key, phrases) in &file.numbers {
            let n: f64 = key.parse().map_err(|_| LexiconError::Number(key.clone()))?;
            for p in phrases {
                numbers.insert(p, n);
            }
        }
        let mut units = Phrasebook::new();
        for (key, phrases) in &file.units {
            let unit: Unit = named(key).ok_or_else(|| LexiconError::Key(key.clone()))?;
            for p in phrases {
                units.insert(p, unit);
            }
        }
        let particles: HashSet<String> = file.particles.words.iter().cloned().collect();
        let determiners: HashSet<String> = file.determiners.words.iter().cloned().collect();
        let mut known: Vec<String> = words
            .phrases()
            .chain(numbers.phrases())
            .chain(units.phrases())
            .chain(GRAMMAR_WORDS.iter().map(|w| (*w).to_owned()))
            .chain(determiners.iter().cloned())
            .collect();
        known.sort();
        known.dedup();
        let opening = PlainPhrases::new(&file.fillers.opening);
        let closing = PlainPhrases::new(&file.fillers.closing);
        let tags = PlainPhrases::new(&file.tags.words);
        let vocabulary: HashSet<String> = known
            .iter()
            .chain(rewrites.phrases().collect::<Vec<_>>().iter())
            .chain(file.rewrite.values())
            .chain(&particles)
            .chain(opening.words())
            .chain(closing.words())
            .chain(tags.words())
            .flat_map(|phrase| tokens(phrase))
            .collect();
        let content: HashSet<String> = words.phrases().flat_map(|p| tokens(&p)).collect();
        Ok(Self {
            rewrites,
            words,
            numbers,
            units,
            particles,
            determiners,
            opening,
            closing,
            tags,
            known,
            vocabulary,
            content,
        })
    }

    /// A word not in the vocabulary, read as the one known word a single slip away
    /// ("tuch" → "touch"), when there is exactly one: among the content words first
    /// ("touch" rather than the "much" of "how much time"; several that mean the same,
    /// as "ball" and "balls" for "bals", count as one), then among all. Short words
    /// are left alone, as a slip in them too easily makes another word; three letters
    /// are read only as a content word ("bal").
    fn corrected(&self, word: String) -> String {
        let length = word.chars().count();
        if length < MIN_CONTENT_CORRECTED_LEN
            || self.vocabulary.contains(&word)
            || word.chars().any(|c| c.is_ascii_digit())
        {
            return word;
        }
        let unique_near = |among: &HashSet<String>| -> Option<String> {
            let mut near = among
                .iter()
                .filter(|known| edit_distance(&word, known) == 1);
            match (near.next(), near.next()) {
                (Some(only), None) => Some(only.clone()),
                _ => None,
            }
        };
        let mut near_content: Vec<&String> = self
            .content
            .iter()
            .filter(|known| edit_distance(&word, known) == 1)
            .collect();
        if !near_content.is_empty() {
            // "bals": "ball" and "balls" are both one slip away, but mean the same, so
            // the slip is not ambiguous.
            near_content.sort();
            let meaning = |known: &String| self.words.longest(std::slice::from_ref(known), 0);
            let first = meaning(near_content[0]);
            let one_meaning = first.as_ref().is_some_and(|(_, len)| *len == 1)
                && near_content.iter().all(|known| meaning(known) == first);
            return if one_meaning {
                near_content[0].clone()
            } else {
                word
            };
        }
        if length < MIN_CORRECTED_LEN {
            return word;
        }
        unique_near(&self.vocabulary).unwrap_or(word)
    }

    /// A hyphenated word the lexicon does not know as a whole, read as its parts
    /// ("red-coloured" as "red coloured"; "medium-sized" stays one word).
    fn compounds_split(&self, words: Vec<String>) -> Vec<String> {
        words
            .into_iter()
            .flat_map(|word| {
                if word.contains('-') && !self.vocabulary.contains(&word) {
                    word.split('-')
                        .filter(|part| !part.is_empty())
                        .map(str::to_owned)
                        .collect()
                } else {
                    vec![word]
                }
            })
            .collect()
    }

    /// Each [`POSSESSIVE`] mark before an attribute noun, read as "the attribute of"
    /// before the noun phrase it closes ("the ball's colour" as "the colour of the
    /// ball"); any other is the contracted "is" ("the ball's on the left").
    fn possessives_read(&self, mut words: Vec<String>) -> Vec<String> {
        while let Some(at) = words.iter().position(|w| w == POSSESSIVE) {
            let attribute = match self.words.longest(&words, at + 1) {
                Some((Word::Attribute(_), len)) if at > 0 => len,
                _ => {
                    words[at] = "is".to_owned();
                    continue;
                }
            };
            // The noun phrase the mark closes opens at its determiner, or is the one
            // word before the mark ("my ball's", "ball's").
            let opens = (at.saturating_sub(MAX_POSSESSOR_WORDS)..at)
                .rev()
                .find(|&i| self.is_determiner(&words[i]))
                .unwrap_or(at - 1);
            let possessor: Vec<String> = words[opens..at].to_vec();
            let asked: Vec<String> = words[at + 1..at + 1 + attribute].to_vec();
            let rest: Vec<String> = words[at + 1 + attribute..].to_vec();
            words.truncate(opens);
            words.push("the".to_owned());
            words.extend(asked);
            words.push("of".to_owned());
            words.extend(possessor);
            words.extend(rest);
        }
        words
    }

    /// The sentence as the grammar reads it: normalised, slips corrected, rewritten,
    /// classified.
    pub fn read(&self, text: &str) -> Vec<Token> {
        let said = self.possessives_read(self.compounds_split(marked_tokens(text)));
        let words: Vec<String> = said.iter().map(|w| self.corrected(w.clone())).collect();
        // Rewrites first: each output word remembers the speaker's words it came from.
        let mut rewritten: Vec<(String, String, usize)> = Vec::new();
        let mut at = 0;
        while at < words.len() {
            match self.rewrites.longest(&words, at) {
                Some((replacement, len)) => {
                    let source = said[at..at + len].join(" ");
                    for w in replacement {
                        rewritten.push((w, source.clone(), at + 1));
                    }
                    at += len;
                }
                None => {
                    rewritten.push((words[at].clone(), said[at].clone(), at + 1));
                    at += 1;
                }
            }
        }
        let plain: Vec<String> = rewritten.iter().map(|(w, _, _)| w.clone()).collect();
        let mut out = Vec::new();
        let mut at = 0;
        while at < plain.len() {
            let (_, source_start, position) = &rewritten[at];
            let source_of = |len: usize| -> String {
                let mut sources: Vec<&str> = Vec::new();
                for (_, s, _) in &rewritten[at..at + len] {
                    if sources.last() != Some(&s.as_str()) {
                        sources.push(s);
                    }
                }
                sources.join(" ")
            };
            // A number counts only before a unit: "ten seconds", "a minute".
            if let Some((n, len)) = self.numbers.longest(&plain, at)
                && let Some((unit, unit_len)) = self.units.longest(&plain, at + len)
            {
                out.push(Token {
                    word: Word::Duration(n * unit.seconds()),
                    source: source_of(len + unit_len),
                    position: *position,
                });
                at += len + unit_len;
                continue;
            }
            if let Some((word, len)) = self.words.longest(&plain, at) {
                out.push(Token {
                    word,
                    source: source_of(len),
                    position: *position,
                });
                at += len;
                continue;
            }
            out.push(Token {
                word: Word::Plain(plain[at].clone()),
                source: source_start.clone(),
                position: *position,
            });
            at += 1;
        }
        out
    }

    /// Whether a word is a particle that may trail a verb ("up", "down").
    pub fn is_particle(&self, word: &str) -> bool {
        self.particles.contains(word)
    }

    /// How many of the plain words `ahead` a filler that may open a question covers
    /// ("um", "ok so", "mister robot"); 0 when none opens them.
    pub fn opening_filler(&self, ahead: &[&str]) -> usize {
        self.opening.opening(ahead)
    }

    /// How many of the plain words `ahead` a filler that may close a question covers
    /// ("then", "or what", "if you know"); 0 when none opens them.
    pub fn closing_filler(&self, ahead: &[&str]) -> usize {
        self.closing.opening(ahead)
    }

    /// How many of the plain words `ahead` a question tag covers ("right", "isn't
    /// that so"); 0 when none opens them.
    pub fn question_tag(&self, ahead: &[&str]) -> usize {
        self.tags.opening(ahead)
    }

    /// Whether a word opens a noun phrase and adds nothing ("the", "a").
    pub fn is_determiner(&self, word: &str) -> bool {
        self.determiners.contains(word)
    }

    /// Whether the lexicon or the grammar knows the word.
    pub fn knows(&self, word: &str) -> bool {
        self.known
            .binary_search_by(|k| k.as_str().cmp(word))
            .is_ok()
            || self.known.iter().any(|k| k.split(' ').any(|w| w == word))
    }

    /// The known word or phrase nearest to `word` in spelling, when it is close enough
    /// to be a slip ("tuch" → "touch").
    pub fn nearest(&self, word: &str) -> Option<&str> {
        let limit = match word.chars().count() {
            // Too short to tell a slip from another word ("why" is not "who").
            0..MIN_CORRECTED_LEN => return None,
            _ => 2,
        };
        self.known
            .iter()
            .map(|k| (edit_distance(word, k), k))
            .filter(|(d, _)| *d <= limit && *d > 0)
            .min_by_key(|(d, k)| (*d, k.len()))
            .map(|(_, k)| k.as_str())
    }
}

/// The enum value a section key names, by its serde name ("pick_up", "green").
pub(crate) fn named<T: serde::de::DeserializeOwned>(key: &str) -> Option<T> {
    serde_json::from_value(serde_json::Value::String(key.to_owned())).ok()
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

static LEXICON: LazyLock<Result<Lexicon, LexiconError>> = LazyLock::new(Lexicon::load);

/// The lexicon (read once).
pub fn lexicon() -> Result<&'static Lexicon, &'static LexiconError> {
    LEXICON.as_ref()
}

/// Contractions as they are often typed, without the apostrophe; only those that are
/// no other word ("its", "were", "well" are left alone).
const UNMARKED_CONTRACTIONS: &[(&str, &str)] = &[
    ("whats", "what is"),
    ("wheres", "where is"),
    ("whos", "who is"),
    ("thats", "that is"),
    ("didnt", "did not"),
    ("dont", "do not"),
    ("doesnt", "does not"),
    ("havent", "have not"),
    ("hasnt", "has not"),
    ("isnt", "is not"),
    ("wasnt", "was not"),
    ("arent", "are not"),
    ("werent", "were not"),
    ("cant", "can not"),
    ("wont", "will not"),
    ("im", "i am"),
    ("ive", "i have"),
];

/// The word [`marked_tokens`] leaves for an "'s" that is either "is" or a possessive.
const POSSESSIVE: &str = "'s";
/// How far back from a possessive its noun phrase's determiner is looked for ("the
/// small red ball's").
const MAX_POSSESSOR_WORDS: usize = 4;

/// Lower-cases, expands the contractions a spoken question carries ("what's",
/// "I'm", "haven't"), and splits into words; punctuation other than the hyphen of
/// a compound ("medium-sized") separates words and is dropped.
pub fn tokens(text: &str) -> Vec<String> {
    marked_tokens(text)
        .into_iter()
        .map(|w| if w == POSSESSIVE { "is".to_owned() } else { w })
        .collect()
}

/// As [`tokens`], with each "'s" left as the word [`POSSESSIVE`]: only the words
/// after it tell "is" from a possessive.
fn marked_tokens(text: &str) -> Vec<String> {
    let lower = text.to_lowercase().replace(['’', '‘'], "'");
    let expanded = lower
        .replace("can't", "can not")
        .replace("won't", "will not")
        .replace("n't", " not")
        .replace("'m", " am")
        .replace("'re", " are")
        .replace("'ve", " have")
        .replace("'ll", " will")
        .replace("'d", " did")
        .replace("'s", " 's ");
    expanded
        .split(|c: char| !(c.is_alphanumeric() || c == '-' || c == '\''))
        .flat_map(|w| {
            if w == POSSESSIVE {
                vec![w]
            } else {
                w.split('\'').collect()
            }
        })
        .map(|w| w.trim_matches('-'))
        .filter(|w| !w.is_empty())
        .flat_map(|w| {
            // The same contractions typed without their apostrophe ("whats", "didnt").
            let whole = UNMARKED_CONTRACTIONS
                .iter()
                .find(|(short, _)| *short == w)
                .map_or(w, |(_, long)| long);
            whole.split(' ').map(str::to_owned).collect::<Vec<_>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(text: &str) -> Vec<Word> {
        lexicon()
            .unwrap()
            .read(text)
            .into_iter()
            .map(|t| t.word)
            .collect()
    }

    #[test]
    fn the_lexicon_file_loads() {
        let lexicon = lexicon().unwrap();
        assert!(lexicon.known.len() > 300, "{}", lexicon.known.len());
    }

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
    fn synonyms_are_read_as_one_word() {
        for verb in ["picked up", "lifted", "grabbed", "took", "raised"] {
            assert_eq!(words(verb), [Word::Verb(Action::PickUp)], "{verb}");
        }
        for verb in ["set down", "placed", "dropped", "put back"] {
            assert_eq!(words(verb), [Word::Verb(Action::PutDown)], "{verb}");
        }
        for verb in ["tapped", "poked", "touched"] {
            assert_eq!(words(verb), [Word::Verb(Action::Touch)], "{verb}");
        }
        for verb in ["pointed at", "showed me", "indicated"] {
            assert_eq!(words(verb), [Word::Verb(Action::PointAt)], "{verb}");
        }
        for verb in ["pushed", "slid", "moved"] {
            assert_eq!(words(verb), [Word::Verb(Action::Move)], "{verb}");
        }
        assert_eq!(words("colour"), words("color"));
        assert_eq!(words("cube"), [Word::Shape(Shape::Box)]);
        assert_eq!(words("gray"), [Word::Colour(ColourName::Grey)]);
        assert_eq!(words("thing"), [Word::Noun]);
        assert_eq!(words("little"), [Word::Size(SizeClass::Small)]);
    }

    #[test]
    fn numbers_count_only_before_a_unit() {
        assert_eq!(words("ten seconds"), [Word::Duration(10.0)]);
        assert_eq!(words("a minute"), [Word::Duration(60.0)]);
        assert_eq!(
            words("the green one"),
            [
                Word::Plain("the".into()),
                Word::Colour(ColourName::Green),
                Word::Noun
            ]
        );
    }

    #[test]
    fn rewrites_keep_the_speakers_words() {
        let tokens = lexicon().unwrap().read("did you see me grab the cube");
        assert_eq!(tokens[0].word, Word::Plain("did".into()));
        assert_eq!(tokens[0].source, "did you see me");
        assert_eq!(tokens[2].source, "grab");
        assert_eq!(tokens[2].position, 5);
    }

    #[test]
    fn the_side_right_before_now_stays_a_side() {
        let mut expected = words("is it on my right");
        expected.extend(words("now"));
        assert_eq!(words("is it on my right now"), expected);
        assert_eq!(words("is it there right now"), words("is it there now"));
    }

    #[test]
    fn slips_get_the_nearest_known_word() {
        let lexicon = lexicon().unwrap();
        assert_eq!(lexicon.nearest("tuched"), Some("touched"));
        assert_eq!(lexicon.nearest("yelow"), Some("yellow"));
        assert_eq!(lexicon.nearest("xylophone"), None);
    }
}

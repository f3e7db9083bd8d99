//! The grammar: English, read through the [lexicon](super::lexicon), into a typed
//! [`Query`] (or a conditional command). A recursive-descent parser over the lexicon's
//! words, no language model; every synonym is the lexicon's, so the rules below speak
//! of canonical words (a verb's action, a colour, "it").
//!
//! ```text
//! utterance := trigger | question
//! trigger   := ("when"|"whenever"|"if"|"once") "i" VERB [referent] command-words
//! question  := "when" AUX clause [time]              | "how long" AUX clause [time]
//!            | "how many" [referent] (AUX clause | BE "there"|relation)? | "how often" AUX clause
//!            | "where" BE referent [time]            | "where" AUX clause
//!            | ("what"|"which") ATTRIBUTE BE referent [time]
//!            | ("what"|"which") [noun-phrase] AUX clause [ORDINAL] [time]
//!            | ("what"|"which") [noun-phrase] BE ("i" VERB [referent] | "i doing" | predicate)
//!            | "what do you see" | "what did i do" | "what happened to" referent
//!            | AUX clause [time]                       (yes/no: did I touch …)
//!            | BE ("there" referent | "i" VERB [referent] | referent (VERB|"moving"|predicate))
//!            | referent                                (which: "the smallest object")
//! clause    := "i" ["been"] VERB [referent] | referent ["been"] VERB [referent]
//! referent  := DET* (PRONOUN | ANYTHING | premod* [NOUN|SHAPE]) postmod*
//! premod    := COLOUR | SIZE | SUPERLATIVE | ORDINAL
//! postmod   := side ["of" referent] | "near" (landmark|referent) | SUPERLATIVE ["to"|"from"] landmark
//!            | ["that"] "i" [ORDINAL] VERB [ORDINAL] | "except" referent
//! time      := "now" | "at the start" | DURATION "ago" | "in the last" DURATION | "recently"
//!            | ("before"|"after"|"since") (clause | referent)
//! ```
//!
//! The meaning it builds is in [`super::question`].

use super::conversation::Recall;
use super::lexicon::{Lexicon, LexiconError, OrdinalWord, SuperlativeWord, Token, Word, lexicon};
use super::question::{
    Action, Actor, Asked, CommandWords, Comparison, CountOf, Depth, EventPattern, FollowUp,
    History, HistoryAnchor, Landmark, LateralSide, Phase, Query, ReferentDescription, Relation,
    Sequence, Side, Superlative, TimeSpec, TriggerRequest, Utterance, Viewer, Which,
};
use crate::situation::moment::SizeClass;

/// "recently", "just now": this many seconds back.
pub const RECENT_S: f64 = 30.0;

/// An example of each kind of question, offered when a question is not understood.
const EXAMPLES: &[(&str, &str)] = &[
    ("when", "when did I touch the green one"),
    ("how", "how long did I hold the red box"),
    ("where", "where is the red box"),
    ("what", "what colour is the cylinder"),
    ("which", "which one did I touch first"),
    ("did", "did I touch the green one"),
    ("is", "is there a purple one"),
    ("yes_no", "did I pick up the blue box"),
];

/// A question or description the grammar could not take: which word, what it
/// expected there, and the nearest form it does understand.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("could not understand \"{text}\": {problem}")]
pub struct ParseError {
    /// The sentence as given.
    pub text: String,
    /// What was not understood, naming the word and what was expected instead.
    pub problem: String,
    /// The word that could not be placed (absent when the sentence ended too soon).
    pub word: Option<String>,
    /// Where that word is, counting words from 1.
    pub position: Option<usize>,
    /// A known word spelt like it ("touch" for "tuch"), when there is one.
    pub suggestion: Option<String>,
    /// A question of the same kind that is understood, to rephrase by.
    pub example: String,
}

/// Why a sentence cannot be parsed at all.
#[derive(Debug, thiserror::Error)]
pub enum GrammarError {
    /// The words were not understood.
    #[error(transparent)]
    NotUnderstood(#[from] Box<ParseError>),
    /// The lexicon file is broken (a build defect).
    #[error(transparent)]
    Lexicon(#[from] &'static LexiconError),
}

/// Parses a question or a conditional command.
pub fn parse(text: &str) -> Result<Utterance, GrammarError> {
    let mut parser = Parser::new(text)?;
    if let Some(follow) = parser.follow_up() {
        return Ok(Utterance::FollowUp(follow));
    }
    let utterance = match parser.trigger() {
        Ok(Some(trigger)) => Ok(Utterance::Trigger(trigger)),
        Ok(None) => parser
            .question()
            .and_then(|q| parser.finish().map(|()| Utterance::Question(q))),
        Err(problem) => Err(problem),
    };
    utterance.map_err(|problem| Box::new(parser.error(problem)).into())
}

/// Parses a question that stands on its own: a conditional command is refused, and
/// so is a follow-up ("and the yellow one?") that needs a question before it.
pub fn parse_question(text: &str) -> Result<Query, GrammarError> {
    match parse(text)? {
        Utterance::Question(query) => Ok(query),
        Utterance::FollowUp(follow) => {
            match super::conversation::follow_up(&follow, &Recall::default(), text.trim()) {
                Ok(query) => Ok(query),
                Err(_) => Err(refused(
                    text,
                    "a question of its own (this one follows up a previous question)",
                )?),
            }
        }
        Utterance::Trigger(_) => Err(refused(
            text,
            "a question, not a command to wait for something",
        )?),
    }
}

/// The error for a sentence that parses but is not what was asked for.
fn refused(text: &str, expected: &str) -> Result<GrammarError, GrammarError> {
    let parser = Parser::new(text)?;
    Ok(Box::new(parser.error(Problem {
        at: 0,
        expected: expected.to_owned(),
    }))
    .into())
}

/// What the parser expected where it stopped (a token index).
#[derive(Clone, Debug)]
pub(crate) struct Problem {
    at: usize,
    expected: String,
}

/// Inside the parser a failure is a [`Problem`]; [`Parser::error`] adds the sentence.
pub(crate) type Parse<T> = Result<T, Problem>;

/// The parser's cursor over one sentence's tokens. Shared with [`super::imagine`].
pub(crate) struct Parser {
    text: String,
    tokens: Vec<Token>,
    pos: usize,
    lexicon: &'static Lexicon,
    /// Whether a "not"/"never" was read in the question's clause.
    negated: bool,
    /// An ordinal adverb read before a verb ("when did I first touch it"), for the
    /// clause being read.
    occurrence: Option<Which>,
}

/// Auxiliaries of the past and of the present simple.
const AUXILIARIES: [&str; 7] = ["did", "do", "does", "have", "has", "had", "can"];
/// Forms of "be".
const BE: [&str; 5] = ["is", "am", "are", "was", "were"];
/// Words that turn a clause into its negation.
const NEGATIONS: [&str; 3] = ["not", "never", "no"];
/// Adverbs before a verb that change nothing of what is asked.
const ADVERBS: [&str; 8] = [
    "just", "ever", "already", "also", "actually", "really", "still", "now",
];

impl Parser {
    pub(crate) fn new(text: &str) -> Result<Self, GrammarError> {
        let lexicon = lexicon()?;
        Ok(Self {
            text: text.trim().to_owned(),
            tokens: lexicon.read(text),
            pos: 0,
            lexicon,
            negated: false,
            occurrence: None,
        })
    }

    pub(crate) fn error(&self, problem: Problem) -> ParseError {
        let token = self.tokens.get(problem.at);
        let example = self.example();
        match token {
            Some(token) => {
                let first = token.source.split(' ').next().unwrap_or(&token.source);
                let suggestion = if self.lexicon.knows(first) {
                    None
                } else {
                    self.lexicon.nearest(first).map(str::to_owned)
                };
                let slip = suggestion
                    .as_deref()
                    .map(|s| format!(" (did you mean '{s}'?)"))
                    .unwrap_or_default();
                ParseError {
                    text: self.text.clone(),
                    problem: format!(
                        "expected {} at word {} ('{}'){slip}",
                        problem.expected, token.position, token.source
                    ),
                    word: Some(token.source.clone()),
                    position: Some(token.position),
                    suggestion,
                    example,
                }
            }
            None => ParseError {
                text: self.text.clone(),
                problem: format!("expected {}, but the sentence ended", problem.expected),
                word: None,
                position: None,
                suggestion: None,
                example,
            },
        }
    }

    /// An understood question of the kind this sentence seems to be.
    fn example(&self) -> String {
        let opener = self.tokens.iter().find_map(Token::plain).unwrap_or("");
        let kind = match opener {
            "did" | "do" | "does" | "have" | "has" | "had" => "did",
            "is" | "are" | "am" | "was" | "were" => "is",
            other => other,
        };
        EXAMPLES
            .iter()
            .find(|(k, _)| *k == kind)
            .or_else(|| EXAMPLES.iter().find(|(k, _)| *k == "yes_no"))
            .map_or_else(String::new, |(_, e)| (*e).to_owned())
    }

    pub(crate) fn expected(&self, what: &str) -> Problem {
        Problem {
            at: self.pos,
            expected: what.to_owned(),
        }
    }

    fn peek(&self) -> Option<&Word> {
        self.tokens.get(self.pos).map(|t| &t.word)
    }

    fn peek_plain(&self) -> Option<&str> {
        self.tokens.get(self.pos).and_then(Token::plain)
    }

    fn peek_plain_at(&self, ahead: usize) -> Option<&str> {
        self.tokens.get(self.pos + ahead).and_then(Token::plain)
    }

    pub(crate) fn at_end(&self) -> bool {
        self.pos >= self.tokens.len()
    }

    fn bump(&mut self) {
        self.pos += 1;
    }

    pub(crate) fn eat(&mut self, word: &str) -> bool {
        let hit = self.peek_plain() == Some(word);
        if hit {
            self.bump();
        }
        hit
    }

    pub(crate) fn eat_any(&mut self, words: &[&str]) -> bool {
        let hit = self.peek_plain().is_some_and(|w| words.contains(&w));
        if hit {
            self.bump();
        }
        hit
    }

    /// Eats the whole sequence or nothing.
    pub(crate) fn eat_seq(&mut self, words: &[&str]) -> bool {
        let hit = words
            .iter()
            .enumerate()
            .all(|(i, w)| self.peek_plain_at(i) == Some(w));
        if hit {
            self.pos += words.len();
        }
        hit
    }

    /// Eats a verb of this action ("put", "place" for putting down).
    pub(crate) fn eat_verb(&mut self, action: Action) -> bool {
        self.eat_word(&Word::Verb(action))
    }

    fn eat_word(&mut self, word: &Word) -> bool {
        let hit = self.peek() == Some(word);
        if hit {
            self.bump();
        }
        hit
    }

    /// A verb, if one comes next (a leading "been"/"being"/"get" of a passive, and
    /// adverbs that change nothing — "just", "ever", "last" — aside).
    fn verb(&mut self) -> Option<Action> {
        let start = self.pos;
        let mut occurrence = None;
        loop {
            if self.eat_any(&ADVERBS) {
                continue;
            }
            match self.ordinal() {
                Some(which) => occurrence = Some(which),
                None => break,
            }
        }
        self.eat_any(&["been", "being", "get", "got", "gotten"]);
        match self.peek() {
            Some(Word::Verb(action)) => {
                let mut action = *action;
                self.bump();
                // "did it get moved": "get" is the passive's, the verb follows.
                let passive_get = self.pos >= 1
                    && matches!(
                        self.tokens[self.pos - 1].source.as_str(),
                        "get" | "got" | "gotten"
                    );
                if passive_get && let Some(Word::Verb(next)) = self.peek() {
                    action = *next;
                    self.bump();
                }
                if occurrence.is_some() {
                    self.occurrence = occurrence;
                }
                Some(action)
            }
            _ => {
                self.pos = start;
                None
            }
        }
    }

    fn ordinal(&mut self) -> Option<Which> {
        let which = match self.peek() {
            Some(Word::Ordinal(o)) => ordinal_which(*o),
            _ => return None,
        };
        self.bump();
        Some(which)
    }

    /// "the first time", "for the second time", "the last time": which occurrence
    /// of a happening (the cursor is back where it was when none follows).
    fn occurrence_phrase(&mut self) -> Option<Which> {
        let start = self.pos;
        self.eat("for");
        let _ = self.eat("the") || self.eat("a");
        if let Some(which) = self.ordinal()
            && self.eat("time")
        {
            return Some(which);
        }
        self.pos = start;
        None
    }

    /// The occurrence a clause just read names: an ordinal adverb before its verb, or
    /// a phrase after it ("the second time").
    fn take_occurrence(&mut self) -> Option<Which> {
        let after = self.occurrence_phrase();
        after.or(self.occurrence.take())
    }

    /// Particles trailing a verb or its object ("pick it up").
    fn particles(&mut self) {
        while let Some(word) = self.peek_plain() {
            let ends_phrase = !matches!(self.peek_plain_at(1), Some("the" | "my" | "your"));
            if self.lexicon.is_particle(word) && ends_phrase {
                self.bump();
            } else {
                break;
            }
        }
    }

    /// The plain words from the cursor on, up to the first classed one.
    fn plain_ahead(&self) -> Vec<&str> {
        self.tokens[self.pos.min(self.tokens.len())..]
            .iter()
            .map_while(Token::plain)
            .collect()
    }

    /// Eats a phrase of plain words that `covered` recognises; whether one was eaten.
    fn eat_phrase(&mut self, covered: fn(&Lexicon, &[&str]) -> usize) -> bool {
        let n = covered(self.lexicon, &self.plain_ahead());
        self.pos += n;
        n > 0
    }

    /// Accepts trailing fillers and then the end of the sentence.
    pub(crate) fn finish(&mut self) -> Parse<()> {
        while self.eat_phrase(Lexicon::closing_filler) {}
        if self.at_end() {
            Ok(())
        } else {
            Err(self.expected("the end of the question"))
        }
    }

    /// Words a question may open with that add nothing ("and", "so").
    fn openers(&mut self) {
        while self.eat_phrase(Lexicon::opening_filler) || self.eat_word(&Word::FollowUp) {}
    }

    /// "not", "never": noted for the question, which then asks about the objects
    /// the happening did not involve.
    fn negation(&mut self) {
        while self.eat_any(&NEGATIONS) {
            self.negated = true;
        }
    }

    /// A question tag after a statement: "didn't I", "did you", or one of the
    /// lexicon's ("right", "correct").
    fn question_tag(&mut self) {
        let start = self.pos;
        if self.eat_any(&AUXILIARIES) || self.eat_any(&BE) {
            self.negation();
            if self.eat_any(&["i", "you", "it", "that"]) {
                return;
            }
            self.pos = start;
        }
        self.eat_phrase(Lexicon::question_tag);
    }

    /// "I" (the lexicon reads "my hand", "my finger" as "i").
    fn human(&mut self) -> bool {
        self.eat("i")
    }

    // ---- conditional commands ----

    /// "when I touch the blue one, give me the red one"; `None` when the sentence is
    /// not one (the cursor is back where it was).
    fn trigger(&mut self) -> Parse<Option<TriggerRequest>> {
        let start = self.pos;
        self.openers();
        let repeat = if self.eat("whenever") || self.eat_seq(&["every", "time"]) {
            true
        } else if self.eat_any(&["when", "if", "once"]) || self.eat_seq(&["as", "soon", "as"]) {
            false
        } else {
            self.pos = start;
            return Ok(None);
        };
        let clause_start = self.pos;
        let Ok(when) = self.clause() else {
            self.pos = start;
            return Ok(None);
        };
        if self.at_end() || !matches!(when.actor, Actor::Hand) || clause_start == self.pos {
            self.pos = start;
            return Ok(None);
        }
        let command_start = self.pos;
        while self.eat_any(&["then", "please"]) {}
        let words: Vec<String> = self.tokens[self.pos..]
            .iter()
            .map(|t| t.source.clone())
            .collect();
        let mut objects = Vec::new();
        while !self.at_end() {
            let at = self.pos;
            match self.referent() {
                Ok(referent) if self.pos > at => objects.push(referent),
                _ => self.pos = at + 1,
            }
        }
        if words.is_empty() || command_start == self.tokens.len() {
            return Err(self.expected("what to do then (\"…, give me the red one\")"));
        }
        Ok(Some(TriggerRequest {
            when,
            then: CommandWords {
                words: words.join(" "),
                objects,
            },
            repeat,
        }))
    }

    // ---- follow-ups ----

    /// "and the yellow one?", "what about the box", "when?", "how long for?", "where
    /// to?", "which one?": a question read against the previous one; `None` when the
    /// sentence is not one (the cursor is back where it was).
    fn follow_up(&mut self) -> Option<FollowUp> {
        let start = self.pos;
        let mut marked = false;
        loop {
            if self.eat_word(&Word::FollowUp) {
                marked = true;
            } else if !self.eat_phrase(Lexicon::opening_filler) {
                break;
            }
        }
        let body = self.pos;
        if let Some((ask, count)) = self.bare_question_word() {
            let destination = ask == Asked::Where && self.eat("to");
            if self.finish().is_ok() {
                return Some(FollowUp {
                    ask: Some(ask),
                    count,
                    referent: None,
                    marked: true,
                    destination,
                });
            }
        }
        self.pos = body;
        if self.starts_referent()
            && let Ok(referent) = self.referent()
            && self.finish().is_ok()
        {
            return Some(FollowUp {
                ask: None,
                count: None,
                referent: Some(referent),
                marked,
                destination: false,
            });
        }
        self.pos = start;
        None
    }

    /// A question word with nothing to ask about but the previous question's
    /// happening: "when (was that)", "how long (did it last)", "where (to)", "which
    /// one (was it)", "how often".
    fn bare_question_word(&mut self) -> Option<(Asked, Option<CountOf>)> {
        let asked = if self.eat("when") || self.eat_seq(&["since", "when"]) {
            (Asked::When, None)
        } else if self.eat_seq(&["how", "long"]) {
            (Asked::HowLong, None)
        } else if self.eat_seq(&["how", "often"]) {
            (Asked::HowMany, Some(CountOf::Times))
        } else if self.eat("where") {
            return Some((Asked::Where, None));
        } else if self.eat_any(&["which", "what"]) {
            if !(self.eat_word(&Word::Noun) || self.eat_word(&Word::Anything)) {
                return None;
            }
            (Asked::Which, None)
        } else {
            return None;
        };
        // "was that", "did it last", "did that happen", "was it".
        if self.eat_any(&AUXILIARIES) || self.eat_any(&BE) {
            let _ = self.eat_word(&Word::Pronoun) || self.eat("that");
            let _ = self.eat_any(&["happen", "take", "end"])
                || self.eat_word(&Word::Ordinal(OrdinalWord::Last));
        }
        Some(asked)
    }

    // ---- questions ----

    fn question(&mut self) -> Parse<Query> {
        let mut query = self.question_kind()?;
        // A negative yes/no ("didn't I touch it") asks the same as the positive one;
        // a negative "which" or "how many" asks for the objects left out.
        query.negated = self.negated
            && query.event.is_some()
            && matches!(query.ask, Asked::Which | Asked::HowMany);
        bind_pronouns(&mut query);
        Ok(query)
    }

    fn question_kind(&mut self) -> Parse<Query> {
        self.openers();
        if self.peek_plain() == Some("i") {
            // "I touched the red one, didn't I?", "you saw me grab it, right?": a
            // statement with a question tag, or said as a question. "I never touched
            // it, did I?" asks the same as "did I touch it".
            let event = self.clause()?;
            let time = self.time(Some(&event))?;
            self.question_tag();
            return Ok(Query::new(Asked::YesNo).event(event).at(time));
        }
        if self.eat_any(&["whether", "if"]) {
            // "(do you know) whether I touched the red one".
            let event = self.clause()?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::YesNo).event(event).at(time));
        }
        if self.eat("when") {
            let _ = self.eat_any(&AUXILIARIES) || self.eat_any(&BE);
            // "when was the first time I touched it".
            let before = self.occurrence_phrase();
            let event = self.occurring(before)?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::When).event(event).at(time));
        }
        if self.eat("how") {
            return self.how();
        }
        if self.eat("where") {
            return self.where_question();
        }
        if self.eat_any(&["what", "which"]) {
            return self.what();
        }
        if self.eat_verb(Action::PointAt) && self.starts_referent() {
            // "show me the red one", "point to the biggest": where it is.
            let referent = self.referent()?;
            let time = self.time(None)?;
            return Ok(Query::new(Asked::Where).referent(referent).at(time));
        }
        if self.eat("who") {
            // "who touched the red box": the hand is the only one who can.
            let _ = self.eat_any(&AUXILIARIES) || self.eat_any(&BE);
            let event = self.hand_does("a verb after 'who'")?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::YesNo).event(event).at(time));
        }
        if let Some(aux) = self.peek_plain().map(str::to_owned)
            && AUXILIARIES.contains(&aux.as_str())
        {
            self.bump();
            return self.did(&aux);
        }
        if let Some(be) = self.peek_plain().map(str::to_owned)
            && BE.contains(&be.as_str())
        {
            self.bump();
            return self.be(&be);
        }
        if let Some(query) = self.attribute_of()? {
            // "(tell me) the colour of the ball".
            return Ok(query);
        }
        if self.starts_referent() {
            // "the smallest object?": which one that is.
            let referent = self.referent()?;
            return Ok(Query::new(Asked::Which).referent(referent));
        }
        Err(self.expected(
            "a question starting with 'when', 'what', 'which', 'where', 'how', 'did', 'is' \
             or 'is there'",
        ))
    }

    /// "the colour of the ball": an attribute question, when the words are one.
    fn attribute_of(&mut self) -> Parse<Option<Query>> {
        let Some(Word::Attribute(attribute)) = self.tokens.get(self.pos + 1).map(|t| &t.word)
        else {
            return Ok(None);
        };
        if self.peek_plain() != Some("the") || self.peek_plain_at(2) != Some("of") {
            return Ok(None);
        }
        let attribute = *attribute;
        self.pos += 3;
        let referent = self.referent()?;
        let time = self.time(None)?;
        let mut query = Query::new(Asked::Attribute).referent(referent).at(time);
        query.attribute = Some(attribute);
        Ok(Some(query))
    }

    /// "of them", "of the objects" after "which" or "how many": the whole table.
    fn partitive(&mut self) {
        if !self.eat("of") {
            return;
        }
        while self
            .peek_plain()
            .is_some_and(|w| self.lexicon.is_determiner(w))
        {
            self.bump();
        }
        let _ = self.eat_word(&Word::Noun) || self.eat_word(&Word::Pronoun);
    }

    /// After "how": "how long", "how many", "how often".
    fn how(&mut self) -> Parse<Query> {
        if self.eat("long") {
            let _ = self.eat_any(&AUXILIARIES) || self.eat_any(&BE);
            let event = self.occurring(None)?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::HowLong).event(event).at(time));
        }
        if self.eat("often") {
            let _ = self.eat_any(&AUXILIARIES) || self.eat_any(&BE);
            let event = self.clause()?;
            let time = self.time(Some(&event))?;
            let mut query = Query::new(Asked::HowMany).event(event).at(time);
            query.count = Some(CountOf::Times);
            return Ok(query);
        }
        if !self.eat("many") {
            return Err(self.expected("'long', 'many' or 'often' after 'how'"));
        }
        self.partitive();
        let mut filter = if self.starts_referent() {
            self.referent()?
        } else {
            ReferentDescription::default()
        };
        let mut query = Query::new(Asked::HowMany);
        if let Some(history) = filter.history.take_if(|h| h.anchor.is_none()) {
            // "how many objects I touched": a count of what the happening was done to.
            let event = EventPattern {
                phase: Phase::Start,
                occurrence: None,
                actor: Actor::Hand,
                action: history.action,
                target: (!filter.is_any()).then_some(filter),
            };
            let time = self.time(Some(&event))?;
            query.count = Some(CountOf::Objects);
            return Ok(query.event(event).at(time));
        }
        if self.eat_any(&AUXILIARIES) {
            let mut event = self.clause()?;
            event.target = Some(filter);
            let time = self.time(Some(&event))?;
            query.count = Some(CountOf::Objects);
            return Ok(query.event(event).at(time));
        }
        let be = self.eat_any(&BE);
        if be && let Some(action) = self.verb() {
            let event = EventPattern {
                phase: Phase::Start,
                occurrence: None,
                actor: Actor::Anyone,
                action,
                target: Some(filter),
            };
            let time = self.time(Some(&event))?;
            query.count = Some(CountOf::Objects);
            return Ok(query.event(event).at(time));
        }
        self.eat("there");
        self.predicate_into(&mut filter)?;
        let time = self.time(None)?;
        Ok(query.referent(filter).at(time))
    }

    fn where_question(&mut self) -> Parse<Query> {
        if self.eat_any(&AUXILIARIES) {
            let start = self.pos;
            // "where did the ball start": where it was at the start.
            if self.peek_plain() != Some("i") && self.starts_referent() {
                let referent = self.referent()?;
                if self.eat_any(&["start", "begin", "started", "begun"]) {
                    self.eat("out");
                    return Ok(Query::new(Asked::Where)
                        .referent(referent)
                        .at(TimeSpec::Start));
                }
                self.pos = start;
            }
            let event = self.clause()?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::Where).event(event).at(time));
        }
        if self.peek_plain() == Some("i") {
            // "(tell me) where I put the red one".
            let event = self.clause()?;
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::Where).event(event).at(time));
        }
        let Some(referent) = self.asked_about(&[], "where the red one is")? else {
            return Err(self.expected("'is' or 'did' after 'where'"));
        };
        // "where was it put", "where is the red one placed": the place it was left.
        if let Some(action) = self.verb() {
            let event = EventPattern {
                phase: Phase::Start,
                occurrence: None,
                actor: Actor::Anyone,
                action,
                target: Some(referent),
            };
            let time = self.time(Some(&event))?;
            return Ok(Query::new(Asked::Where).event(event).at(time));
        }
        let time = self.time(None)?;
        Ok(Query::new(Asked::Where).referent(referent).at(time))
    }

    /// The object a question word asks about: "is the red one" (or `auxiliaries` and
    /// it), or as an embedded question has it, "the red one is" (`embedded` shows that
    /// order in the error); `None` when neither follows.
    fn asked_about(
        &mut self,
        auxiliaries: &[&str],
        embedded: &str,
    ) -> Parse<Option<ReferentDescription>> {
        if self.eat_any(&BE) || self.eat_any(auxiliaries) {
            return self.referent().map(Some);
        }
        if !self.starts_referent() {
            return Ok(None);
        }
        let referent = self.referent()?;
        if !self.eat_any(&BE) {
            return Err(self.expected(&format!("'is' after the object ('{embedded}')")));
        }
        Ok(Some(referent))
    }

    /// After "what"/"which".
    fn what(&mut self) -> Parse<Query> {
        if let Some(Word::Attribute(attribute)) = self.peek() {
            let attribute = *attribute;
            self.bump();
            let Some(referent) = self.asked_about(
                &["does", "do", "did", "has", "have"],
                "what colour the ball is",
            )?
            else {
                return Err(self.expected("'is' after the attribute ('what colour is …')"));
            };
            self.eat_any(&["have", "has"]);
            let time = self.time(None)?;
            let mut query = Query::new(Asked::Attribute).referent(referent).at(time);
            query.attribute = Some(attribute);
            return Ok(query);
        }
        if let Some(query) = self.scene_question(ReferentDescription::default())? {
            return Ok(query);
        }
        if self.eat("happened") {
            if self.eat("to") {
                let referent = self.referent()?;
                let time = self.time(None)?;
                return Ok(Query::new(Asked::WhatHappened).referent(referent).at(time));
            }
            let time = self.time(None)?;
            return Ok(Query::new(Asked::WhatHappened).at(time));
        }
        // "which of them", "which of the objects".
        self.partitive();
        // An optional noun phrase: "which red one", "what object".
        let mut head = if self.starts_noun_phrase() {
            self.noun_phrase()?.description
        } else {
            ReferentDescription::default()
        };
        if self.peek_plain() == Some("i") {
            // "(tell me) what I touched", "which ones I haven't moved".
            return self.which_event(head);
        }
        if let Some(query) = self.scene_question(head.clone())? {
            // "what objects do you see", "which red ones are there".
            return Ok(query);
        }
        if self.eat_any(&AUXILIARIES) {
            self.negation();
            if self.peek_plain() == Some("i")
                && matches!(self.peek_plain_at(1), Some("do" | "done" | "did"))
            {
                self.pos += 2;
                let time = self.time(None)?;
                return Ok(Query::new(Asked::WhatHappened).at(time));
            }
            if self.peek_plain() != Some("i")
                && let Some(action) = self.verb()
            {
                // "which one has been moved".
                return self.which_done_to(head, action);
            }
            return self.which_event(head);
        }
        if let Some(be) = self.peek_plain().map(str::to_owned)
            && BE.contains(&be.as_str())
        {
            self.bump();
            if head.is_any()
                && let Some(query) = self.attribute_of()?
            {
                // "what is the colour of the ball".
                return Ok(query);
            }
            let present = matches!(be.as_str(), "is" | "am" | "are");
            if self.human() {
                if self.eat("doing") {
                    self.eat("now");
                    return Ok(Query::new(Asked::Doing));
                }
                let action = self
                    .verb()
                    .ok_or_else(|| self.expected("a verb ('what am I holding')"))?;
                self.particles();
                let event = EventPattern {
                    phase: Phase::Start,
                    occurrence: None,
                    actor: Actor::Hand,
                    action,
                    target: (!head.is_any()).then_some(head),
                };
                let time = match self.time(Some(&event))? {
                    TimeSpec::Default if present => TimeSpec::Now,
                    other => other,
                };
                return Ok(Query::new(Asked::Which).event(event).at(time));
            }
            if self.eat("happening") {
                self.eat("now");
                return Ok(Query::new(Asked::Doing));
            }
            if let Some(action) = self.verb() {
                // "which one was moved", "what was picked up".
                return self.which_done_to(head, action);
            }
            let set_question = head.is_any() && !self.starts_noun_phrase();
            self.predicate_into(&mut head)?;
            let time = self.time(None)?;
            // "what is on my left": every object there; "which one is on my left": one.
            let only_location =
                head.superlative.is_none() && !head.has_attributes() && !head.pronoun;
            if set_question && only_location && head.relation.is_some() {
                return Ok(Query::new(Asked::Scene).referent(head).at(time));
            }
            if head.is_any() {
                return Err(self.expected("an object ('which one is the biggest')"));
            }
            return Ok(Query::new(Asked::Which).referent(head).at(time));
        }
        if let Some(action) = self.verb() {
            // "which one moved", "what touched the red box".
            return self.which_done_to(head, action);
        }
        Err(self.expected("'did I', 'is' or an attribute after 'what'/'which'"))
    }

    /// "(what) do you see [on your right]", "(what) was there [a minute ago]": the
    /// scene, or what of it fits `filter` and the relation after.
    fn scene_question(&mut self, mut filter: ReferentDescription) -> Parse<Option<Query>> {
        let is_there = self.peek_plain().is_some_and(|w| BE.contains(&w))
            && self.peek_plain_at(1) == Some("there");
        if is_there {
            self.pos += 2;
        } else if !self.eat_seq(&["do", "you", "see"]) {
            return Ok(None);
        }
        self.predicate_into(&mut filter)?;
        let time = self.time(None)?;
        let query = Query::new(Asked::Scene).at(time);
        Ok(Some(if filter.is_any() {
            query
        } else {
            query.referent(filter)
        }))
    }

    /// Which object (of those `head` describes) had `action` done to it, by anyone.
    fn which_done_to(&mut self, head: ReferentDescription, action: Action) -> Parse<Query> {
        let event = EventPattern {
            phase: Phase::Start,
            occurrence: None,
            actor: Actor::Anyone,
            action,
            target: (!head.is_any()).then_some(head),
        };
        let time = self.time(Some(&event))?;
        Ok(Query::new(Asked::Which).event(event).at(time))
    }

    /// "[which one] did I touch first", "what did I pick up after the green one".
    fn which_event(&mut self, head: ReferentDescription) -> Parse<Query> {
        let mut event = self.clause()?;
        // "which one did I first touch" asks for the object of that occurrence.
        let ordinal = event.occurrence.take().or_else(|| self.ordinal());
        let time = self.time(Some(&event))?;
        let ordinal = ordinal.or_else(|| self.ordinal());
        if !head.is_any() {
            event.target = Some(head.clone());
        }
        if let Some(which) = ordinal {
            // "which did I touch first": the object of that occurrence.
            let mut referent = head;
            referent.history = Some(History {
                action: event.action,
                which,
                anchor: None,
            });
            return Ok(Query::new(Asked::Which).referent(referent).at(time));
        }
        Ok(Query::new(Asked::Which).event(event).at(time))
    }

    /// After an auxiliary: "did I touch …", "has the red box been moved".
    fn did(&mut self, aux: &str) -> Parse<Query> {
        let event = self.clause()?;
        let time = self.time(Some(&event))?;
        let time = match (aux, &time) {
            ("do" | "does", TimeSpec::Default) if event_is_state(&event) => TimeSpec::Now,
            _ => time,
        };
        Ok(Query::new(Asked::YesNo).event(event).at(time))
    }

    /// After a form of "be": existence, the hand's state, an object's state.
    fn be(&mut self, be: &str) -> Parse<Query> {
        let present = matches!(be, "is" | "am" | "are");
        // "isn't there a green ball" asks the same as "is there".
        self.negation();
        if self.eat("there") {
            let mut referent = if self.starts_referent() {
                self.referent()?
            } else {
                ReferentDescription::default()
            };
            self.predicate_into(&mut referent)?;
            let time = self.time(None)?;
            let time = match time {
                TimeSpec::Default if !present => TimeSpec::Start,
                other => other,
            };
            return Ok(Query::new(Asked::YesNo).referent(referent).at(time));
        }
        if self.human() {
            let event = self.hand_does("a verb ('am I touching …')")?;
            let time = self.time(Some(&event))?;
            let time = match time {
                TimeSpec::Default if present => TimeSpec::Now,
                other => other,
            };
            return Ok(Query::new(Asked::YesNo).event(event).at(time));
        }
        let mut subject = self.referent()?;
        let more = match subject.superlative {
            // "is the red one closer to me than …": read into the subject's phrase.
            Some(more) if self.peek_plain() == Some("than") => {
                self.bump();
                subject.superlative = None;
                Some(more)
            }
            _ => self.comparative()?,
        };
        if let Some(more) = more {
            let than = self.referent()?;
            let time = self.time(None)?;
            let mut query = Query::new(Asked::YesNo).referent(subject).at(time);
            query.compare = Some(Comparison { more, than });
            return Ok(query);
        }
        if self.eat("still") {
            let event = EventPattern {
                phase: Phase::Start,
                occurrence: None,
                actor: Actor::Object(subject),
                action: Action::StopMoving,
                target: None,
            };
            return Ok(Query::new(Asked::YesNo).event(event).at(TimeSpec::Now));
        }
        if let Some(action) = self.verb() {
            let event = if action == Action::Move && present {
                // "is the red one moving": its motion now.
                EventPattern {
                    phase: Phase::Start,
                    occurrence: None,
                    actor: Actor::Object(subject),
                    action,
                    target: None,
                }
            } else {
                EventPattern {
                    phase: Phase::Start,
                    occurrence: None,
                    actor: Actor::Anyone,
                    action,
                    target: Some(subject),
                }
            };
            self.particles();
            let event = if self.by_me() {
                EventPattern {
                    phase: Phase::Start,
                    actor: Actor::Hand,
                    ..event
                }
            } else {
                event
            };
            let time = self.time(Some(&event))?;
            let time = match time {
                TimeSpec::Default if present && action == Action::Move => TimeSpec::Now,
                other => other,
            };
            return Ok(Query::new(Asked::YesNo).event(event).at(time));
        }
        // "is the red one on my left", "is the ball green", "is it the biggest".
        let mut predicate = ReferentDescription::default();
        self.predicate_into(&mut predicate)?;
        if predicate.is_any() {
            // The relation or superlative went to the subject's noun phrase ("the red
            // box on my left"): it is what is asked.
            predicate.relation = subject.relation.take();
            predicate.superlative = subject.superlative.take();
        }
        let time = self.time(None)?;
        let query = Query::new(Asked::YesNo).referent(subject).at(time);
        if predicate.is_any() {
            // "is the green ball (on the table)": whether it is there.
            return Ok(query);
        }
        Ok(with_predicate(query, predicate))
    }

    /// "bigger than", "closer to me than": the measure of a comparison, when one
    /// follows (the cursor is back where it was if not).
    fn comparative(&mut self) -> Parse<Option<Superlative>> {
        let start = self.pos;
        let more = match self.peek().cloned() {
            Some(Word::Size(SizeClass::Large)) => {
                self.bump();
                Superlative::Largest
            }
            Some(Word::Size(SizeClass::Small)) => {
                self.bump();
                Superlative::Smallest
            }
            Some(Word::Superlative(word)) => {
                self.bump();
                self.superlative_tail(word)?
            }
            _ => return Ok(None),
        };
        if self.eat("than") {
            Ok(Some(more))
        } else {
            self.pos = start;
            Ok(None)
        }
    }

    /// Who did what to which object: "I touched the red one", "the blue one appeared",
    /// "the red box been moved" (a passive: anyone moved it).
    fn clause(&mut self) -> Parse<EventPattern> {
        self.occurrence = None;
        self.negation();
        if self.human() {
            self.negation();
            self.eat_any(&["been", "being"]);
            return self.hand_does("a verb (touch, pick up, put down, point at, move, hold, …)");
        }
        if self.eat_any(&["anyone", "anybody", "someone", "somebody"]) {
            let action = self
                .verb()
                .ok_or_else(|| self.expected("a verb after 'anyone'"))?;
            let target = self.target(action)?;
            return Ok(EventPattern {
                phase: Phase::Start,
                occurrence: self.take_occurrence(),
                actor: Actor::Anyone,
                action,
                target,
            });
        }
        if !self.starts_referent() {
            return Err(self.expected("'I' or an object ('the red box')"));
        }
        let subject = self.referent()?;
        let action = self.verb().ok_or_else(|| {
            self.expected("a verb (touch, pick up, put down, point at, move, appear, …)")
        })?;
        self.particles();
        if action.takes_object() {
            // "the red box (was) moved": done to it, by anyone.
            let by_hand = self.by_me();
            return Ok(EventPattern {
                phase: Phase::Start,
                occurrence: self.take_occurrence(),
                actor: if by_hand { Actor::Hand } else { Actor::Anyone },
                action,
                target: Some(subject),
            });
        }
        Ok(EventPattern {
            phase: Phase::Start,
            occurrence: self.take_occurrence(),
            actor: Actor::Object(subject),
            action,
            target: None,
        })
    }

    /// A clause that may name one occurrence of its happening: before it (`before`,
    /// "the first time …"), in it ("first touch", "the second time"), or by a bare
    /// ordinal after it ("when did I touch it first").
    fn occurring(&mut self, before: Option<Which>) -> Parse<EventPattern> {
        let mut event = self.clause()?;
        if let Some(which) = before.or(event.occurrence).or_else(|| self.ordinal()) {
            event.occurrence = Some(which);
        }
        Ok(event)
    }

    /// "by me" after a passive: the hand did it.
    fn by_me(&mut self) -> bool {
        let start = self.pos;
        if self.eat("by") && (self.human() || self.eat("me")) {
            return true;
        }
        self.pos = start;
        false
    }

    /// After "I": the verb and its object.
    fn hand_does(&mut self, expected: &str) -> Parse<EventPattern> {
        let phase = self.phase();
        let action = self.verb().ok_or_else(|| self.expected(expected))?;
        if phase == Phase::End && !action.lasts() {
            return Err(self.expected("a happening that lasts after 'stop'"));
        }
        let target = self.target(action)?;
        Ok(EventPattern {
            phase,
            occurrence: self.take_occurrence(),
            actor: Actor::Hand,
            action,
            target,
        })
    }

    /// "start touching", "stop touching", "finished pointing at": which end of the
    /// happening the verb that follows names (the cursor is back where it was when
    /// no verb follows, so "stop" alone stays the verb of stopping).
    fn phase(&mut self) -> Phase {
        let start = self.pos;
        while self.eat_any(&ADVERBS) {}
        let phase = match self.peek() {
            Some(Word::Verb(Action::StopMoving)) => Some(Phase::End),
            Some(Word::Plain(w)) => match w.as_str() {
                "start" | "started" | "starting" | "begin" | "began" | "begun" => {
                    Some(Phase::Start)
                }
                "finish" | "finished" | "end" | "ended" | "quit" | "cease" | "ceased" => {
                    Some(Phase::End)
                }
                _ => None,
            },
            _ => None,
        };
        if let Some(phase) = phase
            && self.tokens[self.pos].source.split_whitespace().count() == 1
        {
            self.bump();
            self.eat("to");
            if matches!(self.peek(), Some(Word::Verb(_))) {
                return phase;
            }
        }
        self.pos = start;
        Phase::Start
    }

    /// The object of a verb, if it names one ("touch the red one"; "touch" alone: any).
    fn target(&mut self, action: Action) -> Parse<Option<ReferentDescription>> {
        let target = if action.takes_object() && self.starts_referent() {
            let referent = self.referent()?;
            (!referent.is_any()).then_some(referent)
        } else {
            None
        };
        self.particles();
        Ok(target)
    }

    /// A time phrase, if one follows; `event` is the question's own happening, for
    /// "before the red one" (= before the same action on it).
    fn time(&mut self, event: Option<&EventPattern>) -> Parse<TimeSpec> {
        if self.eat("now") {
            return Ok(TimeSpec::Now);
        }
        if self.eat_seq(&["at", "the", "start"]) {
            return Ok(TimeSpec::Start);
        }
        if let Some(Word::Duration(seconds)) = self.peek() {
            let seconds = *seconds;
            let start = self.pos;
            self.bump();
            if self.eat_any(&["ago", "back", "before", "earlier"]) {
                return Ok(TimeSpec::Ago { seconds });
            }
            self.pos = start;
        }
        let start = self.pos;
        if self.eat_any(&["in", "during", "within", "over", "for"]) {
            self.eat("the");
            let last = self.eat_word(&Word::Ordinal(OrdinalWord::Last)) || self.eat("past");
            if let Some(Word::Duration(seconds)) = self.peek() {
                let seconds = *seconds;
                self.bump();
                return Ok(TimeSpec::Within { seconds });
            }
            if last && let Some(seconds) = self.peek_plain().and_then(unit_seconds) {
                self.bump();
                return Ok(TimeSpec::Within { seconds });
            }
            self.pos = start;
        }
        if self.eat("recently") {
            return Ok(TimeSpec::Within { seconds: RECENT_S });
        }
        let sequence = if self.eat("before") {
            Some(false)
        } else if self.eat_any(&["after", "since"]) {
            Some(true)
        } else {
            None
        };
        if let Some(after) = sequence {
            self.eat("that");
            let anchor = if self.peek_plain() == Some("i") {
                self.clause()?
            } else if matches!(self.peek(), Some(Word::Verb(_))) {
                // "before picking up the red one": the hand's doing.
                self.hand_does("a verb")?
            } else {
                let referent = self.referent()?;
                let action = event.map_or(Action::Touch, |e| e.action);
                EventPattern {
                    phase: Phase::Start,
                    occurrence: None,
                    actor: Actor::Hand,
                    action,
                    target: Some(referent),
                }
            };
            let event = Box::new(anchor);
            return Ok(if after {
                TimeSpec::After { event }
            } else {
                TimeSpec::Before { event }
            });
        }
        Ok(TimeSpec::Default)
    }

    /// Predicates after "is": a relation, a superlative, an attribute or a noun
    /// phrase ("on my left", "the biggest", "red", "the red one"), merged into `into`.
    fn predicate_into(&mut self, into: &mut ReferentDescription) -> Parse<()> {
        loop {
            let start = self.pos;
            if let Some(relation) = self.relation_phrase()? {
                match relation {
                    Phrase::Relation(r) => set_once(&mut into.relation, r, "relation", start)?,
                    Phrase::Superlative(s) => {
                        set_once(&mut into.superlative, s, "superlative", start)?
                    }
                }
                continue;
            }
            if self.starts_noun_phrase() {
                let phrase = self.referent()?;
                merge(into, phrase, start)?;
                continue;
            }
            break;
        }
        Ok(())
    }

    // ---- referents ----

    fn starts_noun_phrase(&self) -> bool {
        matches!(
            self.peek(),
            Some(
                Word::Colour(_)
                    | Word::Size(_)
                    | Word::Shape(_)
                    | Word::Noun
                    | Word::Superlative(_)
                    | Word::Pronoun
                    | Word::Anything
            )
        ) || self.peek_plain().is_some_and(|w| {
            (self.lexicon.is_determiner(w) && w != "that") || matches!(w, "other" | "another")
        }) || matches!(self.peek(), Some(Word::Ordinal(_)))
            && matches!(
                self.tokens.get(self.pos + 1).map(|t| &t.word),
                Some(Word::Noun | Word::Shape(_) | Word::Colour(_) | Word::Size(_))
            )
    }

    /// Whether the next word can open a referent.
    pub(crate) fn starts_referent(&self) -> bool {
        self.starts_noun_phrase()
            || (self.peek_plain() == Some("that") && self.pos + 1 < self.tokens.len())
    }

    /// One noun phrase describing objects, with its relations and history.
    pub(crate) fn referent(&mut self) -> Parse<ReferentDescription> {
        let start = self.pos;
        let NounPhrase {
            mut description,
            has_head,
            which,
        } = self.noun_phrase()?;
        loop {
            let at = self.pos;
            if let Some(phrase) = self.relation_phrase()? {
                match phrase {
                    Phrase::Relation(r) => set_once(&mut description.relation, r, "relation", at)?,
                    Phrase::Superlative(s) => {
                        set_once(&mut description.superlative, s, "superlative", at)?
                    }
                }
            } else if let Some(history) = self.history_clause(which)? {
                set_once(&mut description.history, history, "history clause", at)?;
            } else if let Some(
                Superlative::Nearest { landmark } | Superlative::Farthest { landmark },
            ) = description.superlative.as_mut()
                && matches!(self.peek_plain(), Some("to" | "from"))
                && let Some(from) = self.landmark_tail()
            {
                // "the farthest object from me".
                *landmark = from;
            } else if self.eat("except") {
                let except = self.referent()?;
                description.except = Some(Box::new(except));
            } else if self.eat_seq(&["of", "them"]) || self.eat_seq(&["of", "all"]) {
            } else {
                break;
            }
        }
        if which.is_some() && description.history.is_none() {
            return Err(Problem {
                at: self.pos,
                expected: "'I touched', 'I picked up' or similar after 'first'/'last'".to_owned(),
            });
        }
        let described = has_head
            || description.has_attributes()
            || description.relation.is_some()
            || description.superlative.is_some()
            || description.history.is_some();
        if !described {
            return Err(Problem {
                at: start.max(self.pos),
                expected: "an object (a colour, size or shape, such as 'the small red ball', \
                           or 'the one I touched')"
                    .to_owned(),
            });
        }
        Ok(description)
    }

    /// Determiners, premodifiers and the head noun: "the small red ball".
    pub(crate) fn noun_phrase(&mut self) -> Parse<NounPhrase> {
        let mut description = ReferentDescription::default();
        let mut has_head = false;
        let mut which = None;
        let mut demonstrative = false;
        while self
            .peek_plain()
            .is_some_and(|w| self.lexicon.is_determiner(w))
            && !(self.peek_plain() == Some("that")
                && self.peek_plain_at(1).is_some_and(|w| w == "i"))
        {
            demonstrative |= matches!(self.peek_plain(), Some("that" | "this"));
            self.bump();
        }
        if self.eat_word(&Word::Pronoun) {
            description.pronoun = true;
            return Ok(NounPhrase {
                description,
                has_head: true,
                which,
            });
        }
        if self.eat_word(&Word::Anything) {
            return Ok(NounPhrase {
                description,
                has_head: true,
                which,
            });
        }
        loop {
            let at = self.pos;
            match self.peek().cloned() {
                Some(Word::Colour(colour)) => {
                    set_once(&mut description.colour, colour, "colour", at)?
                }
                Some(Word::Size(size)) => set_once(&mut description.size, size, "size", at)?,
                Some(Word::Superlative(word)) => {
                    self.bump();
                    let superlative = self.superlative_tail(word)?;
                    set_once(&mut description.superlative, superlative, "superlative", at)?;
                    continue;
                }
                Some(Word::Ordinal(ordinal)) => which = Some(ordinal_which(ordinal)),
                Some(Word::Plain(w)) if w == "other" || w == "another" => {
                    description.except = Some(Box::new(ReferentDescription::it()));
                }
                _ => break,
            }
            self.bump();
        }
        match self.peek() {
            Some(Word::Shape(shape)) => {
                let shape = *shape;
                description.shape = Some(shape);
                has_head = true;
                self.bump();
                // "the square block", "the ball thing": a second noun that names the
                // same kind of object adds nothing.
                while matches!(self.peek(), Some(Word::Noun))
                    || self.peek() == Some(&Word::Shape(shape))
                {
                    self.bump();
                }
            }
            Some(Word::Noun) => {
                has_head = true;
                self.bump();
            }
            // A bare "that" ("where is that", "anything other than that"): "it".
            _ if demonstrative
                && description == ReferentDescription::default()
                && which.is_none() =>
            {
                description.pronoun = true;
                has_head = true;
            }
            _ => {}
        }
        Ok(NounPhrase {
            description,
            has_head,
            which,
        })
    }

    /// After a superlative word: its landmark, when one follows ("nearest to me").
    fn superlative_tail(&mut self, word: SuperlativeWord) -> Parse<Superlative> {
        Ok(match word {
            SuperlativeWord::Biggest => Superlative::Largest,
            SuperlativeWord::Smallest => Superlative::Smallest,
            SuperlativeWord::Leftmost => Superlative::Outermost {
                side: self.side_viewer(Side::Left),
            },
            SuperlativeWord::Rightmost => Superlative::Outermost {
                side: self.side_viewer(Side::Right),
            },
            SuperlativeWord::Nearest => Superlative::Nearest {
                landmark: self.landmark_tail().unwrap_or(Landmark::Human),
            },
            SuperlativeWord::Farthest => match self.side() {
                // "furthest to my left": the outermost on that side.
                Some(side) => Superlative::Outermost { side },
                None => Superlative::Farthest {
                    landmark: self.landmark_tail().unwrap_or(Landmark::Human),
                },
            },
        })
    }

    /// "to my left", "on the right": a side of the table, when one follows (the
    /// cursor is back where it was if not).
    fn side(&mut self) -> Option<LateralSide> {
        let at = self.pos;
        match self.relation_phrase() {
            Ok(Some(Phrase::Relation(Relation::OnSide { side }))) => Some(side),
            _ => {
                self.pos = at;
                None
            }
        }
    }

    /// Whether a side of the table follows.
    fn side_follows(&mut self) -> bool {
        let at = self.pos;
        let found = self.side().is_some();
        self.pos = at;
        found
    }

    /// "leftmost from your side": whose side, after an outermost word.
    fn side_viewer(&mut self, side: Side) -> LateralSide {
        let viewer = if self.eat_seq(&["from", "your", "side"]) || self.eat_seq(&["for", "you"]) {
            Viewer::Robot
        } else {
            Viewer::Human
        };
        LateralSide { side, viewer }
    }

    /// "to me", "from you", "to my hand" after nearest/farthest, when one follows and
    /// names a person (not an object).
    fn landmark_tail(&mut self) -> Option<Landmark> {
        let start = self.pos;
        self.eat_any(&["to", "from"]);
        if self.eat("me") {
            return Some(Landmark::Human);
        }
        if self.eat("you") {
            return Some(Landmark::Robot);
        }
        if self.eat("i") {
            return Some(Landmark::Hand);
        }
        self.pos = start;
        None
    }

    /// A relation or superlative after the noun: "on my left", "left of the red one",
    /// "near the green one", "nearest to me", "closest to the red one".
    pub(crate) fn relation_phrase(&mut self) -> Parse<Option<Phrase>> {
        let start = self.pos;
        if let Some(Word::Superlative(word)) = self.peek().cloned() {
            self.bump();
            if matches!(word, SuperlativeWord::Nearest | SuperlativeWord::Farthest)
                && !self.side_follows()
                && self.landmark_tail().is_none()
                && self.eat_any(&["to", "from"])
            {
                // "the one nearest to the red box": next to it.
                let anchor = self.referent()?;
                return Ok(Some(Phrase::Relation(Relation::Near {
                    anchor: Box::new(anchor),
                })));
            }
            self.pos = start + 1;
            if word == SuperlativeWord::Nearest
                && !self.side_follows()
                && self.landmark_tail().is_none()
            {
                // "nearest the red box", without its "to": an object named right
                // after is the anchor, never a candidate itself.
                let at = self.pos;
                match self.referent() {
                    Ok(anchor) => {
                        return Ok(Some(Phrase::Relation(Relation::Near {
                            anchor: Box::new(anchor),
                        })));
                    }
                    Err(_) => self.pos = at,
                }
            }
            self.pos = start + 1;
            return self
                .superlative_tail(word)
                .map(|s| Some(Phrase::Superlative(s)));
        }
        if self.eat("near") {
            self.eat("to");
            if let Some(landmark) = self.landmark_tail() {
                return Ok(Some(Phrase::Superlative(Superlative::Nearest { landmark })));
            }
            let anchor = self.referent()?;
            return Ok(Some(Phrase::Relation(Relation::Near {
                anchor: Box::new(anchor),
            })));
        }
        let depth = if self.eat("behind") {
            Some(Depth::Behind)
        } else if self.eat_seq(&["in", "front", "of"]) {
            Some(Depth::InFront)
        } else {
            None
        };
        if let Some(depth) = depth {
            let anchor = self.referent()?;
            return Ok(Some(Phrase::Relation(Relation::DepthOf {
                depth,
                anchor: Box::new(anchor),
            })));
        }
        let on = self.eat_any(&["on", "to", "at", "towards", "toward", "in"]);
        if on {
            // "on the far left" (read as "on the leftmost"): the outermost there.
            let at = self.pos;
            self.eat("the");
            if let Some(Word::Superlative(
                word @ (SuperlativeWord::Leftmost | SuperlativeWord::Rightmost),
            )) = self.peek().cloned()
            {
                self.bump();
                return self
                    .superlative_tail(word)
                    .map(|s| Some(Phrase::Superlative(s)));
            }
            self.pos = at;
        }
        let viewer = if self.eat("your") {
            Viewer::Robot
        } else {
            let _ = self.eat("the") || self.eat("my");
            Viewer::Human
        };
        let side = if self.eat("left") {
            Side::Left
        } else if self.eat("right") {
            Side::Right
        } else {
            self.pos = start;
            return Ok(None);
        };
        let _ = self.eat_seq(&["hand", "side"]) || self.eat("side");
        let side = LateralSide { side, viewer };
        if self.eat("of") {
            let anchor = self.referent()?;
            return Ok(Some(Phrase::Relation(Relation::SideOf {
                side,
                anchor: Box::new(anchor),
            })));
        }
        if on {
            return Ok(Some(Phrase::Relation(Relation::OnSide { side })));
        }
        self.pos = start;
        Ok(None)
    }

    /// "[that] I touched [first]", "I picked up", "I touched second".
    fn history_clause(&mut self, which: Option<Which>) -> Parse<Option<History>> {
        let start = self.pos;
        self.eat_any(&["that", "which"]);
        if !self.human() {
            self.pos = start;
            return Ok(None);
        }
        let mut which = which;
        if let Some(w) = self.ordinal() {
            which = Some(w);
        }
        self.eat("just");
        let Some(action) = self.verb() else {
            self.pos = start;
            return Ok(None);
        };
        if !action.takes_object() {
            return Err(Problem {
                at: start,
                expected: format!(
                    "what you did to it (touched, picked up, put down, pointed at), not '{}'",
                    action.past()
                ),
            });
        }
        self.particles();
        if let Some(w) = self.ordinal() {
            which = Some(w);
        }
        let sequence = if self.eat("before") {
            Some(Sequence::Before)
        } else if self.eat("after") {
            Some(Sequence::After)
        } else {
            None
        };
        let anchor = match sequence {
            Some(sequence) => {
                self.eat("that");
                let restart = self.pos;
                // "before I touched the red one" or "before the red one".
                let object = if self.human() {
                    match self.verb() {
                        Some(_) => self.referent()?,
                        None => {
                            self.pos = restart;
                            self.referent()?
                        }
                    }
                } else {
                    self.referent()?
                };
                Some(HistoryAnchor {
                    sequence,
                    object: Box::new(object),
                })
            }
            None => None,
        };
        Ok(Some(History {
            action,
            which: which.unwrap_or_default(),
            anchor,
        }))
    }
}

/// A relation or a superlative, as a postmodifier gives it.
pub(crate) enum Phrase {
    Relation(Relation),
    Superlative(Superlative),
}

/// The part of a referent before its postmodifiers.
pub(crate) struct NounPhrase {
    /// Colour, size, shape, superlative.
    pub(crate) description: ReferentDescription,
    /// Whether a noun ("ball", "one") was given.
    pub(crate) has_head: bool,
    /// An ordinal before the noun, for a history clause after it.
    pub(crate) which: Option<Which>,
}

fn ordinal_which(ordinal: OrdinalWord) -> Which {
    match ordinal {
        OrdinalWord::First => Which::First,
        OrdinalWord::Second => Which::Nth(2),
        OrdinalWord::Third => Which::Nth(3),
        OrdinalWord::Fourth => Which::Nth(4),
        OrdinalWord::Fifth => Which::Nth(5),
        OrdinalWord::Last => Which::Last,
    }
}

fn unit_seconds(word: &str) -> Option<f64> {
    match word {
        "second" | "seconds" => Some(1.0),
        "minute" | "minutes" => Some(60.0),
        "hour" | "hours" => Some(3600.0),
        _ => None,
    }
}

/// Whether a happening is also a state the present can be asked about.
fn event_is_state(event: &EventPattern) -> bool {
    matches!(
        event.action,
        Action::Touch | Action::Hold | Action::PointAt | Action::Move
    )
}

/// "where was the green ball before I moved it", "did I put it down after I picked up
/// the red one": a bare "it" means the object the same question names (the
/// conversation's only when the question names none).
fn bind_pronouns(query: &mut Query) {
    let Query {
        referent,
        event,
        time,
        ..
    } = query;
    let mut slots: Vec<&mut ReferentDescription> = referent.iter_mut().collect();
    if let Some(event) = event.as_mut() {
        pattern_slots(event, &mut slots);
    }
    if let TimeSpec::Before { event } | TimeSpec::After { event } = time {
        pattern_slots(event, &mut slots);
    }
    let bare_it = ReferentDescription::it();
    let Some(named) = slots
        .iter()
        .find(|d| !d.pronoun && !d.is_any())
        .map(|d| (**d).clone())
    else {
        return;
    };
    for slot in slots {
        if *slot == bare_it {
            *slot = named.clone();
        }
    }
}

/// The objects a happening names: its actor (an object's own happening) and target.
fn pattern_slots<'a>(event: &'a mut EventPattern, slots: &mut Vec<&'a mut ReferentDescription>) {
    if let Actor::Object(actor) = &mut event.actor {
        slots.push(actor);
    }
    slots.extend(event.target.as_mut());
}

/// "is X Y": the yes/no about X, with Y to check it against.
fn with_predicate(mut query: Query, predicate: ReferentDescription) -> Query {
    query.predicate = Some(predicate);
    query
}

fn set_once<T: PartialEq>(slot: &mut Option<T>, value: T, what: &str, at: usize) -> Parse<()> {
    match slot {
        Some(existing) if *existing != value => Err(Problem {
            at,
            expected: format!("one {what} (the description has two different ones)"),
        }),
        _ => {
            *slot = Some(value);
            Ok(())
        }
    }
}

/// Merges a predicate noun phrase into a description ("is the ball red").
fn merge(into: &mut ReferentDescription, from: ReferentDescription, at: usize) -> Parse<()> {
    if let Some(c) = from.colour {
        set_once(&mut into.colour, c, "colour", at)?;
    }
    if let Some(s) = from.size {
        set_once(&mut into.size, s, "size", at)?;
    }
    if let Some(s) = from.shape {
        set_once(&mut into.shape, s, "shape", at)?;
    }
    if let Some(r) = from.relation {
        set_once(&mut into.relation, r, "relation", at)?;
    }
    if let Some(s) = from.superlative {
        set_once(&mut into.superlative, s, "superlative", at)?;
    }
    if let Some(h) = from.history {
        set_once(&mut into.history, h, "history clause", at)?;
    }
    into.pronoun |= from.pronoun;
    if from.except.is_some() {
        into.except = from.except;
    }
    Ok(())
}

//! A small grammar for the questions Ripley's dialogue asks and for descriptions of
//! objects: a recursive-descent parser over normalised words, no language model.
//!
//! ```text
//! question  := "when" AUX clause | "what" … | "where" BE referent
//!            | BE subject ("moving"|"still") | "how many" referent [there-phrase]
//! clause    := human verb-phrase [referent] | referent verb-phrase [referent]
//! referent  := DET* premod* [noun] postmod*
//! premod    := colour | size | "nearest" | "leftmost" | "last" | "first"
//! postmod   := side "of" referent | "next to" referent | "nearest to" landmark
//!            | "on the" side | ["that"] human verb-phrase ["last"|"first"]
//!              [("before"|"after") referent]
//! ```
//!
//! The meaning it builds is in [`super::question`].

use super::lexicon;
use super::question::{
    Action, Actor, History, Landmark, LateralSide, Question, ReferentDescription, Relation,
    Sequence, Side, TimeAnchor, Viewer, Which,
};

/// A question or description the grammar could not take: which words, and what it
/// expected there.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("could not understand \"{text}\": {problem}")]
pub struct ParseError {
    /// The sentence as given.
    pub text: String,
    /// What was not understood, naming the word and what was expected instead.
    pub problem: String,
}
/// Parses a question.
pub fn parse_question(text: &str) -> Result<Question, ParseError> {
    let mut parser = Parser::new(text);
    parser
        .question()
        .and_then(|q| parser.finish().map(|()| q))
        .map_err(|problem| parser.error(problem))
}

/// Auxiliaries that may follow a question word ("when did", "what has").
const AUXILIARIES: [&str; 10] = [
    "did", "do", "does", "has", "have", "had", "was", "were", "is", "are",
];
/// Forms of "be" that open a present-tense question.
const BE: [&str; 4] = ["is", "am", "are", "was"];
/// Words that may close a question without changing it.
const TRAILING_FILLERS: [&str; 4] = ["please", "now", "ripley", "exactly"];

/// The parser's cursor over one sentence's words. Shared with [`super::imagine`].
pub(crate) struct Parser {
    text: String,
    words: Vec<String>,
    pos: usize,
}

/// Inside the parser a failure is the problem's description; [`Parser::error`]
/// adds the sentence.
pub(crate) type Parse<T> = Result<T, String>;

impl Parser {
    pub(crate) fn new(text: &str) -> Self {
        Self {
            text: text.trim().to_owned(),
            words: lexicon::tokens(text),
            pos: 0,
        }
    }

    pub(crate) fn error(&self, problem: String) -> ParseError {
        ParseError {
            text: self.text.clone(),
            problem,
        }
    }

    pub(crate) fn peek(&self) -> Option<&str> {
        self.words.get(self.pos).map(String::as_str)
    }

    fn peek_at(&self, ahead: usize) -> Option<&str> {
        self.words.get(self.pos + ahead).map(String::as_str)
    }

    pub(crate) fn at_end(&self) -> bool {
        self.pos >= self.words.len()
    }

    pub(crate) fn bump(&mut self) {
        self.pos += 1;
    }

    pub(crate) fn eat(&mut self, word: &str) -> bool {
        let hit = self.peek() == Some(word);
        if hit {
            self.bump();
        }
        hit
    }

    pub(crate) fn eat_any(&mut self, words: &[&str]) -> bool {
        let hit = self.peek().is_some_and(|w| words.contains(&w));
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
            .all(|(i, w)| self.peek_at(i) == Some(w));
        if hit {
            self.pos += words.len();
        }
        hit
    }

    /// "expected X, found 'w'" naming the word and its place.
    pub(crate) fn expected(&self, what: &str) -> String {
        match self.peek() {
            Some(word) => format!("expected {what} at word {} ('{word}')", self.pos + 1),
            None => format!("expected {what}, but the sentence ended"),
        }
    }

    /// Accepts trailing fillers and then the end of the sentence.
    pub(crate) fn finish(&mut self) -> Parse<()> {
        while self.eat_any(&TRAILING_FILLERS) || self.eat_seq(&["right", "now"]) {}
        if self.at_end() {
            Ok(())
        } else {
            let rest = self.words[self.pos..].join(" ");
            Err(format!(
                "did not understand '{rest}' (from word {})",
                self.pos + 1
            ))
        }
    }

    fn skip_politeness(&mut self) {
        while self.eat_any(&["ripley", "please", "so", "and", "ok", "okay"])
            || self.eat_seq(&["can", "you", "tell", "me"])
            || self.eat_seq(&["could", "you", "tell", "me"])
            || self.eat_seq(&["tell", "me"])
            || self.eat_seq(&["do", "you", "know"])
        {}
    }

    fn question(&mut self) -> Parse<Question> {
        self.skip_politeness();
        if self.eat("when") {
            self.eat_any(&AUXILIARIES);
            return self.when_clause();
        }
        if self.eat_any(&["what", "which"]) {
            return self.what();
        }
        if self.eat("where") {
            if !self.eat_any(&BE) {
                return Err(self.expected("'is' after 'where'"));
            }
            return Ok(Question::Where {
                target: self.referent()?,
            });
        }
        if self.eat_seq(&["how", "many"]) {
            let filter = self.count_phrase()?;
            return Ok(Question::HowMany { filter });
        }
        if self.eat_any(&BE) {
            let actor = self.actor()?;
            if !self.eat_any(&["moving", "still"]) && !self.eat_seq(&["in", "motion"]) {
                return Err(self.expected("'moving'"));
            }
            return Ok(Question::IsMoving { actor });
        }
        Err(self.expected("a question starting with 'when', 'what', 'where', 'is', or 'how many'"))
    }

    /// "I", "my hand", "my finger", "the hand".
    pub(crate) fn human(&mut self) -> bool {
        self.eat("i")
            || self.eat_seq(&["my", "hand"])
            || self.eat_seq(&["my", "hands"])
            || self.eat_seq(&["my", "finger"])
            || self.eat_seq(&["the", "hand"])
    }

    fn actor(&mut self) -> Parse<Actor> {
        if self.human() {
            Ok(Actor::Hand)
        } else {
            Ok(Actor::Object(self.referent()?))
        }
    }

    fn when_clause(&mut self) -> Parse<Question> {
        let actor = self.actor()?;
        let (action, target) = self.verb_phrase(true)?;
        Ok(Question::When {
            actor,
            action,
            target,
        })
    }

    fn what(&mut self) -> Parse<Question> {
        self.eat_any(&["one", "object", "thing"]);
        if self.eat_seq(&["do", "you"]) || self.eat_seq(&["can", "you"]) {
            if self.eat_any(&["see", "notice"]) {
                return Ok(Question::WhatDoYouSee);
            }
            return Err(self.expected("'see' after 'what do you'"));
        }
        if self.eat_any(&BE) {
            if self.eat_seq(&["on", "the", "table"]) || self.eat("there") {
                return Ok(Question::WhatDoYouSee);
            }
            if !self.human() {
                return Err(self.expected("'I' or 'my hand'"));
            }
            if self.eat_any(&["touching", "holding", "tapping"]) {
                return Ok(Question::WhatTouching);
            }
            if self.eat("pointing") {
                self.eat_any(&["at", "to", "towards", "toward"]);
                return Ok(Question::WhatPointing);
            }
            return Err(self.expected("'touching' or 'pointing at'"));
        }
        let present = self.peek().is_some_and(|w| w == "do" || w == "does");
        if !self.eat_any(&AUXILIARIES) {
            return Err(self.expected("'did', 'is' or 'am' after 'what'"));
        }
        if !self.human() {
            return Err(self.expected("'I' or 'my hand'"));
        }
        if self.eat_any(&["do", "done", "did"]) {
            return Ok(Question::WhatDidIDo);
        }
        let (action, _) = self.verb_phrase(false)?;
        if present {
            match action {
                Action::Touch => return Ok(Question::WhatTouching),
                Action::PointAt => return Ok(Question::WhatPointing),
                _ => {}
            }
        }
        let anchor = self.time_anchor()?;
        Ok(Question::WhatDid { action, anchor })
    }

    /// "before the red one" / "after the green one", if present.
    fn time_anchor(&mut self) -> Parse<Option<TimeAnchor>> {
        let sequence = if self.eat_any(&["before", "earlier"]) {
            Sequence::Before
        } else if self.eat_any(&["after", "later"]) {
            Sequence::After
        } else {
            return Ok(None);
        };
        self.eat("than");
        self.eat_seq(&["i", "touched"]);
        Ok(Some(TimeAnchor {
            sequence,
            referent: Box::new(self.referent()?),
        }))
    }

    /// A verb with its particle and, when `with_object`, the object it names.
    fn verb_phrase(&mut self, with_object: bool) -> Parse<(Action, Option<ReferentDescription>)> {
        let Some(verb) = self.peek().map(str::to_owned) else {
            return Err(self.expected("a verb (touch, pick up, put down, point at, …)"));
        };
        // (action, particle that must come, particle words that may come)
        let (action, required, optional): (Action, &[&str], &[&str]) = match verb.as_str() {
            "touch" | "touched" | "touching" | "touches" | "tap" | "tapped" => {
                (Action::Touch, &[], &[])
            }
            "pick" | "picked" | "picking" | "picks" => (Action::PickUp, &["up"], &[]),
            "lift" | "lifted" | "lifting" | "lifts" | "grab" | "grabbed" | "grabs" => {
                (Action::PickUp, &[], &["up"])
            }
            "put" | "puts" | "putting" | "set" | "sets" => (Action::PutDown, &["down"], &[]),
            "drop" | "dropped" | "drops" | "place" | "placed" | "places" => {
                (Action::PutDown, &[], &["down"])
            }
            "point" | "pointed" | "pointing" | "points" => {
                (Action::PointAt, &["at", "to", "towards", "toward"], &[])
            }
            "start" | "started" | "starts" | "begin" | "began" | "begins" => {
                self.bump();
                if self.eat("moving") || self.eat_seq(&["to", "move"]) {
                    return Ok((Action::StartMoving, None));
                }
                return Err(self.expected("'moving' after 'start'"));
            }
            "stop" | "stopped" | "stops" => {
                self.bump();
                if self.eat("moving") {
                    return Ok((Action::StopMoving, None));
                }
                return Err(self.expected("'moving' after 'stop'"));
            }
            "move" | "moved" => (Action::StartMoving, &[], &[]),
            "appear" | "appeared" | "appears" => (Action::Appear, &[], &[]),
            "disappear" | "disappeared" | "disappears" | "vanish" | "vanished" => {
                (Action::Disappear, &[], &[])
            }
            _ => {
                return Err(self.expected(
                    "a verb (touch, pick up, put down, point at, start moving, stop moving, \
                     appear, disappear)",
                ));
            }
        };
        self.bump();
        let mut particle_done = self.eat_any(required) || required.is_empty();
        self.eat_any(optional);
        let object = if with_object && action.takes_object() && self.starts_referent() {
            Some(self.referent()?)
        } else {
            None
        };
        if !particle_done {
            particle_done = self.eat_any(required);
        }
        self.eat_any(optional);
        if !particle_done {
            return Err(self.expected(&format!("'{}' after '{verb}'", required.join("' or '"))));
        }
        Ok((action, object))
    }

    /// Whether the next word can open a referent (so "when did I touch" with
    /// nothing after it is a question about any touch).
    fn starts_referent(&self) -> bool {
        self.peek().is_some_and(|w| {
            !TRAILING_FILLERS.contains(&w)
                && !matches!(w, "before" | "after" | "up" | "down" | "last" | "first")
        })
    }

    /// "how many" + "objects" / "red balls" / "things do you see".
    fn count_phrase(&mut self) -> Parse<ReferentDescription> {
        let filter = self.referent()?;
        let _ = self.eat_seq(&["are", "there"])
            || self.eat_seq(&["is", "there"])
            || self.eat_seq(&["do", "you", "see"])
            || self.eat_seq(&["can", "you", "see"])
            || self.eat_seq(&["are", "on", "the", "table"])
            || self.eat_seq(&["there", "are"]);
        self.eat_seq(&["on", "the", "table"]);
        Ok(filter)
    }

    /// One noun phrase describing an object, with its relations and history.
    pub(crate) fn referent(&mut self) -> Parse<ReferentDescription> {
        let NounPhrase {
            mut description,
            has_head,
            which,
        } = self.noun_phrase()?;
        // Postmodifiers.
        loop {
            if let Some(relation) = self.relation_phrase()? {
                set_once(&mut description.relation, relation, "relation")?;
            } else if let Some(history) = self.history_clause(which)? {
                set_once(&mut description.history, history, "history clause")?;
            } else {
                break;
            }
        }
        if which.is_some() && description.history.is_none() {
            return Err(self.expected("'I touched', 'I picked up' or similar after 'last'/'first'"));
        }
        if !(has_head
            || description.has_attributes()
            || description.relation.is_some()
            || description.history.is_some())
        {
            return Err(self.expected(
                "an object (a colour, size or shape, such as 'the small red ball', or \
                 'the one I touched')",
            ));
        }
        Ok(description)
    }

    /// Determiners, premodifiers and the head noun: "the small red ball".
    pub(crate) fn noun_phrase(&mut self) -> Parse<NounPhrase> {
        let mut description = ReferentDescription::default();
        let mut has_head = false;
        let mut which = None;
        // "the nearest (red) one [to …]": the landmark, if any, follows the noun.
        let mut nearest_premodifier = false;
        while self.peek().is_some_and(lexicon::is_determiner) {
            self.bump();
        }
        // Premodifiers, in any order.
        while let Some(word) = self.peek() {
            if let Some(colour) = lexicon::colour(word) {
                set_once(&mut description.colour, colour, "colour")?;
            } else if let Some(size) = lexicon::size(word) {
                set_once(&mut description.size, size, "size")?;
            } else if matches!(word, "nearest" | "closest") {
                nearest_premodifier = true;
            } else if let Some(side) = outermost_word(word) {
                set_once(
                    &mut description.relation,
                    Relation::Outermost { side },
                    "relation",
                )?;
            } else if matches!(word, "last" | "latest") {
                which = Some(Which::Last);
            } else if matches!(word, "first" | "earliest") {
                which = Some(Which::First);
            } else {
                break;
            }
            self.bump();
        }
        // The head noun.
        if let Some(word) = self.peek() {
            if let Some(shape) = lexicon::shape(word) {
                description.shape = Some(shape);
                has_head = true;
                self.bump();
            } else if lexicon::is_object_noun(word) {
                has_head = true;
                self.bump();
            }
        }
        if nearest_premodifier {
            let relation = if self.peek() == Some("to") {
                self.nearest_tail()?
            } else {
                Relation::Nearest {
                    landmark: Landmark::Human,
                }
            };
            set_once(&mut description.relation, relation, "relation")?;
        }
        Ok(NounPhrase {
            description,
            has_head,
            which,
        })
    }

    /// After "nearest"/"closest": "to me", "you", "my hand", or an object.
    fn nearest_tail(&mut self) -> Parse<Relation> {
        // "the nearest one" / "the one nearest to me": the noun may come first.
        self.eat_any(&["one", "object", "thing"]);
        self.eat("to");
        if self.eat_any(&["me", "i"]) {
            return Ok(Relation::Nearest {
                landmark: Landmark::Human,
            });
        }
        if self.eat_any(&["you", "ripley"]) || self.eat_seq(&["the", "robot"]) {
            return Ok(Relation::Nearest {
                landmark: Landmark::Robot,
            });
        }
        if self.eat_seq(&["my", "hand"]) || self.eat_seq(&["my", "finger"]) {
            return Ok(Relation::Nearest {
                landmark: Landmark::Hand,
            });
        }
        if self.at_end() {
            // Bare "the nearest one": nearest to the speaker.
            return Ok(Relation::Nearest {
                landmark: Landmark::Human,
            });
        }
        Ok(Relation::Near {
            anchor: Box::new(self.referent()?),
        })
    }

    pub(crate) fn relation_phrase(&mut self) -> Parse<Option<Relation>> {
        if self.eat_any(&["nearest", "closest", "nearer", "closer"]) {
            return self.nearest_tail().map(Some);
        }
        if self.eat_any(&["near", "beside", "by"]) || self.eat_seq(&["next", "to"]) {
            if matches!(self.peek(), Some("me" | "you")) || self.peek() == Some("my") {
                return self.nearest_tail().map(Some);
            }
            return Ok(Some(Relation::Near {
                anchor: Box::new(self.referent()?),
            }));
        }
        let start = self.pos;
        let on = self.eat_any(&["on", "to", "at"]);
        let viewer = if self.eat("your") {
            Viewer::Robot
        } else {
            // "the left", "my left", and a bare "left" are the human's.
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
        self.eat_seq(&["hand", "side"]);
        self.eat("side");
        let side = LateralSide { side, viewer };
        if self.eat("of") {
            return Ok(Some(Relation::SideOf {
                side,
                anchor: Box::new(self.referent()?),
            }));
        }
        if on {
            return Ok(Some(Relation::Outermost { side }));
        }
        self.pos = start;
        Ok(None)
    }

    /// "[that] I touched [last]", "I picked up", "I touched before the red one".
    fn history_clause(&mut self, which: Option<Which>) -> Parse<Option<History>> {
        let start = self.pos;
        self.eat_any(&["that", "which"]);
        let human = self.human();
        if !human {
            self.pos = start;
            return Ok(None);
        }
        let mut which = which;
        if self.eat("last") || self.eat("just") {
            which = Some(Which::Last);
        } else if self.eat("first") {
            which = Some(Which::First);
        }
        let (action, _) = self.verb_phrase(false)?;
        if !action.takes_object() {
            return Err(format!(
                "'the one I {}' does not name an object: say what you did to it \
                 (touched, picked up, put down, pointed at)",
                action.past()
            ));
        }
        if self.eat("last") {
            which = Some(Which::Last);
        } else if self.eat("first") {
            which = Some(Which::First);
        }
        let anchor = self.time_anchor()?;
        Ok(Some(History {
            action,
            which: which.unwrap_or_default(),
            anchor,
        }))
    }
}

/// The part of a referent before its postmodifiers.
pub(crate) struct NounPhrase {
    /// Colour, size, shape, and a "nearest" premodifier.
    pub(crate) description: ReferentDescription,
    /// Whether a noun ("ball", "one") was given.
    pub(crate) has_head: bool,
    /// "last"/"first" before the noun, for a history clause after it.
    pub(crate) which: Option<Which>,
}

fn outermost_word(word: &str) -> Option<LateralSide> {
    let side = match word {
        "leftmost" => Side::Left,
        "rightmost" => Side::Right,
        _ => return None,
    };
    Some(LateralSide {
        side,
        viewer: Viewer::Human,
    })
}

fn set_once<T: PartialEq>(slot: &mut Option<T>, value: T, what: &str) -> Parse<()> {
    match slot {
        Some(existing) if *existing != value => {
            Err(format!("the description has two different {what}s"))
        }
        _ => {
            *slot = Some(value);
            Ok(())
        }
    }
}

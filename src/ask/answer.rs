//! Answers: the reply's JSON shape, and how each kind of question is answered from
//! the present moment and a few bounded event look-ups.

use super::memory::{Memory, MemoryError};
use super::question::{
    Action, Actor, LEFT_RIGHT_CONVENTION, Question, ReferentDescription, Sequence, TimeAnchor,
    sequence_word,
};
use super::referent::{Candidate, HISTORY_WINDOW, Resolution, Resolver, presence_confidence};
use super::speech::{self, Hedge};
use crate::memory::event::{Event, EventKind};
use crate::memory::store::EventQuery;
use crate::situation::moment::{HandState, Moment, ObjectState, Presence};
use serde::{Deserialize, Serialize};

/// How many of the hand's latest steps "what did I do" recounts.
pub const PROCEDURE_STEPS: usize = 20;
/// The events that are steps of a procedure a robot could imitate.
pub const PROCEDURE_KINDS: [EventKind; 4] = [
    EventKind::TouchStart,
    EventKind::PickUp,
    EventKind::PutDown,
    EventKind::PointingStart,
];

/// The reply to a question: `{"answer", "matches", "understood", "confidence", "outcome"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// A sentence for speech synthesis.
    pub answer: String,
    /// What the answer is about: events (with ids and times) or objects.
    pub matches: Vec<Match>,
    /// How the question was understood.
    pub understood: Understood,
    /// How sure the answer is, 0..1 (said in words in `answer`).
    pub confidence: f64,
    /// Whether this answers the question, asks which object was meant, or says that
    /// nothing fits.
    pub outcome: Outcome,
}

/// One thing an answer is about.
// An event is far larger than the other variants; replies are built once and
// serialised, so the size costs nothing worth an indirection in every pattern.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Match {
    /// An event from the memory.
    Event(Event),
    /// An object of the situation model.
    Object(ObjectState),
    /// A hand of the situation model ("is my hand moving").
    Hand(HandState),
}

/// What kind of reply this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The question is answered.
    Answered,
    /// The referent was ambiguous: the answer asks which object was meant, and the
    /// matches are the candidates.
    Clarify,
    /// Nothing fits the description (or nothing happened): the answer says so.
    NotFound,
}

/// The intent of a question.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intent {
    /// "when did …".
    When,
    /// "what did I …".
    WhatDid,
    /// "what did I do": the hand's steps in order.
    Procedure,
    /// "where is …".
    Where,
    /// "what is my hand touching".
    Touching,
    /// "what am I pointing at".
    PointingAt,
    /// "is … moving".
    IsMoving,
    /// "how many …".
    Count,
    /// "what do you see".
    Scene,
}

/// How a question relates to time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeRelationKind {
    /// The present moment.
    Now,
    /// The latest occurrence.
    Latest,
    /// The recent occurrences, in order.
    Recent,
    /// Just before an anchoring action.
    Before,
    /// Just after an anchoring action.
    After,
    /// The hand's steps, in order.
    Sequence,
}

/// The time a question asks about.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeRelation {
    /// Now, latest, before …, after ….
    pub relation: TimeRelationKind,
    /// The anchoring action, in words ("you touched the red one").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub anchor: Option<String>,
}

/// How the question was understood, for the dialogue system and for debugging.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Understood {
    /// What is asked.
    pub intent: Intent,
    /// The event kind asked about.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub event_kind: Option<EventKind>,
    /// Who acted: "your hand" or an object's description.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub subject: Option<String>,
    /// The object the question is about, as described.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub referent: Option<ReferentDescription>,
    /// The same description in words.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub referent_words: Option<String>,
    /// The time asked about.
    pub time: TimeRelation,
    /// Whose left and right the words mean.
    pub left_right: String,
}

fn understood(question: &Question) -> Understood {
    let time = |relation| TimeRelation {
        relation,
        anchor: None,
    };
    let anchored = |anchor: &Option<TimeAnchor>, action: Action| match anchor {
        Some(anchor) => TimeRelation {
            relation: match anchor.sequence {
                Sequence::Before => TimeRelationKind::Before,
                Sequence::After => TimeRelationKind::After,
            },
            anchor: Some(format!("you {} {}", action.past(), anchor.referent)),
        },
        None => time(TimeRelationKind::Recent),
    };
    let subject_of = |actor: &Actor| match actor {
        Actor::Hand => "your hand".to_owned(),
        Actor::Object(d) => d.to_string(),
    };
    let (intent, event_kind, subject, referent, time) = match question {
        Question::When {
            actor,
            action,
            target,
        } => (
            Intent::When,
            Some(action.event_kind()),
            Some(subject_of(actor)),
            target.clone().or_else(|| match actor {
                Actor::Object(d) => Some(d.clone()),
                Actor::Hand => None,
            }),
            time(TimeRelationKind::Latest),
        ),
        Question::WhatDid { action, anchor } => (
            Intent::WhatDid,
            Some(action.event_kind()),
            Some("your hand".to_owned()),
            anchor.as_ref().map(|a| (*a.referent).clone()),
            anchored(anchor, *action),
        ),
        Question::WhatDidIDo => (
            Intent::Procedure,
            None,
            Some("your hand".to_owned()),
            None,
            time(TimeRelationKind::Sequence),
        ),
        Question::Where { target } => (
            Intent::Where,
            None,
            None,
            Some(target.clone()),
            time(TimeRelationKind::Now),
        ),
        Question::WhatTouching => (
            Intent::Touching,
            None,
            Some("your hand".to_owned()),
            None,
            time(TimeRelationKind::Now),
        ),
        Question::WhatPointing => (
            Intent::PointingAt,
            None,
            Some("your hand".to_owned()),
            None,
            time(TimeRelationKind::Now),
        ),
        Question::IsMoving { actor } => (
            Intent::IsMoving,
            None,
            Some(subject_of(actor)),
            match actor {
                Actor::Object(d) => Some(d.clone()),
                Actor::Hand => None,
            },
            time(TimeRelationKind::Now),
        ),
        Question::HowMany { filter } => (
            Intent::Count,
            None,
            None,
            Some(filter.clone()),
            time(TimeRelationKind::Now),
        ),
        Question::WhatDoYouSee => (Intent::Scene, None, None, None, time(TimeRelationKind::Now)),
    };
    Understood {
        intent,
        event_kind,
        subject,
        referent_words: referent.as_ref().map(ToString::to_string),
        referent,
        time,
        left_right: LEFT_RIGHT_CONVENTION.to_owned(),
    }
}

/// Answers a parsed question from the memory.
pub fn answer(question: &Question, memory: &dyn Memory) -> Result<Reply, MemoryError> {
    let now = memory.now()?;
    let context = Context {
        memory,
        now: &now,
        resolver: Resolver::new(memory, &now),
        understood: understood(question),
    };
    match question {
        Question::When {
            actor,
            action,
            target,
        } => context.when(actor, *action, target.as_ref()),
        Question::WhatDid { action, anchor } => match anchor {
            Some(anchor) => context.what_did_around(*action, anchor),
            None => context.what_did(*action),
        },
        Question::WhatDidIDo => context.procedure(),
        Question::Where { target } => context.where_is(target),
        Question::WhatTouching => Ok(context.hand_contact(Contact::Touching)),
        Question::WhatPointing => Ok(context.hand_contact(Contact::Pointing)),
        Question::IsMoving { actor } => context.is_moving(actor),
        Question::HowMany { filter } => Ok(context.count(filter)),
        Question::WhatDoYouSee => Ok(context.scene()),
    }
}

/// The hand's relation to objects asked about in the present.
#[derive(Clone, Copy)]
enum Contact {
    Touching,
    Pointing,
}

/// A resolved referent, or the reply that ends the answer (ask which, or not found).
type Resolved = Result<Candidate, Reply>;

struct Context<'a> {
    memory: &'a dyn Memory,
    now: &'a Moment,
    resolver: Resolver<'a>,
    understood: Understood,
}

impl Context<'_> {
    fn reply(
        &self,
        answer: String,
        matches: Vec<Match>,
        confidence: f64,
        outcome: Outcome,
    ) -> Reply {
        Reply {
            answer,
            matches,
            understood: self.understood.clone(),
            confidence: confidence.clamp(0.0, 1.0),
            outcome,
        }
    }

    fn not_found(&self, sentence: String) -> Reply {
        self.reply(sentence, Vec::new(), 1.0, Outcome::NotFound)
    }

    /// A referent that must be one object; otherwise the clarifying or not-found reply.
    fn one(&self, description: &ReferentDescription) -> Result<Resolved, MemoryError> {
        Ok(match self.resolver.resolve(description)? {
            Resolution::Found(found) => Ok(found),
            Resolution::NotFound(sentence) => Err(self.not_found(sentence)),
            Resolution::Ambiguous(candidates) => Err(self.clarify(&candidates)),
        })
    }

    fn clarify(&self, candidates: &[Candidate]) -> Reply {
        let objects: Vec<&ObjectState> = candidates.iter().map(|c| &c.object).collect();
        let phrases = speech::distinct_phrases(&objects);
        let answer = format!("Do you mean {}?", speech::join(&phrases, "or"));
        let matches = candidates
            .iter()
            .map(|c| Match::Object(c.object.clone()))
            .collect();
        // A guess among n would be right one time in n.
        let confidence = 1.0 / candidates.len().max(1) as f64;
        self.reply(answer, matches, confidence, Outcome::Clarify)
    }

    /// A sentence noting that an object was only described, never seen.
    fn imagined_note(candidate: &Candidate) -> String {
        if candidate.object.presence == Presence::Imagined {
            format!(
                " You told me about {}; I have not seen it.",
                speech::object_phrase(&candidate.object)
            )
        } else {
            String::new()
        }
    }

    fn when(
        &self,
        actor: &Actor,
        action: Action,
        target: Option<&ReferentDescription>,
    ) -> Result<Reply, MemoryError> {
        let mut query = EventQuery::latest(HISTORY_WINDOW).kinds(&[action.event_kind()]);
        let mut confidence = 1.0;
        let mut notes = String::new();
        let subject_words = match actor {
            Actor::Hand => {
                query = query.by_hand();
                "you".to_owned()
            }
            Actor::Object(description) => {
                let subject = match self.one(description)? {
                    Ok(subject) => subject,
                    Err(reply) => return Ok(reply),
                };
                query = query.subject(subject.object.id.to_string());
                confidence *= subject.confidence;
                notes.push_str(&Self::imagined_note(&subject));
                speech::object_phrase(&subject.object)
            }
        };
        let target_words = match target {
            Some(description) => {
                let object = match self.one(description)? {
                    Ok(object) => object,
                    Err(reply) => return Ok(reply),
                };
                query = query.object(object.object.id.to_string());
                confidence *= object.confidence;
                notes.push_str(&Self::imagined_note(&object));
                format!(" {}", speech::object_phrase(&object.object))
            }
            None if action.takes_object() => " something".to_owned(),
            None => String::new(),
        };
        let mut events = self.memory.events(&query)?;
        let Some(latest) = events.first() else {
            let who = if subject_words == "you" {
                "you".to_owned()
            } else {
                subject_words
            };
            return Ok(self.not_found(format!(
                "I don't remember {who} {}{target_words}.{notes}",
                speech::gerund(action)
            )));
        };
        let when = speech::time_phrase(latest, self.now.t);
        let what = format!("{subject_words} {}{target_words}", action.past());
        let sentence = match events.len() {
            1 => format!("{what} {when}."),
            n => {
                let count = if n >= HISTORY_WINDOW {
                    format!("at least {n} times")
                } else {
                    format!("{} times", speech::number_word(n))
                };
                format!("{what} {count}; the last time was {when}.")
            }
        };
        events.reverse();
        Ok(self.reply(
            format!("{}{notes}", Hedge::of(confidence).apply(&sentence)),
            events.into_iter().map(Match::Event).collect(),
            confidence,
            Outcome::Answered,
        ))
    }

    fn what_did(&self, action: Action) -> Result<Reply, MemoryError> {
        let query = EventQuery::latest(HISTORY_WINDOW)
            .kinds(&[action.event_kind()])
            .by_hand();
        let mut events = self.memory.events(&query)?;
        events.retain(|e| e.object.is_some());
        if events.is_empty() {
            return Ok(self.not_found(format!(
                "I don't remember you {} anything.",
                speech::gerund(action)
            )));
        }
        events.reverse();
        let items: Vec<String> = events
            .iter()
            .filter_map(|e| {
                e.object.as_ref().map(|o| {
                    format!(
                        "{} {}",
                        speech::thing_phrase(o),
                        speech::time_phrase(e, self.now.t)
                    )
                })
            })
            .collect();
        let sentence = format!("You {} {}.", action.past(), speech::join(&items, "and"));
        Ok(self.reply(
            sentence,
            events.into_iter().map(Match::Event).collect(),
            1.0,
            Outcome::Answered,
        ))
    }

    fn what_did_around(&self, action: Action, anchor: &TimeAnchor) -> Result<Reply, MemoryError> {
        let anchor_object = match self.one(&anchor.referent)? {
            Ok(found) => found,
            Err(reply) => return Ok(reply),
        };
        let anchor_id = anchor_object.object.id.to_string();
        let anchor_words = speech::object_phrase(&anchor_object.object);
        let Some(anchor_event) = self
            .resolver
            .latest_action(action.event_kind(), &anchor_id)?
        else {
            return Ok(self.not_found(format!(
                "I don't remember you {} {anchor_words}.",
                speech::gerund(action)
            )));
        };
        let query = match anchor.sequence {
            Sequence::Before => EventQuery::latest(HISTORY_WINDOW).beyond(anchor_event.id),
            Sequence::After => EventQuery::earliest(HISTORY_WINDOW).beyond(anchor_event.id),
        };
        let found = self
            .memory
            .events(&query.kinds(&[action.event_kind()]).by_hand())?
            .into_iter()
            .find(|e| e.object.as_ref().is_some_and(|o| o.id != anchor_id));
        let seq = sequence_word(anchor.sequence);
        let Some(event) = found else {
            return Ok(self.not_found(format!(
                "I don't remember you {} anything {seq} {anchor_words}.",
                speech::gerund(action)
            )));
        };
        let what = event
            .object
            .as_ref()
            .map(speech::thing_phrase)
            .unwrap_or_default();
        let sentence = format!(
            "{} you {} {anchor_words}, you {} {what}, {}.",
            speech::capitalise(seq),
            action.past(),
            action.past(),
            speech::time_phrase(&event, self.now.t)
        );
        let confidence = anchor_object.confidence;
        Ok(self.reply(
            Hedge::of(confidence).apply(&sentence),
            vec![Match::Event(event)],
            confidence,
            Outcome::Answered,
        ))
    }

    fn procedure(&self) -> Result<Reply, MemoryError> {
        let query = EventQuery::latest(PROCEDURE_STEPS)
            .kinds(&PROCEDURE_KINDS)
            .by_hand();
        let mut events = self.memory.events(&query)?;
        events.retain(|e| e.object.is_some());
        events.reverse();
        if events.is_empty() {
            return Ok(self.not_found("I haven't seen your hand do anything yet.".to_owned()));
        }
        let mut steps = Vec::with_capacity(events.len());
        let mut previous_object: Option<&str> = None;
        for event in &events {
            let Some(object) = event.object.as_ref() else {
                continue;
            };
            let Some(action) = Action::of_event(event.kind) else {
                continue;
            };
            // The same object as the step before is "it": "then you picked it up".
            let what = if previous_object == Some(object.id.as_str()) {
                "it".to_owned()
            } else {
                speech::thing_phrase(object)
            };
            let step = match action {
                Action::PickUp => format!("picked {what} up"),
                Action::PutDown => format!("put {what} down"),
                other => format!("{} {what}", other.past()),
            };
            steps.push(step);
            previous_object = Some(object.id.as_str());
        }
        let sentence = match steps.as_slice() {
            [only] => format!("You {only}."),
            [first, middle @ .., last] => {
                let mut s = format!("First you {first}");
                for step in middle {
                    s.push_str(&format!(", then you {step}"));
                }
                s.push_str(&format!(", and then you {last}."));
                s
            }
            [] => "I haven't seen your hand do anything yet.".to_owned(),
        };
        let sentence = if events.len() >= PROCEDURE_STEPS {
            format!("Your last {} steps: {sentence}", events.len())
        } else {
            sentence
        };
        Ok(self.reply(
            sentence,
            events.into_iter().map(Match::Event).collect(),
            1.0,
            Outcome::Answered,
        ))
    }

    fn held(&self, object: &ObjectState) -> bool {
        speech::is_lifted(object)
            && self
                .now
                .hands
                .iter()
                .any(|h| h.touching.contains(&object.id))
    }

    fn where_is(&self, target: &ReferentDescription) -> Result<Reply, MemoryError> {
        let found = match self.one(target)? {
            Ok(found) => found,
            Err(reply) => return Ok(reply),
        };
        let object = &found.object;
        let phrase = speech::object_phrase(object);
        let place = speech::location_phrase(object.position);
        let sentence = if !found.present {
            format!("{phrase} was {place}; I don't see it now.")
        } else if self.held(object) {
            format!("{phrase} is in your hand.")
        } else {
            match object.presence {
                Presence::Imagined => {
                    format!(
                        "You told me there is {} {place}.",
                        speech::indefinite(&speech::object_noun(object))
                    )
                }
                Presence::Occluded => format!(
                    "{phrase} is {place}, but I can't see it right now: I think your hand is covering it."
                ),
                Presence::Seen => format!("{phrase} is {place}."),
            }
        };
        let answer = if object.presence == Presence::Imagined && found.present {
            sentence
        } else {
            Hedge::of(found.confidence).apply(&sentence)
        };
        Ok(self.reply(
            answer,
            vec![Match::Object(object.clone())],
            found.confidence,
            Outcome::Answered,
        ))
    }

    fn hand_contact(&self, contact: Contact) -> Reply {
        if self.now.hands.is_empty() {
            return self.not_found("I don't see your hand.".to_owned());
        }
        let mut ids = Vec::new();
        for hand in &self.now.hands {
            match contact {
                Contact::Touching => ids.extend(hand.touching.iter().copied()),
                Contact::Pointing => ids.extend(hand.pointing_at),
            }
        }
        ids.sort();
        ids.dedup();
        let objects: Vec<&ObjectState> = ids.iter().filter_map(|id| self.now.object(*id)).collect();
        let verb = match contact {
            Contact::Touching => "touching",
            Contact::Pointing => "pointing at",
        };
        if objects.is_empty() {
            return self.not_found(format!("Your hand isn't {verb} anything."));
        }
        let confidence = objects
            .iter()
            .map(|o| presence_confidence(o.presence))
            .fold(1.0, f64::min);
        let phrases = speech::distinct_phrases(&objects);
        let sentence = format!("Your hand is {verb} {}.", speech::join(&phrases, "and"));
        self.reply(
            Hedge::of(confidence).apply(&sentence),
            objects
                .into_iter()
                .map(|o| Match::Object(o.clone()))
                .collect(),
            confidence,
            Outcome::Answered,
        )
    }

    fn is_moving(&self, actor: &Actor) -> Result<Reply, MemoryError> {
        match actor {
            Actor::Hand => {
                if self.now.hands.is_empty() {
                    return Ok(self.not_found("I don't see your hand.".to_owned()));
                }
                let moving = self.now.hands.iter().any(|h| h.moving);
                let sentence = if moving {
                    "Yes, your hand is moving."
                } else {
                    "No, your hand is still."
                };
                Ok(self.reply(
                    sentence.to_owned(),
                    self.now.hands.iter().cloned().map(Match::Hand).collect(),
                    1.0,
                    Outcome::Answered,
                ))
            }
            Actor::Object(description) => {
                let found = match self.one(description)? {
                    Ok(found) => found,
                    Err(reply) => return Ok(reply),
                };
                let phrase = speech::object_phrase(&found.object);
                let sentence = if found.object.moving {
                    format!("Yes, {phrase} is moving.")
                } else {
                    format!("No, {phrase} is still.")
                };
                Ok(self.reply(
                    format!(
                        "{}{}",
                        Hedge::of(found.confidence).apply(&sentence),
                        Self::imagined_note(&found)
                    ),
                    vec![Match::Object(found.object.clone())],
                    found.confidence,
                    Outcome::Answered,
                ))
            }
        }
    }

    fn count(&self, filter: &ReferentDescription) -> Reply {
        let candidates = self.resolver.candidates(filter);
        let (imagined, sensed): (Vec<&Candidate>, Vec<&Candidate>) = candidates
            .iter()
            .partition(|c| c.object.presence == Presence::Imagined);
        let occluded = sensed
            .iter()
            .filter(|c| c.object.presence == Presence::Occluded)
            .count();
        let noun = plural_noun(filter, sensed.len());
        let mut sentence = format!("I see {} {noun}.", speech::number_word(sensed.len()));
        if occluded > 0 {
            sentence.push_str(&format!(
                " {} of them {} hidden under your hand right now.",
                speech::capitalise(&speech::number_word(occluded)),
                if occluded == 1 { "is" } else { "are" }
            ));
        }
        if !imagined.is_empty() {
            sentence.push_str(&format!(
                " You also told me about {} more.",
                speech::number_word(imagined.len())
            ));
        }
        let confidence = sensed.iter().map(|c| c.confidence).fold(1.0, f64::min);
        self.reply(
            Hedge::of(confidence).apply(&sentence),
            candidates
                .iter()
                .map(|c| Match::Object(c.object.clone()))
                .collect(),
            confidence,
            Outcome::Answered,
        )
    }

    fn scene(&self) -> Reply {
        let (imagined, sensed): (Vec<&ObjectState>, Vec<&ObjectState>) = self
            .now
            .objects
            .iter()
            .partition(|o| o.presence == Presence::Imagined);
        let describe = |objects: &[&ObjectState]| -> Vec<String> {
            objects
                .iter()
                .map(|o| {
                    format!(
                        "{} {}",
                        speech::indefinite(&speech::object_noun(o)),
                        speech::location_phrase(o.position)
                    )
                })
                .collect()
        };
        let mut sentence = if sensed.is_empty() {
            "I don't see anything on the table.".to_owned()
        } else {
            format!("I see {}.", speech::join(&describe(&sensed), "and"))
        };
        if !imagined.is_empty() {
            sentence.push_str(&format!(
                " You told me there is {}.",
                speech::join(&describe(&imagined), "and")
            ));
        }
        self.reply(
            sentence,
            self.now
                .objects
                .iter()
                .cloned()
                .map(Match::Object)
                .collect(),
            1.0,
            Outcome::Answered,
        )
    }
}

/// "objects", "red balls", "small boxes", for a count.
fn plural_noun(filter: &ReferentDescription, count: usize) -> String {
    let mut words: Vec<&str> = Vec::new();
    if let Some(size) = filter.size {
        words.push(super::lexicon::size_word(size));
    }
    if let Some(colour) = filter.colour {
        words.push(colour.as_str());
    }
    let noun = match (filter.shape, count == 1) {
        (Some(crate::situation::moment::Shape::Box), false) => "boxes".to_owned(),
        (Some(shape), false) => format!("{}s", super::lexicon::shape_noun(shape)),
        (Some(shape), true) => super::lexicon::shape_noun(shape).to_owned(),
        (None, true) => "object".to_owned(),
        (None, false) => "objects".to_owned(),
    };
    words.push(&noun);
    words.join(" ")
}

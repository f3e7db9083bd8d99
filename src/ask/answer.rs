//! The evaluator: a typed [`Query`] answered from the present moment, the stored
//! moments and a few bounded event look-ups, as a [`Reply`] — a sentence to speak,
//! a typed value, the events and objects it rests on, how the question was
//! understood, and a confidence. Nothing is made up: an answer names only stored
//! events and objects of the situation model; an ambiguous referent gets a question
//! back with the candidates; "no" is said only when the memory was searched.

use super::memory::{Memory, MemoryError};
use super::one_eye::{self, Sighting};
use super::question::{
    Action, Actor, Asked, Attribute, Comparison, CountOf, EventPattern, LEFT_RIGHT_CONVENTION,
    Phase, Query, ReferentDescription, Role, TimeSpec, TriggerRequest, Which, comparative_words,
    ordinal_word, shape_noun, size_word,
};
use super::referent::{
    self, COUNT_WINDOW, Candidate, HISTORY_WINDOW, Resolution, Resolver, presence_confidence,
};
use super::speech::{self, Hedge};
use crate::frame::SessionTime;
use crate::memory::event::{Event, EventId, EventKind, ThingKind, ThingRef};
use crate::memory::store::{EventQuery, time_then_id};
use crate::situation::moment::{ColourName, HandState, Moment, ObjectId, ObjectState, Presence};
use crate::units::TablePoint;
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
/// "ten seconds ago" looks at events this fraction of the span around that instant
/// (at least [`AGO_MIN_TOLERANCE_S`]).
pub const AGO_TOLERANCE: f64 = 0.25;
/// The narrowest window around "… seconds ago", seconds either side.
pub const AGO_MIN_TOLERANCE_S: f64 = 2.0;
/// "At the start" means the first this many seconds of the memory.
pub const START_SPAN_S: f64 = 2.0;
/// An object moved when its motion took it at least this far across the table, metres.
pub const MOVED_M: f64 = 0.03;
/// "Before" a happening: the scene this long before it began, seconds.
pub const BEFORE_S: f64 = 0.2;

/// The reply to a question.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// A sentence for speech synthesis.
    pub answer: String,
    /// What the answer rests on: events (with ids and times) and objects (with ids).
    pub matches: Vec<Match>,
    /// The answer as data: yes/no, objects, a time, a place, a duration, a count, …
    pub value: Value,
    /// How the question was understood.
    pub understood: Understood,
    /// How sure the answer is, 0..1 (said in words in `answer`).
    pub confidence: f64,
    /// Whether this answers the question, asks which object was meant, or says that
    /// nothing fits.
    pub outcome: Outcome,
}

/// One thing an answer rests on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Match {
    /// An event from the memory.
    Event(Box<Event>),
    /// An object of the situation model.
    Object(ObjectState),
    /// A hand of the situation model.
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

/// The answer as data, for a dialogue system that does not read the sentence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Value {
    /// No value: a clarifying question, or nothing found.
    None,
    /// Yes or no.
    YesNo {
        /// The answer.
        yes: bool,
    },
    /// Objects, in the order spoken of.
    Objects {
        /// Their ids.
        objects: Vec<ObjectId>,
    },
    /// A time.
    Time {
        /// Session seconds.
        t_s: f64,
        /// Seconds before the question.
        ago_s: f64,
    },
    /// A place on the table.
    Place {
        /// The object that is (or was) there.
        #[serde(skip_serializing_if = "Option::is_none", default)]
        object: Option<ObjectId>,
        /// Table frame, metres.
        position: TablePoint,
        /// As the human sees it ("on your left, near you").
        words: String,
    },
    /// A duration.
    Duration {
        /// Seconds.
        seconds: f64,
        /// Whether it is still going on.
        ongoing: bool,
    },
    /// A count.
    Count {
        /// How many.
        count: usize,
    },
    /// An attribute's value.
    Attribute {
        /// Which attribute.
        attribute: Attribute,
        /// Its value ("green", "ball", "small").
        value: String,
    },
    /// Events, in time order (what happened).
    Steps {
        /// Their ids.
        events: Vec<EventId>,
    },
    /// A conditional command was armed.
    Trigger {
        /// Its id under `/v1/triggers`.
        trigger: String,
        /// The objects its command names.
        objects: Vec<ObjectId>,
    },
}

/// How the question was understood: the typed query itself, and in words.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Understood {
    /// The query that was evaluated (for `/v1/ask`, what the English was parsed into).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub query: Option<Query>,
    /// The conditional command, when the sentence was one.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub trigger: Option<TriggerRequest>,
    /// The query in the robot's words.
    pub words: String,
    /// Whose left and right the words mean.
    pub left_right: String,
}

impl Reply {
    /// The objects the reply is about, for a follow-up's "it": the value's, else the
    /// matches'.
    pub fn focus(&self) -> Vec<ObjectId> {
        let mut ids: Vec<ObjectId> = match &self.value {
            Value::Objects { objects } => objects.clone(),
            Value::Place {
                object: Some(id), ..
            } => vec![*id],
            _ => Vec::new(),
        };
        if ids.is_empty() && self.outcome == Outcome::Answered {
            for m in &self.matches {
                match m {
                    Match::Object(o) => ids.push(o.id),
                    Match::Event(e) => ids.extend(
                        acted_on(e)
                            .filter(|t| t.kind == ThingKind::Object)
                            .and_then(|t| t.id.parse::<ObjectId>().ok()),
                    ),
                    Match::Hand(_) => {}
                }
            }
        }
        let mut unique = Vec::new();
        for id in ids {
            if !unique.contains(&id) {
                unique.push(id);
            }
        }
        unique
    }
}

/// The thing an event's action was done to: its object, or its subject for an
/// object's own happening (appeared, started moving).
pub fn acted_on(event: &Event) -> Option<&ThingRef> {
    match event.object.as_ref() {
        Some(object) => Some(object),
        None => Some(&event.subject),
    }
}

/// Answers a query from the memory; `focus` is what the conversation spoke of last
/// (for "it").
pub fn evaluate(
    query: &Query,
    memory: &dyn Memory,
    focus: &[ObjectId],
) -> Result<Reply, MemoryError> {
    let now = memory.now()?;
    let context = Context {
        memory,
        now: &now,
        focus,
        understood: Understood {
            query: Some(query.clone()),
            trigger: None,
            words: words_of(query),
            left_right: LEFT_RIGHT_CONVENTION.to_owned(),
        },
    };
    let reply = match query.ask {
        Asked::YesNo => context.yes_no(query),
        Asked::Which | Asked::HowMany if query.negated => match &query.event {
            Some(event) => context.left_out(query, event),
            None if query.ask == Asked::Which => context.which(query),
            None => context.how_many(query),
        },
        Asked::Which => context.which(query),
        Asked::When => context.when(query),
        Asked::Where => context.where_is(query),
        Asked::HowLong => context.how_long(query),
        Asked::HowMany => context.how_many(query),
        Asked::Attribute => context.attribute(query),
        Asked::WhatHappened => context.what_happened(query),
        Asked::Doing => Ok(Ok(context.doing())),
        Asked::Scene => context.scene(query),
    }?;
    Ok(reply.unwrap_or_else(|stop| stop))
}

/// A step that either goes on with a value or ends the answer with a reply (ask
/// which, nothing found).
type Step<T> = Result<Result<T, Reply>, MemoryError>;

/// The value of a [`Step`], or the end of the answer with its reply.
macro_rules! go_on {
    ($step:expr) => {
        match $step? {
            Ok(value) => value,
            Err(reply) => return Ok(Err(reply)),
        }
    };
}

/// Where events may lie: time bounds and happenings they must come before or after.
#[derive(Clone, Debug, Default)]
struct Window {
    since: Option<f64>,
    until: Option<f64>,
    before: Option<Event>,
    after: Option<Event>,
}

impl Window {
    fn admits(&self, event: &Event) -> bool {
        self.since.is_none_or(|t| event.t_s >= t)
            && self.until.is_none_or(|t| event.t_s <= t)
            && self
                .before
                .as_ref()
                .is_none_or(|anchor| time_then_id(event, anchor).is_lt())
            && self
                .after
                .as_ref()
                .is_none_or(|anchor| time_then_id(event, anchor).is_gt())
    }

    fn bound(&self, mut query: EventQuery) -> EventQuery {
        let until = self
            .until
            .into_iter()
            .chain(self.before.as_ref().map(|e| e.t_s))
            .reduce(f64::min);
        let since = self
            .since
            .into_iter()
            .chain(self.after.as_ref().map(|e| e.t_s))
            .reduce(f64::max);
        query.since = since.map(SessionTime);
        query.until = until.map(SessionTime);
        query
    }
}

/// Occurrences of a happening, and what the answer says of its target.
struct Occurrences {
    /// In time order, oldest first.
    events: Vec<Event>,
    /// How sure the referents were.
    confidence: f64,
    /// "the small green ball", "something", "" (an action without an object).
    target_words: String,
    /// "you", "the blue box", "someone".
    actor_words: String,
    /// Notes to add (an object only described, never seen).
    notes: String,
    /// The one object the pattern's target named, when it named exactly one: what a
    /// denial is about, for a follow-up's "it".
    target: Option<ObjectState>,
    /// How many occurrences there were before one was picked by its place in time.
    all_count: usize,
    /// The occurrence the pattern picked, if it picked one.
    occurrence: Option<Which>,
}

impl Occurrences {
    /// "I don't remember you touching the small green ball."
    fn none_said(&self, action: Action) -> String {
        if let (Some(Which::Nth(n)), 1..) = (self.occurrence, self.all_count) {
            return format!(
                "I remember {} {}{} {}, not a {} time.{}",
                self.actor_words,
                speech::gerund(action),
                self.target_words,
                times_phrase(self.all_count),
                ordinal_word(n),
                self.notes
            );
        }
        format!(
            "I don't remember {} {}{}.{}",
            self.actor_words,
            speech::gerund(action),
            self.target_words,
            self.notes
        )
    }
}

/// How a target description is resolved: as one object, or every object it fits.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Targets {
    One,
    All,
}

/// How many occurrences a question needs: the recent few (did, when, how long), many
/// (how often), or the latest of each object (which, how many objects).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Reach {
    Recent,
    Many,
    EachObject,
}

struct Context<'a> {
    memory: &'a dyn Memory,
    now: &'a Moment,
    focus: &'a [ObjectId],
    understood: Understood,
}

impl Context<'_> {
    fn reply(
        &self,
        answer: String,
        matches: Vec<Match>,
        value: Value,
        confidence: f64,
        outcome: Outcome,
    ) -> Reply {
        Reply {
            answer,
            matches,
            value,
            understood: self.understood.clone(),
            confidence: confidence.clamp(0.0, 1.0),
            outcome,
        }
    }

    fn answered(
        &self,
        answer: String,
        matches: Vec<Match>,
        value: Value,
        confidence: f64,
    ) -> Reply {
        let answer = Hedge::of(confidence).apply(&answer);
        self.reply(answer, matches, value, confidence, Outcome::Answered)
    }

    fn not_found(&self, sentence: String) -> Reply {
        self.reply(sentence, Vec::new(), Value::None, 1.0, Outcome::NotFound)
    }

    fn resolver<'s>(&'s self, scene: &'s Moment) -> Resolver<'s> {
        Resolver::new(self.memory, scene, self.focus)
    }

    fn unresolved(&self, resolution: Resolution, description: &ReferentDescription) -> Reply {
        unresolved_reply(resolution, description, &self.understood)
    }

    fn one(&self, description: &ReferentDescription, scene: &Moment) -> Step<Candidate> {
        Ok(match self.resolver(scene).resolve(description)? {
            Resolution::Found(found) => Ok(found),
            Resolution::NotFound(sentence) => {
                // Not in the model, but perhaps seen by one eye: say so, not "no".
                let (seen, confidence) = self.one_eye(description, scene)?;
                if seen.is_empty() {
                    Err(self.unresolved(Resolution::NotFound(sentence), description))
                } else {
                    Err(self.one_eye_reply(&seen, scene, Value::None, confidence))
                }
            }
            other => Err(self.unresolved(other, description)),
        })
    }

    /// What only one eye saw, up to `scene`'s time, that `description` may mean, and
    /// how sure that is.
    fn one_eye(
        &self,
        description: &ReferentDescription,
        scene: &Moment,
    ) -> Result<(Vec<Sighting>, f64), MemoryError> {
        let notices = self.memory.events(
            &EventQuery::latest(one_eye::NOTICES_READ)
                .kinds(&[EventKind::SeenByOneEye])
                .until(scene.t),
        )?;
        let modelled: Vec<ColourName> = scene.objects.iter().map(|o| o.colour).collect();
        let all = one_eye::sightings(&notices, &modelled);
        let (fitting, confidence) = one_eye::fitting(&all, description);
        Ok((fitting.into_iter().cloned().collect(), confidence))
    }

    /// The reply about things only one eye saw: what, with which eye, and that their
    /// place is unknown; it rests on their notices.
    fn one_eye_reply(
        &self,
        seen: &[Sighting],
        scene: &Moment,
        value: Value,
        confidence: f64,
    ) -> Reply {
        let refs: Vec<&Sighting> = seen.iter().collect();
        self.reply(
            one_eye::sentence(&refs, self.see_or_saw(scene)),
            one_eye_matches(seen),
            value,
            confidence,
            Outcome::Answered,
        )
    }

    /// "did I touch the yellow one" when only one eye sees something yellow: no
    /// happening with it can have been seen (events are of objects of the 3-D model),
    /// so the answer is no, said with what the eye sees. `None` when the happening's
    /// object is in the model, or nothing fits it at all.
    fn seen_by_one_eye_only(&self, event: &EventPattern) -> Result<Option<Reply>, MemoryError> {
        let description = match (&event.target, &event.actor) {
            (Some(target), _) => target,
            (None, Actor::Object(actor)) => actor,
            (None, _) => return Ok(None),
        };
        if !matches!(
            self.resolver(self.now).resolve(description)?,
            Resolution::NotFound(_)
        ) {
            return Ok(None);
        }
        let (seen, confidence) = self.one_eye(description, self.now)?;
        if seen.is_empty() {
            return Ok(None);
        }
        let refs: Vec<&Sighting> = seen.iter().collect();
        let actor = match event.actor {
            Actor::Anyone => "anyone",
            _ => "you",
        };
        let sentence = format!(
            "No, I haven't seen {actor} {} it: {}",
            speech::infinitive(event.action),
            one_eye::sentence(&refs, self.see_or_saw(self.now))
        );
        Ok(Some(self.reply(
            sentence,
            one_eye_matches(&seen),
            Value::YesNo { yes: false },
            confidence,
            Outcome::Answered,
        )))
    }

    /// "see" for the present, "saw" for a scene of the past.
    fn see_or_saw(&self, scene: &Moment) -> &'static str {
        if scene.t.0 < self.now.t.0 - 0.5 {
            "saw"
        } else {
            "see"
        }
    }

    fn all(&self, description: &ReferentDescription, scene: &Moment) -> Step<Vec<Candidate>> {
        Ok(match self.resolver(scene).filter(description)? {
            Ok(found) => Ok(found),
            Err(Resolution::NotFound(_)) => Ok(Vec::new()),
            Err(other) => Err(self.unresolved(other, description)),
        })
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

    // ---- time ----

    /// The first instant of the memory: its earliest event, or now.
    fn memory_start(&self) -> Result<f64, MemoryError> {
        Ok(self
            .memory
            .events(&EventQuery::earliest(1))?
            .first()
            .map_or(self.now.t.0, |e| e.t_s))
    }

    /// The latest occurrence of a happening, to put a time relative to it.
    fn anchor(&self, pattern: &EventPattern) -> Step<Event> {
        let found =
            go_on!(self.occurrences(pattern, &Window::default(), Targets::One, Reach::Recent));
        Ok(match found.events.last() {
            Some(event) => Ok(event.clone()),
            None => Err(self.not_found(found.none_said(pattern.action))),
        })
    }

    /// Where events of a question about `time` may lie.
    fn window(&self, time: &TimeSpec) -> Step<Window> {
        let now = self.now.t.0;
        Ok(Ok(match time {
            TimeSpec::Default | TimeSpec::Now => Window::default(),
            TimeSpec::Start => Window {
                until: Some(self.memory_start()? + START_SPAN_S),
                ..Window::default()
            },
            TimeSpec::Ago { seconds } => {
                let at = now - seconds;
                let tolerance = (seconds * AGO_TOLERANCE).max(AGO_MIN_TOLERANCE_S);
                Window {
                    since: Some(at - tolerance),
                    until: Some(at + tolerance),
                    ..Window::default()
                }
            }
            TimeSpec::Within { seconds } => Window {
                since: Some(now - seconds),
                ..Window::default()
            },
            TimeSpec::Before { event } => Window {
                before: Some(go_on!(self.anchor(event))),
                ..Window::default()
            },
            TimeSpec::After { event } => Window {
                after: Some(go_on!(self.anchor(event))),
                ..Window::default()
            },
        }))
    }

    /// The scene at `time`: now, or a stored moment of the past.
    fn scene_at(&self, time: &TimeSpec) -> Step<Moment> {
        let now = self.now.t.0;
        let at = match time {
            TimeSpec::Default | TimeSpec::Now | TimeSpec::Within { .. } => {
                return Ok(Ok(self.now.clone()));
            }
            TimeSpec::Start => {
                // The scene once the first objects were in it: the memory's first
                // seconds, or its first stored moment.
                let start = self.memory_start()?;
                let settled = match self.memory.moment_at(SessionTime(start + START_SPAN_S))? {
                    Some(moment) => Some(moment),
                    None => self.memory.moment_after(SessionTime(start))?,
                };
                return Ok(match settled {
                    Some(moment) => Ok(moment),
                    None => Err(self.not_found("I don't remember the start.".to_owned())),
                });
            }
            TimeSpec::Ago { seconds } => now - seconds,
            TimeSpec::Before { event } => go_on!(self.anchor(event)).t_s - BEFORE_S,
            TimeSpec::After { event } => {
                let anchor = go_on!(self.anchor(event));
                self.end_of(&anchor)?.map_or(anchor.t_s, |e| e.t_s) + BEFORE_S
            }
        };
        Ok(match self.memory.moment_at(SessionTime(at))? {
            Some(moment) => Ok(moment),
            None => Err(self.not_found("I don't remember the table that far back.".to_owned())),
        })
    }

    // ---- happenings ----

    /// Occurrences of `pattern` within `window`, oldest first.
    fn occurrences(
        &self,
        pattern: &EventPattern,
        window: &Window,
        targets: Targets,
        reach: Reach,
    ) -> Step<Occurrences> {
        let mut confidence = 1.0;
        let mut notes = String::new();
        let (actor_id, actor_words) = match &pattern.actor {
            Actor::Hand => (None, "you".to_owned()),
            Actor::Anyone => (None, "anyone".to_owned()),
            Actor::Object(description) => match self.one(description, self.now)? {
                Ok(found) => {
                    confidence *= found.confidence;
                    notes.push_str(&Self::imagined_note(&found));
                    (
                        Some(found.object.id.to_string()),
                        speech::object_phrase(&found.object),
                    )
                }
                Err(stop) => return Ok(Err(stop)),
            },
        };
        let mut target = None;
        let (target_ids, target_words): (Option<Vec<String>>, String) = match &pattern.target {
            Some(description) if !description.is_any() => {
                let resolved = if targets == Targets::One && description.except.is_none() {
                    self.one(description, self.now)?.map(|c| vec![c])
                } else {
                    self.all(description, self.now)?
                };
                match resolved {
                    // "anything else" with nothing else there: no occurrence can fit.
                    Ok(found) if found.is_empty() && description.except.is_some() => {
                        (Some(Vec::new()), " anything else".to_owned())
                    }
                    Ok(found) if found.is_empty() => {
                        return Ok(Err(self.not_found(format!("I don't see {description}."))));
                    }
                    Ok(found) => {
                        confidence *= found.iter().map(|c| c.confidence).fold(1.0, f64::min);
                        for c in &found {
                            notes.push_str(&Self::imagined_note(c));
                        }
                        let words = if let [only] = found.as_slice() {
                            target = Some(only.object.clone());
                            format!(" {}", speech::object_phrase(&only.object))
                        } else {
                            format!(" {description}")
                        };
                        (
                            Some(found.iter().map(|c| c.object.id.to_string()).collect()),
                            words,
                        )
                    }
                    Err(stop) => return Ok(Err(stop)),
                }
            }
            _ if pattern.action.takes_object() => (None, " anything".to_owned()),
            _ => (None, String::new()),
        };
        // How far back to read: a few recent occurrences, many (a count), or the latest
        // one of each object — of the target set, or of every object in the scene (and
        // a few recent ones, for objects since gone).
        let after_anchor = window.after.is_some();
        let each_object = reach == Reach::EachObject && !after_anchor && window.before.is_none();
        let limit = match reach {
            Reach::Many => COUNT_WINDOW,
            _ => HISTORY_WINDOW,
        };
        let scene_ids: Vec<String> = self.now.objects.iter().map(|o| o.id.to_string()).collect();
        let per_object: Option<&Vec<String>> = match &target_ids {
            Some(ids) => Some(ids),
            None if each_object && pattern.action.takes_object() => Some(&scene_ids),
            None => None,
        };
        // The first or n-th occurrence is counted from the oldest end of the memory.
        let from_oldest =
            after_anchor || matches!(pattern.occurrence, Some(Which::First | Which::Nth(_)));
        let order = |n: usize| {
            if from_oldest {
                EventQuery::earliest(n)
            } else {
                EventQuery::latest(n)
            }
        };
        let mut events: Vec<Event> = Vec::new();
        for (kind, role) in pattern.events() {
            let base = window.bound(order(limit).kinds(&[kind]));
            let base = match (role, &pattern.actor) {
                (Role::Object, Actor::Hand) => base.by_hand(),
                (Role::Object, Actor::Object(_)) => match &actor_id {
                    Some(id) => base.subject(id.clone()),
                    None => base,
                },
                (Role::Subject, Actor::Hand) if pattern.action == Action::Move => {
                    let mut q = base;
                    q.subject_kind = Some(ThingKind::Object);
                    q
                }
                (Role::Subject, Actor::Hand) => base.by_hand(),
                (Role::Subject, Actor::Object(_)) => match &actor_id {
                    Some(id) => base.subject(id.clone()),
                    None => base,
                },
                (_, Actor::Anyone) => base,
            };
            let one_each = |mut q: EventQuery| {
                if each_object {
                    q.limit = 1;
                }
                q
            };
            let mut queries: Vec<EventQuery> = match (per_object, role) {
                (Some(ids), Role::Object) => ids
                    .iter()
                    .map(|id| one_each(base.clone().object(id.clone())))
                    .collect(),
                (Some(ids), Role::Subject) => ids
                    .iter()
                    .map(|id| one_each(base.clone().subject(id.clone())))
                    .collect(),
                (None, _) => vec![base.clone()],
            };
            if each_object && target_ids.is_none() && per_object.is_some() {
                queries.push(base);
            }
            for query in queries {
                events.extend(
                    self.memory
                        .events(&query)?
                        .into_iter()
                        .filter(|e| window.admits(e))
                        .filter(|e| {
                            // A touch or a pick-up is done to an object; an object's own
                            // happening is about an object.
                            let thing = match role {
                                Role::Object => e.object.as_ref(),
                                Role::Subject => Some(&e.subject),
                            };
                            !pattern.action.takes_object()
                                || thing.is_some_and(|t| t.kind == ThingKind::Object)
                        }),
                );
            }
        }
        events.sort_by(time_then_id);
        events.dedup_by_key(|e| e.id);
        if pattern.action == Action::Move {
            // An object that "started moving" but ended where it was (a hand passing
            // over it shifts its estimate) was not moved.
            let mut moved = Vec::with_capacity(events.len());
            for event in events {
                if event.kind != EventKind::StartedMoving || self.displaced(&event)? {
                    moved.push(event);
                }
            }
            events = moved;
        }
        let all_count = events.len();
        if let Some(which) = pattern.occurrence {
            let index = match which {
                Which::First => Some(0),
                Which::Last => events.len().checked_sub(1),
                Which::Nth(n) => usize::try_from(n).ok().and_then(|n| n.checked_sub(1)),
            };
            events = index
                .and_then(|i| events.get(i).cloned())
                .into_iter()
                .collect();
        }
        Ok(Ok(Occurrences {
            all_count,
            occurrence: pattern.occurrence,
            events,
            confidence,
            target_words,
            actor_words,
            notes,
            target,
        }))
    }

    /// Whether an object's motion that began with `start` left it elsewhere: its
    /// stop (or, still moving, where it is now) lies at least [`MOVED_M`] away.
    fn displaced(&self, start: &Event) -> Result<bool, MemoryError> {
        let from = start.subject.position;
        let to = match self.end_of(start)? {
            Some(stop) => stop.subject.position,
            None => match start
                .subject
                .id
                .parse::<ObjectId>()
                .ok()
                .and_then(|id| self.now.object(id))
            {
                Some(object) => [object.position.x, object.position.y, object.position.z],
                None => return Ok(true),
            },
        };
        let d = ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2)).sqrt();
        Ok(d >= MOVED_M)
    }

    /// The event that ended an occurrence (a touch's end, a pick-up's put-down).
    fn end_of(&self, start: &Event) -> Result<Option<Event>, MemoryError> {
        let Some(end) = Action::end_of(start.kind) else {
            return Ok(None);
        };
        let mut query = EventQuery::earliest(1).kinds(&[end]).beyond(start.id);
        query = match &start.object {
            Some(object) => query
                .object(object.id.clone())
                .subject(start.subject.id.clone()),
            None => query.subject(start.subject.id.clone()),
        };
        Ok(self.memory.events(&query)?.into_iter().next())
    }

    // ---- the kinds of question ----

    fn yes_no(&self, query: &Query) -> Step<Reply> {
        if let Some(event) = &query.event {
            if let Some(reply) = self.seen_by_one_eye_only(event)? {
                return Ok(Ok(reply));
            }
            if query.time == TimeSpec::Now {
                return self.state_yes_no(event);
            }
            let window = go_on!(self.window(&query.time));
            let found = go_on!(self.occurrences(event, &window, Targets::One, Reach::Recent));
            let Occurrences {
                events,
                confidence,
                target_words,
                actor_words,
                notes,
                target,
                ..
            } = found;
            let when_words = time_words(&query.time);
            return Ok(Ok(match events.last() {
                Some(latest) => {
                    let sentence = format!(
                        "Yes, {actor_words} {}{target_words} {}.{notes}",
                        event.past(),
                        speech::time_phrase(latest, self.now.t)
                    );
                    self.answered(
                        sentence,
                        events.iter().rev().cloned().map(boxed).collect(),
                        Value::YesNo { yes: true },
                        confidence,
                    )
                }
                None => {
                    let sentence = format!(
                        "No, I haven't seen {actor_words} {}{target_words}{when_words}.{notes}",
                        speech::infinitive(event.action)
                    );
                    // A denial rests on no event; the object it is about is named, so
                    // that "where is it" follows it.
                    self.answered(
                        sentence,
                        target.into_iter().map(Match::Object).collect(),
                        Value::YesNo { yes: false },
                        confidence,
                    )
                }
            }));
        }
        let referent = query.referent.clone().unwrap_or_default();
        let scene = go_on!(self.scene_at(&query.time));
        if let Some(comparison) = &query.compare {
            return self.compare(&referent, comparison, &scene);
        }
        if let Some(predicate) = &query.predicate {
            return self.check_predicate(&referent, predicate, &scene);
        }
        // Existence: "is there a purple one".
        let found = go_on!(self.all(&referent, &scene));
        let then = if scene.t.0 < self.now.t.0 - 0.5 {
            " then"
        } else {
            ""
        };
        if found.is_empty() {
            let (seen, confidence) = self.one_eye(&referent, &scene)?;
            if !seen.is_empty() {
                return Ok(Ok(self.one_eye_reply(
                    &seen,
                    &scene,
                    Value::YesNo { yes: true },
                    confidence,
                )));
            }
        }
        Ok(Ok(if found.is_empty() {
            self.answered(
                format!(
                    "No, I don't see {}{then}.",
                    indefinite_description(&referent)
                ),
                Vec::new(),
                Value::YesNo { yes: false },
                1.0,
            )
        } else {
            let objects: Vec<&ObjectState> = found.iter().map(|c| &c.object).collect();
            let phrases = speech::distinct_phrases(&objects);
            let confidence = found.iter().map(|c| c.confidence).fold(0.0, f64::max);
            let verb = if found.len() == 1 { "is" } else { "are" };
            let verb = if then.is_empty() {
                verb
            } else if found.len() == 1 {
                "was"
            } else {
                "were"
            };
            self.answered(
                format!("Yes, there {verb} {}{then}.", speech::join(&phrases, "and")),
                found
                    .iter()
                    .map(|c| Match::Object(c.object.clone()))
                    .collect(),
                Value::YesNo { yes: true },
                confidence,
            )
        }))
    }

    /// "is the red one bigger than the blue one".
    fn compare(
        &self,
        subject: &ReferentDescription,
        comparison: &Comparison,
        scene: &Moment,
    ) -> Step<Reply> {
        let first = go_on!(self.one(subject, scene));
        let second = go_on!(self.one(&comparison.than, scene));
        let first_phrase = speech::object_phrase(&first.object);
        let second_phrase = speech::object_phrase(&second.object);
        let matches = vec![
            Match::Object(first.object.clone()),
            Match::Object(second.object.clone()),
        ];
        let confidence = first.confidence.min(second.confidence);
        if first.object.id == second.object.id {
            return Ok(Ok(self.answered(
                format!("{} is the same object.", speech::capitalise(&first_phrase)),
                matches,
                Value::YesNo { yes: false },
                confidence,
            )));
        }
        let Some(yes) = referent::more_so(comparison.more, &first.object, &second.object, scene)
        else {
            return Ok(Ok(self.not_found("I don't see your hand.".to_owned())));
        };
        let words = comparative_words(comparison.more);
        let sentence = if yes {
            format!("Yes, {first_phrase} is {words} than {second_phrase}.")
        } else {
            format!("No, {first_phrase} is not {words} than {second_phrase}.")
        };
        Ok(Ok(self.answered(
            sentence,
            matches,
            Value::YesNo { yes },
            confidence,
        )))
    }

    /// "which ones haven't I touched", "how many haven't I moved": the objects on the
    /// table now that the happening never involved.
    fn left_out(&self, query: &Query, event: &EventPattern) -> Step<Reply> {
        let window = go_on!(self.window(&query.time));
        let every_object = EventPattern {
            phase: Phase::Start,
            occurrence: None,
            target: None,
            ..event.clone()
        };
        let found =
            go_on!(self.occurrences(&every_object, &window, Targets::All, Reach::EachObject));
        let involved: Vec<&str> = found
            .events
            .iter()
            .filter_map(acted_on)
            .filter(|t| t.kind == ThingKind::Object)
            .map(|t| t.id.as_str())
            .collect();
        let filter = event.target.clone().unwrap_or_default();
        let candidates = go_on!(self.all(&filter, self.now));
        let left: Vec<ObjectState> = candidates
            .into_iter()
            .map(|c| c.object)
            .filter(|o| !involved.contains(&o.id.to_string().as_str()))
            .collect();
        let verb = event.past();
        let actor = speech::capitalise(&found.actor_words);
        if query.ask == Asked::HowMany {
            let n = left.len();
            let noun = plural_noun(event.target.as_ref(), n);
            return Ok(Ok(self.answered(
                format!("{actor} haven't {verb} {} {noun}.", speech::number_word(n)),
                left.into_iter().map(Match::Object).collect(),
                Value::Count { count: n },
                found.confidence,
            )));
        }
        Ok(Ok(self.objects_reply(
            &left,
            &format!("{actor} haven't {verb}"),
            &format!("{actor} have {verb} every one of them."),
        )))
    }

    /// "is the ball red", "is it on my left", "is the red one the biggest".
    fn check_predicate(
        &self,
        subject: &ReferentDescription,
        predicate: &ReferentDescription,
        scene: &Moment,
    ) -> Step<Reply> {
        let found = go_on!(self.one(subject, scene));
        let fitting = go_on!(self.all(predicate, scene));
        let yes = fitting.iter().any(|c| c.object.id == found.object.id);
        let phrase = speech::object_phrase(&found.object);
        let said = predicate_words(predicate);
        let sentence = if yes {
            format!("Yes, {phrase} is {said}.")
        } else {
            format!(
                "No, {phrase} is not {said}; it is {}.",
                speech::location_phrase(found.object.position)
            )
        };
        Ok(Ok(self.answered(
            sentence,
            vec![Match::Object(found.object.clone())],
            Value::YesNo { yes },
            found.confidence,
        )))
    }

    /// The hand's (or an object's) state now, as a yes/no.
    fn state_yes_no(&self, event: &EventPattern) -> Step<Reply> {
        let state = go_on!(self.state_now(event));
        Ok(Ok(match state {
            State::Motion {
                moving,
                words,
                subject,
            } => {
                let yes = if event.action == Action::StopMoving {
                    !moving
                } else {
                    moving
                };
                let sentence = if moving {
                    format!("{}, {words} is moving.", yes_word(yes))
                } else {
                    format!("{}, {words} is still.", yes_word(yes))
                };
                self.answered(sentence, subject, Value::YesNo { yes }, 1.0)
            }
            State::Contact { objects, verb } => {
                let target = match &event.target {
                    Some(description) if !description.is_any() => {
                        match self.one(description, self.now)? {
                            Ok(found) => Some(found),
                            Err(stop) => return Ok(Err(stop)),
                        }
                    }
                    _ => None,
                };
                let phrases = |objects: &[ObjectState]| {
                    let refs: Vec<&ObjectState> = objects.iter().collect();
                    speech::join(&speech::distinct_phrases(&refs), "and")
                };
                let (yes, sentence, confidence) = match &target {
                    Some(target) => {
                        let yes = objects.iter().any(|o| o.id == target.object.id);
                        let phrase = speech::object_phrase(&target.object);
                        let sentence = if yes {
                            format!("Yes, you are {verb} {phrase}.")
                        } else if objects.is_empty() {
                            format!("No, you aren't {verb} anything.")
                        } else {
                            format!("No, you are {verb} {}.", phrases(&objects))
                        };
                        (yes, sentence, target.confidence)
                    }
                    None => {
                        let yes = !objects.is_empty();
                        let sentence = if yes {
                            format!("Yes, you are {verb} {}.", phrases(&objects))
                        } else {
                            format!("No, you aren't {verb} anything.")
                        };
                        (yes, sentence, 1.0)
                    }
                };
                self.answered(
                    sentence,
                    objects.into_iter().map(Match::Object).collect(),
                    Value::YesNo { yes },
                    confidence,
                )
            }
        }))
    }

    /// What the hand touches, holds or points at now, or whether something moves.
    fn state_now(&self, event: &EventPattern) -> Step<State> {
        let hands = &self.now.hands;
        let motion_of_object = matches!(event.actor, Actor::Object(_))
            || (event.target.is_some() && matches!(event.action, Action::Move));
        if matches!(
            event.action,
            Action::Move | Action::StartMoving | Action::StopMoving
        ) {
            if motion_of_object {
                let description = match (&event.actor, &event.target) {
                    (Actor::Object(d), _) => d.clone(),
                    (_, Some(d)) => d.clone(),
                    _ => ReferentDescription::default(),
                };
                let found = go_on!(self.one(&description, self.now));
                return Ok(Ok(State::Motion {
                    moving: found.object.moving,
                    words: speech::object_phrase(&found.object),
                    subject: vec![Match::Object(found.object.clone())],
                }));
            }
            if hands.is_empty() {
                return Ok(Err(self.not_found("I don't see your hand.".to_owned())));
            }
            return Ok(Ok(State::Motion {
                moving: hands.iter().any(|h| h.moving),
                words: "your hand".to_owned(),
                subject: hands.iter().cloned().map(Match::Hand).collect(),
            }));
        }
        if hands.is_empty() {
            return Ok(Err(self.not_found("I don't see your hand.".to_owned())));
        }
        let mut ids: Vec<ObjectId> = Vec::new();
        let verb = match event.action {
            Action::PointAt => {
                ids.extend(hands.iter().filter_map(|h| h.pointing_at));
                "pointing at"
            }
            Action::Hold | Action::PickUp | Action::PutDown => {
                ids.extend(hands.iter().flat_map(|h| h.touching.iter().copied()));
                ids.retain(|id| self.now.object(*id).is_some_and(speech::is_lifted));
                "holding"
            }
            _ => {
                ids.extend(hands.iter().flat_map(|h| h.touching.iter().copied()));
                "touching"
            }
        };
        ids.sort();
        ids.dedup();
        let objects = ids
            .iter()
            .filter_map(|id| self.now.object(*id).cloned())
            .collect();
        Ok(Ok(State::Contact { objects, verb }))
    }

    fn which(&self, query: &Query) -> Step<Reply> {
        if let Some(event) = &query.event {
            if query.time == TimeSpec::Now {
                let state = go_on!(self.state_now(event));
                return Ok(Ok(match state {
                    State::Contact { objects, verb } => {
                        let objects = match &event.target {
                            Some(d) if !d.is_any() => {
                                let fitting = go_on!(self.all(d, self.now));
                                objects
                                    .into_iter()
                                    .filter(|o| fitting.iter().any(|c| c.object.id == o.id))
                                    .collect()
                            }
                            _ => objects,
                        };
                        self.objects_reply(
                            &objects,
                            &format!("You are {verb}"),
                            &format!("You aren't {verb} anything."),
                        )
                    }
                    State::Motion {
                        moving,
                        words,
                        subject,
                    } => self.answered(
                        format!(
                            "{} is {}.",
                            speech::capitalise(&words),
                            if moving { "moving" } else { "still" }
                        ),
                        subject,
                        Value::YesNo { yes: moving },
                        1.0,
                    ),
                }));
            }
            let window = go_on!(self.window(&query.time));
            let found = go_on!(self.occurrences(event, &window, Targets::All, Reach::EachObject));
            let mut events = found.events;
            // Just after (or just before) a happening: the nearest one to it, on
            // another object than the anchor's.
            let anchor_object = window
                .after
                .as_ref()
                .or(window.before.as_ref())
                .and_then(acted_on)
                .map(|t| t.id.clone());
            if let Some(anchor) = &anchor_object {
                events.retain(|e| acted_on(e).is_some_and(|t| &t.id != anchor));
                if window.after.is_some() {
                    events.truncate(1);
                } else if let Some(last) = events.pop() {
                    events = vec![last];
                }
            }
            let mut objects: Vec<String> = Vec::new();
            for e in &events {
                if let Some(t) = acted_on(e).filter(|t| t.kind == ThingKind::Object)
                    && !objects.contains(&t.id)
                {
                    objects.push(t.id.clone());
                }
            }
            if objects.is_empty() {
                return Ok(Ok(self.not_found(format!(
                    "I don't remember {} {} anything{}.",
                    found.actor_words,
                    speech::gerund(event.action),
                    time_words(&query.time)
                ))));
            }
            let items: Vec<String> = objects
                .iter()
                .filter_map(|id| {
                    let last = events
                        .iter()
                        .rev()
                        .find(|e| acted_on(e).is_some_and(|t| &t.id == id))?;
                    let thing = acted_on(last)?;
                    Some(format!(
                        "{} {}",
                        speech::thing_phrase(thing),
                        speech::time_phrase(last, self.now.t)
                    ))
                })
                .collect();
            let who = speech::capitalise(&found.actor_words);
            let anchor = window
                .after
                .as_ref()
                .map(|a| ("After", a))
                .or(window.before.as_ref().map(|a| ("Before", a)));
            let sentence = match (anchor, events.as_slice()) {
                // "After you touched the green ball, you touched the red box, 20 seconds ago."
                (Some((word, anchor)), [only]) => format!(
                    "{word} {} {} {}, {} {} {}, {}.{}",
                    found.actor_words,
                    anchor_verb(anchor),
                    acted_on(anchor)
                        .map(speech::thing_phrase)
                        .unwrap_or_default(),
                    found.actor_words,
                    event.past(),
                    acted_on(only).map(speech::thing_phrase).unwrap_or_default(),
                    speech::time_phrase(only, self.now.t),
                    found.notes
                ),
                _ => format!(
                    "{who} {} {}.{}",
                    event.past(),
                    speech::join(&items, "and"),
                    found.notes
                ),
            };
            let ids = objects.iter().filter_map(|id| id.parse().ok()).collect();
            return Ok(Ok(self.answered(
                sentence,
                events.into_iter().map(boxed).collect(),
                Value::Objects { objects: ids },
                found.confidence,
            )));
        }
        let referent = query.referent.clone().unwrap_or_default();
        let scene = go_on!(self.scene_at(&query.time));
        let found = go_on!(self.one(&referent, &scene));
        let phrase = speech::object_phrase(&found.object);
        let place = speech::location_phrase(found.object.position);
        let sentence = if found.present {
            format!("It is {phrase}, {place}.")
        } else {
            format!("It was {phrase}, {place}; I don't see it now.")
        };
        let mut matches = vec![Match::Object(found.object.clone())];
        matches.extend(found.event.clone().map(boxed));
        Ok(Ok(self.answered(
            format!("{sentence}{}", Self::imagined_note(&found)),
            matches,
            Value::Objects {
                objects: vec![found.object.id],
            },
            found.confidence,
        )))
    }

    /// "You are holding the red box." / "You aren't holding anything."
    fn objects_reply(&self, objects: &[ObjectState], lead: &str, none: &str) -> Reply {
        if objects.is_empty() {
            return self.not_found(none.to_owned());
        }
        let refs: Vec<&ObjectState> = objects.iter().collect();
        let confidence = objects
            .iter()
            .map(|o| presence_confidence(o.presence))
            .fold(1.0, f64::min);
        let sentence = format!(
            "{lead} {}.",
            speech::join(&speech::distinct_phrases(&refs), "and")
        );
        self.answered(
            sentence,
            objects.iter().cloned().map(Match::Object).collect(),
            Value::Objects {
                objects: objects.iter().map(|o| o.id).collect(),
            },
            confidence,
        )
    }

    fn when(&self, query: &Query) -> Step<Reply> {
        let Some(event) = &query.event else {
            return Ok(Ok(
                self.not_found("When what? Say what happened.".to_owned())
            ));
        };
        let window = go_on!(self.window(&query.time));
        let found = go_on!(self.occurrences(event, &window, Targets::One, Reach::Recent));
        let Some(latest) = found.events.last().cloned() else {
            return Ok(Ok(self.not_found(found.none_said(event.action))));
        };
        let when = speech::time_phrase(&latest, self.now.t);
        let who = speech::capitalise(&found.actor_words);
        let what = format!("{who} {}{}", event.past(), found.target_words);
        let sentence = match (found.occurrence, found.events.len()) {
            (Some(_), _) if found.all_count == 1 => format!("{what} {when}, the only time."),
            (Some(which), _) => format!(
                "{what} {when}: the {} of {} times.",
                occurrence_word(which),
                speech::number_word(found.all_count)
            ),
            (None, 1) => format!("{what} {when}."),
            (None, n) => {
                let count = if n >= HISTORY_WINDOW {
                    format!("at least {n} times")
                } else {
                    format!("{} times", speech::number_word(n))
                };
                format!("{what} {count}; the last time was {when}.")
            }
        };
        let recent: Vec<Match> = found
            .events
            .iter()
            .rev()
            .take(HISTORY_WINDOW)
            .rev()
            .cloned()
            .map(boxed)
            .collect();
        Ok(Ok(self.answered(
            format!("{sentence}{}", found.notes),
            recent,
            Value::Time {
                t_s: latest.t_s,
                ago_s: self.now.t.0 - latest.t_s,
            },
            found.confidence,
        )))
    }

    fn where_is(&self, query: &Query) -> Step<Reply> {
        if let Some(event) = &query.event {
            // "where did I put the red box": where the latest occurrence left it.
            let window = go_on!(self.window(&query.time));
            let found = go_on!(self.occurrences(event, &window, Targets::One, Reach::Recent));
            let Some(latest) = found.events.last().cloned() else {
                return Ok(Ok(self.not_found(found.none_said(event.action))));
            };
            let Some(mut thing) = acted_on(&latest).cloned() else {
                return Ok(Ok(self.not_found("I don't remember where.".to_owned())));
            };
            if event.action == Action::Move {
                // Where a move left it: where it was put down, or came to rest.
                if let Some(end) = self.end_of(&latest)?
                    && let Some(rest) = acted_on(&end)
                {
                    thing.position = rest.position;
                }
            }
            let at = TablePoint::new(thing.position[0], thing.position[1], thing.position[2]);
            let place = speech::location_phrase(at);
            let who = speech::capitalise(&found.actor_words);
            let sentence = format!(
                "{who} {} {} {place}, {}.",
                event.past(),
                speech::thing_phrase(&thing),
                speech::time_phrase(&latest, self.now.t)
            );
            return Ok(Ok(self.answered(
                sentence,
                vec![boxed(latest)],
                Value::Place {
                    object: thing.id.parse().ok(),
                    position: at,
                    words: place,
                },
                found.confidence,
            )));
        }
        let referent = query.referent.clone().unwrap_or_default();
        let past = !matches!(
            query.time,
            TimeSpec::Default | TimeSpec::Now | TimeSpec::Within { .. }
        );
        // The object is named as it is now; its place is taken from the scene then.
        let found = go_on!(self.one(&referent, self.now));
        let (object, present_then) = if past {
            let scene = go_on!(self.scene_at(&query.time));
            match scene.object(found.object.id) {
                Some(o) => (o.clone(), true),
                None => {
                    return Ok(Ok(self.not_found(format!(
                        "{} was not on the table then.",
                        speech::capitalise(&speech::object_phrase(&found.object))
                    ))));
                }
            }
        } else {
            (found.object.clone(), found.present)
        };
        let phrase = speech::object_phrase(&object);
        let place = speech::location_phrase(object.position);
        let sentence = if past && present_then {
            format!("{phrase} was {place}{}.", time_words(&query.time))
        } else if !found.present {
            format!("{phrase} was {place}; I don't see it now.")
        } else if self.held(&object) {
            format!("{phrase} is in your hand.")
        } else {
            match object.presence {
                Presence::Imagined => format!(
                    "You told me there is {} {place}.",
                    speech::indefinite(&speech::object_noun(&object))
                ),
                Presence::Occluded => format!(
                    "{phrase} is {place}, but I can't see it right now: I think your hand is covering it."
                ),
                Presence::Seen => format!("{phrase} is {place}."),
            }
        };
        let value = Value::Place {
            object: Some(object.id),
            position: object.position,
            words: place,
        };
        let matches = vec![Match::Object(object.clone())];
        if object.presence == Presence::Imagined && found.present && !past {
            return Ok(Ok(self.reply(
                sentence,
                matches,
                value,
                found.confidence,
                Outcome::Answered,
            )));
        }
        Ok(Ok(self.answered(
            sentence,
            matches,
            value,
            found.confidence,
        )))
    }

    fn held(&self, object: &ObjectState) -> bool {
        speech::is_lifted(object)
            && self
                .now
                .hands
                .iter()
                .any(|h| h.touching.contains(&object.id))
    }

    fn how_long(&self, query: &Query) -> Step<Reply> {
        let Some(event) = &query.event else {
            return Ok(Ok(
                self.not_found("How long what? Say what happened.".to_owned())
            ));
        };
        let window = go_on!(self.window(&query.time));
        let found = go_on!(self.occurrences(event, &window, Targets::One, Reach::Recent));
        let Some(start) = found.events.last().cloned() else {
            return Ok(Ok(self.not_found(found.none_said(event.action))));
        };
        let end = self.end_of(&start)?;
        let (seconds, ongoing) = match &end {
            Some(end) => (end.t_s - start.t_s, false),
            None => (self.now.t.0 - start.t_s, true),
        };
        let who = speech::capitalise(&found.actor_words);
        let verb = match event.action {
            Action::PickUp | Action::Hold | Action::Move if start.kind == EventKind::PickUp => {
                "held".to_owned()
            }
            other => other.past().to_owned(),
        };
        let thing = acted_on(&start)
            .filter(|t| t.kind == ThingKind::Object)
            .map(|t| format!(" {}", speech::thing_phrase(t)))
            .unwrap_or_default();
        let sentence = if ongoing {
            format!(
                "{who} have {verb}{thing} for {} so far.",
                speech::seconds_phrase(seconds)
            )
        } else {
            format!(
                "{who} {verb}{thing} for {}, {}.",
                speech::seconds_phrase(seconds),
                speech::time_phrase(&start, self.now.t)
            )
        };
        let mut matches = vec![boxed(start)];
        matches.extend(end.map(boxed));
        Ok(Ok(self.answered(
            sentence,
            matches,
            Value::Duration { seconds, ongoing },
            found.confidence,
        )))
    }

    fn how_many(&self, query: &Query) -> Step<Reply> {
        if let Some(event) = &query.event {
            let window = go_on!(self.window(&query.time));
            let times = query.count == Some(CountOf::Times);
            let (targets, reach) = if times {
                (Targets::One, Reach::Many)
            } else {
                (Targets::All, Reach::EachObject)
            };
            let found = go_on!(self.occurrences(event, &window, targets, reach));
            let who = speech::capitalise(&found.actor_words);
            if times {
                let n = found.events.len();
                let sentence = format!(
                    "{who} {}{} {}.",
                    event.past(),
                    found.target_words,
                    times_phrase(n)
                );
                return Ok(Ok(self.answered(
                    sentence,
                    found.events.into_iter().map(boxed).collect(),
                    Value::Count { count: n },
                    found.confidence,
                )));
            }
            let mut objects: Vec<String> = Vec::new();
            for e in &found.events {
                if let Some(t) = acted_on(e).filter(|t| t.kind == ThingKind::Object)
                    && !objects.contains(&t.id)
                {
                    objects.push(t.id.clone());
                }
            }
            let n = objects.len();
            let noun = plural_noun(event.target.as_ref(), n);
            let sentence = format!("{who} {} {} {noun}.", event.past(), speech::number_word(n));
            return Ok(Ok(self.answered(
                sentence,
                found.events.into_iter().map(boxed).collect(),
                Value::Count { count: n },
                found.confidence,
            )));
        }
        let filter = query.referent.clone().unwrap_or_default();
        let scene = go_on!(self.scene_at(&query.time));
        let candidates = go_on!(self.all(&filter, &scene));
        let (imagined, sensed): (Vec<&Candidate>, Vec<&Candidate>) = candidates
            .iter()
            .partition(|c| c.object.presence == Presence::Imagined);
        let occluded = sensed
            .iter()
            .filter(|c| c.object.presence == Presence::Occluded)
            .count();
        let noun = plural_noun(Some(&filter), sensed.len());
        let saw = if scene.t.0 < self.now.t.0 - 0.5 {
            "saw"
        } else {
            "see"
        };
        let mut sentence = format!("I {saw} {} {noun}.", speech::number_word(sensed.len()));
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
        let mut confidence = sensed.iter().map(|c| c.confidence).fold(1.0, f64::min);
        let mut matches: Vec<Match> = candidates
            .iter()
            .map(|c| Match::Object(c.object.clone()))
            .collect();
        let (seen, one_eye_confidence) = self.one_eye(&filter, &scene)?;
        if !seen.is_empty() {
            let refs: Vec<&Sighting> = seen.iter().collect();
            sentence.push_str(&format!(
                " I also {saw} {} only, so I can't tell where: {} in all.",
                one_eye::listed(&refs),
                speech::number_word(sensed.len() + seen.len())
            ));
            confidence = confidence.min(one_eye_confidence);
            matches.extend(one_eye_matches(&seen));
        }
        let sentence = Hedge::of(confidence).apply(&sentence);
        Ok(Ok(self.reply(
            sentence,
            matches,
            Value::Count {
                count: sensed.len() + seen.len(),
            },
            confidence,
            Outcome::Answered,
        )))
    }

    fn attribute(&self, query: &Query) -> Step<Reply> {
        let referent = query.referent.clone().unwrap_or_default();
        let scene = go_on!(self.scene_at(&query.time));
        let found = go_on!(self.one(&referent, &scene));
        let object = &found.object;
        let attribute = query.attribute.unwrap_or(Attribute::Colour);
        let (value, words) = match attribute {
            Attribute::Colour => (
                object.colour.as_str().to_owned(),
                object.colour.as_str().to_owned(),
            ),
            Attribute::Shape => (
                object.shape.as_str().to_owned(),
                format!("a {}", shape_noun(object.shape)),
            ),
            Attribute::Size => (
                object.size.as_str().to_owned(),
                size_word(object.size).to_owned(),
            ),
        };
        let is = if found.present { "is" } else { "was" };
        let sentence = format!(
            "{} {is} {words}.",
            speech::capitalise(&described_without(&referent, object, attribute))
        );
        let mut matches = vec![Match::Object(object.clone())];
        matches.extend(found.event.clone().map(boxed));
        Ok(Ok(self.answered(
            sentence,
            matches,
            Value::Attribute { attribute, value },
            found.confidence,
        )))
    }

    fn what_happened(&self, query: &Query) -> Step<Reply> {
        let Some(referent) = &query.referent else {
            return Ok(Ok(self.procedure()?));
        };
        let found = go_on!(self.one(referent, self.now));
        let id = found.object.id.to_string();
        let mut events = self
            .memory
            .events(&EventQuery::latest(HISTORY_WINDOW).object(id.clone()))?;
        events.extend(
            self.memory
                .events(&EventQuery::latest(HISTORY_WINDOW).subject(id))?,
        );
        events.sort_by(time_then_id);
        events.dedup_by_key(|e| e.id);
        let phrase = speech::object_phrase(&found.object);
        if events.is_empty() {
            return Ok(Ok(self.not_found(format!(
                "Nothing has happened to {phrase} that I remember."
            ))));
        }
        let steps: Vec<String> = events
            .iter()
            .filter_map(|e| {
                let action = Action::of_event(e.kind)?;
                let step = if e.object.is_some() {
                    format!("you {} it", action.past())
                } else {
                    format!("it {}", action.past())
                };
                Some(format!("{step} {}", speech::time_phrase(e, self.now.t)))
            })
            .collect();
        let sentence = format!(
            "{}: {}.",
            speech::capitalise(&phrase),
            speech::join(&steps, "and")
        );
        let ids = events.iter().map(|e| e.id).collect();
        Ok(Ok(self.answered(
            sentence,
            events.into_iter().map(boxed).collect(),
            Value::Steps { events: ids },
            found.confidence,
        )))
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
            let (Some(object), Some(action)) =
                (event.object.as_ref(), Action::of_event(event.kind))
            else {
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
        let ids = events.iter().map(|e| e.id).collect();
        Ok(self.reply(
            sentence,
            events.into_iter().map(boxed).collect(),
            Value::Steps { events: ids },
            1.0,
            Outcome::Answered,
        ))
    }

    /// What the hand is doing now: holding, touching, pointing, moving.
    fn doing(&self) -> Reply {
        if self.now.hands.is_empty() {
            return self.not_found("I don't see your hand.".to_owned());
        }
        let mut parts: Vec<String> = Vec::new();
        let mut objects: Vec<ObjectState> = Vec::new();
        for hand in &self.now.hands {
            for id in &hand.touching {
                if let Some(object) = self.now.object(*id) {
                    let verb = if speech::is_lifted(object) {
                        "holding"
                    } else {
                        "touching"
                    };
                    parts.push(format!("{verb} {}", speech::object_phrase(object)));
                    objects.push(object.clone());
                }
            }
            if let Some(object) = hand.pointing_at.and_then(|id| self.now.object(id)) {
                parts.push(format!("pointing at {}", speech::object_phrase(object)));
                objects.push(object.clone());
            }
        }
        let moving = self.now.hands.iter().any(|h| h.moving);
        if parts.is_empty() {
            parts.push(if moving { "moving" } else { "resting, still" }.to_owned());
        } else if moving {
            parts.push("moving".to_owned());
        }
        let sentence = format!("Your hand is {}.", speech::join(&parts, "and"));
        let mut matches: Vec<Match> = self.now.hands.iter().cloned().map(Match::Hand).collect();
        matches.extend(objects.iter().cloned().map(Match::Object));
        self.reply(
            sentence,
            matches,
            Value::Objects {
                objects: objects.iter().map(|o| o.id).collect(),
            },
            1.0,
            Outcome::Answered,
        )
    }

    fn scene(&self, query: &Query) -> Step<Reply> {
        let scene = go_on!(self.scene_at(&query.time));
        let filter = query.referent.clone().unwrap_or_default();
        let found = go_on!(self.all(&filter, &scene));
        let (imagined, sensed): (Vec<&ObjectState>, Vec<&ObjectState>) = found
            .iter()
            .map(|c| &c.object)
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
        let saw = if scene.t.0 < self.now.t.0 - 0.5 {
            "saw"
        } else {
            "see"
        };
        let place = match &filter.relation {
            Some(_) => format!(" {}", filter.to_string().trim_start_matches("the one ")),
            None => " on the table".to_owned(),
        };
        let mut sentence = if sensed.is_empty() {
            format!(
                "I don't {} anything{place}.",
                if saw == "saw" { "remember" } else { "see" }
            )
        } else {
            format!("I {saw} {}.", speech::join(&describe(&sensed), "and"))
        };
        if !imagined.is_empty() {
            sentence.push_str(&format!(
                " You told me there is {}.",
                speech::join(&describe(&imagined), "and")
            ));
        }
        let ids = found.iter().map(|c| c.object.id).collect();
        let mut matches: Vec<Match> = found
            .iter()
            .map(|c| Match::Object(c.object.clone()))
            .collect();
        let (seen, one_eye_confidence) = self.one_eye(&filter, &scene)?;
        let confidence = if seen.is_empty() {
            1.0
        } else {
            let refs: Vec<&Sighting> = seen.iter().collect();
            sentence.push_str(&format!(
                " {} {saw} {} only, so I can't tell where.",
                if sensed.is_empty() { "But I" } else { "I also" },
                one_eye::listed(&refs)
            ));
            matches.extend(one_eye_matches(&seen));
            one_eye_confidence
        };
        Ok(Ok(self.reply(
            sentence,
            matches,
            Value::Objects { objects: ids },
            confidence,
            Outcome::Answered,
        )))
    }
}

/// The reply when a referent is not one object: which one (with the candidates), or
/// that there is none.
pub fn unresolved_reply(
    resolution: Resolution,
    description: &ReferentDescription,
    understood: &Understood,
) -> Reply {
    let reply = |answer: String, matches: Vec<Match>, confidence: f64, outcome| Reply {
        answer,
        matches,
        value: Value::None,
        understood: understood.clone(),
        confidence,
        outcome,
    };
    let clarify = |candidates: &[Candidate], description: &ReferentDescription| {
        let objects: Vec<&ObjectState> = candidates.iter().map(|c| &c.object).collect();
        let phrases = speech::distinct_phrases(&objects);
        let which = if description.has_attributes() {
            description.attribute_words()
        } else {
            "one".to_owned()
        };
        let answer = format!(
            "Which {which} do you mean: {}?",
            speech::join(&phrases, "or")
        );
        let matches = candidates
            .iter()
            .map(|c| Match::Object(c.object.clone()))
            .collect();
        // A guess among n would be right one time in n.
        let confidence = 1.0 / candidates.len().max(1) as f64;
        reply(answer, matches, confidence, Outcome::Clarify)
    };
    match resolution {
        Resolution::Found(found) => clarify(&[found], description),
        Resolution::Ambiguous(candidates) => clarify(&candidates, description),
        Resolution::NoAntecedent(candidates) if !candidates.is_empty() => {
            clarify(&candidates, &ReferentDescription::default())
        }
        Resolution::NoAntecedent(_) => reply(
            "I don't know which object you mean.".to_owned(),
            Vec::new(),
            1.0,
            Outcome::NotFound,
        ),
        Resolution::NotFound(sentence) => reply(sentence, Vec::new(), 1.0, Outcome::NotFound),
    }
}

/// A state of the present, for yes/no and "what am I …".
enum State {
    /// Whether something moves.
    Motion {
        moving: bool,
        words: String,
        subject: Vec<Match>,
    },
    /// The objects the hand touches, holds or points at.
    Contact {
        objects: Vec<ObjectState>,
        verb: &'static str,
    },
}

/// The past tense of the action an event records ("touched", "picked up").
fn anchor_verb(event: &Event) -> &'static str {
    Action::of_event(event.kind).map_or("did something to", Action::past)
}

fn boxed(event: Event) -> Match {
    Match::Event(Box::new(event))
}

/// The notices one-eye sightings rest on.
fn one_eye_matches(seen: &[Sighting]) -> Vec<Match> {
    seen.iter().map(|s| boxed(s.notice.clone())).collect()
}

/// "first", "second", "last": an occurrence's place in time, for replies.
fn occurrence_word(which: Which) -> String {
    match which {
        Which::First => "first".to_owned(),
        Which::Last => "last".to_owned(),
        Which::Nth(n) => ordinal_word(n),
    }
}

fn yes_word(yes: bool) -> &'static str {
    if yes { "Yes" } else { "No" }
}

/// "once", "twice", "three times".
fn times_phrase(n: usize) -> String {
    match n {
        0 => "no times".to_owned(),
        1 => "once".to_owned(),
        2 => "twice".to_owned(),
        n if n >= COUNT_WINDOW => format!("at least {n} times"),
        n => format!("{} times", speech::number_word(n)),
    }
}

/// "a purple one", "a small red ball on your left": an indefinite description.
fn indefinite_description(d: &ReferentDescription) -> String {
    let words = d.to_string();
    let rest = words.strip_prefix("the ").unwrap_or(&words);
    speech::indefinite(rest)
}

/// A predicate in words: "red", "on your left", "the biggest".
fn predicate_words(predicate: &ReferentDescription) -> String {
    if let Some(relation) = &predicate.relation
        && !predicate.has_attributes()
        && predicate.superlative.is_none()
    {
        let full = ReferentDescription {
            relation: Some(relation.clone()),
            ..ReferentDescription::default()
        }
        .to_string();
        return full.trim_start_matches("the one ").to_owned();
    }
    if predicate.superlative.is_some() {
        return predicate.to_string();
    }
    let mut words = Vec::new();
    if let Some(size) = predicate.size {
        words.push(size_word(size).to_owned());
    }
    if let Some(colour) = predicate.colour {
        words.push(colour.as_str().to_owned());
    }
    if let Some(shape) = predicate.shape {
        words.push(format!("a {}", shape_noun(shape)));
    }
    words.join(" ")
}

/// The object as the question called it, without the attribute asked for: "the
/// cylinder" for "what colour is the cylinder".
fn described_without(
    referent: &ReferentDescription,
    object: &ObjectState,
    attribute: Attribute,
) -> String {
    let mut words: Vec<&str> = vec!["the"];
    if attribute != Attribute::Size && referent.size.is_some() {
        words.push(size_word(object.size));
    }
    if attribute != Attribute::Colour {
        words.push(object.colour.as_str());
    }
    let noun = if attribute == Attribute::Shape {
        "one"
    } else {
        shape_noun(object.shape)
    };
    words.push(noun);
    words.join(" ")
}

/// " then", " ten seconds ago", " before you picked up the red one": the time of a
/// question, for a reply.
fn time_words(time: &TimeSpec) -> String {
    match time {
        TimeSpec::Default => String::new(),
        TimeSpec::Now => " now".to_owned(),
        TimeSpec::Start => " at the start".to_owned(),
        TimeSpec::Ago { seconds } => format!(" {} ago", speech::seconds_phrase(*seconds)),
        TimeSpec::Within { seconds } => {
            format!(" in the last {}", speech::seconds_phrase(*seconds))
        }
        TimeSpec::Before { event } => format!(" before {}", pattern_words(event)),
        TimeSpec::After { event } => format!(" after {}", pattern_words(event)),
    }
}

/// "you touched the red one", "the blue one appeared".
fn pattern_words(pattern: &EventPattern) -> String {
    let actor = match &pattern.actor {
        Actor::Hand => "you".to_owned(),
        Actor::Anyone => "someone".to_owned(),
        Actor::Object(d) => d.to_string(),
    };
    let target = pattern
        .target
        .as_ref()
        .map(|t| format!(" {t}"))
        .unwrap_or_default();
    format!("{actor} {}{target}", pattern.past())
}

/// The query in words, for `understood.words`.
fn words_of(query: &Query) -> String {
    let ask = match query.ask {
        Asked::YesNo => "yes or no",
        Asked::Which => "which",
        Asked::When => "when",
        Asked::Where => "where",
        Asked::HowLong => "how long",
        Asked::HowMany => "how many",
        Asked::Attribute => "what attribute",
        Asked::WhatHappened => "what happened",
        Asked::Doing => "what your hand is doing",
        Asked::Scene => "what is on the table",
    };
    let mut parts = vec![ask.to_owned()];
    if let Some(event) = &query.event {
        parts.push(pattern_words(event));
    }
    if let Some(attribute) = query.attribute {
        parts.push(
            match attribute {
                Attribute::Colour => "colour",
                Attribute::Shape => "shape",
                Attribute::Size => "size",
            }
            .to_owned(),
        );
    }
    if let Some(referent) = &query.referent {
        parts.push(referent.to_string());
    }
    if let Some(predicate) = &query.predicate {
        parts.push(format!("is {}", predicate_words(predicate)));
    }
    let time = time_words(&query.time);
    if !time.is_empty() {
        parts.push(time.trim().to_owned());
    }
    parts.join(": ")
}

/// "objects", "red balls", "small boxes", for a count.
fn plural_noun(filter: Option<&ReferentDescription>, count: usize) -> String {
    let mut words: Vec<&str> = Vec::new();
    let empty = ReferentDescription::default();
    let filter = filter.unwrap_or(&empty);
    if let Some(size) = filter.size {
        words.push(size_word(size));
    }
    if let Some(colour) = filter.colour {
        words.push(colour.as_str());
    }
    let noun = match (filter.shape, count == 1) {
        (Some(crate::situation::moment::Shape::Box), false) => "boxes".to_owned(),
        (Some(shape), false) => format!("{}s", shape_noun(shape)),
        (Some(shape), true) => shape_noun(shape).to_owned(),
        (None, true) => "object".to_owned(),
        (None, false) => "objects".to_owned(),
    };
    words.push(&noun);
    words.join(" ")
}

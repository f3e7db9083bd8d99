//! Resolving a [`ReferentDescription`] to an object of the situation model: by
//! attributes (colour, size, shape), by spatial relation, and by the hand's history.
//!
//! Scores are confidences in 0..1: a colour match counts as sure as the model's
//! `colour_confidence`, an occluded object is less sure than a seen one, an imagined
//! one less again. Candidates scoring near the best are ambiguous and the caller
//! asks which was meant.

use super::memory::{Memory, MemoryError};
use super::question::{History, Landmark, ReferentDescription, Relation, Sequence, Which};
use crate::memory::event::{Event, ThingKind};
use crate::memory::store::EventQuery;
use crate::situation::moment::{Moment, ObjectId, ObjectState, Presence, Shape};
use std::collections::HashSet;

/// How sure an object is that the model keeps while a hand covers it.
pub const OCCLUDED_CONFIDENCE: f64 = 0.7;
/// How sure an object is that was only described in words.
pub const IMAGINED_CONFIDENCE: f64 = 0.6;
/// A shape noun matched against an object whose shape the model could not guess.
pub const UNKNOWN_SHAPE_CONFIDENCE: f64 = 0.5;
/// Candidates scoring at least this fraction of the best one are all plausible: the
/// referent is ambiguous and the robot asks.
pub const AMBIGUITY_RATIO: f64 = 0.5;
/// How far to one side (table x) an object must be to count as on that side of
/// another, metres: a row of objects is rarely laid out exactly.
pub const SIDE_MARGIN_M: f64 = 0.02;
/// How many events one history look-up reads at most (the store's `LIMIT`).
pub const HISTORY_WINDOW: usize = 16;

/// One object a description may mean.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// The object's state: now, or when the event that picked it happened.
    pub object: ObjectState,
    /// How sure the match is, 0..1.
    pub confidence: f64,
    /// The event that picked it, for history referents ("the one I touched last").
    pub event: Option<Event>,
    /// Whether the object is in the present moment (a history referent may be gone).
    pub present: bool,
}

/// What a description resolved to.
// Short-lived and matched at once by the caller: no indirection for the common case.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Resolution {
    /// One object, clearly.
    Found(Candidate),
    /// Several objects fit about equally well: best first.
    Ambiguous(Vec<Candidate>),
    /// Nothing fits; the sentence says so for speech ("I don't see the red ball.").
    NotFound(String),
}

/// Either a narrowed candidate list or a final answer (an anchor that did not resolve).
#[allow(clippy::large_enum_variant)]
enum Step {
    Narrowed(Vec<Candidate>),
    Stop(Resolution),
}

/// What a relation minimises over the candidates (distance, or a signed coordinate).
type RelationKey = Box<dyn Fn(&Candidate) -> f64>;

/// Resolves descriptions against one present moment and the memory behind it.
pub struct Resolver<'a> {
    memory: &'a dyn Memory,
    now: &'a Moment,
}

/// A value in 0..1 (a non-finite confidence counts as no confidence).
fn unit(x: f64) -> f64 {
    if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// How sure the model is that the object is there at all.
pub fn presence_confidence(presence: Presence) -> f64 {
    match presence {
        Presence::Seen => 1.0,
        Presence::Occluded => OCCLUDED_CONFIDENCE,
        Presence::Imagined => IMAGINED_CONFIDENCE,
    }
}

/// How well `object` fits the description's colour, size and shape, or `None` when
/// it does not fit.
pub fn attribute_score(object: &ObjectState, description: &ReferentDescription) -> Option<f64> {
    let mut score = presence_confidence(object.presence);
    if let Some(colour) = description.colour {
        if object.colour != colour {
            return None;
        }
        score *= unit(object.colour_confidence);
    }
    if description.size.is_some_and(|size| size != object.size) {
        return None;
    }
    if let Some(shape) = description.shape {
        if object.shape == Shape::Unknown {
            score *= UNKNOWN_SHAPE_CONFIDENCE;
        } else if object.shape != shape {
            return None;
        }
    }
    Some(score)
}

fn by_confidence(a: &Candidate, b: &Candidate) -> std::cmp::Ordering {
    b.confidence.total_cmp(&a.confidence)
}

impl<'a> Resolver<'a> {
    /// A resolver over `now` (the memory's present) and `memory`'s history.
    pub fn new(memory: &'a dyn Memory, now: &'a Moment) -> Self {
        Self { memory, now }
    }

    /// The present objects fitting the description's attributes, surest first.
    pub fn candidates(&self, description: &ReferentDescription) -> Vec<Candidate> {
        let mut found: Vec<Candidate> = self
            .now
            .objects
            .iter()
            .filter_map(|object| {
                attribute_score(object, description).map(|confidence| Candidate {
                    object: object.clone(),
                    confidence,
                    event: None,
                    present: true,
                })
            })
            .collect();
        found.sort_by(by_confidence);
        found
    }

    /// Resolves a description to one object, several, or none.
    pub fn resolve(&self, description: &ReferentDescription) -> Result<Resolution, MemoryError> {
        let mut candidates = self.candidates(description);
        if let Some(relation) = &description.relation {
            match self.apply_relation(relation, candidates, description)? {
                Step::Narrowed(narrowed) => candidates = narrowed,
                Step::Stop(resolution) => return Ok(resolution),
            }
        }
        if let Some(history) = &description.history {
            return self.apply_history(description, history, candidates);
        }
        Ok(choose(candidates, description))
    }

    /// Resolves an anchor that must be one object.
    fn anchor(
        &self,
        description: &ReferentDescription,
    ) -> Result<Result<Candidate, Resolution>, MemoryError> {
        Ok(match self.resolve(description)? {
            Resolution::Found(found) => Ok(found),
            other => Err(other),
        })
    }

    fn apply_relation(
        &self,
        relation: &Relation,
        candidates: Vec<Candidate>,
        description: &ReferentDescription,
    ) -> Result<Step, MemoryError> {
        let (pool, anchor_confidence, key): (Vec<Candidate>, f64, RelationKey) = match relation {
            Relation::SideOf { side, anchor } => {
                let anchor = match self.anchor(anchor)? {
                    Ok(anchor) => anchor,
                    Err(stop) => return Ok(Step::Stop(stop)),
                };
                let sign = side.table_x_sign();
                let at = anchor.object.position;
                let pool = candidates
                    .into_iter()
                    .filter(|c| {
                        c.object.id != anchor.object.id
                            && (c.object.position.x - at.x) * sign > SIDE_MARGIN_M
                    })
                    .collect();
                (
                    pool,
                    anchor.confidence,
                    Box::new(move |c| c.object.position.distance(at).0),
                )
            }
            Relation::Near { anchor } => {
                let anchor = match self.anchor(anchor)? {
                    Ok(anchor) => anchor,
                    Err(stop) => return Ok(Step::Stop(stop)),
                };
                let at = anchor.object.position;
                let pool = candidates
                    .into_iter()
                    .filter(|c| c.object.id != anchor.object.id)
                    .collect();
                (
                    pool,
                    anchor.confidence,
                    Box::new(move |c| c.object.position.distance(at).0),
                )
            }
            // The human sits at +y, the robot at −y: nearness to a person is
            // measured along the table's depth.
            Relation::Nearest {
                landmark: Landmark::Human,
            } => (candidates, 1.0, Box::new(|c| -c.object.position.y)),
            Relation::Nearest {
                landmark: Landmark::Robot,
            } => (candidates, 1.0, Box::new(|c| c.object.position.y)),
            Relation::Nearest {
                landmark: Landmark::Hand,
            } => {
                let Some(hand) = self.now.hands.first() else {
                    return Ok(Step::Stop(Resolution::NotFound(
                        "I don't see your hand.".to_owned(),
                    )));
                };
                let tip = hand.tip;
                (
                    candidates,
                    1.0,
                    Box::new(move |c| c.object.position.distance(tip).0),
                )
            }
            Relation::Outermost { side } => {
                let sign = side.table_x_sign();
                (
                    candidates,
                    1.0,
                    Box::new(move |c| -c.object.position.x * sign),
                )
            }
        };
        let best = pool.into_iter().min_by(|a, b| key(a).total_cmp(&key(b)));
        Ok(match best {
            Some(mut best) => {
                best.confidence *= anchor_confidence;
                Step::Narrowed(vec![best])
            }
            None => Step::Stop(Resolution::NotFound(format!("I don't see {description}."))),
        })
    }

    fn apply_history(
        &self,
        description: &ReferentDescription,
        history: &History,
        candidates: Vec<Candidate>,
    ) -> Result<Resolution, MemoryError> {
        let kind = history.action.event_kind();
        let constrained = description.has_attributes() || description.relation.is_some();
        if constrained && candidates.is_empty() {
            return Ok(Resolution::NotFound(format!("I don't see {description}.")));
        }
        let allowed: Option<HashSet<String>> =
            constrained.then(|| candidates.iter().map(|c| c.object.id.to_string()).collect());
        let fits = |event: &Event| {
            event.object.as_ref().is_some_and(|o| {
                o.kind == ThingKind::Object
                    && allowed.as_ref().is_none_or(|ids| ids.contains(&o.id))
            })
        };
        let event = match &history.anchor {
            Some(anchor) => {
                let anchor_object = match self.anchor(&anchor.referent)? {
                    Ok(found) => found,
                    Err(stop) => return Ok(stop),
                };
                let anchor_id = anchor_object.object.id.to_string();
                let Some(anchor_event) = self.latest_action(kind, &anchor_id)? else {
                    return Ok(Resolution::NotFound(format!(
                        "I don't remember you {} {}.",
                        super::speech::gerund(history.action),
                        super::speech::object_phrase(&anchor_object.object)
                    )));
                };
                let query = match anchor.sequence {
                    Sequence::Before => EventQuery::latest(HISTORY_WINDOW).beyond(anchor_event.id),
                    Sequence::After => EventQuery::earliest(HISTORY_WINDOW).beyond(anchor_event.id),
                };
                self.memory
                    .events(&query.kinds(&[kind]).by_hand())?
                    .into_iter()
                    .find(|e| fits(e) && e.object.as_ref().is_some_and(|o| o.id != anchor_id))
            }
            None => match &allowed {
                // Few candidates: one indexed look-up each, then the latest (or earliest).
                Some(ids) => {
                    let mut found = Vec::new();
                    for id in ids {
                        let query = match history.which {
                            Which::Last => EventQuery::latest(1),
                            Which::First => EventQuery::earliest(1),
                        };
                        found.extend(
                            self.memory
                                .events(&query.kinds(&[kind]).by_hand().object(id))?,
                        );
                    }
                    let order =
                        |a: &Event, b: &Event| a.t_s.total_cmp(&b.t_s).then(a.id.cmp(&b.id));
                    match history.which {
                        Which::Last => found.into_iter().max_by(order),
                        Which::First => found.into_iter().min_by(order),
                    }
                }
                None => {
                    let query = match history.which {
                        Which::Last => EventQuery::latest(HISTORY_WINDOW),
                        Which::First => EventQuery::earliest(HISTORY_WINDOW),
                    };
                    self.memory
                        .events(&query.kinds(&[kind]).by_hand())?
                        .into_iter()
                        .find(|e| fits(e))
                }
            },
        };
        let Some(event) = event else {
            return Ok(Resolution::NotFound(format!(
                "I don't remember {description}."
            )));
        };
        self.candidate_of_event(description, event)
    }

    /// The hand's latest event of `kind` on the object with id `object_id`.
    pub fn latest_action(
        &self,
        kind: crate::memory::event::EventKind,
        object_id: &str,
    ) -> Result<Option<Event>, MemoryError> {
        let query = EventQuery::latest(1)
            .kinds(&[kind])
            .by_hand()
            .object(object_id);
        Ok(self.memory.events(&query)?.into_iter().next())
    }

    /// The object an event was about: as it is now, or as it was then if it has gone.
    fn candidate_of_event(
        &self,
        description: &ReferentDescription,
        event: Event,
    ) -> Result<Resolution, MemoryError> {
        let Some(id) = event
            .object
            .as_ref()
            .and_then(|o| o.id.parse::<ObjectId>().ok())
        else {
            return Ok(Resolution::NotFound(format!(
                "I don't remember {description}."
            )));
        };
        let (object, present) = match self.now.object(id) {
            Some(object) => (object.clone(), true),
            None => match self
                .memory
                .moment_at(event.at())?
                .and_then(|m| m.object(id).cloned())
            {
                Some(object) => (object, false),
                None => {
                    return Ok(Resolution::NotFound(format!(
                        "I remember {description}, but not what it looked like."
                    )));
                }
            },
        };
        let confidence = attribute_score(&object, description)
            .unwrap_or_else(|| presence_confidence(object.presence));
        Ok(Resolution::Found(Candidate {
            object,
            confidence,
            event: Some(event),
            present,
        }))
    }
}

/// One clear winner, several close ones, or none.
fn choose(mut candidates: Vec<Candidate>, description: &ReferentDescription) -> Resolution {
    candidates.sort_by(by_confidence);
    let Some(best) = candidates.first().map(|c| c.confidence) else {
        return Resolution::NotFound(format!("I don't see {description}."));
    };
    let close: Vec<Candidate> = candidates
        .into_iter()
        .filter(|c| c.confidence >= best * AMBIGUITY_RATIO)
        .collect();
    match <[Candidate; 1]>::try_from(close) {
        Ok([only]) => Resolution::Found(only),
        Err(several) => Resolution::Ambiguous(several),
    }
}

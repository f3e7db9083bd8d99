//! Resolving a [`ReferentDescription`] to objects of the situation model: by
//! attributes (colour, size, shape), by spatial relation, by superlative, by the
//! hand's history, and by the conversation ("it").
//!
//! Asked for one object ([`Resolver::resolve`]) a relation picks the best fit and
//! near-equal candidates are ambiguous; asked for a set ([`Resolver::filter`]) a
//! relation filters ("what is on my left").
//!
//! Scores are confidences in 0..1: a colour match counts as sure as the model's
//! `colour_confidence`, an occluded object is less sure than a seen one, an imagined
//! one less again.

use super::memory::{Memory, MemoryError};
use super::question::{
    Action, Depth, History, Landmark, LateralSide, ReferentDescription, Relation, Sequence, Side,
    Superlative, Viewer, Which,
};
use super::speech;
use crate::memory::event::{Event, ThingKind};
use crate::memory::store::{EventQuery, time_then_id};
use crate::situation::moment::{Moment, ObjectId, ObjectState, Presence, Shape};
use crate::units::TablePoint;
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
/// Objects at most this far apart are "near" each other, metres (centre to centre).
pub const NEAR_M: f64 = 0.15;
/// How many events one history look-up reads at most (the store's `LIMIT`).
pub const HISTORY_WINDOW: usize = 16;
/// How many events a count or an ordinal reads at most (a count beyond it is said
/// as "at least").
pub const COUNT_WINDOW: usize = 128;

/// One object a description may mean.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// The object's state: in the scene resolved against, or when the event that
    /// picked it happened.
    pub object: ObjectState,
    /// How sure the match is, 0..1.
    pub confidence: f64,
    /// The event that picked it, for history referents ("the one I touched last").
    pub event: Option<Event>,
    /// Whether the object is in the scene resolved against (a history referent may be gone).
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
    /// "it" with nothing spoken of before: the candidates to choose from.
    NoAntecedent(Vec<Candidate>),
}

/// One object or every object a description fits.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    One,
    All,
}

/// Either a narrowed candidate list or a final answer (an anchor that did not resolve).
#[allow(clippy::large_enum_variant)]
enum Step {
    Narrowed(Vec<Candidate>),
    Stop(Resolution),
}

/// Resolves descriptions against one scene (now, or a moment of the past), the
/// memory behind it and the objects the conversation spoke of last.
pub struct Resolver<'a> {
    memory: &'a dyn Memory,
    scene: &'a Moment,
    focus: &'a [ObjectId],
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
/// it does not fit. A hand over an object hides its outline: an occluded object's
/// shape and size guesses do not rule it out, they only make the match less sure.
pub fn attribute_score(object: &ObjectState, description: &ReferentDescription) -> Option<f64> {
    let mut score = presence_confidence(object.presence);
    let outline_hidden = object.presence == Presence::Occluded;
    if let Some(colour) = description.colour {
        if object.colour != colour {
            return None;
        }
        score *= unit(object.colour_confidence);
    }
    if description.size.is_some_and(|size| size != object.size) {
        if !outline_hidden {
            return None;
        }
        score *= UNKNOWN_SHAPE_CONFIDENCE;
    }
    if let Some(shape) = description.shape {
        if object.shape == Shape::Unknown || (outline_hidden && object.shape != shape) {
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

/// Where the human is, for "my left", "in front of me", "closest to me": the situation
/// model's human while present (they face the table's centre from their head), else the
/// fixed assumption: across the table at +y, facing the robot (−y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewpoint {
    /// The present human's head, table frame.
    pub head: Option<TablePoint>,
}

/// The table-frame (x, y) of a point.
fn plan(p: TablePoint) -> [f64; 2] {
    [p.x, p.y]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

impl Viewpoint {
    /// The viewpoint of a scene: its human if present.
    pub fn of(scene: &Moment) -> Self {
        Self {
            head: scene.human.as_ref().filter(|h| h.present).map(|h| h.head),
        }
    }

    /// The unit (x, y) the human faces: from their head towards the table's centre.
    pub fn facing(&self) -> [f64; 2] {
        let fixed = [0.0, -1.0];
        self.head.map_or(fixed, |h| {
            let n = h.x.hypot(h.y);
            if n < 1e-6 {
                fixed
            } else {
                [-h.x / n, -h.y / n]
            }
        })
    }

    /// The unit (x, y) towards a side: the human's left is their facing turned a
    /// quarter counter-clockwise (seen from above); the robot sits at −y facing +y, so
    /// its left is −x.
    pub fn lateral(&self, side: LateralSide) -> [f64; 2] {
        let left = match side.viewer {
            Viewer::Human => {
                let f = self.facing();
                [-f[1], f[0]]
            }
            Viewer::Robot => [-1.0, 0.0],
        };
        match side.side {
            Side::Left => left,
            Side::Right => [-left[0], -left[1]],
        }
    }

    /// The unit (x, y) of "in front of" (towards the human) or "behind".
    pub fn depth(&self, depth: Depth) -> [f64; 2] {
        let f = self.facing();
        match depth {
            Depth::InFront => [-f[0], -f[1]],
            Depth::Behind => f,
        }
    }

    /// How far `p` is from the human, by the measure "nearest to me" minimises: the
    /// distance on the table's plane to their head, or, with no human in the model,
    /// how far it is from the human's side (−y).
    pub fn from_human(&self, p: TablePoint) -> f64 {
        match self.head {
            Some(h) => (p.x - h.x).hypot(p.y - h.y),
            None => -p.y,
        }
    }
}

/// What a superlative minimises over the candidates.
fn superlative_key(
    superlative: Superlative,
    hand: Option<crate::units::TablePoint>,
    view: Viewpoint,
) -> Box<dyn Fn(&ObjectState) -> f64> {
    // The robot sits at −y: nearness to it is measured along the table's depth.
    let towards = move |landmark: Landmark, o: &ObjectState| -> f64 {
        match landmark {
            Landmark::Human => view.from_human(o.position),
            Landmark::Robot => o.position.y,
            Landmark::Hand => hand.map_or(f64::INFINITY, |tip| o.position.distance(tip).0),
        }
    };
    match superlative {
        Superlative::Largest => Box::new(|o| -o.size_m()),
        Superlative::Smallest => Box::new(|o| o.size_m()),
        Superlative::Nearest { landmark } => Box::new(move |o| towards(landmark, o)),
        Superlative::Farthest { landmark } => Box::new(move |o| -towards(landmark, o)),
        Superlative::Outermost { side } => {
            let dir = view.lateral(side);
            Box::new(move |o| -dot(plan(o.position), dir))
        }
    }
}

/// Whether `a` is more so than `b` in the superlative's sense ("bigger", "closer to
/// you"), by the same measure that picks "the biggest"; `None` when the measure needs
/// the hand and the scene has none.
pub fn more_so(
    superlative: Superlative,
    a: &ObjectState,
    b: &ObjectState,
    scene: &Moment,
) -> Option<bool> {
    let hand = scene.hands.first().map(|h| h.tip);
    if hand.is_none()
        && matches!(
            superlative,
            Superlative::Nearest {
                landmark: Landmark::Hand
            } | Superlative::Farthest {
                landmark: Landmark::Hand
            }
        )
    {
        return None;
    }
    let key = superlative_key(superlative, hand, Viewpoint::of(scene));
    Some(key(a) < key(b))
}

impl<'a> Resolver<'a> {
    /// A resolver over `scene`, `memory`'s history and the conversation's `focus`.
    pub fn new(memory: &'a dyn Memory, scene: &'a Moment, focus: &'a [ObjectId]) -> Self {
        Self {
            memory,
            scene,
            focus,
        }
    }

    /// The scene's objects fitting the description's attributes, surest first.
    pub fn candidates(&self, description: &ReferentDescription) -> Vec<Candidate> {
        let mut found: Vec<Candidate> = self
            .scene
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
        Ok(match self.narrow(description, Mode::One)? {
            Step::Stop(resolution) => resolution,
            Step::Narrowed(candidates) => choose(candidates, description),
        })
    }

    /// Every object the description fits, surest first; `Err` is the reply-ending
    /// resolution (an anchor or "it" that did not resolve).
    pub fn filter(
        &self,
        description: &ReferentDescription,
    ) -> Result<Result<Vec<Candidate>, Resolution>, MemoryError> {
        Ok(match self.narrow(description, Mode::All)? {
            Step::Stop(resolution) => Err(resolution),
            Step::Narrowed(candidates) => Ok(candidates),
        })
    }

    fn narrow(&self, description: &ReferentDescription, mode: Mode) -> Result<Step, MemoryError> {
        let mut candidates = self.candidates(description);
        if description.pronoun {
            if self.focus.is_empty() {
                return Ok(Step::Stop(Resolution::NoAntecedent(candidates)));
            }
            candidates.retain(|c| self.focus.contains(&c.object.id));
            if candidates.is_empty() {
                return Ok(Step::Stop(self.absent_focus(description)?));
            }
        }
        if let Some(except) = &description.except {
            let else_than_it = except.pronoun && except.is_any_but_pronoun();
            if else_than_it && self.focus.is_empty() {
                // "anything else" with nothing spoken of before: else than what?
                return Ok(Step::Stop(Resolution::NoAntecedent(candidates)));
            }
            let excluded: HashSet<ObjectId> = if else_than_it {
                self.focus.iter().copied().collect()
            } else {
                match self.filter(except)? {
                    Ok(found) => found.into_iter().map(|c| c.object.id).collect(),
                    Err(_) => HashSet::new(),
                }
            };
            candidates.retain(|c| !excluded.contains(&c.object.id));
        }
        if let Some(relation) = &description.relation {
            match self.apply_relation(relation, candidates, mode)? {
                Step::Narrowed(narrowed) => candidates = narrowed,
                stop => return Ok(stop),
            }
        }
        if let Some(superlative) = description.superlative {
            let hand = self.scene.hands.first().map(|h| h.tip);
            if matches!(
                superlative,
                Superlative::Nearest {
                    landmark: Landmark::Hand
                }
            ) && hand.is_none()
            {
                return Ok(Step::Stop(Resolution::NotFound(
                    "I don't see your hand.".to_owned(),
                )));
            }
            let key = superlative_key(superlative, hand, Viewpoint::of(self.scene));
            candidates = candidates
                .into_iter()
                .min_by(|a, b| key(&a.object).total_cmp(&key(&b.object)))
                .into_iter()
                .collect();
        }
        if let Some(history) = &description.history {
            return self.apply_history(description, history, candidates);
        }
        if candidates.is_empty() {
            return Ok(Step::Stop(Resolution::NotFound(format!(
                "I don't see {description}."
            ))));
        }
        Ok(Step::Narrowed(candidates))
    }

    /// "it" names objects the scene no longer holds: as they were last remembered.
    fn absent_focus(&self, description: &ReferentDescription) -> Result<Resolution, MemoryError> {
        for id in self.focus {
            let query = EventQuery::latest(1).object(id.to_string());
            let subject = EventQuery::latest(1).subject(id.to_string());
            let latest = self
                .memory
                .events(&query)?
                .into_iter()
                .chain(self.memory.events(&subject)?)
                .max_by(time_then_id);
            if let Some(event) = latest
                && let Some(object) = self
                    .memory
                    .moment_at(event.at())?
                    .and_then(|m| m.object(*id).cloned())
            {
                return Ok(Resolution::Found(Candidate {
                    confidence: presence_confidence(object.presence),
                    object,
                    event: Some(event),
                    present: false,
                }));
            }
        }
        Ok(Resolution::NotFound(format!(
            "I don't see {description} now."
        )))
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
        mode: Mode,
    ) -> Result<Step, MemoryError> {
        let view = Viewpoint::of(self.scene);
        let along = |dir: [f64; 2]| {
            move |at: TablePoint, to: TablePoint| dot([at.x - to.x, at.y - to.y], dir)
        };
        let narrowed = match relation {
            Relation::SideOf { side, anchor } => {
                match self.beyond(anchor, candidates, mode, along(view.lateral(*side)))? {
                    Ok(narrowed) => narrowed,
                    Err(stop) => return Ok(Step::Stop(stop)),
                }
            }
            Relation::DepthOf { depth, anchor } => {
                match self.beyond(anchor, candidates, mode, along(view.depth(*depth)))? {
                    Ok(narrowed) => narrowed,
                    Err(stop) => return Ok(Step::Stop(stop)),
                }
            }
            Relation::Near { anchor } => {
                let anchor = match self.anchor(anchor)? {
                    Ok(anchor) => anchor,
                    Err(stop) => return Ok(Step::Stop(stop)),
                };
                let at = anchor.object.position;
                let pool: Vec<Candidate> = candidates
                    .into_iter()
                    .filter(|c| c.object.id != anchor.object.id)
                    .filter(|c| mode == Mode::One || c.object.position.distance(at).0 <= NEAR_M)
                    .map(|mut c| {
                        c.confidence *= anchor.confidence;
                        c
                    })
                    .collect();
                pick(pool, mode, |c| c.object.position.distance(at).0)
            }
            Relation::OnSide { side } => {
                let dir = view.lateral(*side);
                let pool: Vec<Candidate> = candidates
                    .into_iter()
                    .filter(|c| dot(plan(c.object.position), dir) > speech::LATERAL_BAND_M)
                    .collect();
                pick(pool, mode, |c| -dot(plan(c.object.position), dir))
            }
        };
        Ok(Step::Narrowed(narrowed))
    }

    /// The candidates beyond the anchor in one direction (`offset`: how far a place
    /// lies past the anchor's, metres), the nearest to it first.
    fn beyond(
        &self,
        anchor: &ReferentDescription,
        candidates: Vec<Candidate>,
        mode: Mode,
        offset: impl Fn(TablePoint, TablePoint) -> f64,
    ) -> Result<Result<Vec<Candidate>, Resolution>, MemoryError> {
        let anchor = match self.anchor(anchor)? {
            Ok(anchor) => anchor,
            Err(stop) => return Ok(Err(stop)),
        };
        let at = anchor.object.position;
        let pool: Vec<Candidate> = candidates
            .into_iter()
            .filter(|c| {
                c.object.id != anchor.object.id && offset(c.object.position, at) > SIDE_MARGIN_M
            })
            .map(|mut c| {
                c.confidence *= anchor.confidence;
                c
            })
            .collect();
        Ok(Ok(pick(pool, mode, |c| c.object.position.distance(at).0)))
    }

    fn apply_history(
        &self,
        description: &ReferentDescription,
        history: &History,
        candidates: Vec<Candidate>,
    ) -> Result<Step, MemoryError> {
        let constrained = description.has_attributes()
            || description.relation.is_some()
            || description.superlative.is_some()
            || description.except.is_some()
            || description.pronoun;
        if constrained && candidates.is_empty() {
            return Ok(Step::Stop(Resolution::NotFound(format!(
                "I don't see {description}."
            ))));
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
                let anchor_object = match self.resolve(&anchor.object)? {
                    Resolution::Found(found) => found,
                    other => return Ok(Step::Stop(other)),
                };
                let anchor_id = anchor_object.object.id.to_string();
                let kinds = history.action.event_kinds();
                let latest = EventQuery::latest(1)
                    .kinds(&kinds)
                    .by_hand()
                    .object(anchor_id.clone());
                let Some(anchor_event) = self.memory.events(&latest)?.into_iter().next() else {
                    return Ok(Step::Stop(Resolution::NotFound(format!(
                        "I don't remember you {} {}.",
                        speech::gerund(history.action),
                        speech::object_phrase(&anchor_object.object)
                    ))));
                };
                let query = match anchor.sequence {
                    Sequence::Before => EventQuery::latest(HISTORY_WINDOW),
                    Sequence::After => EventQuery::earliest(HISTORY_WINDOW),
                };
                self.memory
                    .events(&query.kinds(&kinds).by_hand().beyond(anchor_event.id))?
                    .into_iter()
                    .find(|e| fits(e) && e.object.as_ref().is_some_and(|o| o.id != anchor_id))
            }
            None => self.nth_action(history.action, history.which, &fits)?,
        };
        let Some(event) = event else {
            return Ok(Step::Stop(Resolution::NotFound(format!(
                "I don't remember {description}."
            ))));
        };
        Ok(match self.candidate_of_event(description, event)? {
            Resolution::Found(found) => Step::Narrowed(vec![found]),
            other => Step::Stop(other),
        })
    }

    /// The hand's occurrence of `action` that `which` names, among events `fits`
    /// accepts: the latest, the earliest, or the n-th distinct object's first.
    fn nth_action(
        &self,
        action: Action,
        which: Which,
        fits: &dyn Fn(&Event) -> bool,
    ) -> Result<Option<Event>, MemoryError> {
        let kinds = action.event_kinds();
        Ok(match which {
            Which::Last => self
                .memory
                .events(&EventQuery::latest(HISTORY_WINDOW).kinds(&kinds).by_hand())?
                .into_iter()
                .find(|e| fits(e)),
            Which::First => self
                .memory
                .events(&EventQuery::earliest(HISTORY_WINDOW).kinds(&kinds).by_hand())?
                .into_iter()
                .find(|e| fits(e)),
            Which::Nth(n) => {
                let events = self
                    .memory
                    .events(&EventQuery::earliest(COUNT_WINDOW).kinds(&kinds).by_hand())?;
                let mut seen: Vec<&str> = Vec::new();
                let mut found = None;
                for event in events.iter().filter(|e| fits(e)) {
                    let Some(object) = event.object.as_ref() else {
                        continue;
                    };
                    if seen.contains(&object.id.as_str()) {
                        continue;
                    }
                    seen.push(&object.id);
                    if seen.len() == n as usize {
                        found = Some(event.clone());
                        break;
                    }
                }
                found
            }
        })
    }

    /// The object an event was about: as it is in the scene, or as it was then if it
    /// has gone.
    pub fn candidate_of_event(
        &self,
        description: &ReferentDescription,
        event: Event,
    ) -> Result<Resolution, MemoryError> {
        let id = event
            .object
            .as_ref()
            .filter(|o| o.kind == ThingKind::Object)
            .or(Some(&event.subject).filter(|s| s.kind == ThingKind::Object))
            .and_then(|o| o.id.parse::<ObjectId>().ok());
        let Some(id) = id else {
            return Ok(Resolution::NotFound(format!(
                "I don't remember {description}."
            )));
        };
        let (object, present) = match self.scene.object(id) {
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

impl ReferentDescription {
    /// "it" and nothing else.
    fn is_any_but_pronoun(&self) -> bool {
        let mut plain = self.clone();
        plain.pronoun = false;
        plain.is_any()
    }
}

/// The best candidate by `key` (one object), or all of them by `key` (a set).
fn pick(mut pool: Vec<Candidate>, mode: Mode, key: impl Fn(&Candidate) -> f64) -> Vec<Candidate> {
    pool.sort_by(|a, b| key(a).total_cmp(&key(b)));
    if mode == Mode::One {
        pool.truncate(1);
    }
    pool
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

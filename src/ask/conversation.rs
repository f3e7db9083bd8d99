//! What each conversation spoke of last, so a follow-up's "it" ("where is it now",
//! after a question about the red box) means that object, and what it asked last, so
//! "and the yellow one?" or "when?" asks that question again about another object or
//! in another way. A conversation is named by the caller (`conversation` in a
//! request); idle ones are forgotten.

use super::answer::{Outcome, Reply};
use super::question::{Actor, Asked, CountOf, FollowUp, Query, ReferentDescription, TimeSpec};
use crate::situation::moment::ObjectId;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// How long an idle conversation is remembered.
pub const CONVERSATION_IDLE: Duration = Duration::from_secs(30 * 60);
/// The most conversations remembered at once; the longest idle goes first.
pub const MAX_CONVERSATIONS: usize = 1024;
/// The longest conversation id taken, characters.
pub const MAX_CONVERSATION_ID: usize = 128;

/// What a conversation holds between two questions.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recall {
    /// The objects the last reply spoke of (for "it").
    pub focus: Vec<ObjectId>,
    /// The last question, as understood (for a follow-up).
    pub last_query: Option<Query>,
    /// Whether the last reply asked which object was meant, so that a bare "the
    /// small one" answers it.
    pub clarifying: bool,
}

impl Recall {
    /// Notes a reply: its objects become the focus (an empty one keeps the previous),
    /// its query the one a follow-up refers to.
    pub fn after(&mut self, reply: &Reply) {
        let focus = reply.focus();
        if !focus.is_empty() {
            self.focus = focus;
        }
        if let Some(query) = &reply.understood.query {
            self.last_query = Some(query.clone());
            self.clarifying = reply.outcome == Outcome::Clarify;
        }
    }
}

/// Why a follow-up cannot be read against the conversation.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FollowUpError {
    /// There was no question before it.
    #[error(
        "\"{said}\" follows up a previous question, but this conversation has none \
         (send the same conversation id with both, or ask the whole question, \
         e.g. \"did I touch the yellow one\")"
    )]
    NoPreviousQuestion {
        /// The follow-up as said.
        said: String,
    },
    /// The new question kind needs a happening, and the previous question had none.
    #[error(
        "\"{said}\" asks about the happening of the previous question, but it was \
         about no happening (ask e.g. \"when did I touch it\")"
    )]
    NoHappening {
        /// The follow-up as said.
        said: String,
    },
}

/// The question a follow-up asks: the previous one with its new object or kind.
/// `said` is the follow-up's words, for the error.
pub fn follow_up(follow: &FollowUp, recall: &Recall, said: &str) -> Result<Query, FollowUpError> {
    let answers_clarifying = recall.clarifying && recall.last_query.is_some();
    if !follow.marked
        && follow.ask.is_none()
        && !answers_clarifying
        && let Some(referent) = &follow.referent
    {
        // "the smallest one?" on its own: which one that is.
        return Ok(Query::new(Asked::Which).referent(referent.clone()));
    }
    let Some(last) = recall.last_query.as_ref() else {
        return Err(FollowUpError::NoPreviousQuestion {
            said: said.to_owned(),
        });
    };
    let mut query = last.clone();
    if let Some(referent) = &follow.referent {
        let refine = recall.clarifying && !follow.marked;
        put_referent(&mut query, referent, refine);
    }
    if let Some(ask) = follow.ask {
        query = asked_again(query, ask, follow).ok_or_else(|| FollowUpError::NoHappening {
            said: said.to_owned(),
        })?;
    }
    Ok(query)
}

/// Puts `referent` in the place of the object the query is about: the happening's
/// target (or its actor, for an object's own happening), else the referent. A reply
/// to a clarifying question (`refine`) narrows the description instead.
fn put_referent(query: &mut Query, referent: &ReferentDescription, refine: bool) {
    let place = |slot: &mut ReferentDescription| {
        *slot = if refine {
            narrowed(slot, referent)
        } else {
            referent.clone()
        };
    };
    match query.event.as_mut() {
        Some(event) => match (event.target.as_mut(), &mut event.actor) {
            (Some(target), _) => place(target),
            (None, Actor::Object(actor)) if !event.action.takes_object() => place(actor),
            (None, _) => event.target = Some(referent.clone()),
        },
        None => match query.referent.as_mut() {
            Some(slot) => place(slot),
            None => query.referent = Some(referent.clone()),
        },
    }
}

/// `old` with what `new` says on top: "the green one", answered "the small one", is
/// the small green one.
fn narrowed(old: &ReferentDescription, new: &ReferentDescription) -> ReferentDescription {
    ReferentDescription {
        colour: new.colour.or(old.colour),
        size: new.size.or(old.size),
        shape: new.shape.or(old.shape),
        relation: new.relation.clone().or_else(|| old.relation.clone()),
        superlative: new.superlative.or(old.superlative),
        history: new.history.clone().or_else(|| old.history.clone()),
        pronoun: new.pronoun && !new.has_attributes(),
        except: new.except.clone().or_else(|| old.except.clone()),
    }
}

/// The previous question asked as `ask` ("when?", "how long?", "where?", "which
/// one?"): about its happening, or for "where" and "which", its object. `None` when
/// the kind needs a happening and there is none.
fn asked_again(last: Query, ask: Asked, follow: &FollowUp) -> Option<Query> {
    if let Some(event) = last.event {
        if let (true, Some(target)) = (follow.destination, event.target.clone()) {
            // "where to?": where its object was once the happening was over.
            return Some(
                Query::new(Asked::Where)
                    .referent(target)
                    .at(TimeSpec::After {
                        event: Box::new(event),
                    }),
            );
        }
        // A state asked of now ("am I holding it") is, asked "since when", its happening.
        let time = match last.time {
            TimeSpec::Now => TimeSpec::Default,
            other => other,
        };
        let mut query = Query::new(ask).event(event).at(time);
        if ask == Asked::HowMany {
            query.count = Some(follow.count.unwrap_or(CountOf::Times));
        }
        return Some(query);
    }
    let referent = last.referent?;
    matches!(ask, Asked::Where | Asked::Which | Asked::HowMany)
        .then(|| Query::new(ask).referent(referent).at(last.time))
}

struct Entry {
    recall: Recall,
    last_heard: Instant,
}

/// The conversations' focus objects and last questions.
#[derive(Default)]
pub struct Conversations {
    entries: HashMap<String, Entry>,
}

impl Conversations {
    /// What conversation `id` spoke of and asked last (nothing for a new or forgotten
    /// one).
    pub fn recall(&self, id: &str, now: Instant) -> Recall {
        self.entries
            .get(id)
            .filter(|e| now.saturating_duration_since(e.last_heard) <= CONVERSATION_IDLE)
            .map(|e| e.recall.clone())
            .unwrap_or_default()
    }

    /// The objects conversation `id` spoke of last (none for a new or forgotten one).
    pub fn focus(&self, id: &str, now: Instant) -> Vec<ObjectId> {
        self.recall(id, now).focus
    }

    /// Notes a reply of conversation `id` ([`Recall::after`]).
    pub fn remember(&mut self, id: &str, reply: &Reply, now: Instant) {
        self.entry(id, now).recall.after(reply);
    }

    /// The entry of conversation `id`, made room for and marked as heard `now`.
    fn entry(&mut self, id: &str, now: Instant) -> &mut Entry {
        self.entries
            .retain(|_, e| now.saturating_duration_since(e.last_heard) <= CONVERSATION_IDLE);
        if !self.entries.contains_key(id) && self.entries.len() >= MAX_CONVERSATIONS {
            let oldest = self
                .entries
                .iter()
                .min_by_key(|(_, e)| e.last_heard)
                .map(|(k, _)| k.clone());
            if let Some(oldest) = oldest {
                self.entries.remove(&oldest);
            }
        }
        let entry = self.entries.entry(id.to_owned()).or_insert(Entry {
            recall: Recall::default(),
            last_heard: now,
        });
        entry.last_heard = now;
        entry
    }

    /// How many conversations are remembered.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ask::answer::{Understood, Value};

    /// A reply about `objects`, to the question "which one is …".
    fn reply_about(objects: &[u32]) -> Reply {
        Reply {
            answer: String::new(),
            matches: Vec::new(),
            value: Value::Objects {
                objects: objects.iter().map(|&n| ObjectId(n)).collect(),
            },
            understood: Understood {
                query: Some(Query::new(Asked::Which)),
                trigger: None,
                words: String::new(),
                left_right: String::new(),
            },
            confidence: 1.0,
            outcome: Outcome::Answered,
        }
    }

    #[test]
    fn a_conversation_keeps_its_focus_until_it_idles_out() {
        let t0 = Instant::now();
        let mut c = Conversations::default();
        assert!(c.focus("a", t0).is_empty());
        c.remember("a", &reply_about(&[2]), t0);
        c.remember("b", &reply_about(&[5]), t0);
        assert_eq!(c.focus("a", t0), [ObjectId(2)]);
        assert_eq!(c.recall("a", t0).last_query, Some(Query::new(Asked::Which)));
        c.remember("a", &reply_about(&[]), t0 + Duration::from_secs(1));
        assert_eq!(
            c.focus("a", t0),
            [ObjectId(2)],
            "an empty focus keeps the last"
        );
        let later = t0 + CONVERSATION_IDLE + Duration::from_secs(2);
        assert!(c.focus("b", later).is_empty());
        assert_eq!(c.recall("b", later), Recall::default());
        c.remember("c", &reply_about(&[1]), later);
        assert_eq!(c.len(), 1, "idle ones are dropped");
    }

    #[test]
    fn the_longest_idle_conversation_makes_room() {
        let t0 = Instant::now();
        let mut c = Conversations::default();
        for n in 0..MAX_CONVERSATIONS {
            c.remember(
                &n.to_string(),
                &reply_about(&[1]),
                t0 + Duration::from_millis(n as u64),
            );
        }
        c.remember("new", &reply_about(&[9]), t0 + Duration::from_secs(10));
        assert_eq!(c.len(), MAX_CONVERSATIONS);
        assert!(c.focus("0", t0 + Duration::from_secs(10)).is_empty());
        assert_eq!(c.focus("new", t0 + Duration::from_secs(10)), [ObjectId(9)]);
    }
}

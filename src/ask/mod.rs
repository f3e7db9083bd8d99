//! Questions in words about the present and the past, the way Ripley's dialogue
//! asks them ("did I touch the green one", "which one is the biggest", "where was it
//! before I moved it"), conditional commands ("when I touch the blue one, give me the
//! red one"), and descriptions of imagined objects ("a small red ball at the left").
//!
//! A small grammar with a lexicon and a typed meaning, not a language model:
//! * [`question`] holds what a question means: a typed [`Query`] (what is asked,
//!   about which happening and objects, over which time), which a dialogue system may
//!   also send as JSON;
//! * [`lexicon`] reads words through `lexicon.toml` (synonyms are data), and
//!   [`grammar`] parses them into a query;
//! * [`referent`] resolves descriptions against a scene and the event memory, with
//!   confidences and ambiguity;
//! * [`answer`] evaluates a query into a [`Reply`]: a sentence to speak, a typed
//!   value, the events and objects it rests on, the query echoed, and a confidence;
//! * [`conversation`] keeps what a conversation spoke of last, for "it";
//! * [`trigger`] arms conditional commands and fires them on new events;
//! * [`imagine`] parses imagined objects for the situation model;
//! * [`one_eye`] answers about what only one eye sees, from the memory's notices;
//! * [`memory`] is the trait the event store implements, queried only with bounded,
//!   index-friendly [`EventQuery`](crate::memory::store::EventQuery)s.
//!
//! Left and right are the human's (the speaker's) unless they say "your left"; the
//! robot sits at −y and the human at +y (see [`question`], docs/DIALOGUE.md).

pub mod answer;
pub mod conversation;
pub mod grammar;
pub mod imagine;
pub mod lexicon;
pub mod memory;
pub mod one_eye;
pub mod question;
pub mod referent;
pub mod speech;
pub mod trigger;

pub use answer::{Match, Outcome, Reply, Understood, Value, evaluate};
pub use conversation::Recall;
pub use grammar::{GrammarError, ParseError, parse, parse_question};
pub use imagine::{ImagineError, ImaginedObject, parse_imagined};
pub use memory::{InMemory, Memory, MemoryError};
pub use question::{Query, ReferentDescription, TriggerRequest, Utterance};

use crate::situation::moment::ObjectId;

/// Why a question got no reply.
#[derive(Debug, thiserror::Error)]
pub enum AskError {
    /// The question was empty.
    #[error("the question is empty")]
    Empty,
    /// The words were not understood: the error names them (the API answers 422).
    #[error(transparent)]
    NotUnderstood(#[from] Box<ParseError>),
    /// The lexicon file is broken (a build defect; the API answers 5xx).
    #[error(transparent)]
    Lexicon(&'static lexicon::LexiconError),
    /// A follow-up ("and the yellow one?", "when?") with no question to follow.
    #[error(transparent)]
    FollowUp(#[from] conversation::FollowUpError),
    /// The memory could not be read (the API answers 5xx).
    #[error(transparent)]
    Memory(#[from] MemoryError),
}

impl From<GrammarError> for AskError {
    fn from(e: GrammarError) -> Self {
        match e {
            GrammarError::NotUnderstood(p) => AskError::NotUnderstood(p),
            GrammarError::Lexicon(l) => AskError::Lexicon(l),
        }
    }
}

impl AskError {
    /// Whether the question itself is at fault (not the store).
    pub fn is_bad_question(&self) -> bool {
        matches!(
            self,
            AskError::Empty | AskError::NotUnderstood(_) | AskError::FollowUp(_)
        )
    }
}

/// What a sentence was heard as: a question answered, or a command to arm.
#[derive(Clone, Debug, PartialEq)]
pub enum Heard {
    /// A question, answered.
    Answer(Box<Reply>),
    /// A conditional command, for the caller to arm ([`trigger::arm`]).
    Trigger(TriggerRequest),
}

/// Parses a sentence and answers it if it is a question; `recall` is what the
/// conversation spoke of and asked last (for "it", and for a follow-up such as "and
/// the yellow one?").
pub fn hear(text: &str, memory: &dyn Memory, recall: &Recall) -> Result<Heard, AskError> {
    if lexicon::tokens(text).is_empty() {
        return Err(AskError::Empty);
    }
    let query = match parse(text)? {
        Utterance::Question(query) => query,
        Utterance::FollowUp(follow) => conversation::follow_up(&follow, recall, text.trim())?,
        Utterance::Trigger(request) => return Ok(Heard::Trigger(request)),
    };
    Ok(Heard::Answer(Box::new(evaluate(
        &query,
        memory,
        &recall.focus,
    )?)))
}

/// Parses and answers a question from the memory, with no conversation before it.
pub fn ask(question: &str, memory: &dyn Memory) -> Result<Reply, AskError> {
    if lexicon::tokens(question).is_empty() {
        return Err(AskError::Empty);
    }
    let query = parse_question(question)?;
    Ok(evaluate(&query, memory, &[])?)
}

/// Arms a conditional command against the present: the trigger to add, or the reply
/// that asks which object was meant (or says there is none).
pub fn arm_trigger(
    request: &TriggerRequest,
    memory: &dyn Memory,
    focus: &[ObjectId],
) -> Result<Result<trigger::Armed, Reply>, MemoryError> {
    Ok(match trigger::arm(request, memory, focus)? {
        Ok(armed) => Ok(armed),
        Err((resolution, description)) => Err(answer::unresolved_reply(
            resolution,
            &description,
            &trigger_understood(request),
        )),
    })
}

/// The reply to an armed conditional command: what it waits for.
pub fn trigger_reply(request: &TriggerRequest, armed: &trigger::Trigger) -> Reply {
    let every = if armed.repeat { "Whenever" } else { "When" };
    Reply {
        answer: format!(
            "{every} {}, I will: {}.",
            armed.waits_for,
            armed.command.trim_end_matches(['.', '!'])
        ),
        matches: Vec::new(),
        value: Value::Trigger {
            trigger: armed.id.clone(),
            objects: armed.objects.clone(),
        },
        understood: trigger_understood(request),
        confidence: 1.0,
        outcome: Outcome::Answered,
    }
}

fn trigger_understood(request: &TriggerRequest) -> Understood {
    Understood {
        query: None,
        trigger: Some(request.clone()),
        words: format!(
            "a command for when you {}: {}",
            speech::infinitive(request.when.action),
            request.then.words
        ),
        left_right: question::LEFT_RIGHT_CONVENTION.to_owned(),
    }
}

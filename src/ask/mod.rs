//! Questions in words about the present and the past, the way Ripley's dialogue
//! asked them ("when did my hand touch the green one", "what did I do"), and
//! descriptions of imagined objects ("a small red ball at the left").
//!
//! A small grammar, not a language model:
//! * [`question`] holds what a question means: a [`question::Question`] with
//!   [`question::ReferentDescription`]s (colour, size, shape, spatial relation, history);
//! * [`grammar`] parses words into it;
//! * [`referent`] resolves descriptions against the present [`Moment`](crate::situation::moment::Moment)
//!   and the event memory, with confidences and ambiguity;
//! * [`answer`] turns a question into a [`answer::Reply`]: a sentence to speak, the
//!   matching events or objects, how it was understood, and a confidence;
//! * [`imagine`] parses imagined objects for the situation model;
//! * [`memory`] is the trait the event store implements, queried only with bounded,
//!   index-friendly [`EventQuery`](crate::memory::store::EventQuery)s.
//!
//! Left and right are the human's (the speaker's) unless they say "your left"; the
//! robot sits at −y and the human at +y (see [`question`]).

pub mod answer;
pub mod grammar;
pub mod imagine;
pub mod lexicon;
pub mod memory;
pub mod question;
pub mod referent;
pub mod speech;

pub use answer::{Match, Outcome, Reply, Understood};
pub use grammar::{ParseError, parse_question};
pub use imagine::{ImagineError, ImaginedObject, parse_imagined};
pub use memory::{InMemory, Memory, MemoryError};
pub use question::{Question, ReferentDescription};

/// Why a question got no reply.
#[derive(Debug, thiserror::Error)]
pub enum AskError {
    /// The question was empty.
    #[error("the question is empty")]
    Empty,
    /// The words were not understood: the error names them (the API answers 422).
    #[error(transparent)]
    NotUnderstood(#[from] ParseError),
    /// The memory could not be read (the API answers 5xx).
    #[error(transparent)]
    Memory(#[from] MemoryError),
}

impl AskError {
    /// Whether the question itself is at fault (not the store).
    pub fn is_bad_question(&self) -> bool {
        matches!(self, AskError::Empty | AskError::NotUnderstood(_))
    }
}

/// Parses and answers a question from the memory.
pub fn ask(question: &str, memory: &dyn Memory) -> Result<Reply, AskError> {
    if lexicon::tokens(question).is_empty() {
        return Err(AskError::Empty);
    }
    let parsed = parse_question(question)?;
    Ok(answer::answer(&parsed, memory)?)
}

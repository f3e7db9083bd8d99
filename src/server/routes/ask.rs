//! `POST /v1/ask`: questions (and conditional commands) in English, parsed into the
//! typed query of `POST /v1/query` and answered by the same evaluator; the reply
//! echoes the query it was understood as.

use crate::ask::conversation::FollowUpError;
use crate::ask::{AskError, Heard, Reply, arm_trigger, hear, trigger_reply};
use crate::memory::event::Event;
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use crate::server::memory::StoreMemory;
use crate::server::routes::dialogue::{DialogueError, NotUnderstoodBody, check_conversation};
use crate::server::routes::scene::current_moment;
use crate::situation::moment::{HandState, ObjectState};
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The longest question taken, characters.
pub const MAX_QUESTION_CHARS: usize = 500;

/// A question.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AskRequest {
    /// In English: "did I touch the green one", "when I touch the blue one, give me the red one".
    #[schema(max_length = 500, example = "did I touch the green one")]
    pub question: String,
    /// Names the conversation, so a follow-up's "it" means what the last reply spoke of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 128, example = "kitchen-robot-1")]
    pub conversation: Option<String>,
}

/// A reply, with the conversation it belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DialogueReply {
    /// The reply.
    #[serde(flatten)]
    pub reply: Reply,
    /// The request's conversation, echoed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conversation: Option<String>,
}

/// The reply's shape for the OpenAPI document (the reply itself is `ask::Reply`;
/// the API tests hold real replies to this schema).
#[derive(Serialize, ToSchema)]
pub struct AskReply {
    /// A sentence for speech synthesis; it says how sure it is ("probably ...").
    pub answer: String,
    /// What the answer rests on: events (ids, times, objects) and objects (ids); for
    /// an ambiguous referent, the candidates.
    pub matches: Vec<AskMatch>,
    /// The answer as data, tagged by `kind`: `yes_no` {yes}, `objects` {objects},
    /// `time` {t_s, ago_s}, `place` {object, position, words}, `duration` {seconds,
    /// ongoing}, `count` {count}, `attribute` {attribute, value}, `steps` {events},
    /// `trigger` {trigger, objects}, or `none`.
    #[schema(value_type = Object)]
    pub value: serde_json::Value,
    /// How it was understood: `query` (the typed query, as `POST /v1/query` takes it)
    /// or `trigger` (a conditional command), `words`, `left_right`.
    #[schema(value_type = Object)]
    pub understood: serde_json::Value,
    /// How sure the answer is, 0 to 1.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub confidence: f64,
    /// `answered`, `clarify` (ambiguous referent: matches are the candidates) or
    /// `not_found`.
    pub outcome: AskOutcome,
    /// The request's conversation, echoed.
    pub conversation: Option<String>,
}

/// One thing an answer rests on.
#[derive(Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AskMatch {
    /// An event from the memory.
    Event(Box<Event>),
    /// An object of the situation model.
    Object(ObjectState),
    /// A hand of the situation model.
    Hand(HandState),
}

/// What kind of reply it is.
#[derive(Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AskOutcome {
    /// The question is answered.
    Answered,
    /// The referent was ambiguous; the answer asks which one.
    Clarify,
    /// Nothing fits, or nothing happened.
    NotFound,
}

/// What a sentence came to inside the store query.
enum Said {
    Reply(Box<Reply>),
    Armed(Box<(crate::ask::TriggerRequest, crate::ask::trigger::Armed)>),
}

/// Maps an ask failure to the API's answer: a bad question is a 4xx, never a 5xx.
pub fn ask_error(e: AskError) -> DialogueError {
    match e {
        AskError::Empty => DialogueError::Api(ApiError::unprocessable(
            "empty_question",
            "the question is empty; ask e.g. \"did I touch the green one\"",
        )),
        AskError::NotUnderstood(p) => DialogueError::NotUnderstood(p),
        AskError::FollowUp(f) => {
            let code = match f {
                FollowUpError::NoPreviousQuestion { .. } => "no_previous_question",
                FollowUpError::NoHappening { .. } => "no_previous_happening",
            };
            DialogueError::Api(ApiError::unprocessable(code, f.to_string()))
        }
        AskError::Lexicon(l) => DialogueError::Api(ApiError::internal("lexicon", l.to_string())),
        AskError::Memory(m) => DialogueError::Api(ApiError::internal("store", m.to_string())),
    }
}

/// Answers a question about the table, now or in the past, or arms a conditional command.
#[utoipa::path(post, path = "/v1/ask", tag = "ask", request_body = AskRequest,
    responses(
        (status = 200, description = "The answer", body = AskReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "The question was not understood: the body names the word it could not place, suggests a known word spelt like it and an understood question to rephrase by (code not_understood); or the body has unknown fields or wrong types", body = NotUnderstoodBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn ask(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<AskRequest>,
) -> Result<Json<DialogueReply>, DialogueError> {
    let length = request.question.chars().count();
    if length > MAX_QUESTION_CHARS {
        return Err(ApiError::unprocessable(
            "question_too_long",
            format!("the question has {length} characters; at most {MAX_QUESTION_CHARS} are taken"),
        )
        .into());
    }
    check_conversation(request.conversation.as_deref())?;
    let conversation = request.conversation;
    let recall = state.dialogue().recall(conversation.as_deref());
    let now = current_moment(&state);
    let text = request.question;
    let said = state
        .query(move |reader| {
            let memory = StoreMemory { reader, now };
            Ok(match hear(&text, &memory, &recall) {
                Ok(Heard::Answer(reply)) => Ok(Said::Reply(reply)),
                Ok(Heard::Trigger(request)) => {
                    match arm_trigger(&request, &memory, &recall.focus) {
                        Ok(Ok(armed)) => Ok(Said::Armed(Box::new((request, armed)))),
                        Ok(Err(reply)) => Ok(Said::Reply(Box::new(reply))),
                        Err(e) => Err(AskError::Memory(e)),
                    }
                }
                Err(e) => Err(e),
            })
        })
        .await?
        .map_err(ask_error)?;
    let reply = match said {
        Said::Reply(reply) => *reply,
        Said::Armed(armed) => {
            let (request, armed) = *armed;
            let trigger = state.dialogue().arm(&state, armed)?;
            trigger_reply(&request, &trigger)
        }
    };
    state.dialogue().remember(conversation.as_deref(), &reply);
    Ok(Json(DialogueReply {
        reply,
        conversation,
    }))
}

//! `POST /v1/ask`: questions in English about the present and the past, answered with
//! a sentence for speech, the structured matches and how the question was understood.

use crate::ask::{AskError, ask as answer_question};
use crate::memory::event::Event;
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use crate::server::memory::StoreMemory;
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
    /// In English: "when did my hand touch the green one".
    #[schema(max_length = 500, example = "when did my hand touch the green one")]
    pub question: String,
}

/// The reply's shape for the OpenAPI document (the reply itself is `ask::Reply`;
/// the API tests hold real replies to this schema).
#[derive(Serialize, ToSchema)]
pub struct AskReply {
    /// A sentence for speech synthesis; it says how sure it is ("probably ...").
    pub answer: String,
    /// What the answer is about: events (ids, times, objects) or objects; for an
    /// ambiguous referent, the candidates.
    pub matches: Vec<AskMatch>,
    /// How the question was understood: intent, event kind, referent, time relation.
    #[schema(value_type = Object)]
    pub understood: serde_json::Value,
    /// How sure the answer is, 0 to 1.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub confidence: f64,
    /// `answered`, `clarify` (ambiguous referent: matches are the candidates) or
    /// `not_found`.
    pub outcome: AskOutcome,
}

/// One thing an answer is about.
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

/// Answers a question about the table, now or in the past.
#[utoipa::path(post, path = "/v1/ask", tag = "ask", request_body = AskRequest,
    responses(
        (status = 200, description = "The answer", body = AskReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "The question was not understood (the message says which words), or the body has unknown fields or wrong types", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn ask(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<AskRequest>,
) -> Result<Json<crate::ask::Reply>, ApiError> {
    let length = request.question.chars().count();
    if length > MAX_QUESTION_CHARS {
        return Err(ApiError::unprocessable(
            "question_too_long",
            format!("the question has {length} characters; at most {MAX_QUESTION_CHARS} are taken"),
        ));
    }
    let now = current_moment(&state);
    let reply = state
        .query(move |reader| {
            let memory = StoreMemory { reader, now };
            answer_question(&request.question, &memory).map_err(|e| match e {
                AskError::Empty => ApiError::unprocessable(
                    "empty_question",
                    "the question is empty; ask e.g. \"when did my hand touch the green one\"",
                ),
                AskError::NotUnderstood(p) => {
                    ApiError::unprocessable("not_understood", p.to_string())
                }
                AskError::Memory(m) => ApiError::internal("store", m.to_string()),
            })
        })
        .await?;
    Ok(Json(reply))
}

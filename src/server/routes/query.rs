//! `POST /v1/query`: the typed query, for a dialogue system that does its own
//! language understanding; answered by the evaluator `POST /v1/ask` uses.

use crate::ask::question::{EventPattern, Query, ReferentDescription, TimeSpec};
use crate::ask::{AskError, evaluate};
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use crate::server::memory::StoreMemory;
use crate::server::routes::ask::{AskReply, DialogueReply, ask_error};
use crate::server::routes::dialogue::{DialogueError, check_conversation};
use crate::server::routes::scene::current_moment;
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Longest span a time may reach back, seconds (a week).
pub const MAX_SPAN_S: f64 = 7.0 * 24.0 * 3600.0;
/// Deepest nesting of referents (anchors of anchors) taken.
pub const MAX_DEPTH: usize = 8;

/// A typed query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct QueryRequest {
    /// What is asked, about which happening and objects, over which time.
    pub query: Query,
    /// Names the conversation, so `"pronoun": true` means what the last reply spoke of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 128)]
    pub conversation: Option<String>,
}

/// Checks what serde cannot: finite, bounded times and a bounded nesting.
pub fn check_query(query: &Query) -> Result<(), ApiError> {
    check_time(&query.time, 0)?;
    if let Some(event) = &query.event {
        check_event(event, 0)?;
    }
    let compared = query.compare.as_ref().map(|c| &c.than);
    for referent in query
        .referent
        .iter()
        .chain(&query.predicate)
        .chain(compared)
    {
        check_referent(referent, 0)?;
    }
    Ok(())
}

fn bad(message: String) -> ApiError {
    ApiError::unprocessable("bad_query", message)
}

fn check_time(time: &TimeSpec, depth: usize) -> Result<(), ApiError> {
    match time {
        TimeSpec::Ago { seconds } | TimeSpec::Within { seconds } => {
            if !(seconds.is_finite() && *seconds >= 0.0 && *seconds <= MAX_SPAN_S) {
                return Err(bad(format!(
                    "time.seconds must be between 0 and {MAX_SPAN_S}, got {seconds}"
                )));
            }
            Ok(())
        }
        TimeSpec::Before { event } | TimeSpec::After { event } => check_event(event, depth + 1),
        _ => Ok(()),
    }
}

fn check_event(event: &EventPattern, depth: usize) -> Result<(), ApiError> {
    if depth > MAX_DEPTH {
        return Err(bad(format!("the query nests deeper than {MAX_DEPTH}")));
    }
    if let crate::ask::question::Actor::Object(d) = &event.actor {
        check_referent(d, depth + 1)?;
    }
    if let Some(target) = &event.target {
        check_referent(target, depth + 1)?;
    }
    Ok(())
}

fn check_referent(referent: &ReferentDescription, depth: usize) -> Result<(), ApiError> {
    use crate::ask::question::{History, Relation, Which};
    if depth > MAX_DEPTH {
        return Err(bad(format!("the query nests deeper than {MAX_DEPTH}")));
    }
    if let Some(History {
        which: Which::Nth(0),
        ..
    }) = &referent.history
    {
        return Err(bad("history.which.nth counts from 1".to_owned()));
    }
    if let Some(
        Relation::SideOf { anchor, .. }
        | Relation::Near { anchor }
        | Relation::DepthOf { anchor, .. },
    ) = &referent.relation
    {
        check_referent(anchor, depth + 1)?;
    }
    if let Some(except) = &referent.except {
        check_referent(except, depth + 1)?;
    }
    Ok(())
}

/// Answers a typed query.
#[utoipa::path(post, path = "/v1/query", tag = "ask", request_body = QueryRequest,
    responses(
        (status = 200, description = "The answer (as /v1/ask's)", body = AskReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "The body is not a query (unknown fields, wrong types) or asks beyond its bounds", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn query(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<QueryRequest>,
) -> Result<Json<DialogueReply>, DialogueError> {
    check_conversation(request.conversation.as_deref())?;
    check_query(&request.query)?;
    let conversation = request.conversation;
    let focus = state.dialogue().focus(conversation.as_deref());
    let now = current_moment(&state);
    let query = request.query;
    let reply = state
        .query(move |reader| {
            let memory = StoreMemory { reader, now };
            Ok(evaluate(&query, &memory, &focus).map_err(AskError::Memory))
        })
        .await?
        .map_err(ask_error)?;
    state.dialogue().remember(conversation.as_deref(), &reply);
    Ok(Json(DialogueReply {
        reply,
        conversation,
    }))
}

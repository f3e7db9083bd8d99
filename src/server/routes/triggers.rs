//! `/v1/triggers`: conditional commands ("when I touch the blue one, give me the red
//! one") — armed by `POST /v1/ask` in words or here as JSON, listed, disarmed. A
//! trigger that fires reaches every `/v1/stream` subscriber as `{"type": "trigger", …}`.

use crate::ask::question::TriggerRequest;
use crate::ask::trigger::Trigger;
use crate::ask::{AskError, arm_trigger, trigger_reply};
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ApiPath, ErrorBody};
use crate::server::memory::StoreMemory;
use crate::server::routes::ask::{AskReply, DialogueReply, ask_error};
use crate::server::routes::dialogue::DialogueError;
use crate::server::routes::query::check_query;
use crate::server::routes::scene::current_moment;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The armed triggers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TriggerList {
    /// Oldest first.
    pub triggers: Vec<Trigger>,
}

/// The armed conditional commands.
#[utoipa::path(get, path = "/v1/triggers", tag = "ask",
    responses(
        (status = 200, description = "The armed triggers", body = TriggerList),
        (status = 401, description = "A token is required", body = ErrorBody),
    ))]
pub async fn list(State(state): State<AppState>) -> Json<TriggerList> {
    Json(TriggerList {
        triggers: state.dialogue().triggers(),
    })
}

/// Arms a conditional command given as JSON (the typed form of "when I …, …").
#[utoipa::path(post, path = "/v1/triggers", tag = "ask", request_body = TriggerRequest,
    responses(
        (status = 200, description = "Armed (value.trigger is its id), or a question back: which object was meant", body = AskReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Not a trigger request, or too many are armed", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn arm(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<TriggerRequest>,
) -> Result<Json<DialogueReply>, DialogueError> {
    check_query(
        &crate::ask::Query::new(crate::ask::question::Asked::YesNo).event(request.when.clone()),
    )?;
    let now = current_moment(&state);
    let asked = request.clone();
    let armed = state
        .query(move |reader| {
            let memory = StoreMemory { reader, now };
            Ok(arm_trigger(&asked, &memory, &[]).map_err(AskError::Memory))
        })
        .await?
        .map_err(ask_error)?;
    let reply = match armed {
        Ok(armed) => {
            let trigger = state.dialogue().arm(&state, armed)?;
            trigger_reply(&request, &trigger)
        }
        Err(reply) => reply,
    };
    Ok(Json(DialogueReply {
        reply,
        conversation: None,
    }))
}

/// Disarms a trigger.
#[utoipa::path(delete, path = "/v1/triggers/{id}", tag = "ask",
    params(("id" = String, Path, description = "A trigger id, `trg-N`")),
    responses(
        (status = 204, description = "Disarmed"),
        (status = 400, description = "Not a trigger id", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No such trigger is armed", body = ErrorBody),
    ))]
pub async fn disarm(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    if state.dialogue().disarm(&id) {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!("no trigger {id} is armed")))
    }
}

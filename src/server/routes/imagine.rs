//! `POST /v1/imagine`: an object described in words joins the situation model,
//! flagged as imagined (not sensed); a sensed object that matches it replaces it.

use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use crate::server::pipeline_port::ControlError;
use crate::situation::moment::ObjectState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The longest description taken, characters.
pub const MAX_DESCRIPTION_CHARS: usize = 500;

/// What to imagine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ImagineRequest {
    /// The object in words: "a small red ball at the left".
    #[schema(max_length = 500, example = "a small red ball at the left")]
    pub description: String,
}

/// The imagined object as it now lives in the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ImagineReply {
    /// The object, `presence` = `imagined`.
    pub object: ObjectState,
}

/// Puts an imagined object into the situation model.
#[utoipa::path(post, path = "/v1/imagine", tag = "scene", request_body = ImagineRequest,
    responses(
        (status = 201, description = "The object was imagined", body = ImagineReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Unknown fields, wrong types, or words not understood", body = ErrorBody),
        (status = 503, description = "No situation model is attached, or it cannot take it now", body = ErrorBody),
    ))]
pub async fn imagine(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<ImagineRequest>,
) -> Result<(StatusCode, Json<ImagineReply>), ApiError> {
    let description = request.description.trim();
    if description.is_empty() {
        return Err(ApiError::unprocessable(
            "empty_description",
            "description is empty; say what to imagine (\"a small red ball at the left\")",
        ));
    }
    let length = description.chars().count();
    if length > MAX_DESCRIPTION_CHARS {
        return Err(ApiError::unprocessable(
            "description_too_long",
            format!(
                "description has {length} characters; at most {MAX_DESCRIPTION_CHARS} are taken"
            ),
        ));
    }
    let Some(scene) = state.scene() else {
        return Err(ApiError::unavailable(
            "no_situation_model",
            "this server has no running situation model to imagine into",
        ));
    };
    let scene = std::sync::Arc::clone(scene);
    let owned = description.to_string();
    let outcome = tokio::task::spawn_blocking(move || scene.imagine(&owned))
        .await
        .map_err(|e| ApiError::internal("imagine", format!("imagining failed: {e}")))?;
    match outcome {
        Ok(object) => Ok((StatusCode::CREATED, Json(ImagineReply { object }))),
        Err(ControlError::Rejected(why)) => Err(ApiError::unprocessable("not_understood", why)),
        Err(ControlError::Unavailable(why)) => Err(ApiError::unavailable("scene_unavailable", why)),
    }
}

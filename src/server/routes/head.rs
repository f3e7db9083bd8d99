//! `PUT /v1/head`, `GET /v1/head`: the head's pose stream from a motor controller
//! (the stream's `head` message takes the same sample, [`take_sample`]).

use crate::frame::SessionTime;
use crate::head::{HeadPose, HeadSample, HeadStatus};
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Sample times further than this from the session's present, seconds, are taken as a
/// wrong clock rather than a late or early sample.
pub const MAX_SAMPLE_OFFSET_S: f64 = 3600.0;

/// One pose sample: pan and tilt about the neck (docs/ARCHITECTURE.md, "The head").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HeadSampleRequest {
    /// Turn about the vertical through the neck, degrees, −180 to 180; positive turns
    /// left (counter-clockwise seen from above).
    #[schema(example = 12.5)]
    pub pan_deg: f64,
    /// Turn about the head's horizontal axis through the neck, degrees, −90 to 90;
    /// positive looks up.
    #[schema(example = -4.0)]
    pub tilt_deg: f64,
    /// When the pose held (the controller's capture time), session seconds; absent:
    /// now. Within an hour of now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = 12.034)]
    pub t_s: Option<f64>,
}

/// What became of a sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HeadSampleReply {
    /// The sample's time, session seconds (the request's, or now).
    pub t_s: f64,
    /// It is older than a sample taken before it.
    pub out_of_order: bool,
    /// It replaced a sample of the same time.
    pub replaced: bool,
    /// The head now (the pose the latest frame was interpreted with).
    pub head: HeadStatus,
}

/// A refused sample: the error code and message, for HTTP (422) and the stream.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleRefused {
    pub code: &'static str,
    pub message: String,
}

impl From<SampleRefused> for ApiError {
    fn from(r: SampleRefused) -> Self {
        match r.code {
            "no_head" => ApiError::unavailable(r.code, r.message),
            _ => ApiError::unprocessable(r.code, r.message),
        }
    }
}

/// Checks a sample and puts it into the running pipeline's head feed.
pub fn take_sample(
    state: &AppState,
    request: &HeadSampleRequest,
) -> Result<HeadSampleReply, SampleRefused> {
    let refuse = |code, message: String| SampleRefused { code, message };
    let Some(feed) = state.live().head.as_ref() else {
        return Err(refuse(
            "no_head",
            "this server has no running pipeline to take head poses".into(),
        ));
    };
    let pose = HeadPose::new(request.pan_deg, request.tilt_deg)
        .map_err(|problem| refuse("bad_pose", problem))?;
    let now = SessionTime::now(state.live().session_start).0;
    let t = request.t_s.unwrap_or(now);
    if !(t.is_finite() && (t - now).abs() <= MAX_SAMPLE_OFFSET_S) {
        return Err(refuse(
            "bad_time",
            format!(
                "t_s = {t}: must be session seconds within {MAX_SAMPLE_OFFSET_S} s of now ({now:.3} s)"
            ),
        ));
    }
    let insertion = feed
        .push(HeadSample {
            t: SessionTime(t),
            pose,
        })
        .map_err(|e| refuse("bad_time", e.to_string()))?;
    Ok(HeadSampleReply {
        t_s: t,
        out_of_order: insertion.out_of_order,
        replaced: insertion.replaced,
        head: feed.status(),
    })
}

/// Takes one head pose sample.
#[utoipa::path(put, path = "/v1/head", tag = "scene", request_body = HeadSampleRequest,
    responses(
        (status = 200, description = "The sample was taken", body = HeadSampleReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Unknown fields, wrong types, a pose out of range (`bad_pose`) or a time that is not near the session's present (`bad_time`)", body = ErrorBody),
        (status = 503, description = "No running pipeline takes head poses", body = ErrorBody),
    ))]
pub async fn put_head(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<HeadSampleRequest>,
) -> Result<Json<HeadSampleReply>, ApiError> {
    Ok(Json(take_sample(&state, &request)?))
}

/// The head now: the pose the latest frame was interpreted with, and the samples' figures.
#[utoipa::path(get, path = "/v1/head", tag = "scene",
    responses(
        (status = 200, description = "The head", body = HeadStatus),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 503, description = "No running pipeline", body = ErrorBody),
    ))]
pub async fn get_head(State(state): State<AppState>) -> Result<Json<HeadStatus>, ApiError> {
    state
        .live()
        .head
        .as_ref()
        .map(|feed| Json(feed.status()))
        .ok_or_else(|| ApiError::unavailable("no_head", "this server has no running pipeline"))
}

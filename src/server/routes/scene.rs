//! `GET /v1/scene` (now, or `?at=` from the stored history), `GET /v1/objects`,
//! `GET /v1/objects/{id}`.

use crate::head::HeadStatus;
use crate::memory::store::wall_time;
use crate::server::AppState;
use crate::server::error::{ApiError, ApiPath, ApiQuery, ErrorBody};
use crate::server::time::parse_time;
use crate::situation::human::HumanState;
use crate::situation::moment::{HandState, Moment, ObjectId, ObjectState};
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// The situation model at one instant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Scene {
    /// Session time of the moment, seconds.
    pub t_s: f64,
    /// The same instant, RFC 3339.
    pub time: String,
    /// `live` (the model now) or `history` (a stored moment).
    pub source: SceneSource,
    /// The objects: id, colour name, size class, shape, position, presence (seen,
    /// occluded, imagined).
    pub objects: Vec<ObjectState>,
    /// The hands: tip, direction, inclination, moving or not, what each touches and
    /// points at.
    pub hands: Vec<HandState>,
    /// The human across the table, once a face was seen this session: present or not,
    /// head position (table frame), the side of the table they are on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub human: Option<HumanState>,
    /// The head now (live scenes of a running pipeline): the pose the latest frame was
    /// interpreted with, and whether it is the config's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub head: Option<HeadStatus>,
}

/// Where a scene comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SceneSource {
    /// The latest moment of the running pipeline.
    Live,
    /// A moment from the stored history.
    History,
}

/// The objects of the model now.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectList {
    /// Session time of the moment, seconds.
    pub t_s: f64,
    /// The same instant, RFC 3339.
    pub time: String,
    /// The objects.
    pub objects: Vec<ObjectState>,
}

/// `?at=`: the scene as it was then.
#[derive(Clone, Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SceneParams {
    /// An RFC 3339 time, or seconds of the session; absent = now.
    pub at: Option<String>,
}

impl Scene {
    /// The scene of one moment.
    pub fn of(moment: &Moment, source: SceneSource, state: &AppState) -> Self {
        Self {
            t_s: moment.t.0,
            time: wall_time(state.live().session_start, moment.t),
            source,
            objects: moment.objects.clone(),
            hands: moment.hands.clone(),
            human: moment.human.clone(),
            head: match source {
                SceneSource::Live => state.live().head.as_ref().map(|feed| feed.status()),
                SceneSource::History => None,
            },
        }
    }
}

/// The latest moment of the running pipeline.
pub fn current_moment(state: &AppState) -> std::sync::Arc<Moment> {
    std::sync::Arc::clone(&state.live().moment.borrow())
}

/// The situation model now, or as it was at `at`.
#[utoipa::path(get, path = "/v1/scene", tag = "scene", params(SceneParams),
    responses(
        (status = 200, description = "The scene", body = Scene),
        (status = 400, description = "A bad time or unknown parameter", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No moment is stored at or before that time", body = ErrorBody),
        (status = 500, description = "The store could not be read", body = ErrorBody),
    ))]
pub async fn scene(
    State(state): State<AppState>,
    ApiQuery(params): ApiQuery<SceneParams>,
) -> Result<Json<Scene>, ApiError> {
    let Some(at) = params.at else {
        return Ok(Json(Scene::of(
            &current_moment(&state),
            SceneSource::Live,
            &state,
        )));
    };
    let t = parse_time("at", &at, state.live().session_start)?;
    let moment = state.query(move |reader| Ok(reader.moment_at(t)?)).await?;
    match moment {
        Some(m) => Ok(Json(Scene::of(&m, SceneSource::History, &state))),
        None => Err(ApiError::not_found(format!(
            "no moment is stored at or before {at} (session time {:.3} s)",
            t.0
        ))),
    }
}

/// The objects of the model now.
#[utoipa::path(get, path = "/v1/objects", tag = "scene",
    responses(
        (status = 200, description = "The objects", body = ObjectList),
        (status = 401, description = "A token is required", body = ErrorBody),
    ))]
pub async fn objects(State(state): State<AppState>) -> Json<ObjectList> {
    let moment = current_moment(&state);
    Json(ObjectList {
        t_s: moment.t.0,
        time: wall_time(state.live().session_start, moment.t),
        objects: moment.objects.clone(),
    })
}

/// One object of the model now.
#[utoipa::path(get, path = "/v1/objects/{id}", tag = "scene",
    params(("id" = String, Path, description = "An object id, `obj-N`")),
    responses(
        (status = 200, description = "The object", body = ObjectState),
        (status = 400, description = "Not an object id", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No such object in the model now", body = ErrorBody),
    ))]
pub async fn object(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ObjectState>, ApiError> {
    let object_id: ObjectId = id.parse().map_err(ApiError::invalid_parameter)?;
    current_moment(&state)
        .object(object_id)
        .cloned()
        .map(Json)
        .ok_or_else(|| ApiError::not_found(format!("no object {object_id} in the model now")))
}

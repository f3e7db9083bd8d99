//! The dashboard the binary serves at `/`: both camera views with the segmenter's
//! overlays, a top view of the situation model, the event timeline, a question box and
//! the stage figures, side by side (the seed report's Figure 7).
//!
//! The page (HTML, JS, CSS in `assets/`) is compiled into the binary with
//! `include_str!`: no front-end build, nothing to install beside the binary. It reads:
//!
//! * `GET /v1/cameras/{left|right}/frame.jpg[?overlay=1]` — the latest frame as JPEG,
//!   optionally with the overlays drawn in by the server ([`overlay::draw`]);
//! * `GET /v1/cameras/{left|right}/overlay` — the regions and hand tips as JSON, which
//!   the page draws on a canvas over the frame ([`overlay::CameraOverlay`]);
//! * `GET /v1/dashboard/state` — the latest moment, the stage figures and the
//!   supervisor's status in one consistent read ([`DashboardState`]);
//! * `GET /v1/stats` — the stage figures alone, for scripts;
//! * and, from the API beside it, `/v1/stream` (events live, falling back to polling
//!   `/v1/events`) and `POST /v1/ask`.

pub mod overlay;

use crate::frame::CameraId;
use crate::pipeline::live::LiveView;
use crate::pipeline::stats::StageSnapshot;
use crate::server::error::ApiPath;
use crate::situation::moment::Moment;
use axum::Json;
use axum::Router;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::{Deserialize, Serialize};

/// The page.
const INDEX_HTML: &str = include_str!("assets/index.html");
/// Its script.
const APP_JS: &str = include_str!("assets/app.js");
/// Its style sheet.
const STYLE_CSS: &str = include_str!("assets/style.css");

/// Live data must never be served from a cache.
const NO_STORE: &str = "no-store";
/// The header carrying a JPEG's frame sequence number, so the page can pair a frame
/// with the overlay of the same frame (two requests may straddle a new frame).
pub const FRAME_SEQ_HEADER: &str = "x-ripley-frame-seq";

/// An error reply, `{"error": {"code", "message"}}`, the API's error form.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    /// The path names a camera that does not exist.
    #[error("{0}")]
    UnknownCamera(String),
    /// The camera has delivered no frame yet.
    #[error("camera {0} has delivered no frame yet")]
    NoFrame(CameraId),
    /// A query string that does not parse.
    #[error("bad query string: {0}")]
    BadQuery(String),
    /// The frame could not be encoded.
    #[error(transparent)]
    Encode(#[from] overlay::EncodeError),
    /// The encoding task died.
    #[error("the JPEG encoding task failed: {0}")]
    Task(String),
}

impl DashboardError {
    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            DashboardError::UnknownCamera(_) => (StatusCode::BAD_REQUEST, "unknown_camera"),
            DashboardError::NoFrame(_) => (StatusCode::NOT_FOUND, "no_frame"),
            DashboardError::BadQuery(_) => (StatusCode::BAD_REQUEST, "invalid_parameter"),
            DashboardError::Encode(_) | DashboardError::Task(_) => {
                (StatusCode::INTERNAL_SERVER_ERROR, "encoding")
            }
        }
    }
}

#[derive(Serialize)]
struct ErrorDetail<'a> {
    code: &'a str,
    message: String,
}

#[derive(Serialize)]
struct ErrorBody<'a> {
    error: ErrorDetail<'a>,
}

impl IntoResponse for DashboardError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        if status.is_server_error() {
            tracing::error!(code, error = %self, "dashboard request failed");
        }
        let body = ErrorBody {
            error: ErrorDetail {
                code,
                message: self.to_string(),
            },
        };
        (status, Json(body)).into_response()
    }
}

/// The query of `frame.jpg`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameParams {
    /// `1`/`true` draws the overlays into the frame; `0`/`false` (default) does not.
    pub overlay: Option<String>,
}

impl FrameParams {
    fn with_overlay(&self) -> Result<bool, DashboardError> {
        match self.overlay.as_deref() {
            None | Some("0") | Some("false") => Ok(false),
            Some("1") | Some("true") => Ok(true),
            Some(other) => Err(DashboardError::BadQuery(format!(
                "overlay must be 1, 0, true or false, found '{other}'"
            ))),
        }
    }
}

/// The supervisor's status, as the page shows it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SupervisionSummary {
    /// Stages whose input ended normally (a scenario played to its end).
    pub finished: Vec<String>,
    /// Stages given up on after too many restarts.
    pub failed: Vec<String>,
    /// Restarts so far, all stages.
    pub restarts: u64,
}

/// The stage figures and the supervision status (`GET /v1/stats`).
#[derive(Clone, Debug, Serialize)]
pub struct Stats {
    /// One entry a stage, in the order the stages registered.
    pub stages: Vec<StageSnapshot>,
    /// The supervisor's status.
    pub supervision: SupervisionSummary,
}

/// What the page polls besides the frames (`GET /v1/dashboard/state`).
#[derive(Clone, Debug, Serialize)]
pub struct DashboardState {
    /// The wall-clock instant of session time 0, RFC 3339.
    pub session_start: String,
    /// The situation model now.
    pub moment: Moment,
    /// The figures.
    pub stats: Stats,
    /// The stereo rig ranged with: `ideal rig from [rig]` or `calibrated: FILE, rms R
    /// px` (absent: no pipeline).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig: Option<String>,
}

fn stats_of(live: &LiveView) -> Stats {
    let status = live.status.borrow().clone();
    Stats {
        stages: live.stats.snapshot(),
        supervision: SupervisionSummary {
            finished: status.finished,
            failed: status.failed,
            restarts: status.restarts,
        },
    }
}

fn camera_of(name: &str) -> Result<CameraId, DashboardError> {
    name.parse().map_err(DashboardError::UnknownCamera)
}

fn with_type(content_type: &'static str, body: impl IntoResponse) -> Response {
    (
        [(header::CONTENT_TYPE, HeaderValue::from_static(content_type))],
        body,
    )
        .into_response()
}

fn fresh(mut response: Response) -> Response {
    response
        .headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static(NO_STORE));
    response
}

async fn index() -> Response {
    with_type("text/html; charset=utf-8", INDEX_HTML)
}

async fn app_js() -> Response {
    with_type("text/javascript; charset=utf-8", APP_JS)
}

async fn style_css() -> Response {
    with_type("text/css; charset=utf-8", STYLE_CSS)
}

async fn frame_jpg(
    State(live): State<LiveView>,
    ApiPath(camera): ApiPath<String>,
    params: Result<Query<FrameParams>, QueryRejection>,
) -> Result<Response, DashboardError> {
    let camera = camera_of(&camera)?;
    let Query(params) = params.map_err(|e| DashboardError::BadQuery(e.body_text()))?;
    let with_overlay = params.with_overlay()?;
    let view = live.camera(camera).ok_or(DashboardError::NoFrame(camera))?;
    let seq = view.frame.seq;
    // A 720×480 encode takes milliseconds: off the async workers.
    let jpeg = tokio::task::spawn_blocking(move || overlay::frame_jpeg(&view, with_overlay))
        .await
        .map_err(|e| DashboardError::Task(e.to_string()))??;
    let mut response = fresh(with_type("image/jpeg", jpeg));
    response
        .headers_mut()
        .insert(FRAME_SEQ_HEADER, HeaderValue::from(seq));
    Ok(response)
}

async fn camera_overlay(
    State(live): State<LiveView>,
    ApiPath(camera): ApiPath<String>,
) -> Result<Response, DashboardError> {
    let camera = camera_of(&camera)?;
    let view = live.camera(camera).ok_or(DashboardError::NoFrame(camera))?;
    Ok(fresh(Json(overlay::describe(&view)).into_response()))
}

async fn stats(State(live): State<LiveView>) -> Response {
    fresh(Json(stats_of(&live)).into_response())
}

async fn state(State(live): State<LiveView>) -> Response {
    let moment = Moment::clone(&live.moment.borrow());
    let state = DashboardState {
        session_start: live.session_start.to_rfc3339(),
        moment,
        stats: stats_of(&live),
        rig: live.rig_origin(),
    };
    fresh(Json(state).into_response())
}

/// The dashboard's routes: the page and its assets, the camera frames and overlays,
/// the state and figures. Merge into the API router (`.merge(dashboard::routes())`)
/// before `.with_state(live_view)`.
pub fn routes() -> Router<LiveView> {
    Router::new()
        .route("/", get(index))
        .route("/dashboard/app.js", get(app_js))
        .route("/dashboard/style.css", get(style_css))
        .route("/v1/cameras/{camera}/frame.jpg", get(frame_jpg))
        .route("/v1/cameras/{camera}/overlay", get(camera_overlay))
        .route("/v1/dashboard/state", get(state))
        .route("/v1/stats", get(stats))
}

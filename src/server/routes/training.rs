//! `/v1/training/{camera}/{class}/…`: colour models trained online (seed 2.2, 7).
//! Sample the live view (the middle as foreground, with the hand or object held
//! there; the whole frame as background, with it away), retrain, and the model is
//! swapped into the running segmenter without a restart. The work is the
//! [`TrainingDesk`](crate::server::training::TrainingDesk)'s; these are its shells.

use crate::frame::CameraId;
use crate::server::AppState;
use crate::server::error::{ApiError, ApiJson, ApiPath, ErrorBody};
use crate::server::pipeline_port::{ControlError, ModelControl};
use crate::server::training::{
    DeskError, LastRetrain, RetrainRequest, SavedFiles, SlotStatus, TrainingDesk,
};
use crate::vision::colour_model::{ColourClass, centre_rect};
use crate::vision::region::PixelBox;
use crate::vision::training::{
    DEFAULT_CENTRE_FRACTION, LabelCounts, SampleArea, SampleLabel, TrainingError,
};
use crate::vision::tuning::{Criterion, SweepPoint, TuningError};
use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use utoipa::{IntoParams, ToSchema};

/// What a sample teaches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    /// The class's colours: the hand (or object) held in the middle of the view.
    Foreground,
    /// What the class must not be mistaken for: the table with the hand away.
    Background,
}

impl From<Label> for SampleLabel {
    fn from(l: Label) -> Self {
        match l {
            Label::Foreground => SampleLabel::Foreground,
            Label::Background => SampleLabel::Background,
        }
    }
}

/// A rectangle of the frame, pixels: top-left corner and size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl From<Rect> for PixelBox {
    fn from(r: Rect) -> Self {
        PixelBox {
            x: r.x,
            y: r.y,
            width: r.width,
            height: r.height,
        }
    }
}

impl From<PixelBox> for Rect {
    fn from(r: PixelBox) -> Self {
        Rect {
            x: r.x,
            y: r.y,
            width: r.width,
            height: r.height,
        }
    }
}

/// One sample of the camera's current frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SampleRequest {
    /// `foreground` or `background`.
    pub label: Label,
    /// The pixels to take. Default: the middle of the view (15 % of width and height)
    /// for foreground, the whole frame for background.
    #[serde(default)]
    pub rect: Option<Rect>,
    /// Take the pixels outside the rectangle instead (the surroundings of a hand held
    /// in the middle, in the same frame). Default false.
    #[serde(default)]
    pub outside: bool,
}

/// Samples and pixels of one label.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct LabelFigures {
    /// Samples taken.
    pub samples: u64,
    /// Pixels taken, training and held out.
    pub pixels: u64,
    /// Of them held out to tune on (every fourth band of 4 rows).
    pub held_out_pixels: u64,
}

impl From<LabelCounts> for LabelFigures {
    fn from(c: LabelCounts) -> Self {
        Self {
            samples: c.samples,
            pixels: c.pixels,
            held_out_pixels: c.held_out_pixels,
        }
    }
}

/// One point of the ROC sweep, scored on the held-out pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OperatingPoint {
    /// Smoothing passes.
    pub passes: u32,
    /// Foreground prior p(fg).
    pub prior_fg: f64,
    /// True positive rate (recall).
    pub tpr: f64,
    /// False positive rate.
    pub fpr: f64,
    /// Precision.
    pub precision: f64,
    /// F1.
    pub f1: f64,
    /// Intersection over union.
    pub iou: f64,
}

impl From<&SweepPoint> for OperatingPoint {
    fn from(p: &SweepPoint) -> Self {
        let c = &p.confusion;
        Self {
            passes: p.passes,
            prior_fg: p.prior_fg,
            tpr: c.tpr(),
            fpr: c.fpr(),
            precision: c.precision(),
            f1: c.f1(),
            iou: c.iou(),
        }
    }
}

/// Where a retrained model was written on the server.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SavedPaths {
    /// The model file (loaded at the next start).
    pub model: String,
    /// The sweep as CSV.
    pub roc_csv: String,
    /// The ROC plot.
    pub roc_png: String,
}

impl From<&SavedFiles> for SavedPaths {
    fn from(s: &SavedFiles) -> Self {
        Self {
            model: s.model.display().to_string(),
            roc_csv: s.roc_csv.display().to_string(),
            roc_png: s.roc_png.display().to_string(),
        }
    }
}

/// What a retrain chose and did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RetrainSummary {
    /// When the model was swapped in, RFC 3339.
    pub retrained_at: String,
    /// `best_f1`, or `best_tpr_under_fpr` with `fpr_max`.
    pub criterion: String,
    /// The FPR cap, when one was asked.
    pub fpr_max: Option<f64>,
    /// The operating point the model now runs at.
    pub chosen: OperatingPoint,
    /// Held-out foreground pixels the sweep scored.
    pub held_out_foreground_pixels: u64,
    /// Held-out background pixels the sweep scored.
    pub held_out_background_pixels: u64,
    /// Whether the counts of the model in use were merged in (else from scratch).
    pub merged: bool,
    /// Where it was saved on the server; null when not saved.
    pub saved: Option<SavedPaths>,
    /// The ROC plot: `GET` this path.
    pub roc_png: String,
}

/// A camera and class's training session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TrainingStatus {
    /// `left` or `right`.
    pub camera: String,
    /// `hand` or `objects`.
    pub class: String,
    /// Foreground samples so far.
    pub foreground: LabelFigures,
    /// Background samples so far.
    pub background: LabelFigures,
    /// The last retrain since the server started; null before the first.
    pub last_retrain: Option<RetrainSummary>,
}

/// What a sample took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SampleReply {
    /// The label it was taken under.
    pub label: Label,
    /// The rectangle (the pixels outside it when `outside`).
    pub rect: Rect,
    /// Whether the pixels outside the rectangle were taken.
    pub outside: bool,
    /// The sampled frame's sequence number.
    pub frame_seq: u64,
    /// What this sample added.
    pub added: LabelFigures,
    /// The session after it.
    pub status: TrainingStatus,
}

/// How to retrain.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RetrainBody {
    /// Choose the best TPR with FPR at most this (0..=1) on the held-out pixels;
    /// without it, the best F1.
    #[serde(default)]
    pub fpr_max: Option<f64>,
    /// Add the counts of the model in use to the samples' (default false: a model from
    /// the samples alone, for a new table or new light).
    #[serde(default)]
    pub merge: bool,
    /// Also write the model and its ROC into the server's models directory, so the
    /// next start loads it (default false: swapped in, not saved).
    #[serde(default)]
    pub save: bool,
}

/// The retrained model, now in use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RetrainReply {
    /// `left` or `right`.
    pub camera: String,
    /// `hand` or `objects`.
    pub class: String,
    /// What was chosen and done.
    pub retrain: RetrainSummary,
    /// Every point of the sweep, in (passes, prior) order.
    pub sweep: Vec<OperatingPoint>,
}

/// A PNG image, for the OpenAPI document only (the body is the file's bytes; the
/// handler never builds one).
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct PngImage(#[allow(dead_code)] Vec<u8>);

/// The camera and class a training path names.
#[derive(Clone, Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Path)]
pub struct TrainingPath {
    /// `left` or `right`: each eye has its own models.
    pub camera: String,
    /// A model class the camera runs: `hand` or `objects`.
    pub class: String,
}

/// The camera and class of a training path, checked against what the pipeline runs.
struct Target {
    camera: CameraId,
    class: ColourClass,
    control: Arc<dyn ModelControl>,
}

fn target(state: &AppState, camera: &str, class: &str) -> Result<Target, ApiError> {
    let camera: CameraId = camera
        .parse()
        .map_err(|why: String| ApiError::unprocessable("unknown_camera", why))?;
    let control = state.models().cloned().ok_or_else(|| {
        ApiError::unavailable(
            "no_models",
            "this server runs no colour models to train (no pipeline is attached)",
        )
    })?;
    let classes = control.classes(camera);
    if !classes.iter().any(|c| c == class) {
        return Err(ApiError::unprocessable(
            "unknown_class",
            format!(
                "unknown model class '{class}' for camera {camera} (it runs: {})",
                classes.join(", ")
            ),
        ));
    }
    let class: ColourClass = class
        .parse()
        .map_err(|why: String| ApiError::unprocessable("unknown_class", why))?;
    Ok(Target {
        camera,
        class,
        control,
    })
}

fn desk_error(e: DeskError) -> ApiError {
    use crate::vision::colour_model::ColourModelError as M;
    match e {
        DeskError::Training(TrainingError::MissingSamples { .. }) => {
            ApiError::new(StatusCode::CONFLICT, "missing_samples", e.to_string())
        }
        DeskError::Training(
            TrainingError::EmptyRect(_)
            | TrainingError::NothingSampled { .. }
            | TrainingError::Model(M::RectOutside { .. }),
        ) => ApiError::unprocessable("bad_rect", e.to_string()),
        DeskError::Training(TrainingError::BadFprCap(_)) => {
            ApiError::unprocessable("bad_fpr_max", e.to_string())
        }
        DeskError::Training(TrainingError::Tuning(TuningError::FprCapUnreachable { .. })) => {
            ApiError::unprocessable("fpr_cap_unreachable", e.to_string())
        }
        DeskError::NoBase { .. } | DeskError::NoModelsDir => {
            ApiError::new(StatusCode::CONFLICT, "no_model_files", e.to_string())
        }
        DeskError::Training(TrainingError::Model(M::BinsDiffer { .. })) => {
            ApiError::new(StatusCode::CONFLICT, "incompatible_model", e.to_string())
        }
        DeskError::Control(ControlError::Rejected(why)) => {
            ApiError::unprocessable("swap_rejected", why)
        }
        DeskError::Control(ControlError::Unavailable(why)) => {
            ApiError::unavailable("swap_unavailable", why)
        }
        DeskError::Training(_) | DeskError::Save(_) | DeskError::Plot(_) => {
            ApiError::internal("training", e.to_string())
        }
    }
}

fn roc_path(camera: CameraId, class: ColourClass) -> String {
    format!("/v1/training/{camera}/{}/roc.png", class.as_str())
}

fn summary(camera: CameraId, class: ColourClass, last: &LastRetrain) -> RetrainSummary {
    let (held_fg, held_bg) = last.retrained.held_out;
    RetrainSummary {
        retrained_at: last.at.to_rfc3339_opts(chrono::SecondsFormat::Millis, true),
        criterion: match last.retrained.sweep.criterion {
            Criterion::BestF1 => "best_f1".into(),
            Criterion::BestTprUnderFpr(_) => "best_tpr_under_fpr".into(),
        },
        fpr_max: last.request.fpr_max,
        chosen: last.retrained.sweep.chosen_point().into(),
        held_out_foreground_pixels: held_fg,
        held_out_background_pixels: held_bg,
        merged: last.request.merge,
        saved: last.saved.as_ref().map(SavedPaths::from),
        roc_png: roc_path(camera, class),
    }
}

fn status_of(camera: CameraId, class: ColourClass, s: &SlotStatus) -> TrainingStatus {
    TrainingStatus {
        camera: camera.to_string(),
        class: class.as_str().to_string(),
        foreground: s.foreground.into(),
        background: s.background.into(),
        last_retrain: s.last.as_deref().map(|l| summary(camera, class, l)),
    }
}

/// A desk call that answers with the session of the path's camera and class.
fn session(
    state: &AppState,
    camera: &str,
    class: &str,
    call: fn(&TrainingDesk, CameraId, ColourClass) -> Result<SlotStatus, DeskError>,
) -> Result<Json<TrainingStatus>, ApiError> {
    let t = target(state, camera, class)?;
    let status = call(state.training(), t.camera, t.class).map_err(desk_error)?;
    Ok(Json(status_of(t.camera, t.class, &status)))
}

/// Runs desk work on a blocking thread (samples and retrains are CPU work).
async fn blocking<T: Send + 'static>(
    work: impl FnOnce() -> Result<T, DeskError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(work)
        .await
        .map_err(|e| ApiError::internal("training", format!("the training task failed: {e}")))?
        .map_err(desk_error)
}

/// Samples the camera's current frame as foreground or background of a class.
#[utoipa::path(post, path = "/v1/training/{camera}/{class}/samples", tag = "training",
    params(TrainingPath),
    request_body = SampleRequest,
    responses(
        (status = 200, description = "Sampled", body = SampleReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Unknown camera or class, unknown fields, or a rectangle not inside the frame", body = ErrorBody),
        (status = 503, description = "No pipeline models, or the camera has delivered no frame yet", body = ErrorBody),
    ))]
pub async fn sample(
    State(state): State<AppState>,
    ApiPath(TrainingPath { camera, class }): ApiPath<TrainingPath>,
    ApiJson(request): ApiJson<SampleRequest>,
) -> Result<Json<SampleReply>, ApiError> {
    let t = target(&state, &camera, &class)?;
    let view = state.live().camera(t.camera).ok_or_else(|| {
        ApiError::unavailable(
            "no_frame",
            format!(
                "camera {} has delivered no frame yet; try again in a moment",
                t.camera
            ),
        )
    })?;
    let frame = view.frame.clone();
    let rect = match request.rect {
        Some(r) => PixelBox::from(r),
        // the background with the hand away: all of it
        None if request.label == Label::Background && !request.outside => {
            SampleArea::whole(frame.width, frame.height).rect()
        }
        // the middle of the view: the hand held there, or what surrounds it
        None => centre_rect(frame.width, frame.height, DEFAULT_CENTRE_FRACTION),
    };
    let area = if request.outside {
        SampleArea::Outside(rect)
    } else {
        SampleArea::Inside(rect)
    };
    let desk = Arc::clone(state.training());
    let (camera, class, seq) = (t.camera, t.class, frame.seq);
    let (added, status) =
        blocking(move || desk.sample(class, &frame, request.label.into(), area)).await?;
    Ok(Json(SampleReply {
        label: request.label,
        rect: rect.into(),
        outside: request.outside,
        frame_seq: seq,
        added: added.into(),
        status: status_of(camera, class, &status),
    }))
}

/// Forgets a class's samples (the last retrain and its ROC stay).
#[utoipa::path(delete, path = "/v1/training/{camera}/{class}/samples", tag = "training",
    params(TrainingPath),
    responses(
        (status = 200, description = "The samples are gone", body = TrainingStatus),
        (status = 400, description = "A path parameter that is not valid UTF-8 text", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 422, description = "Unknown camera or class", body = ErrorBody),
        (status = 503, description = "No pipeline models", body = ErrorBody),
    ))]
pub async fn clear_samples(
    State(state): State<AppState>,
    ApiPath(TrainingPath { camera, class }): ApiPath<TrainingPath>,
) -> Result<Json<TrainingStatus>, ApiError> {
    session(&state, &camera, &class, TrainingDesk::clear)
}

/// A class's samples so far and its last retrain.
#[utoipa::path(get, path = "/v1/training/{camera}/{class}", tag = "training",
    params(TrainingPath),
    responses(
        (status = 200, description = "The session", body = TrainingStatus),
        (status = 400, description = "A path parameter that is not valid UTF-8 text", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 422, description = "Unknown camera or class", body = ErrorBody),
        (status = 503, description = "No pipeline models", body = ErrorBody),
    ))]
pub async fn status(
    State(state): State<AppState>,
    ApiPath(TrainingPath { camera, class }): ApiPath<TrainingPath>,
) -> Result<Json<TrainingStatus>, ApiError> {
    session(&state, &camera, &class, TrainingDesk::status)
}

/// Retrains a class's model from its samples, tunes it by an ROC sweep on the held-out
/// pixels and swaps it into the running segmenter (from the next frame on).
#[utoipa::path(post, path = "/v1/training/{camera}/{class}/retrain", tag = "training",
    params(TrainingPath),
    request_body = RetrainBody,
    responses(
        (status = 200, description = "Retrained and in use", body = RetrainReply),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 409, description = "Foreground or background not sampled yet, or no model files to merge with or save into", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Unknown camera or class, unknown fields, an FPR cap outside 0..=1 or one no point meets", body = ErrorBody),
        (status = 500, description = "Saving the model failed", body = ErrorBody),
        (status = 503, description = "No pipeline models, or the pipeline cannot swap now", body = ErrorBody),
    ))]
pub async fn retrain(
    State(state): State<AppState>,
    ApiPath(TrainingPath { camera, class }): ApiPath<TrainingPath>,
    ApiJson(body): ApiJson<RetrainBody>,
) -> Result<Json<RetrainReply>, ApiError> {
    let t = target(&state, &camera, &class)?;
    let desk = Arc::clone(state.training());
    let request = RetrainRequest {
        fpr_max: body.fpr_max,
        merge: body.merge,
        save: body.save,
    };
    let (camera, class, control) = (t.camera, t.class, t.control);
    let last = blocking(move || desk.retrain(camera, class, &request, control.as_ref())).await?;
    Ok(Json(RetrainReply {
        camera: camera.to_string(),
        class: class.as_str().to_string(),
        retrain: summary(camera, class, &last),
        sweep: last
            .retrained
            .sweep
            .points
            .iter()
            .map(OperatingPoint::from)
            .collect(),
    }))
}

/// The ROC plot of a class's last retrain (TPR against FPR, a curve per smoothing
/// amount, the chosen point circled).
#[utoipa::path(get, path = "/v1/training/{camera}/{class}/roc.png", tag = "training",
    params(TrainingPath),
    responses(
        (status = 200, description = "The plot", body = PngImage, content_type = "image/png"),
        (status = 400, description = "A path parameter that is not valid UTF-8 text", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No retrain has run for this camera and class", body = ErrorBody),
        (status = 422, description = "Unknown camera or class", body = ErrorBody),
        (status = 503, description = "No pipeline models", body = ErrorBody),
    ))]
pub async fn roc_png(
    State(state): State<AppState>,
    ApiPath(TrainingPath { camera, class }): ApiPath<TrainingPath>,
) -> Result<Response, ApiError> {
    let t = target(&state, &camera, &class)?;
    let last = state
        .training()
        .roc_png(t.camera, t.class)
        .map_err(desk_error)?;
    let Some(last) = last else {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "no_roc",
            format!(
                "no retrain has run for {}-{} yet: sample, then POST .../retrain",
                t.camera,
                t.class.as_str()
            ),
        ));
    };
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        last.png.clone(),
    )
        .into_response())
}

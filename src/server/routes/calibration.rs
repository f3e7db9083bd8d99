//! `/v1/calibration/live`: the stereo pair calibrated from board views the running
//! cameras see, as ROS's calibrator does (coverage of x, y, size and skew), and
//! swapped into the pipeline without a restart. The work is the
//! [`CalibrationDesk`](crate::server::calibration::CalibrationDesk)'s; these are its shells.

use crate::calibration::Board;
use crate::server::AppState;
use crate::server::calibration::{DeskError, LiveStatus};
use crate::server::error::{ApiError, ApiJson, ErrorBody};
use crate::units::Meters;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Deserialize;
use utoipa::ToSchema;

impl From<DeskError> for ApiError {
    fn from(e: DeskError) -> Self {
        let message = e.to_string();
        match e {
            DeskError::FeatureMissing => {
                ApiError::new(StatusCode::NOT_IMPLEMENTED, "feature_missing", message)
            }
            DeskError::Conflict(_) => ApiError::new(StatusCode::CONFLICT, "conflict", message),
            DeskError::Unavailable(_) => ApiError::unavailable("unavailable", message),
            DeskError::Calibration(_) => ApiError::unprocessable("calibration_failed", message),
        }
    }
}

/// What to do with the session.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LiveAction {
    /// Start collecting board views (a session before is dropped).
    Start,
    /// Stop collecting; the views stay for a commit.
    Stop,
    /// Calibrate from the views kept and swap the result in (refused until coverage suffices).
    Commit,
}

/// A request to the live calibration.
#[derive(Clone, Debug, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LiveRequest {
    pub action: LiveAction,
    /// With `start`: inner corners of the chessboard, `COLUMNSxROWS` (default `9x6`).
    #[serde(default)]
    pub board: Option<String>,
    /// With `start`: the side of one square, millimetres (required to start).
    #[serde(default)]
    pub square_mm: Option<f64>,
}

/// The live calibration now: coverage of the kept views, the last commit, the rig in
/// use, and whether this build can calibrate at all (`available`).
#[utoipa::path(get, path = "/v1/calibration/live", tag = "calibration",
    responses(
        (status = 200, description = "The session; in a build without the opencv feature `available` is false and `unavailable` says how to build it", body = LiveStatus),
        (status = 401, description = "A token is required", body = ErrorBody),
    ))]
pub async fn status(State(state): State<AppState>) -> Result<Json<LiveStatus>, ApiError> {
    Ok(Json(state.calibration().status(state.live())?))
}

/// Starts, stops or commits the live calibration. A commit answers at once (state
/// `solving`) and solves the calibration as `ripley calibrate` does; then it writes
/// `live-calibration.toml` (and each eye's ROS `camera_info`) into the data directory,
/// the stereo stage ranges the next pair through it and the state is `committed`.
#[utoipa::path(post, path = "/v1/calibration/live", tag = "calibration",
    request_body = LiveRequest,
    responses(
        (status = 200, description = "Done: the session after it", body = LiveStatus),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 409, description = "Stop or commit with no session collecting, or a commit before coverage suffices", body = ErrorBody),
        (status = 413, description = "The body is too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Unknown fields, a bad board or square size, or a calibration the solver refused", body = ErrorBody),
        (status = 501, description = "This build lacks the opencv feature (the message says how to build it)", body = ErrorBody),
        (status = 503, description = "No running pipeline", body = ErrorBody),
    ))]
pub async fn act(
    State(state): State<AppState>,
    ApiJson(request): ApiJson<LiveRequest>,
) -> Result<Json<LiveStatus>, ApiError> {
    let desk = state.calibration();
    let live = state.live();
    let status = match request.action {
        LiveAction::Start => {
            let board = board(&request)?;
            desk.start(board, live)?
        }
        LiveAction::Stop => desk.stop(live)?,
        LiveAction::Commit => desk.commit(live).await?,
    };
    Ok(Json(status))
}

fn board(request: &LiveRequest) -> Result<Board, ApiError> {
    let square_mm = request.square_mm.ok_or_else(|| {
        ApiError::unprocessable(
            "invalid_board",
            "start needs square_mm: the side of one square of the board, millimetres",
        )
    })?;
    Board::parse(
        request.board.as_deref().unwrap_or("9x6"),
        Meters(square_mm / 1000.0),
    )
    .map_err(|e| ApiError::unprocessable("invalid_board", e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_desks_refusals_map_to_statuses_and_a_missing_feature_is_named() {
        let cases = [
            (
                DeskError::FeatureMissing,
                StatusCode::NOT_IMPLEMENTED,
                "feature_missing",
            ),
            (
                DeskError::Conflict("x".into()),
                StatusCode::CONFLICT,
                "conflict",
            ),
            (
                DeskError::Unavailable("x".into()),
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
            ),
        ];
        for (e, status, code) in cases {
            let api = ApiError::from(e);
            assert_eq!((api.status, api.code), (status, code));
        }
        let message = ApiError::from(DeskError::FeatureMissing).message;
        assert!(message.contains("opencv feature") && message.contains("--features opencv"));
    }

    #[test]
    fn a_start_needs_a_square_size_and_a_board_it_can_read() {
        let request = |board: Option<&str>, square_mm: Option<f64>| LiveRequest {
            action: LiveAction::Start,
            board: board.map(str::to_string),
            square_mm,
        };
        let b = board(&request(None, Some(25.0))).unwrap();
        assert_eq!((b.columns, b.rows, b.square_m), (9, 6, 0.025));
        let e = board(&request(None, None)).unwrap_err().message;
        assert!(e.contains("square_mm"), "{e}");
        let e = board(&request(Some("9by6"), Some(25.0)))
            .unwrap_err()
            .message;
        assert!(e.contains("9by6"), "{e}");
    }
}

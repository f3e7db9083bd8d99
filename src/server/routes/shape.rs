//! `GET /v1/objects/{id}/shape`: an object's voxel model, compact (docs/ARCHITECTURE.md,
//! "Shapes in 3-D").

use crate::memory::store::wall_time;
use crate::server::AppState;
use crate::server::error::{ApiError, ApiPath, ErrorBody};
use crate::server::routes::scene::current_moment;
use crate::situation::moment::{ObjectId, Shape};
use crate::situation::shape::solids::{Solid, SolidKind};
use crate::situation::shape::voxels::EncodedVoxels;
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An object's voxel model and what it gives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectShapeReply {
    /// The object, `obj-N`.
    pub id: ObjectId,
    /// Capture time of the latest view carved into the model, session seconds.
    pub t_s: f64,
    /// The same instant, RFC 3339.
    pub time: String,
    /// `ball`, `box`, `cylinder`, or `other` when no solid fits the hull.
    pub shape: Shape,
    /// How sure the shape is, 0..1.
    pub shape_confidence: f64,
    /// The voxel model's table-frame extent [x, y, z], metres.
    pub extent_m: [f64; 3],
    /// The voxel model's volume, cubic metres.
    pub volume_m3: f64,
    /// Views carved into the hull since the object last stood somewhere new.
    pub views: u16,
    /// The solid that bounds the hull along the line of sight (absent for `other`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solid: Option<SolidReply>,
    /// Each kind's agreement with the silhouettes (intersection over union, averaged
    /// over the views): ball, box, cylinder.
    pub agreement: [f64; 3],
    /// The voxel grid.
    pub voxels: EncodedVoxels,
}

/// A solid resting on the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SolidReply {
    /// `ball`, `box` (square footprint, turned by `yaw_deg`) or `cylinder` (upright).
    pub kind: String,
    /// Centre of its footprint on the table, table frame, metres.
    pub at_m: [f64; 2],
    /// Diameter or footprint edge, metres.
    pub width_m: f64,
    /// Height, metres.
    pub height_m: f64,
    /// A box's turn about the vertical, degrees in [0, 90).
    pub yaw_deg: f64,
}

impl From<Solid> for SolidReply {
    fn from(s: Solid) -> Self {
        let kind = match s.kind {
            SolidKind::Ball => "ball",
            SolidKind::Box => "box",
            SolidKind::Cylinder => "cylinder",
        };
        Self {
            kind: kind.into(),
            at_m: [s.x, s.y],
            width_m: s.width,
            height_m: s.extent()[2],
            yaw_deg: s.yaw.to_degrees(),
        }
    }
}

/// An object's voxel model.
#[utoipa::path(get, path = "/v1/objects/{id}/shape", tag = "scene",
    params(("id" = String, Path, description = "An object id, `obj-N`")),
    responses(
        (status = 200, description = "The object's voxel model", body = ObjectShapeReply),
        (status = 400, description = "Not an object id", body = ErrorBody),
        (status = 401, description = "A token is required", body = ErrorBody),
        (status = 404, description = "No such object in the model now, or it has no voxel model yet", body = ErrorBody),
    ))]
pub async fn object_shape(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ObjectShapeReply>, ApiError> {
    let object_id: ObjectId = id.parse().map_err(ApiError::invalid_parameter)?;
    if current_moment(&state).object(object_id).is_none() {
        return Err(ApiError::not_found(format!(
            "no object {object_id} in the model now"
        )));
    }
    let shape = state
        .live()
        .shapes
        .as_ref()
        .and_then(|book| book.get(object_id))
        .ok_or_else(|| {
            ApiError::not_found(format!(
                "{object_id} has no voxel model yet: it needs a clear view (whole in both \
                 eyes, no hand near) while it stands still"
            ))
        })?;
    let measure = shape.measure();
    Ok(Json(ObjectShapeReply {
        id: object_id,
        t_s: shape.t.0,
        time: wall_time(state.live().session_start, shape.t),
        shape: shape.shape,
        shape_confidence: shape.confidence,
        extent_m: measure.extent_m.unwrap_or_default(),
        volume_m3: measure.volume_m3.unwrap_or_default(),
        views: shape.views,
        solid: shape.solid.map(SolidReply::from),
        agreement: shape.agreement,
        voxels: shape.voxels.encoded(),
    }))
}

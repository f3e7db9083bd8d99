//! Objects' shapes in 3-D (seed 2.1's voxel model): a visual hull carved from both
//! eyes' pixel-level silhouettes and the table plane, refined over the frames an object
//! stands still and rebuilt when it moves; from it the object's extent, volume, size
//! and shape class (ball, box, cylinder or other) with a confidence, which the size and
//! shape words take.
//!
//! Per object and view ([`ShapeEstimator::observe`]):
//! 1. the hull: a grid of `shape.voxel_m` voxels round the object, from the table
//!    plane up, each voxel voted for by every view in whose two silhouettes it projects
//!    ([`voxels`]);
//! 2. the solids: for each kind ([`solids::SolidKind`]) the solid resting on the table
//!    whose silhouettes in both eyes agree best with the observed ones (intersection
//!    over union over sampled pixels). Two eyes 12 cm apart leave a silhouette's depth
//!    open along the line of sight (see [`solids`]): the solid closes it;
//! 3. the class: the kind whose agreement, averaged over the views of this standing,
//!    is highest, if it is at least [`MIN_AGREEMENT`] (else `other`); the confidence
//!    grows with the agreement and with the lead over the runner-up;
//! 4. the voxel model: the hull's voxels inside the winning solid (for `other`, the
//!    whole hull); extent and volume are the model's.
//!
//! Only clear views count: both silhouettes whole in the image and no hand near the
//! object (a hand cuts a silhouette, and a cut silhouette would carve the object away).

pub mod config;
pub mod silhouette;
pub mod solids;
pub mod voxels;

pub use config::{ShapeConfig, ShapeConfigError};

use crate::frame::{CameraId, SessionTime};
use crate::geometry::Rig;
use crate::situation::moment::{ObjectId, Shape};
use crate::units::{Meters, PixelPoint, TablePoint};
use serde::{Deserialize, Serialize};
use silhouette::{SilhouetteMask, SilhouettePair};
use solids::{Fitted, SampledRay, Solid, SolidKind, fit};
use std::collections::HashMap;
use std::sync::{Arc, RwLock};
use voxels::{VoxelGrid, VoxelHull};

/// A best solid agreeing less than this with the silhouettes makes the object `other`.
pub const MIN_AGREEMENT: f64 = 0.8;
/// A fit less sure than this gives no size (`size_m`): the outline's width stands.
/// Measured on development seeds 1-40: every wrong "biggest" was a fit at 0.16-0.19
/// (docs/EVALUATION.md).
pub const MIN_SIZE_CONFIDENCE: f64 = 0.5;
/// Agreement at which a fit counts as perfect for the confidence (pixel rounding at the
/// outline keeps real fits a few per cent short of 1).
const FULL_AGREEMENT: f64 = 0.92;
/// A lead over the runner-up of this much agreement makes the class certain.
const FULL_LEAD: f64 = 0.03;
/// Pixels sampled across the larger side of a silhouette's box (every pixel of
/// smaller silhouettes).
const SAMPLES_ACROSS: u32 = 56;
/// The hull's grid reaches this many object radii (plus [`GRID_MARGIN_M`]) from the
/// object's centre horizontally: a box turned 45° reaches 1.41 radii.
const GRID_RADII_ACROSS: f64 = 2.0;
/// And this many radii up from the table.
const GRID_RADII_UP: f64 = 5.0;
/// Margin of the grid, metres.
const GRID_MARGIN_M: f64 = 0.01;

/// One clear or unclear view of an object in one stereo pair, as the situation model
/// hands it to the hull stage.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeView {
    pub id: ObjectId,
    /// Its silhouettes in both eyes.
    pub silhouettes: SilhouettePair,
    /// Where the model has its centre, table frame.
    pub centre: TablePoint,
    /// The model's radius for it (half its width as the outlines measure it).
    pub radius: Meters,
    /// Both silhouettes whole in the image and no hand near it: the view may carve.
    pub clear: bool,
    /// The model has it moving.
    pub moving: bool,
}

/// What the shape words and `/v1/scene` take from an object's voxel model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SolidMeasure {
    /// The voxel model's table-frame extent [x, y, z], metres; absent before its first
    /// clear view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extent_m: Option<[f64; 3]>,
    /// The voxel model's volume, cubic metres; absent before its first clear view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_m3: Option<f64>,
    /// Its size as the size words use it: the largest of the fitted solid's own
    /// dimensions (diameter, edge, height), metres; absent without a fitted solid or
    /// when the fit's confidence is below 0.5 (the outline's width is the size then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size_m: Option<f64>,
    /// How sure `shape` is, 0..1: from the voxel model's fit once there is one, else
    /// from the outline guess (at most 0.8).
    #[serde(default)]
    pub shape_confidence: f64,
}

/// An object's shape from its voxel model.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectShape {
    /// Capture time of the latest view carved.
    pub t: SessionTime,
    /// `Ball`, `Box`, `Cylinder` or `Other`.
    pub shape: Shape,
    pub confidence: f64,
    /// The best solid of the winning kind (`None` for `other`).
    pub solid: Option<Solid>,
    /// Each kind's agreement averaged over the views (ball, box, cylinder).
    pub agreement: [f64; 3],
    /// The voxel model.
    pub voxels: VoxelGrid,
    /// Views carved into it.
    pub views: u16,
    /// What the moment shows of it, measured once when it is made (the situation model
    /// reads it every pair, on the hot path).
    measure: SolidMeasure,
}

impl ObjectShape {
    /// What the moment shows of it: the voxel model's extent and volume, the solid's
    /// size, the confidence.
    pub fn measure(&self) -> SolidMeasure {
        self.measure
    }
}

/// The objects' latest shapes, written by the hull stage, read by the situation
/// model (the words) and the API (`/v1/objects/{id}/shape`).
#[derive(Debug, Default)]
pub struct ShapeBook {
    shapes: RwLock<HashMap<ObjectId, Arc<ObjectShape>>>,
}

impl ShapeBook {
    /// Sets an object's shape.
    pub fn publish(&self, id: ObjectId, shape: ObjectShape) {
        self.write().insert(id, Arc::new(shape));
    }

    /// An object's latest shape.
    pub fn get(&self, id: ObjectId) -> Option<Arc<ObjectShape>> {
        self.shapes
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(&id)
            .cloned()
    }

    /// Forgets the objects `keep` rejects (they left the model).
    pub fn retain(&self, keep: impl Fn(ObjectId) -> bool) {
        self.write().retain(|id, _| keep(*id));
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, HashMap<ObjectId, Arc<ObjectShape>>> {
        self.shapes.write().unwrap_or_else(|p| p.into_inner())
    }
}

/// One object's hull and fits since it last stood somewhere new.
#[derive(Clone, Debug)]
struct Standing {
    /// Where it stood when the hull began.
    anchor: TablePoint,
    hull: VoxelHull,
    /// The last fit of each kind (ball, box, cylinder): the next view refines it.
    fits: [Option<Fitted>; 3],
    /// Each kind's agreement summed over the views.
    agreement_sum: [f64; 3],
    last_carved: SessionTime,
}

/// Every object's hull and fits (the hull stage owns one).
#[derive(Clone, Debug)]
pub struct ShapeEstimator {
    table_z: f64,
    config: ShapeConfig,
    standings: HashMap<ObjectId, Standing>,
}

impl ShapeEstimator {
    /// An estimator for objects on the table plane `z = table_z`, carving as `config`
    /// says (validated by the caller: `Config::validate`, `HullStage::new`).
    pub fn new(table_z: Meters, config: ShapeConfig) -> Self {
        Self {
            table_z: table_z.0,
            config,
            standings: HashMap::new(),
        }
    }

    /// Takes one view of an object (with the rig of its stereo pair); returns the
    /// object's new shape when the view was carved.
    pub fn observe(&mut self, t: SessionTime, rig: &Rig, view: &ShapeView) -> Option<ObjectShape> {
        if view.moving {
            // Rebuilt where it comes to rest.
            self.standings.remove(&view.id);
            return None;
        }
        if !(view.clear && view.radius.0.is_finite() && view.radius.0 > 0.0) {
            return None;
        }
        let config = &self.config;
        let moved = self
            .standings
            .get(&view.id)
            .is_some_and(|s| horizontal_distance(s.anchor, view.centre) > config.rebuild_after_m);
        if moved {
            self.standings.remove(&view.id);
        }
        if self.standings.get(&view.id).is_some_and(|s| {
            t.0 - s.last_carved.0 < config.carve_interval_s
                || (config.refine_views > 0 && s.hull.views() >= config.refine_views)
        }) {
            return None;
        }
        let left = view.silhouettes.left.mask()?;
        let right = view.silhouettes.right.mask()?;
        let table_z = self.table_z;
        let standing = self.standings.entry(view.id).or_insert_with(|| {
            let r = view.radius.0;
            Standing {
                anchor: view.centre,
                hull: VoxelHull::around(
                    view.centre,
                    GRID_RADII_ACROSS * r + GRID_MARGIN_M,
                    GRID_RADII_UP * r + GRID_MARGIN_M,
                    table_z,
                    config.voxel_m,
                ),
                fits: [None; 3],
                agreement_sum: [0.0; 3],
                last_carved: t,
            }
        });
        standing.hull.carve(rig, &left, &right);
        standing.last_carved = t;
        let mut rays = sample_rays(rig, CameraId::Left, &left);
        rays.extend(sample_rays(rig, CameraId::Right, &right));
        for (k, kind) in SolidKind::ALL.into_iter().enumerate() {
            let fitted = match standing.fits[k] {
                Some(previous) => fit(previous.solid, &rays, 0.25),
                None => first_fit(kind, view, table_z, &rays),
            };
            standing.agreement_sum[k] += fitted.agreement;
            standing.fits[k] = Some(fitted);
        }
        Some(standing.shape(t))
    }

    /// Forgets the objects `keep` rejects.
    pub fn retain(&mut self, keep: impl Fn(ObjectId) -> bool) {
        self.standings.retain(|id, _| keep(*id));
    }
}

impl Standing {
    /// The class, confidence and voxel model after the views so far.
    fn shape(&self, t: SessionTime) -> ObjectShape {
        let views = self.hull.views();
        let agreement = self.agreement_sum.map(|s| s / f64::from(views.max(1)));
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| agreement[b].total_cmp(&agreement[a]));
        let (best, runner_up) = (order[0], order[1]);
        let fitted = self.fits[best].filter(|_| agreement[best] >= MIN_AGREEMENT);
        let quality =
            ((agreement[best] - MIN_AGREEMENT) / (FULL_AGREEMENT - MIN_AGREEMENT)).clamp(0.0, 1.0);
        let lead = ((agreement[best] - agreement[runner_up]) / FULL_LEAD).clamp(0.0, 1.0);
        let (shape, confidence, solid) = match fitted {
            Some(f) => (
                match f.solid.kind {
                    SolidKind::Ball => Shape::Ball,
                    SolidKind::Box => Shape::Box,
                    SolidKind::Cylinder => Shape::Cylinder,
                },
                quality * (0.5 + 0.5 * lead),
                Some(f.solid),
            ),
            // Nothing fits: the hull itself is all there is; the worse the best fit, the
            // surer that none is right.
            None => {
                let miss = ((MIN_AGREEMENT - agreement[best]) / MIN_AGREEMENT).clamp(0.0, 1.0);
                (Shape::Other, 0.5 + 0.5 * (4.0 * miss).min(1.0), None)
            }
        };
        let voxels = match solid {
            Some(s) => self.hull.grid(|p| s.contains(p)),
            None => self.hull.grid(|_| true),
        };
        let measure = SolidMeasure {
            extent_m: Some(voxels.extent()),
            volume_m3: Some(voxels.volume()),
            // A poor fit is no measure of size: the silhouettes it was fitted to may
            // not be this object's alone (one behind it, joined to its outline in both
            // eyes, adds its height), so the outline's width stands instead.
            size_m: solid
                .filter(|_| confidence >= MIN_SIZE_CONFIDENCE)
                .map(|s| s.size()),
            shape_confidence: confidence,
        };
        ObjectShape {
            t,
            shape,
            confidence,
            solid,
            agreement,
            voxels,
            views,
            measure,
        }
    }
}

/// The first fit of a kind, from the model's centre and radius (a box from two turns,
/// square and 45°, as a compass search does not cross the ridge between them).
fn first_fit(kind: SolidKind, view: &ShapeView, table_z: f64, rays: &[SampledRay]) -> Fitted {
    let width = 2.0 * view.radius.0;
    let start = Solid {
        kind,
        x: view.centre.x,
        y: view.centre.y,
        width,
        height: width,
        yaw: 0.0,
        table_z,
    };
    let square = fit(start, rays, 1.0);
    if kind != SolidKind::Box {
        return square;
    }
    let turned = fit(
        Solid {
            yaw: std::f64::consts::FRAC_PI_4,
            width: width / std::f64::consts::SQRT_2,
            ..start
        },
        rays,
        1.0,
    );
    if turned.agreement > square.agreement {
        turned
    } else {
        square
    }
}

/// Rays through pixels sampled over a silhouette's box and a margin round it, each
/// with whether the silhouette covers its pixel.
fn sample_rays(rig: &Rig, camera: CameraId, mask: &SilhouetteMask) -> Vec<SampledRay> {
    let b = mask.bbox;
    let margin = (b.width.max(b.height) / 4).max(4);
    let (x0, y0) = (
        i64::from(b.x) - i64::from(margin),
        i64::from(b.y) - i64::from(margin),
    );
    let (w, h) = (b.width + 2 * margin, b.height + 2 * margin);
    let step = w.max(h).div_ceil(SAMPLES_ACROSS).max(1);
    let mut rays = Vec::with_capacity(((w / step + 1) * (h / step + 1)) as usize);
    for dy in (0..h).step_by(step as usize) {
        for dx in (0..w).step_by(step as usize) {
            let (x, y) = (x0 + i64::from(dx), y0 + i64::from(dy));
            let px = PixelPoint::new(x as f64, y as f64);
            if !rig.intrinsics.contains(px) {
                continue;
            }
            let (origin, dir) = rig.pixel_ray(camera, px);
            rays.push(SampledRay {
                origin: origin.to_na(),
                dir,
                inside: mask.contains_pixel(x, y),
            });
        }
    }
    rays
}

fn horizontal_distance(a: TablePoint, b: TablePoint) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A standing whose kinds agree with the silhouettes as `agreement` says (one
    /// view's worth), each fitted to a 5 cm solid of its kind.
    fn standing(agreement: [f64; 3]) -> Standing {
        let centre = TablePoint::new(0.0, 0.1, 0.0);
        let fitted = |kind| Fitted {
            solid: Solid {
                kind,
                x: centre.x,
                y: centre.y,
                width: 0.05,
                height: 0.05,
                yaw: 0.0,
                table_z: 0.0,
            },
            agreement: 0.0,
        };
        Standing {
            anchor: centre,
            hull: VoxelHull::around(centre, 0.06, 0.135, 0.0, 0.005),
            fits: SolidKind::ALL.map(|k| Some(fitted(k))),
            agreement_sum: agreement,
            last_carved: SessionTime(0.0),
        }
    }

    #[test]
    fn a_sure_fit_gives_the_size_and_a_poor_one_leaves_it_to_the_outline() {
        let sure = standing([0.95, 0.85, 0.80]).shape(SessionTime(1.0));
        assert_eq!(sure.shape, Shape::Ball);
        assert!(
            sure.confidence >= MIN_SIZE_CONFIDENCE,
            "{}",
            sure.confidence
        );
        assert_eq!(sure.measure().size_m, Some(0.05));
        // Episode 28's kind of fit: above the class threshold, far from a full one,
        // barely ahead of the next kind (confidence 0.25 × (0.5 + 0.5 / 3) ≈ 0.17).
        let poor = standing([0.83, 0.82, 0.81]).shape(SessionTime(1.0));
        assert_eq!(poor.shape, Shape::Ball);
        assert!(poor.confidence < MIN_SIZE_CONFIDENCE, "{}", poor.confidence);
        assert_eq!(poor.measure().size_m, None);
        // The voxel model's extent and volume are shown all the same.
        assert!(poor.measure().extent_m.is_some() && poor.measure().volume_m3.is_some());
    }
}

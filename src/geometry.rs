//! The stereo head: two cameras `baseline` apart along the head's x axis, and the
//! head's pose above the table.
//!
//! Conventions (see `units`): the head frame is the virtual middle eye; the left eye
//! sits at head x = −baseline/2, the right eye at +baseline/2. Stereo works in the
//! *rectified* view: two identical pinholes ([`Rig::intrinsics`]) with the head's
//! orientation, so a point at head depth `z` has disparity
//! `x_left − x_right = f·baseline / z` pixels (positive; negative is impossible, which
//! is why the stereo matcher punishes it) and lies on one row in both eyes.
//!
//! The *ideal* rig of `[rig]` is that view itself: its images are rectified. A
//! *calibrated* rig (`crate::calibration`) has real lenses ([`EyeLens`]: unequal focal
//! lengths, `plumb_bob` distortion, each eye turned a little from the head's axes;
//! the head frame is then the pair's rectified frame). Its images are not rectified:
//! [`Rig::rectify`] takes an image point to the rectified view, and [`Rig::project`],
//! [`Rig::project_head`] and [`Rig::pixel_ray`] always speak of the image as the
//! camera delivers it.

use crate::frame::CameraId;
use crate::lens::Lens;
use crate::units::{HeadPoint, Meters, PixelPoint, TablePoint};
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// Errors in a rig description.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RigError {
    #[error("rig.{key}: {problem}")]
    Invalid { key: &'static str, problem: String },
}

/// The rig as written in config (`[rig]`): every value in metres or degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigConfig {
    /// Distance between the two cameras' centres, metres.
    pub baseline_m: f64,
    /// Horizontal field of view of each camera, degrees.
    pub hfov_deg: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The middle eye's position in the table frame, metres (each coordinate within
    /// ±100).
    pub head_position: [f64; 3],
    /// The table point the head looks at, metres (each coordinate within ±100).
    pub look_at: [f64; 3],
    /// A calibration file (`ripley calibrate`; relative to the config file's folder).
    /// Set, stereo ranges through its lenses, R, T and (when the file has
    /// one) its table pose instead of `baseline_m`, `hfov_deg` and, with a table
    /// pose, `head_position` and `look_at`. Unset: the ideal rig of these keys.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<PathBuf>,
}

impl Default for RigConfig {
    /// The default rig of DESIGN.md: the head above the robot's edge of the table,
    /// looking down at the table, eyes 0.12 m apart, 720×480. Both eyes see
    /// |x| ≤ 0.25 m, −0.15 ≤ y ≤ 0.25 m of the table up to 0.3 m above it (a test
    /// below checks it); table points there are 0.70–0.91 m from the eyes.
    fn default() -> Self {
        Self {
            baseline_m: 0.12,
            hfov_deg: 75.0,
            width: 720,
            height: 480,
            head_position: [0.0, -0.35, 0.70],
            look_at: [0.0, 0.10, 0.0],
            calibration: None,
        }
    }
}

/// Pinhole intrinsics shared by both eyes: square pixels, principal point at the
/// image centre, no distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    /// Focal length in pixels.
    pub focal_px: f64,
    /// Principal point (the image centre, in pixel coordinates).
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let focal_px = (width as f64 / 2.0) / (hfov_rad / 2.0).tan();
        Self {
            width,
            height,
            focal_px,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
        }
    }

    /// Half the horizontal field of view, radians.
    pub fn half_hfov(&self) -> f64 {
        ((self.width as f64 / 2.0) / self.focal_px).atan()
    }

    pub fn contains(&self, p: PixelPoint) -> bool {
        p.x >= -0.5
            && p.y >= -0.5
            && p.x < self.width as f64 - 0.5
            && p.y < self.height as f64 - 0.5
    }
}

/// One eye of a rig with real lenses: its lens, and how it is turned in the head.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EyeLens {
    pub lens: Lens,
    /// Eye frame (OpenCV's: x right, y down, z forward) → head frame; for a calibrated
    /// pair the rectification rotation.
    pub to_head: Rotation3<f64>,
}

/// Where a rig's geometry came from: what `/v1/health` and the dashboard show.
#[derive(Clone, Debug, PartialEq)]
pub enum RigOrigin {
    /// `[rig]`'s ideal pinholes.
    Ideal,
    /// A calibration file and its stereo reprojection RMS.
    Calibrated { file: String, rms_px: f64 },
    /// A scenario's rendered, non-ideal rig (the synthetic world's truth).
    Scenario { name: String },
    /// A live calibration committed while the service ran: when (RFC 3339), from how
    /// many pairs, its stereo reprojection RMS, and the file it was saved to.
    Live {
        at: String,
        pairs: u32,
        rms_px: f64,
        file: String,
    },
}

impl std::fmt::Display for RigOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ideal => write!(f, "ideal rig from [rig]"),
            Self::Calibrated { file, rms_px } => {
                write!(f, "calibrated: {file}, rms {rms_px:.3} px")
            }
            Self::Scenario { name } => write!(f, "scenario rig: {name}"),
            Self::Live {
                at,
                pairs,
                rms_px,
                file,
            } => write!(
                f,
                "calibrated live at {at}: {pairs} pairs, rms {rms_px:.3} px (saved to {file})"
            ),
        }
    }
}

/// The stereo head.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// The rectified pinhole both eyes share in stereo (for the ideal rig, the image's own).
    pub intrinsics: Intrinsics,
    pub baseline: Meters,
    /// Head frame → table frame.
    head_to_table: Isometry3<f64>,
    /// Real lenses, left then right; `None`: the ideal rig, whose images are rectified.
    lenses: Option<Arc<[EyeLens; 2]>>,
    origin: RigOrigin,
}

/// How far from the table centre a rig point may be, metres: beyond it a table-top rig
/// is a typo, and products of such coordinates lose every digit that matters.
const MAX_RIG_REACH_M: f64 = 100.0;

impl Rig {
    pub fn from_config(c: &RigConfig) -> Result<Self, RigError> {
        let bad = |key, problem: &str| RigError::Invalid {
            key,
            problem: problem.to_string(),
        };
        if !(c.baseline_m.is_finite() && c.baseline_m > 0.0 && c.baseline_m < 2.0) {
            return Err(bad("baseline_m", "must be between 0 and 2 metres"));
        }
        if !(c.hfov_deg.is_finite() && c.hfov_deg > 1.0 && c.hfov_deg < 170.0) {
            return Err(bad("hfov_deg", "must be between 1 and 170 degrees"));
        }
        if c.width < 16 || c.height < 16 || c.width > 8192 || c.height > 8192 {
            return Err(bad("width/height", "must be between 16 and 8192 pixels"));
        }
        let pos = Point3::from(c.head_position);
        let target = Point3::from(c.look_at);
        let within_reach = |p: &Point3<f64>| p.iter().all(|v| v.abs() <= MAX_RIG_REACH_M);
        if !within_reach(&pos) {
            return Err(bad(
                "head_position",
                "must be finite, within 100 m of the table centre",
            ));
        }
        if !within_reach(&target) {
            return Err(bad(
                "look_at",
                "must be finite, within 100 m of the table centre",
            ));
        }
        let forward = target - pos;
        if forward.norm() < 1e-6 {
            return Err(bad("look_at", "must differ from head_position"));
        }
        let forward = forward.normalize();
        let right = forward.cross(&Vector3::z());
        if right.norm() < 1e-6 {
            return Err(bad("look_at", "the head must not look straight down or up"));
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        // Columns: where the head's x (right), y (down) and z (forward) axes point in the table frame.
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
        let head_to_table = Isometry3::from_parts(
            Translation3::from(pos.coords),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        Ok(Self {
            intrinsics: Intrinsics::from_hfov(c.width, c.height, c.hfov_deg.to_radians()),
            baseline: Meters(c.baseline_m),
            head_to_table,
            lenses: None,
            origin: RigOrigin::Ideal,
        })
    }

    /// A rig with real lenses: `rectified` is the pinhole stereo works in, the eyes
    /// sit `baseline` apart on the head's x axis, and each eye's lens and turn in the
    /// head are `eyes` (left, right).
    pub fn with_lenses(
        rectified: Intrinsics,
        baseline: Meters,
        head_to_table: Isometry3<f64>,
        eyes: [EyeLens; 2],
        origin: RigOrigin,
    ) -> Rig {
        Rig {
            intrinsics: rectified,
            baseline,
            head_to_table,
            lenses: Some(Arc::new(eyes)),
            origin,
        }
    }

    /// Where the geometry came from.
    pub fn origin(&self) -> &RigOrigin {
        &self.origin
    }

    /// An eye's lens and turn; `None` for the ideal rig.
    pub fn eye_lens(&self, camera: CameraId) -> Option<&EyeLens> {
        self.lenses.as_deref().map(|eyes| match camera {
            CameraId::Left => &eyes[0],
            CameraId::Right => &eyes[1],
        })
    }

    /// Where an image point of `camera` lies in the rectified view (undistorted, turned
    /// to the head's axes, through [`Rig::intrinsics`]): the ideal rig's points are
    /// already there. `None` when the lens model cannot invert the point or its ray
    /// turns away from the head's forward direction.
    pub fn rectify(&self, camera: CameraId, image: PixelPoint) -> Option<PixelPoint> {
        let Some(eye) = self.eye_lens(camera) else {
            return Some(image);
        };
        let n = eye.lens.to_normalised(image)?;
        let dir = eye.to_head * Vector3::new(n.x, n.y, 1.0);
        self.project_rectified_direction(dir)
    }

    /// A head-frame direction from an eye, in the rectified view.
    fn project_rectified_direction(&self, dir: Vector3<f64>) -> Option<PixelPoint> {
        if dir.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        Some(PixelPoint::new(
            k.cx + k.focal_px * dir.x / dir.z,
            k.cy + k.focal_px * dir.y / dir.z,
        ))
    }

    /// Projects a head-frame point into one eye's rectified view. `None` when the point
    /// is not in front of the eye.
    pub fn project_rectified(&self, camera: CameraId, p: HeadPoint) -> Option<PixelPoint> {
        self.project_rectified_direction(Vector3::new(p.x - self.eye_offset(camera), p.y, p.z))
    }

    /// The head frame → table frame transform (the head's pose).
    pub fn head_to_table_isometry(&self) -> Isometry3<f64> {
        self.head_to_table
    }

    /// The same rig with the head at another pose (`crate::head` turns it about the
    /// neck); the eyes and their intrinsics are unchanged.
    pub fn with_head_to_table(&self, head_to_table: Isometry3<f64>) -> Rig {
        Rig {
            head_to_table,
            ..self.clone()
        }
    }

    pub fn head_to_table(&self, p: HeadPoint) -> TablePoint {
        TablePoint::from_na(self.head_to_table * p.to_na())
    }

    pub fn table_to_head(&self, p: TablePoint) -> HeadPoint {
        HeadPoint::from_na(self.head_to_table.inverse_transform_point(&p.to_na()))
    }

    /// A head-frame direction expressed in the table frame.
    pub fn head_dir_to_table(&self, v: Vector3<f64>) -> Vector3<f64> {
        self.head_to_table.rotation * v
    }

    /// The eye's x offset in the head frame.
    pub fn eye_offset(&self, camera: CameraId) -> f64 {
        match camera {
            CameraId::Left => -self.baseline.0 / 2.0,
            CameraId::Right => self.baseline.0 / 2.0,
        }
    }

    /// The eye's centre in the table frame.
    pub fn eye_position(&self, camera: CameraId) -> TablePoint {
        self.head_to_table(HeadPoint::new(self.eye_offset(camera), 0.0, 0.0))
    }

    /// Projects a head-frame point into one eye's image (through its lens, for a rig
    /// that has them). `None` when the point is not in front of the eye.
    pub fn project_head(&self, camera: CameraId, p: HeadPoint) -> Option<PixelPoint> {
        let Some(eye) = self.eye_lens(camera) else {
            return self.project_rectified(camera, p);
        };
        let in_eye = eye.to_head.inverse() * Vector3::new(p.x - self.eye_offset(camera), p.y, p.z);
        if in_eye.z <= 1e-9 {
            return None;
        }
        Some(
            eye.lens
                .to_pixel(Vector2::new(in_eye.x / in_eye.z, in_eye.y / in_eye.z)),
        )
    }

    /// Projects a table point into one eye (it may fall outside the image).
    pub fn project(&self, camera: CameraId, p: TablePoint) -> Option<PixelPoint> {
        self.project_head(camera, self.table_to_head(p))
    }

    /// Whether both eyes see `p` at least `inset_x` / `inset_y` pixels inside their
    /// images (on the border counts as inside).
    pub fn both_eyes_see_inset(&self, p: TablePoint, inset_x: f64, inset_y: f64) -> bool {
        let (w, h) = (
            f64::from(self.intrinsics.width),
            f64::from(self.intrinsics.height),
        );
        CameraId::BOTH.into_iter().all(|eye| {
            self.project(eye, p).is_some_and(|px| {
                px.x >= inset_x && px.x <= w - inset_x && px.y >= inset_y && px.y <= h - inset_y
            })
        })
    }

    /// The viewing ray of an image pixel: its origin (the eye) and unit direction, both
    /// in the table frame. Through a lens, a pixel beyond the region its distortion
    /// model inverts (a strong barrel's folded rim) keeps its distorted direction.
    pub fn pixel_ray(&self, camera: CameraId, px: PixelPoint) -> (TablePoint, Vector3<f64>) {
        let dir_head = match self.eye_lens(camera) {
            None => {
                let k = &self.intrinsics;
                Vector3::new((px.x - k.cx) / k.focal_px, (px.y - k.cy) / k.focal_px, 1.0)
            }
            Some(eye) => {
                let n = eye
                    .lens
                    .to_normalised(px)
                    .unwrap_or_else(|| eye.lens.distorted_normalised(px));
                eye.to_head * Vector3::new(n.x, n.y, 1.0)
            }
        };
        (
            self.eye_position(camera),
            self.head_dir_to_table(dir_head.normalize()),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> Rig {
        Rig::from_config(&RigConfig::default()).unwrap()
    }

    #[test]
    fn head_table_round_trip_and_axes() {
        let r = rig();
        let p = TablePoint::new(0.1, -0.05, 0.02);
        let back = r.head_to_table(r.table_to_head(p));
        assert!(p.distance(back).0 < 1e-12);
        // Image right is table +x; the far side of the table (human side, +y) is up in the image.
        let c = r
            .project(CameraId::Left, TablePoint::new(0.0, 0.05, 0.0))
            .unwrap();
        let right = r
            .project(CameraId::Left, TablePoint::new(0.1, 0.05, 0.0))
            .unwrap();
        let far = r
            .project(CameraId::Left, TablePoint::new(0.0, 0.2, 0.0))
            .unwrap();
        assert!(right.x > c.x);
        assert!(far.y < c.y);
    }

    #[test]
    fn default_rig_sees_the_working_area_with_both_eyes() {
        let r = rig();
        for cam in CameraId::BOTH {
            for &x in &[-0.25, 0.0, 0.25] {
                for &y in &[-0.15, 0.05, 0.25] {
                    for &z in &[0.0, 0.3] {
                        let px = r.project(cam, TablePoint::new(x, y, z)).unwrap();
                        assert!(
                            r.intrinsics.contains(px),
                            "{cam} does not see ({x},{y},{z}): {px:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn disparity_is_f_b_over_z() {
        let r = rig();
        let p = HeadPoint::new(0.03, -0.02, 0.6);
        let l = r.project_head(CameraId::Left, p).unwrap();
        let rr = r.project_head(CameraId::Right, p).unwrap();
        let d = l.x - rr.x;
        assert!((d - r.intrinsics.focal_px * 0.12 / 0.6).abs() < 1e-9);
        assert!((l.y - rr.y).abs() < 1e-12);
    }

    #[test]
    fn pixel_ray_passes_through_projected_point() {
        let r = rig();
        let p = TablePoint::new(0.12, 0.1, 0.05);
        let px = r.project(CameraId::Right, p).unwrap();
        let (o, d) = r.pixel_ray(CameraId::Right, px);
        let t = (p.to_na() - o.to_na()).dot(&d);
        let closest = o.to_na() + d * t;
        assert!((closest - p.to_na()).norm() < 1e-9);
    }

    #[test]
    fn bad_config_names_key() {
        let c = RigConfig {
            baseline_m: -1.0,
            ..RigConfig::default()
        };
        assert!(
            Rig::from_config(&c)
                .unwrap_err()
                .to_string()
                .starts_with("rig.baseline_m")
        );
        let mut c = RigConfig::default();
        c.look_at = c.head_position;
        assert!(
            Rig::from_config(&c)
                .unwrap_err()
                .to_string()
                .starts_with("rig.look_at")
        );
    }
}

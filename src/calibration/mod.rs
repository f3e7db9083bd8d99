//! A stereo pair's calibration as `ripley calibrate` writes it and ripley loads it:
//! per-eye pinhole intrinsics with radial–tangential (OpenCV / ROS `plumb_bob`)
//! distortion, the right eye's pose from the left, the rectification OpenCV derives
//! from them, and optionally the head's pose on the table (`ripley calibrate --table`).
//!
//! The file is TOML (docs/CAMERAS.md, "Calibrating a stereo pair", documents every
//! key). [`Calibration::load`] refuses a file that does not parse, misses a key, or
//! whose numbers cannot describe a camera (a focal length ≤ 0, a rotation that is not
//! one, a head pose that disagrees with the eyes'), naming the key.
//!
//! Frames: an eye's frame is OpenCV's (x right in the image, y down, z forward, origin
//! at the eye's centre, metres). `stereo.rotation` / `stereo.translation_m` map a
//! left-eye point to the right eye: `p_right = R · p_left + T`. The table frame is
//! `units`' (origin at the table centre on its surface, x to the robot's right, y away
//! from the robot, z up).
//!
//! The numerics that produce a calibration (OpenCV's) live in [`solve`] behind the
//! `opencv` cargo feature; this module and [`table`] are plain Rust.

pub mod live;
#[cfg(feature = "opencv")]
pub mod solve;
pub mod table;

use crate::frame::CameraId;
use crate::geometry::{EyeLens, Intrinsics, Rig, RigConfig, RigOrigin};
use crate::lens::{Lens, PlumbBob};
use crate::units::Meters;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` key every calibration file carries; a file without it (or with
/// another) is not one of ours, or from an incompatible version.
pub const FORMAT: &str = "ripley-calibration-1";

/// How far from orthonormal (max |RᵀR − I| entry) a stored rotation may be: the file
/// keeps 17 significant digits, so anything beyond rounding is a damaged file.
const ROTATION_TOLERANCE: f64 = 1e-6;
/// How far the stored head position may lie from the one the eyes' poses give, metres:
/// beyond a micrometre, the two were not written together.
const HEAD_CONSISTENCY_M: f64 = 1e-6;
/// How far from the table (an extent that is not a table-top rig) a head may be, metres.
const MAX_REACH_M: f64 = 100.0;
/// How far the rectified eyes may be from parallel (max entry of |R2·R·R1ᵀ − I|), and
/// the baseline from the rectified x axis (its y, z over its length): OpenCV's
/// `stereoRectify` makes both exact to rounding, so more is a file mixed or edited.
const RECTIFICATION_TOLERANCE: f64 = 1e-6;

/// Errors loading, validating or writing a calibration.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("calibration file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("calibration file {path}: not a calibration file: {message}")]
    Parse { path: String, message: String },
    #[error("calibration: {key}: {problem}")]
    Invalid { key: String, problem: String },
    #[error("--board {0:?}: expected COLUMNSxROWS of inner corners, e.g. 9x6 (each at least 2)")]
    BadBoard(String),
    #[error("calibration: {0}")]
    Failed(String),
    #[error("calibration: OpenCV: {0}")]
    OpenCv(String),
    #[error(transparent)]
    Rig(#[from] crate::geometry::RigError),
}

impl CalibrationError {
    fn invalid(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Invalid {
            key: key.into(),
            problem: problem.into(),
        }
    }
}

/// A chessboard target: its count of inner corners and its square's side.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Inner corners along a row (the board's long side on a 9×6 board).
    pub columns: u32,
    /// Inner corners along a column.
    pub rows: u32,
    /// The side of one square, metres.
    pub square_m: f64,
}

impl Board {
    /// `"9x6"` and a square side.
    pub fn parse(spec: &str, square: Meters) -> Result<Self, CalibrationError> {
        let bad = || CalibrationError::BadBoard(spec.to_string());
        let (c, r) = spec.trim().split_once(['x', 'X', '×']).ok_or_else(bad)?;
        let columns: u32 = c.trim().parse().map_err(|_| bad())?;
        let rows: u32 = r.trim().parse().map_err(|_| bad())?;
        let board = Self {
            columns,
            rows,
            square_m: square.0,
        };
        board.validate("board").map_err(|_| bad())?;
        if !(square.0.is_finite() && square.0 > 0.0) {
            return Err(CalibrationError::invalid(
                "--square-mm",
                "must be a positive length",
            ));
        }
        Ok(board)
    }

    /// The board's inner corners in its own plane, metres, in OpenCV's order (row by
    /// row, `columns` a row): corner (i, j) at (i·square, j·square, 0).
    pub fn object_points(&self) -> Vec<Vector3<f64>> {
        (0..self.rows)
            .flat_map(|j| {
                (0..self.columns).map(move |i| {
                    Vector3::new(i as f64 * self.square_m, j as f64 * self.square_m, 0.0)
                })
            })
            .collect()
    }

    pub fn corner_count(&self) -> usize {
        (self.columns * self.rows) as usize
    }

    pub(crate) fn validate(&self, key: &str) -> Result<(), CalibrationError> {
        if self.columns < 2 || self.rows < 2 || self.columns > 100 || self.rows > 100 {
            return Err(CalibrationError::invalid(
                format!("{key}.columns/rows"),
                "must be between 2 and 100 inner corners",
            ));
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0 && self.square_m < 10.0) {
            return Err(CalibrationError::invalid(
                format!("{key}.square_m"),
                "must be a length between 0 and 10 metres",
            ));
        }
        Ok(())
    }
}

/// One eye: pinhole intrinsics, distortion, and its rectification.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EyeCalibration {
    /// Focal lengths, pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point, pixels (OpenCV's: pixel centres at integers).
    pub cx: f64,
    pub cy: f64,
    /// k1, k2, p1, p2, k3 (OpenCV's order; ROS's `plumb_bob`).
    pub distortion: [f64; 5],
    /// This eye's reprojection RMS over the kept views, pixels.
    pub rms_px: f64,
    /// Rotation from this eye's frame to the rectified frame both eyes share (row-major).
    pub rectification: [[f64; 3]; 3],
    /// The rectified eye's 3×4 projection (row-major); the right eye's `[0][3]` is
    /// −fx′·baseline in metres, as ROS's `camera_info` has it.
    pub projection: [[f64; 4]; 3],
}

impl EyeCalibration {
    /// The 3×3 camera matrix K.
    pub fn camera_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    fn validate(&self, key: &str, width: u32, height: u32) -> Result<(), CalibrationError> {
        let max_focal = 100.0 * width.max(height) as f64;
        for (name, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(f.is_finite() && f > 0.0 && f < max_focal) {
                return Err(CalibrationError::invalid(
                    format!("{key}.{name}"),
                    format!("must be a focal length between 0 and {max_focal} pixels"),
                ));
            }
        }
        for (name, c, size) in [("cx", self.cx, width), ("cy", self.cy, height)] {
            if !(c.is_finite() && c >= 0.0 && c <= size as f64) {
                return Err(CalibrationError::invalid(
                    format!("{key}.{name}"),
                    format!("must lie in the image (0..{size} pixels)"),
                ));
            }
        }
        if !self
            .distortion
            .iter()
            .all(|d| d.is_finite() && d.abs() < 1e4)
        {
            return Err(CalibrationError::invalid(
                format!("{key}.distortion"),
                "must be five finite coefficients k1, k2, p1, p2, k3",
            ));
        }
        validate_rms(&format!("{key}.rms_px"), self.rms_px)?;
        validate_rotation(
            &format!("{key}.rectification"),
            &matrix_from_rows(&self.rectification),
        )?;
        if !self.projection.iter().flatten().all(|v| v.is_finite()) {
            return Err(CalibrationError::invalid(
                format!("{key}.projection"),
                "must be twelve finite numbers",
            ));
        }
        Ok(())
    }
}

/// The right eye's pose from the left: `p_right = rotation · p_left + translation_m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StereoExtrinsics {
    /// Row-major rotation, left-eye frame → right-eye frame.
    pub rotation: [[f64; 3]; 3],
    /// Metres, in the right eye's frame (about (−baseline, 0, 0) for a side-by-side pair).
    pub translation_m: [f64; 3],
    /// Reprojection RMS of the stereo calibration over both eyes and the kept pairs, pixels.
    pub rms_px: f64,
}

impl StereoExtrinsics {
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        matrix_from_rows(&self.rotation)
    }

    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.translation_m)
    }

    /// The distance between the eyes' centres.
    pub fn baseline(&self) -> Meters {
        Meters(self.translation().norm())
    }

    /// The right eye's centre in the left eye's frame: −Rᵀ·T.
    pub fn right_eye_in_left(&self) -> Vector3<f64> {
        -(self.rotation_matrix().transpose() * self.translation())
    }
}

/// Where the head sits on the table (`ripley calibrate --table`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TablePose {
    /// Row-major rotation, left-eye frame → table frame (its columns: the left eye's
    /// x, y, z axes in table coordinates).
    pub left_eye_rotation: [[f64; 3]; 3],
    /// The left eye's centre in the table frame, metres.
    pub left_eye_position_m: [f64; 3],
    /// The middle eye (halfway between the eyes' centres) in the table frame, metres:
    /// what `[rig] head_position` holds for the ideal rig.
    pub head_position: [f64; 3],
    /// Where the left eye's optical axis, moved to the middle eye, meets the table
    /// (z = 0), metres: what `[rig] look_at` holds for the ideal rig.
    pub look_at: [f64; 3],
    /// Where the board's origin corner was taken to lie on the table (x, y), metres.
    pub board_origin_m: [f64; 2],
    /// The table views the pose was solved from.
    pub views: u32,
    /// Reprojection RMS of the board through the solved pose, both eyes, pixels.
    pub rms_px: f64,
    /// The largest distance of a single eye's or view's estimate of the left eye's
    /// centre from the pose written, metres: how well the views agree.
    pub spread_m: f64,
    /// The largest angle of such an estimate's rotation from the pose written, degrees.
    pub spread_deg: f64,
}

/// A stereo pair's calibration: the file `ripley calibrate` writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Always [`FORMAT`].
    pub format: String,
    /// The size of the images calibrated, pixels (both eyes).
    pub image_width: u32,
    pub image_height: u32,
    /// The board the views showed.
    pub board: Board,
    /// The pairs kept (after rejections) that the calibration was solved from.
    pub pairs: u32,
    pub left: EyeCalibration,
    pub right: EyeCalibration,
    pub stereo: StereoExtrinsics,
    /// The head's pose on the table, once `ripley calibrate --table` has run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TablePose>,
}

/// One eye as a calibration measures it: pinhole intrinsics and lens distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasuredEye {
    /// Focal lengths, pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    pub cy: f64,
    /// k1, k2, p1, p2, k3 (OpenCV's order).
    pub distortion: [f64; 5],
}

impl MeasuredEye {
    /// An eye without distortion and with square pixels.
    pub fn pinhole(focal_px: f64, cx: f64, cy: f64) -> Self {
        Self {
            fx: focal_px,
            fy: focal_px,
            cx,
            cy,
            distortion: [0.0; 5],
        }
    }
}

/// What calibrating a pair measures, from which [`Calibration::rectified`] derives the
/// rest of the file: known values, e.g. from a stereo camera's factory calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredPair {
    pub image_width: u32,
    pub image_height: u32,
    pub board: Board,
    pub pairs: u32,
    pub left: MeasuredEye,
    pub right: MeasuredEye,
    /// Left-eye frame → right-eye frame: `p_right = rotation · p_left + translation_m`.
    pub rotation: Rotation3<f64>,
    pub translation_m: Vector3<f64>,
    /// The reprojection RMS given to each eye and to the pair, pixels.
    pub rms_px: f64,
}

/// The comment block at the head of a written file: the file says what it is.
const FILE_HEADER: &str = "\
# ripley stereo calibration (written by `ripley calibrate`; docs/CAMERAS.md,
# \"Calibrating a stereo pair\", describes every key).
# Eye frames are OpenCV's: x right, y down, z forward, metres. [stereo] maps a left-eye
# point to the right eye: p_right = rotation * p_left + translation_m. Matrices are
# row-major. [table] (from `ripley calibrate --table`) is in the table frame: origin at
# the table centre on its surface, x to the robot's right, y away from the robot, z up.
";

impl Calibration {
    /// The calibration file of a measured pair. Both eyes are rectified onto one pinhole
    /// of `rectified_focal_px` centred in the image, the rectified x axis along the
    /// baseline and the left eye's optical axis kept as nearly as that allows (Fusiello's
    /// construction). A pair whose right eye lies on the left eye's x axis gets R1 = I and
    /// R2 = Rᵀ. A baseline along the optical axis cannot be rectified; [`Self::validate`]
    /// refuses what comes out.
    pub fn rectified(pair: &MeasuredPair, rectified_focal_px: f64) -> Self {
        let rotation = *pair.rotation.matrix();
        let right_eye_in_left = -(rotation.transpose() * pair.translation_m);
        let along = right_eye_in_left
            .try_normalize(f64::EPSILON)
            .unwrap_or_else(Vector3::x);
        let down = Vector3::z()
            .cross(&along)
            .try_normalize(f64::EPSILON)
            .unwrap_or_else(Vector3::y);
        let r1 = Matrix3::from_rows(&[
            along.transpose(),
            down.transpose(),
            along.cross(&down).transpose(),
        ]);
        let r2 = r1 * rotation.transpose();
        let (f, cx, cy) = (
            rectified_focal_px,
            (pair.image_width as f64 - 1.0) / 2.0,
            (pair.image_height as f64 - 1.0) / 2.0,
        );
        let eye = |m: &MeasuredEye, r: &Matrix3<f64>, tx: f64| EyeCalibration {
            fx: m.fx,
            fy: m.fy,
            cx: m.cx,
            cy: m.cy,
            distortion: m.distortion,
            rms_px: pair.rms_px,
            rectification: rows_from_matrix(r),
            projection: [[f, 0.0, cx, tx], [0.0, f, cy, 0.0], [0.0, 0.0, 1.0, 0.0]],
        };
        Self {
            format: FORMAT.into(),
            image_width: pair.image_width,
            image_height: pair.image_height,
            board: pair.board,
            pairs: pair.pairs,
            left: eye(&pair.left, &r1, 0.0),
            right: eye(&pair.right, &r2, -f * right_eye_in_left.norm()),
            stereo: StereoExtrinsics {
                rotation: rows_from_matrix(&rotation),
                translation_m: pair.translation_m.into(),
                rms_px: pair.rms_px,
            },
            table: None,
        }
    }

    pub fn eye(&self, camera: CameraId) -> &EyeCalibration {
        match camera {
            CameraId::Left => &self.left,
            CameraId::Right => &self.right,
        }
    }

    /// Reads and validates a calibration file.
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            CalibrationError::Parse { message, .. } => CalibrationError::Parse {
                path: path.display().to_string(),
                message,
            },
            CalibrationError::Invalid { key, problem } => CalibrationError::Invalid {
                key: format!("{}: {key}", path.display()),
                problem,
            },
            other => other,
        })
    }

    /// Parses and validates a calibration from TOML text.
    pub fn from_toml(text: &str) -> Result<Self, CalibrationError> {
        let calibration: Self = toml::from_str(text).map_err(|e| CalibrationError::Parse {
            path: "(text)".into(),
            message: e.message().to_string(),
        })?;
        calibration.validate()?;
        Ok(calibration)
    }

    /// The file's text: the header comment, then the keys.
    pub fn to_toml(&self) -> Result<String, CalibrationError> {
        let body = toml::to_string(self).map_err(|e| CalibrationError::Failed(e.to_string()))?;
        Ok(format!("{FILE_HEADER}\n{body}"))
    }

    /// Writes the file (validated first: a calibration that would not load is not written).
    pub fn save(&self, path: &Path) -> Result<(), CalibrationError> {
        self.validate()?;
        let text = self.to_toml()?;
        std::fs::write(path, text).map_err(|source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Every check [`Calibration::load`] makes.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        if self.format != FORMAT {
            return Err(CalibrationError::invalid(
                "format",
                format!("is {:?}, expected {FORMAT:?}", self.format),
            ));
        }
        let (w, h) = (self.image_width, self.image_height);
        if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
            return Err(CalibrationError::invalid(
                "image_width/image_height",
                "must be between 16 and 8192 pixels",
            ));
        }
        self.board.validate("board")?;
        if self.pairs == 0 {
            return Err(CalibrationError::invalid(
                "pairs",
                "must be at least 1 view pair",
            ));
        }
        self.left.validate("left", w, h)?;
        self.right.validate("right", w, h)?;
        validate_rotation("stereo.rotation", &self.stereo.rotation_matrix())?;
        if !self.stereo.translation_m.iter().all(|v| v.is_finite()) {
            return Err(CalibrationError::invalid(
                "stereo.translation_m",
                "must be three finite numbers",
            ));
        }
        let baseline = self.stereo.baseline().0;
        if !(1e-3..=2.0).contains(&baseline) {
            return Err(CalibrationError::invalid(
                "stereo.translation_m",
                format!("a baseline of {baseline} m: must be between 1 mm and 2 m"),
            ));
        }
        validate_rms("stereo.rms_px", self.stereo.rms_px)?;
        self.validate_rectification()?;
        if let Some(table) = &self.table {
            self.validate_table(table)?;
        }
        Ok(())
    }

    /// The rectification must be the pair's: both eyes turned parallel, the baseline
    /// along the rectified x axis, the rectified pinhole a real one. Stereo ranges in it.
    fn validate_rectification(&self) -> Result<(), CalibrationError> {
        let r1 = matrix_from_rows(&self.left.rectification);
        let r2 = matrix_from_rows(&self.right.rectification);
        let off = (r2 * self.stereo.rotation_matrix() * r1.transpose() - Matrix3::identity())
            .abs()
            .max();
        if off > RECTIFICATION_TOLERANCE {
            return Err(CalibrationError::invalid(
                "left.rectification/right.rectification",
                format!(
                    "disagree with stereo.rotation: the rectified eyes are {:.4}° from parallel \
                     (the file was edited or mixed from two calibrations)",
                    (off.min(1.0)).asin().to_degrees()
                ),
            ));
        }
        let baseline = r2 * self.stereo.translation();
        let across = baseline.y.abs().max(baseline.z.abs()) / baseline.norm();
        if baseline.x >= 0.0 || across > RECTIFICATION_TOLERANCE {
            return Err(CalibrationError::invalid(
                "right.rectification",
                format!(
                    "does not put the baseline on the rectified x axis with the right eye on \
                     the right (R2·T = {:?})",
                    baseline.as_slice()
                ),
            ));
        }
        let p = &self.left.projection;
        let f = p[0][0];
        if !(f.is_finite() && f > 0.0 && (p[1][1] - f).abs() <= 1e-9 * f) {
            return Err(CalibrationError::invalid(
                "left.projection",
                format!(
                    "the rectified focal lengths must be one positive number, found {} and {}",
                    p[0][0], p[1][1]
                ),
            ));
        }
        Ok(())
    }

    /// The rig this calibration describes, for a `[rig]` of the same image size: the
    /// head frame is the pair's rectified frame, with the middle eye halfway between the
    /// eyes; it sits on the table where `[table]` says, or (no table pose) where
    /// `[rig]` puts the ideal head. `file` names the calibration in `/v1/health`.
    pub fn rig(&self, config: &RigConfig, file: &str) -> Result<Rig, CalibrationError> {
        self.check_size(config.width, config.height, "rig.width x rig.height")?;
        let ideal = Rig::from_config(config)?;
        Ok(self.rig_at(
            ideal.head_to_table_isometry(),
            RigOrigin::Calibrated {
                file: file.to_string(),
                rms_px: self.stereo.rms_px,
            },
        ))
    }

    /// The rig of a live calibration in place of `current` (the rig the pipeline
    /// ranges with now, of the same image size). Without a table pose the calibrated
    /// left eye is put where `current` has its left eye, looking where it looks; the
    /// head (the rectified frame, turned from the left eye by the rectification, half
    /// the eyes' relative turn) follows from it. Putting the rectified head where
    /// `current`'s head was instead turned every eye by that rotation, a few tenths of
    /// a degree: 12 mm at the edge of the table.
    pub fn rig_replacing(&self, current: &Rig, origin: RigOrigin) -> Result<Rig, CalibrationError> {
        let size = &current.intrinsics;
        self.check_size(size.width, size.height, "the running rig")?;
        let current_left_to_head = current
            .eye_lens(CameraId::Left)
            .map(|eye| eye.to_head)
            .unwrap_or_else(Rotation3::identity);
        let left_eye_to_table = Isometry3::from_parts(
            Translation3::from(current.eye_position(CameraId::Left).to_na().coords),
            current.head_to_table_isometry().rotation
                * UnitQuaternion::from_rotation_matrix(&current_left_to_head),
        );
        let rectification =
            Rotation3::from_matrix_unchecked(matrix_from_rows(&self.left.rectification));
        let left_eye_to_head = Isometry3::from_parts(
            Translation3::new(-self.stereo.baseline().0 / 2.0, 0.0, 0.0),
            UnitQuaternion::from_rotation_matrix(&rectification),
        );
        Ok(self.rig_at(left_eye_to_table * left_eye_to_head.inverse(), origin))
    }

    fn check_size(&self, width: u32, height: u32, what: &str) -> Result<(), CalibrationError> {
        if (self.image_width, self.image_height) != (width, height) {
            return Err(CalibrationError::invalid(
                "image_width/image_height",
                format!(
                    "the calibration is of {}x{} images, but {what} is {width}x{height}",
                    self.image_width, self.image_height
                ),
            ));
        }
        Ok(())
    }

    /// The rig with the head at `head_to_table` unless `[table]` places it.
    fn rig_at(&self, untabled_head_to_table: Isometry3<f64>, origin: RigOrigin) -> Rig {
        let r1 = matrix_from_rows(&self.left.rectification);
        let r2 = matrix_from_rows(&self.right.rectification);
        let head_to_table = match &self.table {
            Some(t) => {
                // Rectified → left eye → table.
                let rotation = matrix_from_rows(&t.left_eye_rotation) * r1.transpose();
                Isometry3::from_parts(
                    Translation3::from(Vector3::from(t.head_position)),
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                        rotation,
                    )),
                )
            }
            None => untabled_head_to_table,
        };
        let p = &self.left.projection;
        let rectified = Intrinsics {
            width: self.image_width,
            height: self.image_height,
            focal_px: p[0][0],
            cx: p[0][2],
            cy: p[1][2],
        };
        let eye = |e: &EyeCalibration, to_rectified: &Matrix3<f64>| EyeLens {
            lens: Lens {
                fx: e.fx,
                fy: e.fy,
                cx: e.cx,
                cy: e.cy,
                distortion: PlumbBob::from_coefficients(e.distortion),
            },
            to_head: Rotation3::from_matrix_unchecked(*to_rectified),
        };
        Rig::with_lenses(
            rectified,
            self.stereo.baseline(),
            head_to_table,
            [eye(&self.left, &r1), eye(&self.right, &r2)],
            origin,
        )
    }

    /// Writes the calibration file `out` and each eye's ROS `camera_info` beside it
    /// (see [`camera_info_path`]): what `ripley calibrate` writes. Returns the files.
    pub fn write_files(&self, out: &Path) -> Result<Vec<std::path::PathBuf>, CalibrationError> {
        self.save(out)?;
        let mut files = vec![out.to_path_buf()];
        for eye in CameraId::BOTH {
            let path = camera_info_path(out, eye);
            std::fs::write(&path, self.camera_info_yaml(eye)).map_err(|source| {
                CalibrationError::Io {
                    path: path.display().to_string(),
                    source,
                }
            })?;
            files.push(path);
        }
        Ok(files)
    }

    /// The line `ripley calibrate` ends with: `calibration pairs=N rms_px=R fx=FX
    /// fy=FY baseline=B` (the left eye's focal lengths, B in millimetres).
    pub fn summary_line(&self) -> String {
        format!(
            "calibration pairs={} rms_px={:.4} fx={:.3} fy={:.3} baseline={:.3}",
            self.pairs,
            self.stereo.rms_px,
            self.left.fx,
            self.left.fy,
            self.stereo.baseline().0 * 1000.0
        )
    }

    fn validate_table(&self, t: &TablePose) -> Result<(), CalibrationError> {
        let rotation = matrix_from_rows(&t.left_eye_rotation);
        validate_rotation("table.left_eye_rotation", &rotation)?;
        for (key, p) in [
            ("table.left_eye_position_m", &t.left_eye_position_m),
            ("table.head_position", &t.head_position),
            ("table.look_at", &t.look_at),
        ] {
            if !p.iter().all(|v| v.is_finite() && v.abs() <= MAX_REACH_M) {
                return Err(CalibrationError::invalid(
                    key,
                    "must be finite, within 100 m of the table centre",
                ));
            }
        }
        if !t.board_origin_m.iter().all(|v| v.is_finite()) {
            return Err(CalibrationError::invalid(
                "table.board_origin_m",
                "must be two finite numbers",
            ));
        }
        let expected = table::head_position(
            &rotation,
            &Vector3::from(t.left_eye_position_m),
            &self.stereo,
        );
        if (expected - Vector3::from(t.head_position)).norm() > HEAD_CONSISTENCY_M {
            return Err(CalibrationError::invalid(
                "table.head_position",
                "disagrees with table.left_eye_* and [stereo]: it must lie halfway between \
                 the eyes' centres (the file was edited or mixed from two calibrations)",
            ));
        }
        if t.look_at[2].abs() > HEAD_CONSISTENCY_M {
            return Err(CalibrationError::invalid(
                "table.look_at",
                "must lie on the table (z = 0)",
            ));
        }
        if t.views == 0 {
            return Err(CalibrationError::invalid(
                "table.views",
                "must be at least 1",
            ));
        }
        validate_rms("table.rms_px", t.rms_px)?;
        if !(t.spread_m.is_finite()
            && t.spread_m >= 0.0
            && t.spread_deg.is_finite()
            && t.spread_deg >= 0.0)
        {
            return Err(CalibrationError::invalid(
                "table.spread_m/spread_deg",
                "must be finite and not negative",
            ));
        }
        Ok(())
    }

    /// One eye as a ROS `camera_info` YAML (what `camera_calibration_parsers` reads and
    /// `camera_calibration` writes).
    pub fn camera_info_yaml(&self, camera: CameraId) -> String {
        let eye = self.eye(camera);
        let k = eye.camera_matrix();
        let mut k_rows = Vec::with_capacity(9);
        for r in 0..3 {
            for c in 0..3 {
                k_rows.push(k[(r, c)]);
            }
        }
        let rect: Vec<f64> = eye.rectification.iter().flatten().copied().collect();
        let proj: Vec<f64> = eye.projection.iter().flatten().copied().collect();
        format!(
            "image_width: {w}\nimage_height: {h}\ncamera_name: {name}\n\
             camera_matrix:\n{k}\
             distortion_model: plumb_bob\n\
             distortion_coefficients:\n{d}\
             rectification_matrix:\n{r}\
             projection_matrix:\n{p}",
            w = self.image_width,
            h = self.image_height,
            name = camera.as_str(),
            k = yaml_matrix(3, 3, &k_rows),
            d = yaml_matrix(1, 5, &eye.distortion),
            r = yaml_matrix(3, 3, &rect),
            p = yaml_matrix(3, 4, &proj),
        )
    }
}

/// The rig `[rig]` describes: the ideal one, or the one its `calibration` file
/// describes (loaded and checked here, so a bad file stops the start naming the problem).
pub fn configured_rig(config: &RigConfig) -> Result<Rig, CalibrationError> {
    match &config.calibration {
        None => Ok(Rig::from_config(config)?),
        Some(path) => {
            let file = path.display().to_string();
            let in_file = |e: CalibrationError| match e {
                CalibrationError::Invalid { key, problem } if !key.starts_with(&file) => {
                    CalibrationError::Invalid {
                        key: format!("{file}: {key}"),
                        problem,
                    }
                }
                other => other,
            };
            Calibration::load(path)?.rig(config, &file).map_err(in_file)
        }
    }
}

/// Where an eye's ROS `camera_info` goes beside the calibration file `out`:
/// `<stem>.left.yaml` / `<stem>.right.yaml`.
pub fn camera_info_path(out: &Path, eye: CameraId) -> std::path::PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calibration".into());
    out.with_file_name(format!("{stem}.{}.yaml", eye.as_str()))
}

/// The file extensions read as board views.
pub const VIEW_EXTENSIONS: [&str; 8] = ["png", "jpg", "jpeg", "bmp", "pgm", "ppm", "tif", "tiff"];

/// One view pair's files, named by what the two file stems share.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewFiles {
    pub name: String,
    pub left: std::path::PathBuf,
    pub right: std::path::PathBuf,
}

/// The name a view file pairs by: its stem without the words "left" / "right" (any
/// case), so `left07.jpg` pairs with `right07.jpg` and `07.png` with `07.png`.
fn pairing_key(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    stem.replace("left", "").replace("right", "")
}

/// Pairs the left folder's view files with the right folder's by name (see
/// [`pairing_key`]), sorted by name. A file without a partner, or two files one name
/// pairs, is an error naming them.
pub fn pair_view_files(
    left: &[std::path::PathBuf],
    right: &[std::path::PathBuf],
) -> Result<Vec<ViewFiles>, CalibrationError> {
    let index = |files: &[std::path::PathBuf], eye: &str| {
        let mut by_key = std::collections::BTreeMap::new();
        for f in files {
            if let Some(previous) = by_key.insert(pairing_key(f), f.clone()) {
                return Err(CalibrationError::Failed(format!(
                    "{} and {} in the {eye} folder pair under one name: rename one",
                    previous.display(),
                    f.display()
                )));
            }
        }
        Ok(by_key)
    };
    let left = index(left, "left")?;
    let mut right = index(right, "right")?;
    let mut pairs = Vec::with_capacity(left.len());
    for (key, left_file) in left {
        let Some(right_file) = right.remove(&key) else {
            return Err(CalibrationError::Failed(format!(
                "{} has no partner in the right folder (pairs are named alike, \
                 e.g. left07.jpg and right07.jpg)",
                left_file.display()
            )));
        };
        let name = format!(
            "{}|{}",
            left_file.file_name().unwrap_or_default().to_string_lossy(),
            right_file.file_name().unwrap_or_default().to_string_lossy()
        );
        pairs.push(ViewFiles {
            name,
            left: left_file,
            right: right_file,
        });
    }
    if let Some(orphan) = right.values().next() {
        return Err(CalibrationError::Failed(format!(
            "{} has no partner in the left folder (pairs are named alike, \
             e.g. left07.jpg and right07.jpg)",
            orphan.display()
        )));
    }
    Ok(pairs)
}

/// A matrix in `camera_calibration_parsers`' layout (rows, cols, data).
fn yaml_matrix(rows: usize, cols: usize, data: &[f64]) -> String {
    let numbers: Vec<String> = data.iter().map(|v| format!("{v:?}")).collect();
    format!(
        "  rows: {rows}\n  cols: {cols}\n  data: [{}]\n",
        numbers.join(", ")
    )
}

pub(crate) fn matrix_from_rows(rows: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

pub(crate) fn rows_from_matrix(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

fn validate_rotation(key: &str, m: &Matrix3<f64>) -> Result<(), CalibrationError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(CalibrationError::invalid(
            key,
            "must be nine finite numbers",
        ));
    }
    let off = (m.transpose() * m - Matrix3::identity()).abs().max();
    if off > ROTATION_TOLERANCE || m.determinant() <= 0.0 {
        return Err(CalibrationError::invalid(
            key,
            format!(
                "is not a rotation (|RᵀR − I| = {off:.2e}, det = {:.6})",
                m.determinant()
            ),
        ));
    }
    Ok(())
}

fn validate_rms(key: &str, rms: f64) -> Result<(), CalibrationError> {
    if !(rms.is_finite() && rms >= 0.0) {
        return Err(CalibrationError::invalid(
            key,
            "must be a finite, non-negative number of pixels",
        ));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::units::{HeadPoint, PixelPoint, TablePoint};

    const BOARD: Board = Board {
        columns: 9,
        rows: 6,
        square_m: 0.025,
    };

    /// A real pair on the default rig's 720×480 images: unequal focal lengths, barrel
    /// distortion, the right eye turned 0.6° about y and 0.3° about x from the left and
    /// 0.12 m to its right. No table pose: the head sits where `[rig]` puts it.
    pub(crate) fn distorted() -> Calibration {
        let rotation = Rotation3::from_euler_angles(0.3f64.to_radians(), 0.6f64.to_radians(), 0.0);
        let measured = MeasuredPair {
            image_width: 720,
            image_height: 480,
            board: BOARD,
            pairs: 12,
            left: MeasuredEye {
                fx: 468.0,
                fy: 472.5,
                cx: 362.0,
                cy: 236.0,
                distortion: [-0.12, 0.03, 0.0008, -0.0005, 0.0],
            },
            right: MeasuredEye {
                fx: 474.0,
                fy: 477.0,
                cx: 355.0,
                cy: 243.0,
                distortion: [-0.10, 0.02, -0.0004, 0.0006, 0.0],
            },
            rotation,
            translation_m: -(rotation * Vector3::new(0.12, 0.0, 0.0)),
            rms_px: 0.1,
        };
        Calibration::rectified(&measured, 470.0)
    }

    /// An ideal side-by-side pair 60 mm apart, both eyes alike.
    pub(crate) fn ideal() -> Calibration {
        Calibration::rectified(&ideal_pair(), 500.0)
    }

    fn ideal_pair() -> MeasuredPair {
        let eye = MeasuredEye::pinhole(500.0, 319.5, 239.5);
        MeasuredPair {
            image_width: 640,
            image_height: 480,
            board: BOARD,
            pairs: 10,
            left: eye,
            right: eye,
            rotation: Rotation3::identity(),
            translation_m: Vector3::new(-0.06, 0.0, 0.0),
            rms_px: 0.1,
        }
    }

    #[test]
    fn a_pair_off_the_left_eyes_x_axis_is_rectified_onto_one_row() {
        let rotation = Rotation3::from_euler_angles(0.0, 2f64.to_radians(), 0.0);
        let right_eye_in_left = Vector3::new(0.10, 0.004, -0.006);
        let measured = MeasuredPair {
            translation_m: -(rotation * right_eye_in_left),
            rotation,
            ..ideal_pair()
        };
        let c = Calibration::rectified(&measured, 480.0);
        c.validate().unwrap();
        let r1 = matrix_from_rows(&c.left.rectification);
        let rectified_baseline = r1 * right_eye_in_left;
        assert!((rectified_baseline.x - right_eye_in_left.norm()).abs() < 1e-12);
        assert!(rectified_baseline.y.abs() < 1e-12 && rectified_baseline.z.abs() < 1e-12);
        assert!((c.right.projection[0][3] + 480.0 * right_eye_in_left.norm()).abs() < 1e-9);
    }

    #[test]
    fn a_live_calibration_keeps_the_running_rigs_left_eye_and_its_gaze() {
        let current = Rig::from_config(&RigConfig::default()).unwrap();
        let origin = RigOrigin::Live {
            at: "2026-12-24T00:00:00Z".into(),
            pairs: 12,
            rms_px: 0.1,
            file: "live-calibration.toml".into(),
        };
        let c = distorted();
        let rig = c.rig_replacing(&current, origin).unwrap();
        let (was, now) = (
            current.eye_position(CameraId::Left),
            rig.eye_position(CameraId::Left),
        );
        assert!(was.distance(now).0 < 1e-9, "{was:?} → {now:?}");
        // The ray through each left eye's principal point (where the lens bends
        // nothing) is its optical axis: the same one.
        let k = &current.intrinsics;
        let (_, axis_was) = current.pixel_ray(CameraId::Left, PixelPoint::new(k.cx, k.cy));
        let (_, axis_now) = rig.pixel_ray(CameraId::Left, PixelPoint::new(c.left.cx, c.left.cy));
        assert!(
            axis_was.normalize().angle(&axis_now.normalize()) < 1e-9,
            "{axis_was:?} → {axis_now:?}"
        );
        let right = rig.eye_position(CameraId::Right);
        assert!((right.distance(now).0 - 0.12).abs() < 1e-9);
    }

    #[test]
    fn a_calibrated_rig_projects_through_its_lenses_and_rectifies_onto_one_row() {
        let c = distorted();
        c.validate().unwrap();
        let rig = c.rig(&RigConfig::default(), "stereo.toml").unwrap();
        assert_eq!(
            rig.origin().to_string(),
            "calibrated: stereo.toml, rms 0.100 px"
        );
        assert!((rig.baseline.0 - 0.12).abs() < 1e-12);
        let mut bent: f64 = 0.0;
        for p in [
            TablePoint::new(-0.2, -0.1, 0.0),
            TablePoint::new(0.22, 0.2, 0.15),
            TablePoint::new(0.0, 0.05, 0.3),
        ] {
            let head = rig.table_to_head(p);
            let mut rows = Vec::new();
            for camera in CameraId::BOTH {
                let image = rig.project(camera, p).unwrap();
                assert!(rig.intrinsics.contains(image), "{camera} {image:?}");
                // The image point is the lens's: undistorting and turning it gives the
                // rectified pinhole's projection.
                let rectified = rig.rectify(camera, image).unwrap();
                let expected = rig.project_rectified(camera, head).unwrap();
                assert!(
                    rectified.distance(expected) < 1e-8,
                    "{rectified:?} {expected:?}"
                );
                rows.push(rectified.y);
                // The image pixel's ray passes through the point.
                let (o, d) = rig.pixel_ray(camera, image);
                let along = (p.to_na() - o.to_na()).dot(&d);
                assert!((o.to_na() + d * along - p.to_na()).norm() < 1e-9);
                bent = bent.max(image.distance(rectified));
            }
            assert!((rows[0] - rows[1]).abs() < 1e-8, "rows {rows:?}");
        }
        // The lens bends: the images are not the rectified view.
        assert!(bent > 3.0, "{bent}");
        // The head frame is the rectified frame: a point straight ahead of the middle eye
        // is on the rectified principal row in both eyes.
        let ahead = HeadPoint::new(0.0, 0.0, 0.8);
        let l = rig.project_rectified(CameraId::Left, ahead).unwrap();
        assert!((l.y - 239.5).abs() < 1e-12 && (l.x - (359.5 + 470.0 * 0.06 / 0.8)).abs() < 1e-9);
    }

    #[test]
    fn a_table_pose_places_the_rectified_head_on_the_table() {
        let mut c = distorted();
        // The left eye (= rectified frame) 6 cm left of the middle eye of `[rig]`'s
        // default head, turned like it.
        let ideal = Rig::from_config(&RigConfig::default()).unwrap();
        let head = ideal.head_to_table_isometry();
        let rotation = *head.rotation.to_rotation_matrix().matrix();
        let left = head * nalgebra::Point3::new(-0.06, 0.0, 0.0);
        c.table = Some(TablePose {
            left_eye_rotation: rows_from_matrix(&rotation),
            left_eye_position_m: left.coords.into(),
            head_position: table::head_position(&rotation, &left.coords, &c.stereo).into(),
            look_at: [0.0, 0.1, 0.0],
            board_origin_m: [0.0, 0.0],
            views: 3,
            rms_px: 0.1,
            spread_m: 0.0,
            spread_deg: 0.0,
        });
        c.validate().unwrap();
        let rig = c.rig(&RigConfig::default(), "f").unwrap();
        let eye = rig.eye_position(CameraId::Left);
        assert!(eye.distance(TablePoint::from_na(left)).0 < 1e-12);
        let (ideal_right, right) = (
            ideal.eye_position(CameraId::Right),
            rig.eye_position(CameraId::Right),
        );
        // The right eye sits where R and T put it: 0.12 m along the left eye's x.
        assert!(
            ideal_right.distance(right).0 < 1e-9,
            "{ideal_right:?} {right:?}"
        );
    }

    #[test]
    fn a_calibration_that_cannot_be_the_pairs_is_refused_naming_the_key() {
        let good = distorted();
        let mut turned = good.clone();
        turned.stereo.rotation = rows_from_matrix(&Matrix3::identity());
        let e = turned.validate().unwrap_err().to_string();
        assert!(e.contains("left.rectification/right.rectification"), "{e}");
        assert!(e.contains("from parallel"), "{e}");
        let mut vertical = good.clone();
        vertical.stereo.translation_m = [0.0, -0.12, 0.0];
        vertical.stereo.rotation = rows_from_matrix(&Matrix3::identity());
        vertical.right.rectification = rows_from_matrix(&Matrix3::identity());
        let e = vertical.validate().unwrap_err().to_string();
        assert!(e.contains("right.rectification"), "{e}");
        assert!(e.contains("baseline"), "{e}");
        let mut skewed = good.clone();
        skewed.left.projection[1][1] = 480.0;
        let e = skewed.validate().unwrap_err().to_string();
        assert!(e.contains("left.projection"), "{e}");
        let small = RigConfig {
            width: 640,
            ..RigConfig::default()
        };
        let e = good.rig(&small, "f").unwrap_err().to_string();
        assert!(e.contains("720x480") && e.contains("640x480"), "{e}");
    }

    #[test]
    fn the_configured_rig_is_ideal_without_a_file_and_names_a_bad_one() {
        let ideal = configured_rig(&RigConfig::default()).unwrap();
        assert_eq!(ideal.origin().to_string(), "ideal rig from [rig]");
        assert!(ideal.eye_lens(CameraId::Left).is_none());
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.toml");
        let config = |path: &Path| RigConfig {
            calibration: Some(path.to_path_buf()),
            ..RigConfig::default()
        };
        let e = configured_rig(&config(&missing)).unwrap_err().to_string();
        assert!(e.contains("none.toml"), "{e}");
        let file = dir.path().join("stereo.toml");
        let mut bad = distorted();
        bad.left.fy = f64::NAN;
        std::fs::write(&file, toml::to_string(&bad).unwrap().replace("nan", "-1.0")).unwrap();
        let e = configured_rig(&config(&file)).unwrap_err().to_string();
        assert!(e.contains("stereo.toml") && e.contains("left.fy"), "{e}");
        distorted().save(&file).unwrap();
        let rig = configured_rig(&config(&file)).unwrap();
        assert!(
            rig.origin().to_string().starts_with("calibrated: "),
            "{:?}",
            rig.origin()
        );
        assert!(rig.eye_lens(CameraId::Right).is_some());
    }

    #[test]
    fn a_written_file_loads_back_equal() {
        let c = ideal();
        let text = c.to_toml().unwrap();
        assert!(text.starts_with("# ripley stereo calibration"));
        assert_eq!(Calibration::from_toml(&text).unwrap(), c);
    }

    #[test]
    fn board_specs_parse_and_bad_ones_are_named() {
        let b = Board::parse("9x6", Meters(0.025)).unwrap();
        assert_eq!((b.columns, b.rows), (9, 6));
        assert_eq!(b.object_points().len(), 54);
        assert_eq!(b.object_points()[9], Vector3::new(0.0, 0.025, 0.0));
        for bad in ["9", "9x", "ax6", "1x6", "9x6x2"] {
            let e = Board::parse(bad, Meters(0.025)).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn a_corrupt_file_is_refused_naming_the_key() {
        let good = ideal().to_toml().unwrap();
        let cases = [
            (good.replace("fx = 500.0", "fx = -500.0"), "left.fx"),
            (
                good.replacen("[1.0, 0.0, 0.0]", "[1.0, 0.5, 0.0]", 1),
                "rectification",
            ),
            (
                good.replace(
                    "translation_m = [-0.06, 0.0, 0.0]",
                    "translation_m = [0.0, 0.0, 0.0]",
                ),
                "stereo.translation_m",
            ),
            (good.replace(FORMAT, "something-else"), "format"),
            (good.replace("cx = 319.5", "cx = 9999.0"), "left.cx"),
        ];
        for (text, key) in cases {
            assert_ne!(text, good, "the corruption for {key} must change the file");
            let e = Calibration::from_toml(&text).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
        let truncated = &good[..good.len() / 2];
        let e = Calibration::from_toml(truncated).unwrap_err();
        assert!(matches!(e, CalibrationError::Parse { .. }), "{e}");
    }

    #[test]
    fn view_files_pair_by_name_and_orphans_are_named() {
        let p = |s: &str| std::path::PathBuf::from(s);
        let pairs = pair_view_files(
            &[p("l/left02.jpg"), p("l/left01.jpg")],
            &[p("r/right01.jpg"), p("r/right02.jpg")],
        )
        .unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!(pairs[0].name, "left01.jpg|right01.jpg");
        assert_eq!(pairs[1].right, p("r/right02.jpg"));
        let e = pair_view_files(
            &[p("l/left01.jpg")],
            &[p("r/right01.jpg"), p("r/right03.jpg")],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("right03.jpg"), "{e}");
    }

    #[test]
    fn camera_info_has_the_keys_ros_reads() {
        let yaml = ideal().camera_info_yaml(CameraId::Right);
        for key in [
            "image_width: 640",
            "image_height: 480",
            "camera_name: right",
            "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0]",
            "distortion_model: plumb_bob",
            "distortion_coefficients:\n  rows: 1\n  cols: 5",
            "rectification_matrix:\n  rows: 3",
            "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [500.0, 0.0, 319.5, -30.0,",
        ] {
            assert!(yaml.contains(key), "{key} missing in\n{yaml}");
        }
    }
}

//! The calibration numerics, by OpenCV (feature `opencv`): the same calls, flags and
//! criteria as OpenCV's `stereo_calib` sample and ROS's `camera_calibration` —
//! `findChessboardCorners`, `cornerSubPix` (in ROS's window, at most the sample's
//! 11×11), `calibrateCamera` per eye
//! (k1, k2, p1, p2, k3), `stereoCalibrate` with those intrinsics fixed,
//! `stereoRectify`; for the table, `solvePnP` per eye and view.
//!
//! Views come in decoded (8-bit grey `Mat`s); reading files is the caller's business.

use super::table::{TableFit, board_to_table, mean_pose};
use super::{
    Board, Calibration, CalibrationError, EyeCalibration, FORMAT, StereoExtrinsics, TablePose,
    matrix_from_rows, rows_from_matrix,
};
use crate::frame::CameraId;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::calib3d;
use opencv::core::{
    self, Mat, MatTrait, MatTraitConst, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type,
    Vector,
};
use opencv::imgproc;

/// A view is an outlier when its stereo reprojection RMS exceeds this many times the
/// median view's...
const OUTLIER_MEDIAN_FACTOR: f64 = 3.0;
/// ...and this many pixels. Corners are found to a few tenths of a pixel, yet a good
/// view at the image's edge, where distortion is strongest, reaches 1.2 px on OpenCV's
/// sample pairs (and OpenCV keeps it); two pixels off means a wrong corner, a board
/// that moved between the two exposures, or motion blur.
const OUTLIER_FLOOR_PX: f64 = 2.0;
/// Fewer kept pairs than this do not pin down five distortion coefficients.
pub const MIN_PAIRS: usize = 3;

impl From<opencv::Error> for CalibrationError {
    fn from(e: opencv::Error) -> Self {
        CalibrationError::OpenCv(e.to_string())
    }
}

/// One view pair: 8-bit grey images, and the name reports use.
pub struct ViewPair {
    pub name: String,
    pub left: Mat,
    pub right: Mat,
}

/// Why a view pair was left out.
#[derive(Clone, Debug, PartialEq)]
pub enum Rejection {
    CornersNotFound {
        view: String,
        eye: CameraId,
    },
    SizeMismatch {
        view: String,
        eye: CameraId,
        width: i32,
        height: i32,
    },
    Outlier {
        view: String,
        rms_px: f64,
        limit_px: f64,
    },
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::CornersNotFound { view, eye } => {
                write!(
                    f,
                    "rejected {view}: the board's corners were not found in the {eye} image"
                )
            }
            Rejection::SizeMismatch {
                view,
                eye,
                width,
                height,
            } => write!(
                f,
                "rejected {view}: the {eye} image is {width}×{height}, unlike the first view's"
            ),
            Rejection::Outlier {
                view,
                rms_px,
                limit_px,
            } => write!(
                f,
                "rejected {view}: reprojection RMS {rms_px:.3} px is an outlier (limit {limit_px:.3} px)"
            ),
        }
    }
}

/// A kept view's reprojection RMS in each eye through the stereo calibration, pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewError {
    pub view: String,
    pub left_px: f64,
    pub right_px: f64,
}

impl ViewError {
    /// Both eyes together.
    pub fn rms_px(&self) -> f64 {
        ((self.left_px.powi(2) + self.right_px.powi(2)) / 2.0).sqrt()
    }
}

/// What `calibrate_stereo` found.
pub struct StereoReport {
    pub calibration: Calibration,
    pub views: Vec<ViewError>,
    pub rejected: Vec<Rejection>,
}

/// A view's corners in both eyes, sub-pixel, in OpenCV's order (row by row).
#[derive(Clone, Debug)]
pub struct Detected {
    pub name: String,
    pub left: Vector<Point2f>,
    pub right: Vector<Point2f>,
}

/// The corners as pixel points.
pub fn pixel_points(corners: &Vector<Point2f>) -> Vec<crate::units::PixelPoint> {
    corners
        .iter()
        .map(|p| crate::units::PixelPoint::new(f64::from(p.x), f64::from(p.y)))
        .collect()
}

fn pattern_size(board: &Board) -> Size {
    Size::new(board.columns as i32, board.rows as i32)
}

/// How hard the corner finder looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// Every image is searched in full (views chosen to show the board).
    Thorough,
    /// A quick look for a board first (OpenCV's `CALIB_CB_FAST_CHECK`), as ROS's live
    /// calibrator does: most live frames show none, and the full search of such a
    /// frame costs a camera period or more.
    FastCheck,
}

/// The half-width of `cornerSubPix`'s search window of OpenCV's `stereo_calib` sample,
/// pixels (an 11 × 11 half-window: 23 × 23 pixels)...
const MAX_REFINEMENT_HALF_WINDOW: i32 = 11;
/// ...and the smallest one refined with.
const MIN_REFINEMENT_HALF_WINDOW: i32 = 2;

/// The half-width of the window the corners are refined in: half the shortest distance
/// between neighbouring corners (ROS's `camera_calibration`, `_get_corners`), at most
/// the sample's 11. A window wider than a square reaches the neighbouring corners, and
/// their edges pull the refined corner off by pixels: boards 15 px a square, far from
/// the eyes or at the image's corners, came out up to 10 px off with 11 (rms 2–5 px a
/// view), in rendered files and the live scene alike; with half the spacing, 0.1 px.
fn refinement_half_window(corners: &[crate::units::PixelPoint], board: &Board) -> i32 {
    let columns = board.columns as usize;
    let along_rows = corners
        .iter()
        .enumerate()
        .filter(|(i, _)| (i + 1) % columns != 0)
        .filter_map(|(i, p)| corners.get(i + 1).map(|q| p.distance(*q)));
    let down_columns = corners
        .iter()
        .zip(corners.iter().skip(columns))
        .map(|(p, q)| p.distance(*q));
    let spacing = along_rows.chain(down_columns).fold(f64::INFINITY, f64::min);
    if !spacing.is_finite() {
        return MAX_REFINEMENT_HALF_WINDOW;
    }
    ((spacing / 2.0).ceil() as i32).clamp(MIN_REFINEMENT_HALF_WINDOW, MAX_REFINEMENT_HALF_WINDOW)
}

/// The board's inner corners to sub-pixel accuracy, in OpenCV's order; `None` when the
/// whole board is not found.
pub fn find_corners(
    image: &Mat,
    board: &Board,
    search: Search,
) -> Result<Option<Vector<Point2f>>, CalibrationError> {
    let mut corners = Vector::<Point2f>::new();
    let fast = match search {
        Search::Thorough => 0,
        Search::FastCheck => calib3d::CALIB_CB_FAST_CHECK,
    };
    let found = calib3d::find_chessboard_corners(
        image,
        pattern_size(board),
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE | fast,
    )?;
    if !found || corners.len() != board.corner_count() {
        return Ok(None);
    }
    let half_window = refinement_half_window(&pixel_points(&corners), board);
    imgproc::corner_sub_pix(
        image,
        &mut corners,
        Size::new(half_window, half_window),
        Size::new(-1, -1),
        TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            30,
            0.01,
        )?,
    )?;
    Ok(Some(corners))
}

/// What a corner search that does not wait past its deadline gave.
#[derive(Debug)]
pub enum Bounded {
    Found(Vector<Point2f>),
    NoBoard,
    /// Still searching at the deadline, or not started because earlier searches still
    /// run: no answer for this image.
    GaveUp,
}

/// OpenCV's corner search with a deadline, for live frames. A board partly out of
/// view passes the fast check and then keeps the full search busy for about a second
/// (4.7 s seen under load) trying groupings of its squares, where a whole board is
/// found in 2–3 ms and an empty frame rejected in 6 ms. OpenCV cannot be interrupted,
/// so a search past its deadline is left to finish on its own thread and its answer
/// dropped; the caller goes on with later frames meanwhile.
pub struct BoundedSearch {
    deadline: std::time::Duration,
    running: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl BoundedSearch {
    /// Searches, counting those left behind, that may run at once: beyond it a frame
    /// gets no search, so a board held partly out of view cannot take every core.
    pub const MAX_RUNNING: usize = 2;

    pub fn new(deadline: std::time::Duration) -> Self {
        Self {
            deadline,
            running: std::sync::Arc::default(),
        }
    }

    pub fn deadline(&self) -> std::time::Duration {
        self.deadline
    }

    /// Searches running now, those given up on included.
    pub fn running(&self) -> usize {
        self.running.load(std::sync::atomic::Ordering::Acquire)
    }

    /// Searches `image` for `board` (`Search::FastCheck`), waiting at most the deadline.
    pub fn find(&self, image: Mat, board: &Board) -> Result<Bounded, CalibrationError> {
        use std::sync::atomic::Ordering;
        let started = self
            .running
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < Self::MAX_RUNNING).then_some(n + 1)
            });
        if started.is_err() {
            return Ok(Bounded::GaveUp);
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let running = std::sync::Arc::clone(&self.running);
        let board = *board;
        let spawned = std::thread::Builder::new()
            .name("corner-search".into())
            .spawn(move || {
                let found = find_corners(&image, &board, Search::FastCheck);
                running.fetch_sub(1, Ordering::AcqRel);
                // The receiver is gone when the caller gave up: nobody needs the answer.
                let _ = tx.send(found);
            });
        if let Err(e) = spawned {
            self.running.fetch_sub(1, Ordering::AcqRel);
            return Err(CalibrationError::Failed(format!(
                "cannot start the corner search: {e}"
            )));
        }
        match rx.recv_timeout(self.deadline) {
            Ok(found) => Ok(found?.map_or(Bounded::NoBoard, Bounded::Found)),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Ok(Bounded::GaveUp),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err(CalibrationError::Failed(
                "the corner search stopped without an answer".into(),
            )),
        }
    }
}

/// Detects the board in every pair; the pairs whose corners are not found in either
/// eye, or whose size differs from the first image's, are rejected.
fn detect_all(
    views: &[ViewPair],
    board: &Board,
    rejected: &mut Vec<Rejection>,
) -> Result<(Vec<Detected>, Option<Size>), CalibrationError> {
    let mut size: Option<Size> = None;
    let mut detected = Vec::new();
    'views: for view in views {
        let mut corners = Vec::with_capacity(2);
        for (eye, image) in [(CameraId::Left, &view.left), (CameraId::Right, &view.right)] {
            let this = image.size()?;
            match size {
                Some(s) if s != this => {
                    rejected.push(Rejection::SizeMismatch {
                        view: view.name.clone(),
                        eye,
                        width: this.width,
                        height: this.height,
                    });
                    continue 'views;
                }
                _ => size = Some(this),
            }
            match find_corners(image, board, Search::Thorough)? {
                Some(c) => corners.push(c),
                None => {
                    rejected.push(Rejection::CornersNotFound {
                        view: view.name.clone(),
                        eye,
                    });
                    continue 'views;
                }
            }
        }
        let right = corners.pop().unwrap_or_default();
        let left = corners.pop().unwrap_or_default();
        detected.push(Detected {
            name: view.name.clone(),
            left,
            right,
        });
    }
    Ok((detected, size))
}

fn object_points(board: &Board) -> Vector<Point3f> {
    board
        .object_points()
        .iter()
        .map(|p| Point3f::new(p.x as f32, p.y as f32, p.z as f32))
        .collect()
}

fn mat3_to_na(m: &Mat) -> Result<Matrix3<f64>, CalibrationError> {
    let mut out = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            out[(r, c)] = *m.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    Ok(out)
}

fn na_to_mat3(m: &Matrix3<f64>) -> Result<Mat, CalibrationError> {
    let mut out = Mat::new_rows_cols_with_default(3, 3, core::CV_64F, core::Scalar::all(0.0))?;
    for r in 0..3 {
        for c in 0..3 {
            *out.at_2d_mut::<f64>(r as i32, c as i32)? = m[(r, c)];
        }
    }
    Ok(out)
}

fn vec_to_mat(v: &[f64]) -> Result<Mat, CalibrationError> {
    let mut out =
        Mat::new_rows_cols_with_default(v.len() as i32, 1, core::CV_64F, core::Scalar::all(0.0))?;
    for (i, x) in v.iter().enumerate() {
        *out.at_mut::<f64>(i as i32)? = *x;
    }
    Ok(out)
}

fn mat_values(m: &Mat) -> Result<Vec<f64>, CalibrationError> {
    let n = m.total() as i32;
    (0..n).map(|i| Ok(*m.at::<f64>(i)?)).collect()
}

/// One eye's intrinsics and distortion by `calibrateCamera`, and its RMS.
struct EyeFit {
    camera_matrix: Mat,
    distortion: Mat,
    rms_px: f64,
}

fn calibrate_eye(
    objects: &Vector<Vector<Point3f>>,
    corners: &Vector<Vector<Point2f>>,
    size: Size,
) -> Result<EyeFit, CalibrationError> {
    let mut camera_matrix = Mat::default();
    let mut distortion = Mat::default();
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let (mut sd_in, mut sd_ex, mut per_view) = (Mat::default(), Mat::default(), Mat::default());
    let rms_px = calib3d::calibrate_camera_extended(
        objects,
        corners,
        size,
        &mut camera_matrix,
        &mut distortion,
        &mut rvecs,
        &mut tvecs,
        &mut sd_in,
        &mut sd_ex,
        &mut per_view,
        0,
        TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            30,
            f64::EPSILON,
        )?,
    )?;
    Ok(EyeFit {
        camera_matrix,
        distortion,
        rms_px,
    })
}

/// One full solve on the given detections: both eyes, then the pair.
struct PairFit {
    left: EyeFit,
    right: EyeFit,
    rotation: Mat,
    translation: Mat,
    rms_px: f64,
    per_view: Vec<(f64, f64)>,
}

fn fit_pair(detected: &[Detected], board: &Board, size: Size) -> Result<PairFit, CalibrationError> {
    let board_points = object_points(board);
    let objects: Vector<Vector<Point3f>> = detected.iter().map(|_| board_points.clone()).collect();
    let left_corners: Vector<Vector<Point2f>> = detected.iter().map(|d| d.left.clone()).collect();
    let right_corners: Vector<Vector<Point2f>> = detected.iter().map(|d| d.right.clone()).collect();
    let mut left = calibrate_eye(&objects, &left_corners, size)?;
    let mut right = calibrate_eye(&objects, &right_corners, size)?;
    let (mut rotation, mut translation) = (Mat::default(), Mat::default());
    let (mut essential, mut fundamental, mut per_view) =
        (Mat::default(), Mat::default(), Mat::default());
    let rms_px = calib3d::stereo_calibrate_extended(
        &objects,
        &left_corners,
        &right_corners,
        &mut left.camera_matrix,
        &mut left.distortion,
        &mut right.camera_matrix,
        &mut right.distortion,
        size,
        &mut rotation,
        &mut translation,
        &mut essential,
        &mut fundamental,
        &mut per_view,
        calib3d::CALIB_FIX_INTRINSIC,
        TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            30,
            1e-6,
        )?,
    )?;
    let per_view = (0..detected.len() as i32)
        .map(|i| Ok((*per_view.at_2d::<f64>(i, 0)?, *per_view.at_2d::<f64>(i, 1)?)))
        .collect::<Result<Vec<_>, CalibrationError>>()?;
    Ok(PairFit {
        left,
        right,
        rotation,
        translation,
        rms_px,
        per_view,
    })
}

fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    if n == 0 {
        return 0.0;
    }
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    }
}

fn eye_calibration(
    fit: &EyeFit,
    rectification: &Mat,
    projection: &Mat,
) -> Result<EyeCalibration, CalibrationError> {
    let k = mat3_to_na(&fit.camera_matrix)?;
    let d = mat_values(&fit.distortion)?;
    let mut distortion = [0.0; 5];
    for (slot, v) in distortion.iter_mut().zip(d) {
        *slot = v;
    }
    let mut proj = [[0.0; 4]; 3];
    for (r, row) in proj.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = *projection.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    Ok(EyeCalibration {
        fx: k[(0, 0)],
        fy: k[(1, 1)],
        cx: k[(0, 2)],
        cy: k[(1, 2)],
        distortion,
        rms_px: fit.rms_px,
        rectification: rows_from_matrix(&mat3_to_na(rectification)?),
        projection: proj,
    })
}

/// Calibrates both eyes and the pair from chessboard views. Pairs whose corners are
/// not found are rejected first; then, while some kept view's RMS is an outlier
/// (above [`OUTLIER_MEDIAN_FACTOR`] × the median and [`OUTLIER_FLOOR_PX`]), the worst
/// such view is rejected and everything solved again.
pub fn calibrate_stereo(
    views: &[ViewPair],
    board: &Board,
) -> Result<StereoReport, CalibrationError> {
    let mut rejected = Vec::new();
    let (detected, size) = detect_all(views, board, &mut rejected)?;
    match size {
        Some(size) => calibrate_detected(detected, board, size, rejected, views.len()),
        None => Err(too_few(0, views.len(), &rejected)),
    }
}

fn too_few(kept: usize, offered: usize, rejected: &[Rejection]) -> CalibrationError {
    let reasons: Vec<String> = rejected.iter().map(|r| r.to_string()).collect();
    CalibrationError::Failed(format!(
        "{kept} usable view pair(s) of {offered}, at least {MIN_PAIRS} needed{}{}",
        if reasons.is_empty() { "" } else { ": " },
        reasons.join("; ")
    ))
}

/// The solve of [`calibrate_stereo`] on views whose corners are found already (the
/// live collector's): outliers rejected as there, then the pair rectified. `size` is
/// the images'; `rejected` the views left out before, `offered` how many there were.
pub fn calibrate_detected(
    mut detected: Vec<Detected>,
    board: &Board,
    size: Size,
    mut rejected: Vec<Rejection>,
    offered: usize,
) -> Result<StereoReport, CalibrationError> {
    if detected.len() < MIN_PAIRS {
        return Err(too_few(detected.len(), offered, &rejected));
    }
    let fit = loop {
        let fit = fit_pair(&detected, board, size)?;
        let rms: Vec<f64> = fit
            .per_view
            .iter()
            .map(|(l, r)| ((l * l + r * r) / 2.0).sqrt())
            .collect();
        let limit_px = (OUTLIER_MEDIAN_FACTOR * median(&rms)).max(OUTLIER_FLOOR_PX);
        let worst = rms
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, r)| (i, *r));
        match worst {
            Some((i, rms_px)) if rms_px > limit_px => {
                let view = detected.remove(i);
                rejected.push(Rejection::Outlier {
                    view: view.name,
                    rms_px,
                    limit_px,
                });
                if detected.len() < MIN_PAIRS {
                    return Err(too_few(detected.len(), offered, &rejected));
                }
            }
            _ => break fit,
        }
    };

    let (mut r1, mut r2, mut p1, mut p2, mut q) = (
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
        Mat::default(),
    );
    calib3d::stereo_rectify(
        &fit.left.camera_matrix,
        &fit.left.distortion,
        &fit.right.camera_matrix,
        &fit.right.distortion,
        size,
        &fit.rotation,
        &fit.translation,
        &mut r1,
        &mut r2,
        &mut p1,
        &mut p2,
        &mut q,
        calib3d::CALIB_ZERO_DISPARITY,
        -1.0,
        Size::new(0, 0),
        None,
        None,
    )?;
    let translation = mat_values(&fit.translation)?;
    let calibration = Calibration {
        format: FORMAT.to_string(),
        image_width: size.width as u32,
        image_height: size.height as u32,
        board: *board,
        pairs: detected.len() as u32,
        left: eye_calibration(&fit.left, &r1, &p1)?,
        right: eye_calibration(&fit.right, &r2, &p2)?,
        stereo: StereoExtrinsics {
            rotation: rows_from_matrix(&mat3_to_na(&fit.rotation)?),
            translation_m: [translation[0], translation[1], translation[2]],
            rms_px: fit.rms_px,
        },
        table: None,
    };
    calibration.validate()?;
    let views = detected
        .iter()
        .zip(&fit.per_view)
        .map(|(d, (l, r))| ViewError {
            view: d.name.clone(),
            left_px: *l,
            right_px: *r,
        })
        .collect();
    Ok(StereoReport {
        calibration,
        views,
        rejected,
    })
}

/// What `calibrate_table` found.
pub struct TableReport {
    pub pose: TablePose,
    /// Each kept view's reprojection RMS through the pose written, both eyes, pixels.
    pub views: Vec<(String, f64)>,
    pub rejected: Vec<Rejection>,
}

fn isometry_from(rvec: &Mat, tvec: &Mat) -> Result<Isometry3<f64>, CalibrationError> {
    let r = mat_values(rvec)?;
    let t = mat_values(tvec)?;
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
    ))
}

/// Puts the corners in the order the table frame assumes: the origin corner nearest
/// the top of the image (the table's far side). A board's corner list read from its
/// other end is the same board turned half round, so reversing it is enough.
fn origin_at_top(corners: &Vector<Point2f>) -> Vector<Point2f> {
    let first = corners.get(0).map(|p| p.y).unwrap_or_default();
    let last = corners
        .get(corners.len().saturating_sub(1))
        .map(|p| p.y)
        .unwrap_or_default();
    if first <= last {
        corners.clone()
    } else {
        corners.iter().rev().collect()
    }
}

struct EyeModel {
    camera_matrix: Mat,
    distortion: Mat,
}

fn eye_model(eye: &EyeCalibration) -> Result<EyeModel, CalibrationError> {
    Ok(EyeModel {
        camera_matrix: na_to_mat3(&eye.camera_matrix())?,
        distortion: vec_to_mat(&eye.distortion)?,
    })
}

/// eye ← board by `solvePnP`.
fn board_pose(
    objects: &Vector<Point3f>,
    corners: &Vector<Point2f>,
    eye: &EyeModel,
) -> Result<Isometry3<f64>, CalibrationError> {
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    let solved = calib3d::solve_pnp(
        objects,
        corners,
        &eye.camera_matrix,
        &eye.distortion,
        &mut rvec,
        &mut tvec,
        false,
        calib3d::SOLVEPNP_ITERATIVE,
    )?;
    if !solved {
        return Err(CalibrationError::Failed(
            "solvePnP found no pose for a table view".into(),
        ));
    }
    isometry_from(&rvec, &tvec)
}

/// Squared reprojection errors of the board through eye ← board.
fn squared_errors(
    objects: &Vector<Point3f>,
    corners: &Vector<Point2f>,
    eye_from_board: &Isometry3<f64>,
    eye: &EyeModel,
) -> Result<Vec<f64>, CalibrationError> {
    let scaled = eye_from_board.rotation.scaled_axis();
    let t = eye_from_board.translation.vector;
    let rvec = vec_to_mat(&[scaled.x, scaled.y, scaled.z])?;
    let tvec = vec_to_mat(&[t.x, t.y, t.z])?;
    let mut projected = Vector::<Point2f>::new();
    calib3d::project_points(
        objects,
        &rvec,
        &tvec,
        &eye.camera_matrix,
        &eye.distortion,
        &mut projected,
        &mut Mat::default(),
        0.0,
    )?;
    Ok(projected
        .iter()
        .zip(corners.iter())
        .map(|(p, c)| ((p.x - c.x) as f64).powi(2) + ((p.y - c.y) as f64).powi(2))
        .collect())
}

/// The head's pose on the table from views of a board lying flat on it (see
/// [`super::table`] for how the board sits in the table frame), with `calibration`'s
/// eyes and extrinsics; `board` is the one on the table. Every view gives two estimates of the left eye's pose (its
/// own, and the right eye's carried over by the extrinsics); the pose written is their
/// mean.
pub fn calibrate_table(
    views: &[ViewPair],
    board: &Board,
    calibration: &Calibration,
    board_origin: [f64; 2],
) -> Result<TableReport, CalibrationError> {
    let mut rejected = Vec::new();
    let (detected, size) = detect_all(views, board, &mut rejected)?;
    let expected = Size::new(
        calibration.image_width as i32,
        calibration.image_height as i32,
    );
    if let Some(size) = size
        && size != expected
    {
        return Err(CalibrationError::Failed(format!(
            "the table views are {}×{}, the calibration's images {}×{}",
            size.width, size.height, expected.width, expected.height
        )));
    }
    if detected.is_empty() {
        let reasons: Vec<String> = rejected.iter().map(|r| r.to_string()).collect();
        return Err(CalibrationError::Failed(format!(
            "no table view shows the whole board in both eyes: {}",
            reasons.join("; ")
        )));
    }
    let left = eye_model(&calibration.left)?;
    let right = eye_model(&calibration.right)?;
    let right_from_left = Isometry3::from_parts(
        Translation3::from(calibration.stereo.translation()),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(matrix_from_rows(
            &calibration.stereo.rotation,
        ))),
    );
    let table_from_board = board_to_table(board_origin);
    let objects = object_points(board);
    let mut estimates = Vec::with_capacity(2 * detected.len());
    let oriented: Vec<(Vector<Point2f>, Vector<Point2f>)> = detected
        .iter()
        .map(|d| (origin_at_top(&d.left), origin_at_top(&d.right)))
        .collect();
    for (left_corners, right_corners) in &oriented {
        let left_from_board = board_pose(&objects, left_corners, &left)?;
        let right_from_board = board_pose(&objects, right_corners, &right)?;
        estimates.push(table_from_board * left_from_board.inverse());
        estimates.push(table_from_board * (right_from_left.inverse() * right_from_board).inverse());
    }
    let (table_from_left, spread_m, spread_deg) = mean_pose(&estimates)
        .ok_or_else(|| CalibrationError::Failed("no table pose estimate".into()))?;
    let left_from_board = table_from_left.inverse() * table_from_board;
    let right_from_board = right_from_left * left_from_board;
    let mut all = Vec::new();
    let mut per_view = Vec::with_capacity(detected.len());
    for (d, (left_corners, right_corners)) in detected.iter().zip(&oriented) {
        let mut errors = squared_errors(&objects, left_corners, &left_from_board, &left)?;
        errors.extend(squared_errors(
            &objects,
            right_corners,
            &right_from_board,
            &right,
        )?);
        per_view.push((
            d.name.clone(),
            (errors.iter().sum::<f64>() / errors.len() as f64).sqrt(),
        ));
        all.extend(errors);
    }
    let rms_px = (all.iter().sum::<f64>() / all.len() as f64).sqrt();
    let fit = TableFit {
        left_eye_to_table: table_from_left,
        board_origin,
        views: detected.len() as u32,
        rms_px,
        spread_m,
        spread_deg,
    };
    let pose = TablePose::from_fit(&fit, &calibration.stereo)?;
    Ok(TableReport {
        pose,
        views: per_view,
        rejected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::PixelPoint;

    fn board() -> Board {
        Board {
            columns: 9,
            rows: 6,
            square_m: 0.03,
        }
    }

    /// A board's corners, `along` pixels apart in a row and `down` apart in a column.
    fn grid(along: f64, down: f64) -> Vec<PixelPoint> {
        (0..6)
            .flat_map(|j| {
                (0..9)
                    .map(move |i| PixelPoint::new(100.0 + i as f64 * along, 80.0 + j as f64 * down))
            })
            .collect()
    }

    #[test]
    fn the_refinement_window_is_half_the_shortest_corner_spacing_at_most_the_samples() {
        // Rows 16 px apart, columns 15: the window reaches no neighbouring corner.
        assert_eq!(refinement_half_window(&grid(15.0, 16.0), &board()), 8);
        // The spacing is the shorter of rows and columns, whichever it is.
        assert_eq!(refinement_half_window(&grid(30.0, 13.0), &board()), 7);
        // Big squares keep OpenCV's sample's window.
        assert_eq!(refinement_half_window(&grid(40.0, 44.0), &board()), 11);
        // Never below a few pixels.
        assert_eq!(refinement_half_window(&grid(1.0, 1.0), &board()), 2);
        // A row's last corner and the next row's first are not neighbours.
        let mut wrapped = grid(20.0, 20.0);
        wrapped[9] = PixelPoint::new(wrapped[8].x + 1.0, wrapped[8].y);
        assert_eq!(refinement_half_window(&wrapped, &board()), 10);
    }
}

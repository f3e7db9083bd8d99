//! Live calibration, as ROS's `camera_calibration` does it: board views are taken
//! from the running cameras one stereo pair at a time; each pair whose board both eyes
//! show is described by four numbers of the left eye's view — where the board is
//! across the image (x) and down it (y), how much of the image it fills (size) and how
//! far it is turned from facing the eye (skew), each in 0..1 — and kept only when it
//! differs from every view kept so far. Coverage is how far the kept views spread in
//! each number; calibration is ready when they spread enough (or many were kept), and
//! is solved by the same code as `ripley calibrate` ([`super::solve`]).
//!
//! The numbers and thresholds are `camera_calibration`'s (`calibrator.py`:
//! `get_parameters`, `is_good_sample`, `compute_goodenough`), so a user of ROS's
//! calibrator sees the bars fill as they are used to.
//!
//! [`CoverageBook`] and [`ViewParameters`] are plain Rust; [`LiveCollector`], which
//! finds the board (OpenCV), needs the `opencv` feature.

use super::Board;
use crate::units::PixelPoint;
use serde::Serialize;

/// The spread of the kept views that fills each bar (x, y, size, skew):
/// `camera_calibration`'s `_param_ranges`.
pub const PARAMETER_RANGES: [f64; 4] = [0.7, 0.7, 0.4, 0.5];
/// The parameters' names, as ROS's calibrator shows them.
pub const PARAMETER_NAMES: [&str; 4] = ["x", "y", "size", "skew"];
/// A view is kept only when its parameters are farther than this (sum of absolute
/// differences) from every kept view's: `is_good_sample`'s threshold.
pub const MIN_VIEW_DISTANCE: f64 = 0.2;
/// With this many views kept, calibration is ready whatever the bars say
/// (`compute_goodenough`).
pub const ENOUGH_VIEWS: usize = 40;

/// One view of the board described as ROS's calibrator describes it, each in 0..1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ViewParameters {
    /// The corners' mean column, the image shrunk by half the board's size all round
    /// (a large board cannot move far, and is not penalised for it).
    pub x: f64,
    /// The corners' mean row, likewise.
    pub y: f64,
    /// The square root of the share of the image the board's outline covers.
    pub size: f64,
    /// Twice the difference of the board's corner angle from a right angle, radians,
    /// at most 1: how far the board is turned from facing the eye.
    pub skew: f64,
}

impl ViewParameters {
    /// The parameters of a board whose inner corners (OpenCV's order: row by row,
    /// `board.columns` a row) are `corners`, in an image of `width` × `height`
    /// pixels; `None` when the corners are not the board's count or the outline is
    /// degenerate (no area).
    pub fn of(corners: &[PixelPoint], board: &Board, width: u32, height: u32) -> Option<Self> {
        let columns = board.columns as usize;
        if corners.len() != board.corner_count() || corners.len() < columns || columns < 2 {
            return None;
        }
        let up_left = corners[0];
        let up_right = corners[columns - 1];
        let down_right = corners[corners.len() - 1];
        let down_left = corners[corners.len() - columns];
        let area = quadrilateral_area(up_left, up_right, down_right, down_left);
        let (w, h) = (f64::from(width), f64::from(height));
        if !(area > 0.0 && area.is_finite()) || w <= 0.0 || h <= 0.0 {
            return None;
        }
        let n = corners.len() as f64;
        let mean_x = corners.iter().map(|p| p.x).sum::<f64>() / n;
        let mean_y = corners.iter().map(|p| p.y).sum::<f64>() / n;
        let border = area.sqrt();
        let across = |mean: f64, extent: f64| {
            let room = extent - border;
            if room <= 0.0 {
                0.5
            } else {
                ((mean - border / 2.0) / room).clamp(0.0, 1.0)
            }
        };
        let angle = corner_angle(up_left, up_right, down_right)?;
        Some(Self {
            x: across(mean_x, w),
            y: across(mean_y, h),
            size: (area / (w * h)).sqrt(),
            skew: (2.0 * (std::f64::consts::FRAC_PI_2 - angle).abs()).min(1.0),
        })
    }

    /// x, y, size, skew.
    pub fn values(&self) -> [f64; 4] {
        [self.x, self.y, self.size, self.skew]
    }

    /// The sum of absolute differences: how unlike two views are.
    pub fn distance(&self, other: &Self) -> f64 {
        self.values()
            .iter()
            .zip(other.values())
            .map(|(a, b)| (a - b).abs())
            .sum()
    }
}

/// The area of the quadrilateral a → b → c → d (half the cross product of its
/// diagonals), square pixels.
fn quadrilateral_area(a: PixelPoint, b: PixelPoint, c: PixelPoint, d: PixelPoint) -> f64 {
    let (p_x, p_y) = (c.x - a.x, c.y - a.y);
    let (q_x, q_y) = (d.x - b.x, d.y - b.y);
    (p_x * q_y - p_y * q_x).abs() / 2.0
}

/// The angle at `b` between `a` and `c`, radians; `None` when a side has no length.
fn corner_angle(a: PixelPoint, b: PixelPoint, c: PixelPoint) -> Option<f64> {
    let (ab_x, ab_y) = (a.x - b.x, a.y - b.y);
    let (cb_x, cb_y) = (c.x - b.x, c.y - b.y);
    let lengths = ab_x.hypot(ab_y) * cb_x.hypot(cb_y);
    (lengths > 0.0).then(|| {
        ((ab_x * cb_x + ab_y * cb_y) / lengths)
            .clamp(-1.0, 1.0)
            .acos()
    })
}

/// How far the kept views spread in one parameter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParameterCoverage {
    /// `x`, `y`, `size` or `skew`.
    pub name: &'static str,
    /// The smallest value kept (0 for size and skew: small boards and boards facing
    /// the eye earn nothing, as in ROS's calibrator).
    pub min: f64,
    /// The largest value kept.
    pub max: f64,
    /// (max − min) over the parameter's range, at most 1: the bar.
    pub progress: f64,
}

/// The coverage of the views kept so far.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Coverage {
    /// Views kept.
    pub views: usize,
    /// x, y, size, skew.
    pub parameters: Vec<ParameterCoverage>,
    /// Whether calibration may be solved: every bar full, or [`ENOUGH_VIEWS`] kept
    /// (and never fewer than the solver needs).
    pub ready: bool,
}

impl Coverage {
    /// One line for a terminal: `views=N x=0.52 y=0.31 size=1.00 skew=0.80 ready=no`.
    pub fn line(&self) -> String {
        let bars: Vec<String> = self
            .parameters
            .iter()
            .map(|p| format!("{}={:.2}", p.name, p.progress))
            .collect();
        format!(
            "views={} {} ready={}",
            self.views,
            bars.join(" "),
            if self.ready { "yes" } else { "no" }
        )
    }
}

/// The views kept, by their parameters: which to keep and how far they cover.
#[derive(Clone, Debug, Default)]
pub struct CoverageBook {
    kept: Vec<ViewParameters>,
}

/// The fewest views that can be solved from (`solve::MIN_PAIRS`, which needs OpenCV;
/// the same number here so a build without it still reports coverage rightly).
const MIN_VIEWS: usize = 3;

impl CoverageBook {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a view with these parameters would be kept: the first always, later
    /// ones when farther than [`MIN_VIEW_DISTANCE`] from every kept view.
    pub fn is_new(&self, view: &ViewParameters) -> bool {
        self.kept
            .iter()
            .all(|kept| kept.distance(view) > MIN_VIEW_DISTANCE)
    }

    /// Keeps the view if it is new; says whether it was.
    pub fn offer(&mut self, view: ViewParameters) -> bool {
        let keep = self.is_new(&view);
        if keep {
            self.kept.push(view);
        }
        keep
    }

    pub fn len(&self) -> usize {
        self.kept.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }

    /// The views kept.
    pub fn views(&self) -> &[ViewParameters] {
        &self.kept
    }

    /// Per parameter, the spread of the kept views and the bar it fills.
    pub fn coverage(&self) -> Coverage {
        let parameters = (0..4)
            .map(|k| {
                let values = self.kept.iter().map(|v| v.values()[k]);
                let max = values.clone().fold(f64::NEG_INFINITY, f64::max);
                // Size and skew are rewarded for reaching high, not for spreading.
                let min = if k >= 2 {
                    0.0
                } else {
                    values.fold(f64::INFINITY, f64::min)
                };
                let progress = if self.kept.is_empty() {
                    0.0
                } else {
                    ((max - min) / PARAMETER_RANGES[k]).clamp(0.0, 1.0)
                };
                ParameterCoverage {
                    name: PARAMETER_NAMES[k],
                    min: if self.kept.is_empty() { 0.0 } else { min },
                    max: if self.kept.is_empty() { 0.0 } else { max },
                    progress,
                }
            })
            .collect::<Vec<_>>();
        let full = parameters.iter().all(|p| p.progress >= 1.0);
        Coverage {
            views: self.kept.len(),
            ready: self.kept.len() >= MIN_VIEWS && (full || self.kept.len() >= ENOUGH_VIEWS),
            parameters,
        }
    }
}

#[cfg(feature = "opencv")]
pub use collector::{LiveCollector, Look};

#[cfg(feature = "opencv")]
mod collector {
    use super::{Coverage, CoverageBook, ViewParameters};
    use crate::calibration::solve::{
        Bounded, BoundedSearch, Detected, StereoReport, calibrate_detected, pixel_points,
    };
    use crate::calibration::{Board, CalibrationError};
    use crate::frame::{CameraId, Frame};
    use opencv::core::{Mat, MatTraitManual, Size};
    use opencv::imgproc;

    /// What one stereo pair gave.
    #[derive(Clone, Debug, PartialEq)]
    pub enum Look {
        /// The board is not (whole) in this eye.
        NoBoard(CameraId),
        /// The search in this eye was still running at its deadline (a board partly
        /// out of view, most often), or earlier such searches still ran.
        SearchGaveUp(CameraId),
        /// Both eyes show it, but a kept view is too like it.
        TooSimilar(ViewParameters),
        /// Both eyes show it and it adds coverage: kept.
        Kept(ViewParameters),
    }

    /// Collects board views from stereo pairs and calibrates from them (see the module).
    pub struct LiveCollector {
        board: Board,
        width: u32,
        height: u32,
        book: CoverageBook,
        kept: Vec<Detected>,
        pairs_seen: u64,
        search: BoundedSearch,
    }

    /// How long a look waits for one eye's corner search: a hundred times a whole
    /// board's 2–3 ms, well under the second a board partly out of view can take.
    pub const SEARCH_DEADLINE: std::time::Duration = std::time::Duration::from_millis(250);

    impl LiveCollector {
        /// A collector for `board` in images of `width` × `height` pixels.
        pub fn new(board: Board, width: u32, height: u32) -> Self {
            Self {
                board,
                width,
                height,
                book: CoverageBook::new(),
                kept: Vec::new(),
                pairs_seen: 0,
                search: BoundedSearch::new(SEARCH_DEADLINE),
            }
        }

        pub fn board(&self) -> &Board {
            &self.board
        }

        /// Stereo pairs looked at.
        pub fn pairs_seen(&self) -> u64 {
            self.pairs_seen
        }

        /// Finds the board in both eyes of a pair and keeps the view if it adds
        /// coverage. Frames of another size than the collector's are an error naming
        /// both sizes.
        pub fn look(&mut self, left: &Frame, right: &Frame) -> Result<Look, CalibrationError> {
            self.pairs_seen += 1;
            let mut corners = Vec::with_capacity(2);
            for frame in [left, right] {
                if (frame.width, frame.height) != (self.width, self.height) {
                    return Err(CalibrationError::Failed(format!(
                        "the {} frame is {}×{}, the live calibration's images {}×{}",
                        frame.camera, frame.width, frame.height, self.width, self.height
                    )));
                }
                match self.search.find(grey(frame)?, &self.board)? {
                    Bounded::Found(c) => corners.push(c),
                    Bounded::NoBoard => return Ok(Look::NoBoard(frame.camera)),
                    Bounded::GaveUp => return Ok(Look::SearchGaveUp(frame.camera)),
                }
            }
            let (Some(right_corners), Some(left_corners)) = (corners.pop(), corners.pop()) else {
                return Ok(Look::NoBoard(CameraId::Left));
            };
            let Some(parameters) = ViewParameters::of(
                &pixel_points(&left_corners),
                &self.board,
                self.width,
                self.height,
            ) else {
                return Ok(Look::NoBoard(CameraId::Left));
            };
            if !self.book.offer(parameters) {
                return Ok(Look::TooSimilar(parameters));
            }
            self.kept.push(Detected {
                name: format!(
                    "live{:03} (frames {}|{})",
                    self.kept.len(),
                    left.seq,
                    right.seq
                ),
                left: left_corners,
                right: right_corners,
            });
            Ok(Look::Kept(parameters))
        }

        pub fn coverage(&self) -> Coverage {
            self.book.coverage()
        }

        /// Solves the calibration from the kept views, as `ripley calibrate` does.
        pub fn calibrate(&self) -> Result<StereoReport, CalibrationError> {
            calibrate_detected(
                self.kept.clone(),
                &self.board,
                Size::new(self.width as i32, self.height as i32),
                Vec::new(),
                self.kept.len(),
            )
        }
    }

    /// A frame's 8-bit grey image, by OpenCV's own RGB → grey.
    pub(super) fn grey(frame: &Frame) -> Result<Mat, CalibrationError> {
        let mut rgb = Mat::new_rows_cols_with_default(
            frame.height as i32,
            frame.width as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(0.0),
        )?;
        let bytes = rgb.data_bytes_mut()?;
        if bytes.len() != frame.pixels().len() {
            return Err(CalibrationError::Failed(format!(
                "the {} frame holds {} bytes, not {}×{}×3",
                frame.camera,
                frame.pixels().len(),
                frame.width,
                frame.height
            )));
        }
        bytes.copy_from_slice(frame.pixels());
        let mut out = Mat::default();
        imgproc::cvt_color_def(&rgb, &mut out, imgproc::COLOR_RGB2GRAY)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board() -> Board {
        Board {
            columns: 9,
            rows: 6,
            square_m: 0.03,
        }
    }

    /// A board's corners as a grid: `origin` the first corner, `along` one step along
    /// a row, `down` one step along a column, pixels.
    fn grid(origin: (f64, f64), along: (f64, f64), down: (f64, f64)) -> Vec<PixelPoint> {
        let b = board();
        (0..b.rows)
            .flat_map(|j| {
                (0..b.columns).map(move |i| {
                    let (i, j) = (f64::from(i), f64::from(j));
                    PixelPoint::new(
                        origin.0 + i * along.0 + j * down.0,
                        origin.1 + i * along.1 + j * down.1,
                    )
                })
            })
            .collect()
    }

    #[test]
    fn a_square_on_board_in_the_middle_has_no_skew_and_centred_position() {
        // 8 × 20 px by 5 × 20 px: 160 × 100 px centred on a 720 × 480 image.
        let corners = grid((280.0, 190.0), (20.0, 0.0), (0.0, 20.0));
        let p = ViewParameters::of(&corners, &board(), 720, 480).unwrap();
        let border = (160.0f64 * 100.0).sqrt();
        assert!((p.x - (360.0 - border / 2.0) / (720.0 - border)).abs() < 1e-12);
        assert!(
            (p.x - 0.5).abs() < 1e-12 && (p.y - 0.5).abs() < 1e-12,
            "{p:?}"
        );
        assert!((p.size - (16_000.0f64 / (720.0 * 480.0)).sqrt()).abs() < 1e-12);
        assert!(p.skew.abs() < 1e-12);
    }

    #[test]
    fn a_sheared_board_has_skew_twice_its_corner_angle_off_square() {
        // Rows go right; columns lean by 10° from vertical: the corner angle at the
        // upper right is 90° − 10°.
        let lean = 10f64.to_radians();
        let corners = grid(
            (40.0, 40.0),
            (20.0, 0.0),
            (20.0 * lean.sin(), 20.0 * lean.cos()),
        );
        let p = ViewParameters::of(&corners, &board(), 720, 480).unwrap();
        assert!((p.skew - 2.0 * lean).abs() < 1e-9, "{p:?}");
        // At the left edge of the image, near the top.
        assert!(p.x < 0.2 && p.y < 0.2, "{p:?}");
    }

    #[test]
    fn corners_of_the_wrong_count_or_no_area_give_no_parameters() {
        let mut corners = grid((100.0, 100.0), (20.0, 0.0), (0.0, 20.0));
        corners.pop();
        assert!(ViewParameters::of(&corners, &board(), 720, 480).is_none());
        let flat = grid((100.0, 100.0), (20.0, 0.0), (20.0, 0.0));
        assert!(ViewParameters::of(&flat, &board(), 720, 480).is_none());
    }

    fn at(x: f64, y: f64, size: f64, skew: f64) -> ViewParameters {
        ViewParameters { x, y, size, skew }
    }

    #[test]
    fn a_view_too_like_a_kept_one_is_not_kept() {
        let mut book = CoverageBook::new();
        assert!(book.offer(at(0.5, 0.5, 0.3, 0.0)));
        // 0.04 × 4 = 0.16: not farther than the threshold.
        assert!(!book.offer(at(0.54, 0.54, 0.34, 0.04)));
        assert!(book.offer(at(0.6, 0.6, 0.3, 0.05)));
        assert_eq!(book.len(), 2);
    }

    #[test]
    fn coverage_fills_each_bar_by_its_range_and_is_ready_when_all_are_full() {
        let mut book = CoverageBook::new();
        let empty = book.coverage();
        assert_eq!(empty.views, 0);
        assert!(!empty.ready);
        assert!(empty.parameters.iter().all(|p| p.progress == 0.0));
        book.offer(at(0.2, 0.3, 0.2, 0.1));
        book.offer(at(0.55, 0.3, 0.3, 0.1));
        let c = book.coverage();
        let bar = |name: &str| {
            c.parameters
                .iter()
                .find(|p| p.name == name)
                .unwrap()
                .progress
        };
        assert!((bar("x") - 0.35 / 0.7).abs() < 1e-12);
        assert_eq!(bar("y"), 0.0);
        // Size and skew count from zero.
        assert!((bar("size") - 0.3 / 0.4).abs() < 1e-12);
        assert!((bar("skew") - 0.1 / 0.5).abs() < 1e-12);
        assert!(!c.ready);
        book.offer(at(0.9, 0.0, 0.45, 0.6));
        book.offer(at(0.1, 0.8, 0.1, 0.2));
        let c = book.coverage();
        assert!(c.parameters.iter().all(|p| p.progress == 1.0), "{c:?}");
        assert!(c.ready);
        assert_eq!(
            c.line(),
            "views=4 x=1.00 y=1.00 size=1.00 skew=1.00 ready=yes"
        );
    }

    #[test]
    fn many_views_are_ready_even_with_a_bar_short() {
        let mut book = CoverageBook::new();
        for k in 0..ENOUGH_VIEWS {
            // All at one place and size, ever more skewed: only skew spreads.
            assert!(book.offer(at(0.5, 0.5, 0.2, k as f64 * 0.21)));
        }
        let c = book.coverage();
        assert!(c.parameters[0].progress == 0.0 && c.ready, "{c:?}");
    }
}

#[cfg(all(test, feature = "opencv"))]
mod collector_tests {
    use super::*;
    use crate::calibration::solve::{Bounded, BoundedSearch, Search, find_corners, pixel_points};
    use crate::camera::synthetic::{Scenario, SyntheticConfig, SyntheticWorld};
    use crate::frame::CameraId;
    use crate::geometry::{Rig, RigConfig};
    use crate::units::TablePoint;
    use std::sync::Arc;

    /// The world's cameras: two webcams as they come out of the box.
    const LENS: &str = include_str!("../../tests/fixtures/webcam-lens.toml");

    /// A scene at 2 frames a second in which the board is held at `views` (centre,
    /// turn), one frame each, then taken away for the last frame.
    fn scene(views: &[([f64; 3], [f64; 3])]) -> Arc<Scenario> {
        let mut text = format!(
            "name = \"live\"\nduration_s = {}\nfps = 2.0\nseed = 7\n{LENS}\n\
             [board]\ncolumns = 9\nrows = 6\nsquare_m = 0.03\n",
            views.len() as f64 * 0.5
        );
        for (k, (centre, turn)) in views.iter().enumerate() {
            text.push_str(&format!(
                "[[board_view]]\ncentre = {centre:?}\nturn_deg = {turn:?}\nat_s = {}\nhold_s = 0.5\n",
                k as f64 * 0.5
            ));
        }
        Arc::new(Scenario::parse(&text, "live").expect("scene"))
    }

    fn world(scenario: &Arc<Scenario>) -> SyntheticWorld {
        let ideal = Rig::from_config(&RigConfig::default()).unwrap();
        let rig = scenario.world_rig(&ideal);
        SyntheticWorld::new(Arc::clone(scenario), rig, &SyntheticConfig::default())
    }

    /// Where the board is held (tests/fixtures/board-sweep.toml).
    fn sweep() -> Vec<([f64; 3], [f64; 3])> {
        #[derive(serde::Deserialize)]
        struct Sweep {
            views: Vec<([f64; 3], [f64; 3])>,
        }
        let text = include_str!("../../tests/fixtures/board-sweep.toml");
        let sweep: Sweep = toml::from_str(text).expect("board-sweep.toml");
        sweep.views
    }

    /// Whether every inner corner of the board at `view` lies at least 8 px inside
    /// both images: by the geometry, the whole board is there to be found.
    fn wholly_in_view(
        world: &SyntheticWorld,
        board: &Board,
        view: &crate::camera::synthetic::lens_rig::BoardView,
    ) -> bool {
        let pose = view.board_to_table(board);
        let (w, h) = (
            f64::from(world.rig().intrinsics.width),
            f64::from(world.rig().intrinsics.height),
        );
        CameraId::BOTH.iter().all(|&camera| {
            board.object_points().iter().all(|p| {
                world
                    .rig()
                    .project(
                        camera,
                        TablePoint::from_na(pose * nalgebra::Point3::from(*p)),
                    )
                    .is_some_and(|q| q.x >= 8.0 && q.y >= 8.0 && q.x <= w - 8.0 && q.y <= h - 8.0)
            })
        })
    }

    #[test]
    fn the_scene_renders_a_held_board_whose_corners_are_found_where_the_lens_puts_them() {
        // Near the eyes and tilted; then far and flat at the top of the view, where a
        // square is 16 px and a refinement window of 23 px (OpenCV's sample's 11)
        // reached the neighbouring corners and put the found ones up to 7 px off.
        let views = [
            ([0.05, 0.02, 0.1], [20.0, -15.0, 10.0]),
            ([0.0, 0.25, 0.15], [0.0, 0.0, 0.0]),
        ];
        let scenario = scene(&views);
        let mut world = world(&scenario);
        let board = scenario.board.unwrap();
        for k in 0..views.len() {
            let view = world.render(k as u64).unwrap();
            let pose = view.state.board.expect("held").board_to_table(&board);
            for camera in CameraId::BOTH {
                let frame = &view.eye(camera).frame;
                let grey = collector_grey(frame);
                let corners = find_corners(&grey, &board, Search::FastCheck)
                    .unwrap()
                    .expect("the board is found");
                let found = pixel_points(&corners);
                let mut worst: f64 = 0.0;
                for (p, c) in board.object_points().iter().zip(&found) {
                    let truth = world
                        .rig()
                        .project(
                            camera,
                            TablePoint::from_na(pose * nalgebra::Point3::from(*p)),
                        )
                        .unwrap();
                    worst = worst.max(truth.distance(*c));
                }
                // Sub-pixel: what the anti-aliased squares are for (0.14 px measured
                // at worst, with the sensor noise).
                assert!(
                    worst < 0.2,
                    "view {k}, {camera}: worst corner {worst} px off"
                );
            }
        }
        // Taken away, there is no board.
        let gone = world.render(views.len() as u64).unwrap();
        assert!(gone.state.board.is_none());
        let grey = collector_grey(&gone.left.frame);
        assert!(
            find_corners(&grey, &board, Search::FastCheck)
                .unwrap()
                .is_none()
        );
    }

    /// Near the eyes and tilted towards them: part of the board is out of the left
    /// eye's view, and OpenCV's full search spends about a second failing on it.
    const PARTLY_OUT_OF_VIEW: ([f64; 3], [f64; 3]) = ([0.0, 0.12, 0.35], [35.0, 0.0, 0.0]);

    /// The board and a world that holds it partly out of view (frame 0), then wholly
    /// in view (frame 1).
    fn partly_out_then_whole() -> (Board, SyntheticWorld) {
        let scenario = scene(&[PARTLY_OUT_OF_VIEW, ([0.0, 0.1, 0.1], [10.0, 0.0, 0.0])]);
        (scenario.board.unwrap(), world(&scenario))
    }

    #[test]
    fn a_search_past_its_deadline_is_given_up_and_searches_at_once_are_bounded() {
        let (board, mut w) = partly_out_then_whole();
        let partial = collector_grey(&w.render(0).unwrap().left.frame);
        let whole = collector_grey(&w.render(1).unwrap().left.frame);

        let impatient = BoundedSearch::new(std::time::Duration::ZERO);
        for _ in 0..BoundedSearch::MAX_RUNNING {
            let gave_up = impatient.find(partial.clone(), &board).unwrap();
            assert!(matches!(gave_up, Bounded::GaveUp), "{gave_up:?}");
        }
        // Both left behind still search: a third is not started, even on a whole board.
        assert_eq!(impatient.running(), BoundedSearch::MAX_RUNNING);
        let refused = impatient.find(whole.clone(), &board).unwrap();
        assert!(matches!(refused, Bounded::GaveUp), "{refused:?}");
        let waited = std::time::Instant::now();
        while impatient.running() > 0 {
            assert!(
                waited.elapsed().as_secs() < 60,
                "the searches left behind never ended"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        eprintln!(
            "the searches left behind ended {:?} later",
            waited.elapsed()
        );

        let patient = BoundedSearch::new(std::time::Duration::from_secs(60));
        assert!(matches!(patient.find(whole, &board).unwrap(), Bounded::Found(c) if c.len() == 54));
        assert!(matches!(
            patient.find(partial, &board).unwrap(),
            Bounded::NoBoard
        ));
        assert_eq!(patient.running(), 0);
    }

    #[test]
    fn a_board_partly_out_of_view_does_not_hold_up_the_views_after_it() {
        let (board, mut w) = partly_out_then_whole();
        let mut collector = LiveCollector::new(board, 720, 480);

        let partial = w.render(0).unwrap();
        assert!(!wholly_in_view(
            &w,
            &board,
            partial.state.board.as_ref().unwrap()
        ));
        let started = std::time::Instant::now();
        let look = collector
            .look(&partial.left.frame, &partial.right.frame)
            .unwrap();
        eprintln!("the partial view: {look:?} after {:?}", started.elapsed());
        assert!(
            matches!(
                look,
                Look::NoBoard(CameraId::Left) | Look::SearchGaveUp(CameraId::Left)
            ),
            "{look:?}"
        );

        let next = w.render(1).unwrap();
        assert!(wholly_in_view(
            &w,
            &board,
            next.state.board.as_ref().unwrap()
        ));
        let look = collector.look(&next.left.frame, &next.right.frame).unwrap();
        assert!(matches!(look, Look::Kept(_)), "{look:?}");
    }

    fn collector_grey(frame: &crate::frame::Frame) -> opencv::core::Mat {
        super::collector::grey(frame).unwrap()
    }

    #[test]
    fn views_from_the_running_scene_fill_the_bars_and_calibrate_like_the_files_do() {
        let views = sweep();
        let scenario = scene(&views);
        let mut world = world(&scenario);
        let board = scenario.board.unwrap();
        let mut collector = LiveCollector::new(board, 720, 480);
        let mut kept = 0;
        for k in 0..scenario.frame_count() {
            let view = world.render(k).unwrap();
            let look = collector.look(&view.left.frame, &view.right.frame).unwrap();
            let whole = view
                .state
                .board
                .is_some_and(|b| wholly_in_view(&world, &board, &b));
            match (whole, &look) {
                (true, Look::Kept(_)) => kept += 1,
                // Two views of the sweep may be alike by ROS's measure.
                (true, Look::TooSimilar(_)) | (false, Look::NoBoard(_) | Look::SearchGaveUp(_)) => {
                }
                (whole, look) => panic!("frame {k}: board wholly in view {whole}, {look:?}"),
            }
        }
        assert!(kept >= views.len() / 2, "{kept} of {} kept", views.len());
        // The same view again adds nothing.
        let again = world.render(0).unwrap();
        assert!(matches!(
            collector
                .look(&again.left.frame, &again.right.frame)
                .unwrap(),
            Look::TooSimilar(_)
        ));
        let coverage = collector.coverage();
        eprintln!("{}", coverage.line());
        assert!(coverage.ready, "{coverage:?}");
        let report = collector.calibrate().unwrap();
        let c = &report.calibration;
        // The solver may reject outliers, as it does from files, and says so.
        assert_eq!(c.pairs as usize + report.rejected.len(), kept);
        assert!(c.pairs >= 3);
        let truth = scenario.lens.unwrap();
        for (got, want) in [
            (c.left.fx, truth.left.fx),
            (c.left.fy, truth.left.fy),
            (c.right.fx, truth.right.fx),
            (c.right.fy, truth.right.fy),
        ] {
            assert!((got / want - 1.0).abs() < 0.005, "{got} vs {want}");
        }
        let baseline = c.stereo.baseline().0;
        assert!((baseline / 0.12 - 1.0).abs() < 0.01, "baseline {baseline}");
        assert!(c.stereo.rms_px < 0.3, "rms {}", c.stereo.rms_px);
    }
}

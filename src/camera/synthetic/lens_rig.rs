//! A scenario's real cameras and its calibration board: the synthetic world seen
//! through lenses that are not ideal (`[lens]`: unequal focal lengths, `plumb_bob`
//! distortion, the right eye turned a little), and chessboard views to calibrate them
//! from (`[board]`, `[[board_view]]`), rendered through the same lenses.
//!
//! The eyes keep `[rig]`'s places (±baseline/2 on the head's x axis, the head where
//! `[rig]` puts it); the lenses and the turn are the world's truth, which `ripley
//! calibrate` must recover from the rendered boards.

use crate::calibration::Board;
use crate::frame::CameraId;
use crate::geometry::{EyeLens, Rig, RigOrigin};
use crate::lens::{Lens, PlumbBob};
use crate::units::PixelPoint;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Sub-pixel samples per pixel side when a board is rendered: its edges are
/// anti-aliased, so the corner finder's sub-pixel refinement has grey levels to work on.
const BOARD_SAMPLES: usize = 4;

/// One camera's lens as a scenario writes it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensSpec {
    /// Focal lengths, pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    pub cy: f64,
    /// k1, k2, p1, p2, k3.
    #[serde(default)]
    pub distortion: [f64; 5],
}

/// `[lens]`: the world's two cameras.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensRig {
    pub left: LensSpec,
    pub right: LensSpec,
    /// The right eye's turn from the head's axes: about x, y, z (roll, pitch, yaw of
    /// nalgebra's Euler angles), degrees.
    #[serde(default)]
    pub right_turn_deg: [f64; 3],
}

impl LensRig {
    /// What is wrong with it, naming the key.
    pub fn problem(&self) -> Option<(String, String)> {
        for (eye, spec) in [("left", &self.left), ("right", &self.right)] {
            let values = [spec.fx, spec.fy, spec.cx, spec.cy];
            if !values.iter().all(|v| v.is_finite()) || spec.fx <= 0.0 || spec.fy <= 0.0 {
                return Some((
                    format!("lens.{eye}"),
                    "fx, fy must be positive and cx, cy finite".into(),
                ));
            }
            if !spec
                .distortion
                .iter()
                .all(|d| d.is_finite() && d.abs() < 10.0)
            {
                return Some((
                    format!("lens.{eye}.distortion"),
                    "must be five finite coefficients".into(),
                ));
            }
        }
        if !self
            .right_turn_deg
            .iter()
            .all(|a| a.is_finite() && a.abs() <= 10.0)
        {
            return Some((
                "lens.right_turn_deg".into(),
                "must be three angles within ±10°".into(),
            ));
        }
        None
    }

    /// `ideal` (the `[rig]` rig) with these lenses: the world's true rig.
    pub fn rig(&self, ideal: &Rig, scenario: &str) -> Rig {
        let lens = |s: &LensSpec| Lens {
            fx: s.fx,
            fy: s.fy,
            cx: s.cx,
            cy: s.cy,
            distortion: PlumbBob::from_coefficients(s.distortion),
        };
        let [rx, ry, rz] = self.right_turn_deg.map(f64::to_radians);
        Rig::with_lenses(
            ideal.intrinsics,
            ideal.baseline,
            ideal.head_to_table_isometry(),
            [
                EyeLens {
                    lens: lens(&self.left),
                    to_head: Rotation3::identity(),
                },
                EyeLens {
                    lens: lens(&self.right),
                    to_head: Rotation3::from_euler_angles(rx, ry, rz),
                },
            ],
            RigOrigin::Scenario {
                name: scenario.to_string(),
            },
        )
    }
}

/// `[[board_view]]`: where the board is for one view pair, in the table frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardView {
    /// The board's centre, table frame, metres.
    pub centre: [f64; 3],
    /// The board's turn from lying flat (its rows along table x, its origin corner on
    /// the far side, as `ripley calibrate --table` expects): about table x, y, z, degrees.
    #[serde(default)]
    pub turn_deg: [f64; 3],
    /// When the board is held there in the scene the cameras play, scenario seconds
    /// (live calibration: `ripley calibrate --live`, `POST /v1/calibration/live`);
    /// unset: the view is only rendered on its own (`render_board`), never in the scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_s: Option<f64>,
    /// How long it is held there from `at_s`, seconds.
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
}

fn default_hold_s() -> f64 {
    1.0
}

impl BoardView {
    /// Whether the board is held in the scene at scenario time `t`.
    pub fn held_at(&self, t: f64) -> bool {
        self.at_s.is_some_and(|at| at <= t && t < at + self.hold_s)
    }

    /// What is wrong with its times, naming the key.
    pub fn problem(&self) -> Option<(String, String)> {
        if !self
            .centre
            .iter()
            .chain(&self.turn_deg)
            .all(|v| v.is_finite())
        {
            return Some((
                "board_view.centre/turn_deg".into(),
                "must be finite numbers".into(),
            ));
        }
        if self.at_s.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
            return Some((
                "board_view.at_s".into(),
                "must be a time of the scenario, seconds from 0".into(),
            ));
        }
        if !(self.hold_s.is_finite() && self.hold_s > 0.0) {
            return Some((
                "board_view.hold_s".into(),
                "must be a positive number of seconds".into(),
            ));
        }
        None
    }

    /// Board frame (OpenCV's: x along a row, y along a column, origin the first inner
    /// corner) → table frame.
    pub fn board_to_table(&self, board: &Board) -> Isometry3<f64> {
        let flat = crate::calibration::table::board_to_table([0.0, 0.0]);
        let [rx, ry, rz] = self.turn_deg.map(f64::to_radians);
        let turn = UnitQuaternion::from_euler_angles(rx, ry, rz);
        let half = Vector3::new(
            (board.columns - 1) as f64 * board.square_m / 2.0,
            (board.rows - 1) as f64 * board.square_m / 2.0,
            0.0,
        );
        // The board's centre to the table centre, turned, then moved to `centre`.
        Isometry3::from_parts(Translation3::from(Vector3::from(self.centre)), turn)
            * flat
            * Isometry3::from_parts(Translation3::from(-half), UnitQuaternion::identity())
    }
}

/// Whether a board-frame point lies on a dark square: squares alternate, the one
/// before the origin corner (−1 < x, y < 0 squares) dark, as printed boards have it;
/// a margin of one square of white surrounds the board (the corner finder needs it).
fn board_shade(board: &Board, p: Point3<f64>) -> Option<u8> {
    let (i, j) = (
        (p.x / board.square_m).floor() as i64,
        (p.y / board.square_m).floor() as i64,
    );
    let (columns, rows) = (board.columns as i64, board.rows as i64);
    if i < -2 || j < -2 || i > columns || j > rows {
        return None;
    }
    if i < -1 || j < -1 || i >= columns || j >= rows {
        return Some(235);
    }
    Some(if (i + j).rem_euclid(2) == 0 { 20 } else { 235 })
}

/// One eye's image of a board at `board_to_table` through `rig` (its lenses): grey
/// levels, the board on a mid-grey background, each pixel the mean of
/// [`BOARD_SAMPLES`]² rays.
pub fn render_board(
    rig: &Rig,
    camera: CameraId,
    board: &Board,
    board_to_table: &Isometry3<f64>,
) -> image::GrayImage {
    let (w, h) = (rig.intrinsics.width, rig.intrinsics.height);
    let table_to_board = board_to_table.inverse();
    let eye = table_to_board * rig.eye_position(camera).to_na();
    let step = 1.0 / BOARD_SAMPLES as f64;
    image::GrayImage::from_fn(w, h, |x, y| {
        let mut sum = 0u32;
        for sy in 0..BOARD_SAMPLES {
            for sx in 0..BOARD_SAMPLES {
                let px = PixelPoint::new(
                    x as f64 - 0.5 + (sx as f64 + 0.5) * step,
                    y as f64 - 0.5 + (sy as f64 + 0.5) * step,
                );
                let (_, dir) = rig.pixel_ray(camera, px);
                let dir = table_to_board.rotation * dir;
                let shade = (dir.z.abs() > 1e-12)
                    .then(|| -eye.z / dir.z)
                    .filter(|t| *t > 0.0)
                    .and_then(|t| board_shade(board, eye + dir * t));
                sum += u32::from(shade.unwrap_or(128));
            }
        }
        image::Luma([(sum / (BOARD_SAMPLES * BOARD_SAMPLES) as u32) as u8])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;

    #[test]
    fn a_board_corner_renders_where_the_lens_projects_it() {
        let ideal = Rig::from_config(&RigConfig::default()).unwrap();
        let lenses = LensRig {
            left: LensSpec {
                fx: 465.0,
                fy: 472.0,
                cx: 362.0,
                cy: 236.0,
                distortion: [-0.1, 0.02, 0.0, 0.0, 0.0],
            },
            right: LensSpec {
                fx: 470.0,
                fy: 474.0,
                cx: 356.0,
                cy: 242.0,
                distortion: [-0.08, 0.01, 0.0, 0.0, 0.0],
            },
            right_turn_deg: [0.3, -0.5, 0.2],
        };
        assert!(lenses.problem().is_none());
        let rig = lenses.rig(&ideal, "test");
        let board = Board {
            columns: 9,
            rows: 6,
            square_m: 0.03,
        };
        let view = BoardView {
            centre: [0.0, 0.05, 0.0],
            turn_deg: [0.0, 0.0, 0.0],
            at_s: None,
            hold_s: 1.0,
        };
        let pose = view.board_to_table(&board);
        // The board's centre sits at `centre`.
        let middle = pose * Point3::new(4.0 * 0.03, 2.5 * 0.03, 0.0);
        assert!((middle.coords - Vector3::new(0.0, 0.05, 0.0)).norm() < 1e-12);
        let image = render_board(&rig, CameraId::Right, &board, &pose);
        // Around an inner corner the four squares alternate dark and light.
        let corner = rig
            .project(
                CameraId::Right,
                crate::units::TablePoint::from_na(pose * Point3::new(0.09, 0.06, 0.0)),
            )
            .unwrap();
        let at = |dx: f64, dy: f64| {
            image
                .get_pixel(
                    (corner.x + dx).round() as u32,
                    (corner.y + dy).round() as u32,
                )
                .0[0]
        };
        let (a, b, c, d) = (at(-4.0, -4.0), at(4.0, -4.0), at(-4.0, 4.0), at(4.0, 4.0));
        assert!(a.abs_diff(d) < 30 && b.abs_diff(c) < 30, "{a} {b} {c} {d}");
        assert!(a.abs_diff(b) > 150, "{a} {b} {c} {d}");
    }
}

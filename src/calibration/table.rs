//! The head's pose on the table from views of a board lying flat on it: the frame
//! convention that ties the board to the table, and how single-eye, single-view pose
//! estimates become one pose.
//!
//! The board lies flat, its long side (the `columns` inner corners of a row) along the
//! table's x axis. OpenCV numbers the corners row by row from an origin corner, and the
//! board's own frame is x along a row, y along a column, z = x × y. Seen from above
//! with rows running to the right, y runs down the image and z points *into* the
//! table. ripley takes the origin corner to be the one nearest the top of the image
//! (the far side of the table, away from the head), so the board's y runs towards the
//! robot: board → table is a half turn about x (x stays, y and z flip), then a shift
//! to where the origin corner lies on the table (`--board-origin`, by default the one
//! that centres the board on the table centre).

use super::{Board, CalibrationError, StereoExtrinsics, TablePose, rows_from_matrix};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Board frame → table frame for a board whose origin corner lies at `origin` (table
/// x, y in metres).
pub fn board_to_table(origin: [f64; 2]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(origin[0], origin[1], 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The origin corner's table position that centres the board on the table centre.
pub fn centred_board_origin(board: &Board) -> [f64; 2] {
    [
        -((board.columns - 1) as f64) * board.square_m / 2.0,
        (board.rows - 1) as f64 * board.square_m / 2.0,
    ]
}

/// The middle eye in the table frame: halfway between the left eye's centre and the
/// right eye's (which the stereo extrinsics place in the left eye's frame).
pub fn head_position(
    left_eye_rotation: &Matrix3<f64>,
    left_eye_position: &Vector3<f64>,
    stereo: &StereoExtrinsics,
) -> Vector3<f64> {
    left_eye_position + left_eye_rotation * (stereo.right_eye_in_left() / 2.0)
}

/// One pose from several estimates of the same pose (a view's left eye, its right
/// eye carried over by the stereo extrinsics, other views): the mean position and the
/// normalised mean quaternion (hemisphere-aligned), which for estimates a fraction of
/// a degree apart is the chordal L2 mean. Also the largest distance and angle of an
/// estimate from it, metres and degrees.
pub fn mean_pose(estimates: &[Isometry3<f64>]) -> Option<(Isometry3<f64>, f64, f64)> {
    let first = estimates.first()?;
    let n = estimates.len() as f64;
    let position = estimates
        .iter()
        .map(|e| e.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let reference = first.rotation.coords;
    let quaternion_sum = estimates
        .iter()
        .map(|e| {
            let q = e.rotation.coords;
            if q.dot(&reference) < 0.0 { -q } else { q }
        })
        .sum::<nalgebra::Vector4<f64>>();
    let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(quaternion_sum));
    let mean = Isometry3::from_parts(Translation3::from(position), rotation);
    let spread_m = estimates
        .iter()
        .map(|e| (e.translation.vector - position).norm())
        .fold(0.0, f64::max);
    let spread_deg = estimates
        .iter()
        .map(|e| e.rotation.angle_to(&rotation).to_degrees())
        .fold(0.0, f64::max);
    Some((mean, spread_m, spread_deg))
}

/// What the table views measured, before it becomes a [`TablePose`].
#[derive(Clone, Debug)]
pub struct TableFit {
    /// Left-eye frame → table frame.
    pub left_eye_to_table: Isometry3<f64>,
    pub board_origin: [f64; 2],
    pub views: u32,
    pub rms_px: f64,
    pub spread_m: f64,
    pub spread_deg: f64,
}

impl TablePose {
    /// The pose written to the file, with the head position and look-at point the
    /// ideal rig's `[rig]` keys take.
    pub fn from_fit(fit: &TableFit, stereo: &StereoExtrinsics) -> Result<Self, CalibrationError> {
        let rotation: Matrix3<f64> = *fit.left_eye_to_table.rotation.to_rotation_matrix().matrix();
        let left_position = fit.left_eye_to_table.translation.vector;
        let head = head_position(&rotation, &left_position, stereo);
        let forward = rotation * Vector3::z();
        if forward.z >= -1e-6 || head.z <= 0.0 {
            return Err(CalibrationError::Failed(format!(
                "the table views put the head at height {:.3} m looking {} the table: \
                 the board must lie flat on the table, below the head",
                head.z,
                if forward.z >= -1e-6 {
                    "away from"
                } else {
                    "up at"
                }
            )));
        }
        let along = -head.z / forward.z;
        let look_at = head + forward * along;
        Ok(Self {
            left_eye_rotation: rows_from_matrix(
                &Rotation3::from_matrix_unchecked(rotation).into_inner(),
            ),
            left_eye_position_m: left_position.into(),
            head_position: head.into(),
            look_at: [look_at.x, look_at.y, 0.0],
            board_origin_m: fit.board_origin,
            views: fit.views,
            rms_px: fit.rms_px,
            spread_m: fit.spread_m,
            spread_deg: fit.spread_deg,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::tests::ideal;

    #[test]
    fn the_board_frame_maps_rows_towards_the_robot_and_its_normal_down() {
        let t = board_to_table([0.1, 0.2]);
        let p = t * nalgebra::Point3::new(0.03, 0.05, 0.0);
        assert!((p.coords - Vector3::new(0.13, 0.15, 0.0)).norm() < 1e-12);
        let normal = t.rotation * Vector3::z();
        assert!((normal + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn the_centred_origin_puts_the_board_centre_on_the_table_centre() {
        let board = Board {
            columns: 9,
            rows: 6,
            square_m: 0.03,
        };
        let t = board_to_table(centred_board_origin(&board));
        let centre = t * nalgebra::Point3::new(4.0 * 0.03, 2.5 * 0.03, 0.0);
        assert!(centre.coords.norm() < 1e-12, "{centre}");
    }

    #[test]
    fn the_mean_of_close_poses_and_its_spread() {
        let a = Isometry3::new(Vector3::new(0.0, 0.0, 1.0), Vector3::new(0.0, 0.0, 0.01));
        let b = Isometry3::new(Vector3::new(0.0, 0.002, 1.0), Vector3::new(0.0, 0.0, -0.01));
        let (m, spread_m, spread_deg) = mean_pose(&[a, b]).unwrap();
        assert!((m.translation.vector - Vector3::new(0.0, 0.001, 1.0)).norm() < 1e-12);
        assert!(m.rotation.angle() < 1e-9);
        assert!((spread_m - 0.001).abs() < 1e-12);
        assert!((spread_deg - 0.01f64.to_degrees()).abs() < 1e-6);
        assert!(mean_pose(&[]).is_none());
    }

    #[test]
    fn a_head_looking_down_gets_its_middle_eye_and_look_at_point() {
        let stereo = ideal().stereo; // right eye 60 mm to the left eye's right
        // Left eye at (-0.03, -0.35, 0.7), x along table x, looking straight at the
        // table point (−0.03, 0.05, 0): pitch chosen so z = (0, 0.4, −0.7)/|…|.
        let forward = Vector3::new(0.0, 0.4, -0.7).normalize();
        let right = Vector3::x();
        let down = forward.cross(&right);
        let rotation = Matrix3::from_columns(&[right, down, forward]);
        let fit = TableFit {
            left_eye_to_table: Isometry3::from_parts(
                Translation3::new(-0.03, -0.35, 0.7),
                UnitQuaternion::from_matrix(&rotation),
            ),
            board_origin: [0.0, 0.0],
            views: 1,
            rms_px: 0.1,
            spread_m: 0.0,
            spread_deg: 0.0,
        };
        let pose = TablePose::from_fit(&fit, &stereo).unwrap();
        let near = |a: [f64; 3], b: [f64; 3]| (Vector3::from(a) - Vector3::from(b)).norm() < 1e-9;
        assert!(near(pose.head_position, [0.0, -0.35, 0.7]), "{pose:?}");
        assert!(near(pose.look_at, [0.0, 0.05, 0.0]), "{pose:?}");
        let mut c = ideal();
        c.table = Some(pose.clone());
        c.validate().unwrap();
        let mut moved = pose;
        moved.head_position[0] += 0.01;
        c.table = Some(moved);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("table.head_position"), "{e}");
    }
}

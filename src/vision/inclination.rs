//! The hand's pitch from the depths of two points along its axis (seed 4.4, 5.3).
//!
//! The seed found no landmark on the hand other than the tip that both eyes agree
//! on; the endpoint module supplies a second one, the middle of the hand a fixed
//! image distance back along the axis from the tip, and both are triangulated. The
//! pitch is then the angle of the axis-point→tip vector out of a reference plane.

use crate::geometry::Rig;
use crate::units::{HeadPoint, Meters};

/// Below this separation the two points' depth noise (about a centimetre each on
/// the default rig) swamps the angle: no pitch is given.
pub const MIN_AXIS_SPAN: Meters = Meters(0.02);

/// Angle of `from → to` out of the plane normal to `normal_axis` (a unit vector),
/// positive along it. `None` when the points are too close or not finite.
fn pitch_along(from: [f64; 3], to: [f64; 3], normal_axis: [f64; 3]) -> Option<f64> {
    let v = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
    let length = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if !length.is_finite() || length < MIN_AXIS_SPAN.0 {
        return None;
    }
    let along = v[0] * normal_axis[0] + v[1] * normal_axis[1] + v[2] * normal_axis[2];
    Some((along / length).clamp(-1.0, 1.0).asin())
}

/// The hand's pitch in the head frame, radians: the angle of the axis-point→tip
/// vector out of the head's x–y plane, positive when the tip is farther from the eyes
/// than the axis point (the convention of `HandPercept::inclination`).
pub fn head_pitch(axis_point: HeadPoint, tip: HeadPoint) -> Option<f64> {
    pitch_along(
        [axis_point.x, axis_point.y, axis_point.z],
        [tip.x, tip.y, tip.z],
        [0.0, 0.0, 1.0],
    )
}

/// The hand's pitch below the table's horizontal, radians, positive when the tip is
/// lower than the axis point (pointing down; the convention of `HandState`).
pub fn table_pitch(rig: &Rig, axis_point: HeadPoint, tip: HeadPoint) -> Option<f64> {
    let a = rig.head_to_table(axis_point);
    let t = rig.head_to_table(tip);
    pitch_along([a.x, a.y, a.z], [t.x, t.y, t.z], [0.0, 0.0, -1.0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CameraId;
    use crate::geometry::RigConfig;
    use crate::units::TablePoint;
    use crate::vision::triangulation::triangulate;

    #[test]
    fn pitch_in_the_head_frame() {
        let axis = HeadPoint::new(0.0, 0.0, 0.70);
        let level = head_pitch(axis, HeadPoint::new(0.0, 0.10, 0.70)).unwrap();
        assert!(level.abs() < 1e-12);
        let away = head_pitch(axis, HeadPoint::new(0.0, 0.10, 0.80)).unwrap();
        assert!((away - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let towards = head_pitch(axis, HeadPoint::new(0.10, 0.0, 0.60)).unwrap();
        assert!((towards + std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(head_pitch(axis, HeadPoint::new(0.0, 0.005, 0.705)), None);
        assert_eq!(head_pitch(axis, HeadPoint::new(f64::NAN, 0.0, 0.8)), None);
    }

    /// A finger pointing 30° down at the table, seen by the default rig, is measured
    /// as 30° from the two points' triangulated depths.
    #[test]
    fn pitch_of_a_pointing_hand_from_its_two_images() {
        let rig = Rig::from_config(&RigConfig::default()).unwrap();
        let down = 30f64.to_radians();
        let wrist_side = TablePoint::new(0.05, 0.22, 0.15);
        let tip = TablePoint::new(
            wrist_side.x,
            wrist_side.y - 0.10 * down.cos(),
            wrist_side.z - 0.10 * down.sin(),
        );
        let ranged = |p: TablePoint| {
            let l = rig.project(CameraId::Left, p).unwrap();
            let r = rig.project(CameraId::Right, p).unwrap();
            triangulate(&rig, l, r).unwrap()
        };
        let (a, t) = (ranged(wrist_side), ranged(tip));
        let pitch = table_pitch(&rig, a, t).unwrap();
        assert!((pitch - down).abs() < 1e-9, "pitch {}", pitch.to_degrees());
        // The tip comes towards the robot, i.e. nearer the eyes: negative in the head frame.
        assert!(head_pitch(a, t).unwrap() < 0.0);
    }
}

//! The head's kinematics: pan and tilt about a neck point turn the rest rig (`[rig]`,
//! the head at pan = tilt = 0) into the rig of one instant, and back: the pose that
//! brings a table point onto the middle eye's axis.

use super::{MAX_PAN_DEG, MAX_TILT_DEG};
use crate::geometry::Rig;
use crate::units::{HeadPoint, TablePoint};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The head's pose: pan and tilt about the neck, degrees (see [`crate::head`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HeadPose {
    /// Turn about the table's vertical axis through the neck, degrees; positive turns
    /// left (counter-clockwise seen from above).
    pub pan_deg: f64,
    /// Turn about the head's horizontal axis through the neck, degrees; positive looks up.
    pub tilt_deg: f64,
}

impl HeadPose {
    /// A checked pose: finite, |pan| ≤ 180°, |tilt| ≤ 90°; the error says which is wrong.
    pub fn new(pan_deg: f64, tilt_deg: f64) -> Result<Self, String> {
        if !(pan_deg.is_finite() && pan_deg.abs() <= MAX_PAN_DEG) {
            return Err(format!(
                "pan_deg = {pan_deg}: must be a number from -{MAX_PAN_DEG} to {MAX_PAN_DEG}"
            ));
        }
        if !(tilt_deg.is_finite() && tilt_deg.abs() <= MAX_TILT_DEG) {
            return Err(format!(
                "tilt_deg = {tilt_deg}: must be a number from -{MAX_TILT_DEG} to {MAX_TILT_DEG}"
            ));
        }
        Ok(Self { pan_deg, tilt_deg })
    }

    /// The larger of the pan and tilt differences to `other`, degrees.
    pub fn angle_to(&self, other: &HeadPose) -> f64 {
        (self.pan_deg - other.pan_deg)
            .abs()
            .max((self.tilt_deg - other.tilt_deg).abs())
    }

    /// The pose a share `s` (0..1) of the way from `self` to `to`.
    pub fn lerp(&self, to: &HeadPose, s: f64) -> HeadPose {
        HeadPose {
            pan_deg: self.pan_deg + (to.pan_deg - self.pan_deg) * s,
            tilt_deg: self.tilt_deg + (to.tilt_deg - self.tilt_deg) * s,
        }
    }
}

/// The head on its neck: the rest rig and the point it turns about.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadMount {
    rest: Rig,
    neck: TablePoint,
}

/// Iterations of [`HeadMount::pose_towards`]: each one removes most of the error left
/// by the neck's offset from the eyes; a handful reach micro-degrees.
const AIM_ITERATIONS: usize = 12;

impl HeadMount {
    /// `rest` is the rig at pan = tilt = 0; `neck` the point it turns about (`None`: the
    /// middle eye).
    pub fn new(rest: Rig, neck: Option<TablePoint>) -> Self {
        let neck = neck.unwrap_or_else(|| rest.head_to_table(HeadPoint::new(0.0, 0.0, 0.0)));
        Self { rest, neck }
    }

    /// The rig at pan = tilt = 0.
    pub fn rest(&self) -> &Rig {
        &self.rest
    }

    /// The neck point, table frame.
    pub fn neck(&self) -> TablePoint {
        self.neck
    }

    /// The head → table transform at `pose`.
    pub fn head_to_table(&self, pose: HeadPose) -> Isometry3<f64> {
        let rest = self.rest.head_to_table_isometry();
        // The rest head's x axis is horizontal by construction (`Rig::from_config`).
        let right = rest.rotation * Vector3::x_axis();
        let tilt = UnitQuaternion::from_axis_angle(&right, pose.tilt_deg.to_radians());
        let pan = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pose.pan_deg.to_radians());
        let neck = Translation3::from(self.neck.to_na().coords);
        let turn =
            neck * Isometry3::from_parts(Translation3::identity(), pan * tilt) * neck.inverse();
        turn * rest
    }

    /// The rig at `pose`.
    pub fn rig_at(&self, pose: HeadPose) -> Rig {
        if pose == HeadPose::default() {
            return self.rest.clone();
        }
        self.rest.with_head_to_table(self.head_to_table(pose))
    }

    /// The pose whose middle eye looks straight at `target` (the point then sits on
    /// both eyes' image centre line, seen by both), within the pan and tilt limits;
    /// `None` for a target at the neck.
    pub fn pose_towards(&self, target: TablePoint) -> Option<HeadPose> {
        if (target.to_na() - self.neck.to_na()).norm() < 1e-6 {
            return None;
        }
        let mut pose = HeadPose::default();
        for _ in 0..AIM_ITERATIONS {
            let head = self
                .head_to_table(pose)
                .inverse_transform_point(&target.to_na());
            // Head frame: x right, y down, z forward.
            let right_of_axis = head.x.atan2(head.z).to_degrees();
            let above_axis = (-head.y).atan2(head.x.hypot(head.z)).to_degrees();
            pose = HeadPose {
                pan_deg: (pose.pan_deg - right_of_axis).clamp(-MAX_PAN_DEG, MAX_PAN_DEG),
                tilt_deg: (pose.tilt_deg + above_axis).clamp(-MAX_TILT_DEG, MAX_TILT_DEG),
            };
        }
        Some(pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::CameraId;
    use crate::geometry::RigConfig;

    fn mount(neck: Option<TablePoint>) -> HeadMount {
        HeadMount::new(Rig::from_config(&RigConfig::default()).unwrap(), neck)
    }

    #[test]
    fn rest_pose_is_the_configured_rig() {
        let m = mount(Some(TablePoint::new(0.0, -0.45, 0.55)));
        let rest = m.rig_at(HeadPose::default());
        assert_eq!(&rest, m.rest());
        let iso = m.head_to_table(HeadPose::default());
        let p = HeadPoint::new(0.1, 0.2, 0.7);
        assert!(
            TablePoint::from_na(iso * p.to_na())
                .distance(m.rest().head_to_table(p))
                .0
                < 1e-12
        );
    }

    #[test]
    fn positive_pan_turns_left_and_positive_tilt_looks_up() {
        let m = mount(None);
        let axis = |pose: HeadPose| m.rig_at(pose).head_dir_to_table(Vector3::z());
        let rest = axis(HeadPose::default());
        let left = axis(HeadPose::new(20.0, 0.0).unwrap());
        let up = axis(HeadPose::new(0.0, 10.0).unwrap());
        assert!(left.x < rest.x - 0.1, "{left:?} vs {rest:?}");
        assert!((left.z - rest.z).abs() < 1e-12, "pan keeps the pitch");
        assert!(up.z > rest.z + 0.1, "{up:?} vs {rest:?}");
        // A pan by θ turns the axis by θ about the vertical.
        let heading = |v: Vector3<f64>| v.y.atan2(v.x).to_degrees();
        assert!((heading(left) - heading(rest) - 20.0).abs() < 1e-9);
    }

    #[test]
    fn the_neck_stays_put_and_the_eyes_swing_about_it() {
        let neck = TablePoint::new(0.0, -0.42, 0.60);
        let m = mount(Some(neck));
        let pose = HeadPose::new(-25.0, 12.0).unwrap();
        let iso = m.head_to_table(pose);
        let rest = m.rest().head_to_table_isometry();
        let neck_in_head = rest.inverse_transform_point(&neck.to_na());
        assert!(((iso * neck_in_head) - neck.to_na()).norm() < 1e-12);
        let eye_rest = m.rest().eye_position(CameraId::Left);
        let eye_now = m.rig_at(pose).eye_position(CameraId::Left);
        assert!(eye_rest.distance(eye_now).0 > 0.01);
        assert!(
            (eye_rest.distance(neck).0 - eye_now.distance(neck).0).abs() < 1e-12,
            "the eye keeps its distance to the neck"
        );
    }

    #[test]
    fn pose_towards_puts_the_target_on_the_axis() {
        for neck in [None, Some(TablePoint::new(0.02, -0.45, 0.58))] {
            let m = mount(neck);
            for target in [
                TablePoint::new(0.45, 0.10, 0.0),
                TablePoint::new(-0.40, 0.30, 0.05),
                TablePoint::new(0.0, 0.10, 0.0),
            ] {
                let pose = m.pose_towards(target).unwrap();
                let rig = m.rig_at(pose);
                let head = rig.table_to_head(target);
                assert!(head.z > 0.0);
                assert!(head.x.abs() / head.z < 1e-6, "{target:?}: {head:?}");
                assert!(head.y.abs() / head.z < 1e-6, "{target:?}: {head:?}");
                for cam in CameraId::BOTH {
                    let px = rig.project(cam, target).unwrap();
                    assert!(rig.intrinsics.contains(px));
                }
            }
        }
        let m = mount(None);
        // The rest rig looks at (0, 0.10, 0): no turn needed.
        let pose = m.pose_towards(TablePoint::new(0.0, 0.10, 0.0)).unwrap();
        assert!(pose.angle_to(&HeadPose::default()) < 1e-6, "{pose:?}");
        // Something at the robot's right needs a turn to the right: negative pan.
        assert!(
            m.pose_towards(TablePoint::new(0.5, 0.1, 0.0))
                .unwrap()
                .pan_deg
                < -10.0
        );
    }

    #[test]
    fn poses_out_of_range_are_refused_by_name() {
        assert!(
            HeadPose::new(181.0, 0.0)
                .unwrap_err()
                .starts_with("pan_deg")
        );
        assert!(
            HeadPose::new(0.0, -91.0)
                .unwrap_err()
                .starts_with("tilt_deg")
        );
        assert!(
            HeadPose::new(f64::NAN, 0.0)
                .unwrap_err()
                .starts_with("pan_deg")
        );
    }
}

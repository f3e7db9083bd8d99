//! The synthetic hand's geometry: a forearm, a palm, an extended index finger and
//! three curled fingers plus a tucked thumb, all as capsules, built from the two
//! points a scenario gives (index fingertip and wrist). Palm down, back of the hand up.

use super::scenario::HandPose;
use nalgebra::{Point3, Vector3};

/// Capsules the forearm is drawn with (one long one would cull poorly).
pub const FOREARM_PIECES: usize = 8;
/// Radius of the forearm, metres.
pub const FOREARM_RADIUS_M: f64 = 0.030;
/// How far the forearm runs from the wrist: far enough to leave the view of both eyes.
pub const FOREARM_LENGTH_M: f64 = 0.90;
/// Half the palm's thickness, metres (the palm is three side-by-side capsules of this radius).
pub const PALM_RADIUS_M: f64 = 0.017;
/// Half the distance between the palm's two capsules at the knuckles, metres.
pub const PALM_HALF_WIDTH_M: f64 = 0.022;
/// Radius of a finger, metres.
pub const FINGER_RADIUS_M: f64 = 0.0095;
/// Length of the extended index finger (knuckle to tip), metres; shortened on short hands.
pub const INDEX_LENGTH_M: f64 = 0.075;
/// The index finger never takes more than this share of the wrist–tip distance.
pub const MAX_INDEX_SHARE: f64 = 0.45;
/// How far a curled finger reaches forward and down from its knuckle, metres.
pub const CURLED_REACH_M: f64 = 0.022;
/// Sideways spacing of the curled fingers' knuckles, metres: they span the palm.
pub const CURLED_SPACING_M: f64 = 2.0 * PALM_HALF_WIDTH_M / 3.0;
/// How far each further curled finger's knuckle sits back, metres (a hand's knuckle arc).
pub const CURLED_STAGGER_M: f64 = 0.004;
/// How much the forearm turns towards the human's side (+y) and up, so that it always
/// leaves the view beyond the far edge of the table, whatever way the hand points.
pub const FOREARM_PULL: f64 = 0.6;
/// Upward share of the forearm's pull (the elbow is above the table).
pub const FOREARM_RISE: f64 = 0.35;

/// A capsule: all points within `radius` of the segment `a`–`b`, table frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule {
    /// One end of the axis.
    pub a: Point3<f64>,
    /// The other end of the axis.
    pub b: Point3<f64>,
    /// Radius, metres.
    pub radius: f64,
}

/// Every capsule of the hand at `pose`, appended to `out` (cleared first), so the
/// renderer reuses one buffer frame after frame.
pub fn hand_capsules(pose: &HandPose, out: &mut Vec<Capsule>) {
    out.clear();
    let tip = pose.tip.to_na();
    let wrist = pose.wrist.to_na();
    let along = tip - wrist;
    let length = along.norm();
    if length <= f64::EPSILON {
        return;
    }
    let forward = along / length;
    // Sideways in the table plane; straight-down pointing falls back to table x.
    let side = forward
        .cross(&Vector3::z())
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::x);
    let up = side.cross(&forward);

    let index_length = INDEX_LENGTH_M.min(length * MAX_INDEX_SHARE);
    let knuckle = tip - forward * index_length;

    // Forearm: from the wrist back out of view, bent towards the human's side.
    let back = -forward + Vector3::new(0.0, FOREARM_PULL, FOREARM_PULL * FOREARM_RISE);
    let back = back.try_normalize(1e-9).unwrap_or_else(Vector3::y);
    // In short pieces, so each one's screen rectangle stays tight around it.
    let piece = FOREARM_LENGTH_M / FOREARM_PIECES as f64;
    for k in 0..FOREARM_PIECES {
        out.push(Capsule {
            a: wrist + back * (piece * k as f64),
            b: wrist + back * (piece * (k + 1) as f64),
            radius: FOREARM_RADIUS_M,
        });
    }

    // Palm: three capsules side by side from the wrist to the knuckles; the index
    // knuckle is on the `side` edge of the palm, so the finger runs along that edge.
    let palm_centre = knuckle - side * PALM_HALF_WIDTH_M;
    for s in [-1.0, 0.0, 1.0] {
        out.push(Capsule {
            a: wrist + side * (s * PALM_HALF_WIDTH_M * 0.7) - side * PALM_HALF_WIDTH_M * 0.5,
            b: palm_centre + side * (s * PALM_HALF_WIDTH_M),
            radius: PALM_RADIUS_M,
        });
    }

    // The extended index finger.
    out.push(Capsule {
        a: knuckle,
        b: tip - forward * FINGER_RADIUS_M,
        radius: FINGER_RADIUS_M,
    });

    // Middle, ring and little finger, curled under the palm.
    for n in 1..=3 {
        let k = knuckle
            - side * (n as f64 * CURLED_SPACING_M)
            - forward * (n as f64 * CURLED_STAGGER_M);
        out.push(Capsule {
            a: k,
            b: k + forward * (CURLED_REACH_M * 0.5) - up * CURLED_REACH_M,
            radius: FINGER_RADIUS_M,
        });
    }

    // Thumb, tucked along the palm's other edge.
    let thumb_root = wrist + side * (PALM_HALF_WIDTH_M * 1.2) + forward * (length * 0.15);
    out.push(Capsule {
        a: thumb_root,
        b: knuckle - forward * 0.01 + side * (FINGER_RADIUS_M * 0.5) - up * 0.012,
        radius: FINGER_RADIUS_M * 1.1,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::TablePoint;

    fn distance_to_segment(p: Point3<f64>, c: &Capsule) -> f64 {
        let ab = c.b - c.a;
        let h = ((p - c.a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        (p - (c.a + ab * h)).norm()
    }

    #[test]
    fn the_index_fingertip_is_the_hands_forward_end() {
        let pose = HandPose {
            tip: TablePoint::new(0.05, 0.02, 0.06),
            wrist: TablePoint::new(0.07, 0.20, 0.12),
        };
        let mut caps = Vec::new();
        hand_capsules(&pose, &mut caps);
        assert_eq!(caps.len(), FOREARM_PIECES + 8);
        let tip = pose.tip.to_na();
        // The tip is on the surface of the index finger…
        let index = caps[FOREARM_PIECES + 3];
        assert!((distance_to_segment(tip, &index) - index.radius).abs() < 1e-9);
        // …and no part of the hand reaches further along the pointing direction.
        let forward = pose.direction();
        let reach =
            |c: &Capsule| (c.a - tip).dot(&forward).max((c.b - tip).dot(&forward)) + c.radius;
        for c in &caps {
            assert!(reach(c) <= 1e-9, "{c:?} sticks out beyond the fingertip");
        }
        // The forearm leaves towards the human's side, far beyond the working area.
        assert!(caps[FOREARM_PIECES - 1].b.y > 0.8);
    }
}

//! The gap between a hand's surface and an object's solid: one measure of contact for
//! the touch detector (`memory/detectors/touch.rs`) and for the situation model, which
//! lets only a hand in contact displace a resting object.
//!
//! The tip alone is not the hand: a finger laid over a box's top touches it with its
//! underside while its tip hangs past the edge, a box's flat top is nearer a finger
//! over its edge than the sphere of its radius, and a hand closing over an object from
//! above or behind meets it with its palm and curled fingers before its fingertip gets
//! there.

use crate::situation::moment::Shape;
use crate::units::Meters;
use nalgebra::{Point3, Vector3};

/// Length of the extended finger, from its tip back to the knuckle, metres (an adult
/// index finger).
pub const FINGER_LENGTH_M: f64 = 0.07;
/// Radius of the extended finger, metres (half an adult finger's thickness).
pub const FINGER_RADIUS_M: f64 = 0.009;
/// Points along the finger's axis at which the gap is measured: 7 mm apart, fine beside
/// the smallest objects' 1.5 cm radius.
const FINGER_SAMPLES: usize = 9;
/// The widest palm believed, half its width, metres: a large adult hand is 10 cm
/// across. A wider measurement has taken in the arm or what the hand holds (its regions
/// merge), and would make the whole neighbourhood touched.
pub const MAX_PALM_HALF_WIDTH_M: f64 = 0.05;

/// What of a hand can touch: its tip, the direction it points in (towards the tip) and,
/// once measured, half its palm's width. Table frame, metres.
#[derive(Clone, Copy, Debug)]
pub struct HandSurface {
    pub tip: Point3<f64>,
    pub direction: Vector3<f64>,
    pub palm_half_width: Option<f64>,
}

/// An object as a solid: the shape its name gives, of its radius. Table frame, metres.
#[derive(Clone, Copy, Debug)]
pub struct ObjectSolid {
    pub centre: Point3<f64>,
    pub radius: f64,
    pub shape: Shape,
}

/// The gap between a hand's surface and an object's solid, metres (negative when the
/// measurements overlap). The object is the solid its shape names, of its radius: a
/// ball a sphere; a box or a cylinder an upright cylinder as high as it is wide, whose
/// flat top and round side hold for a box at any turn about the vertical (its corners,
/// reaching further, are not assumed); an object of unknown or other shape a sphere.
/// The finger is a capsule of [`FINGER_RADIUS_M`] whose far end is the tip, back along
/// the hand's direction for [`FINGER_LENGTH_M`]; a hand with no usable direction is its
/// tip alone. The palm, once measured, is a sphere of the measured half-width (at most
/// [`MAX_PALM_HALF_WIDTH_M`]) whose front touches the finger's knuckle end: it lies
/// behind the tip along the measured direction, and so below it as much as the hand is
/// inclined. The gap is the nearer of the finger's and the palm's.
pub fn hand_gap(hand: &HandSurface, object: &ObjectSolid) -> Meters {
    let tip = hand.tip;
    let Some(forward) = hand
        .direction
        .try_normalize(f64::EPSILON)
        .filter(|d| d.iter().all(|c| c.is_finite()))
    else {
        return Meters(object.distance_to(tip));
    };
    let near_end = tip - forward * FINGER_RADIUS_M;
    let span = FINGER_LENGTH_M - FINGER_RADIUS_M;
    let nearest = (0..FINGER_SAMPLES)
        .map(|k| {
            let back = span * k as f64 / (FINGER_SAMPLES - 1) as f64;
            object.distance_to(near_end - forward * back)
        })
        .fold(f64::INFINITY, f64::min);
    let finger = nearest - FINGER_RADIUS_M;
    let palm = hand
        .palm_half_width
        .map(|w| w.min(MAX_PALM_HALF_WIDTH_M))
        .filter(|r| r.is_finite() && *r > 0.0)
        .map(|r| object.distance_to(tip - forward * (FINGER_LENGTH_M + r)) - r);
    Meters(palm.map_or(finger, |palm| finger.min(palm)))
}

impl ObjectSolid {
    /// Distance from `p` to the solid (see [`hand_gap`]), 0 inside it.
    pub fn distance_to(&self, p: Point3<f64>) -> f64 {
        let centre = self.centre;
        let radius = self.radius;
        match self.shape {
            Shape::Ball | Shape::Other | Shape::Unknown => ((p - centre).norm() - radius).max(0.0),
            Shape::Box | Shape::Cylinder => {
                let across = (p.x - centre.x).hypot(p.y - centre.y);
                let beside = (across - radius).max(0.0);
                let above_or_below = ((p.z - centre.z).abs() - radius).max(0.0);
                beside.hypot(above_or_below)
            }
        }
    }
}

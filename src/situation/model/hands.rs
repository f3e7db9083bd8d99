//! The human's hands in the model: measured from hand percepts, followed frame to
//! frame by a gated assignment on the predicted tip, and the occlusion test (does a
//! hand's body come between the middle eye and an object).

use super::kinematics::Kinematics;
use super::{SituationError, SituationModel, finite_head, seen_since};
use crate::assignment::assign;
use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::situation::contact::HandSurface;
use crate::situation::moment::HandId;
use crate::situation::track::{TRACKING_GATE, TrackLife};
use crate::units::{Rgb8, TablePoint};
use crate::vision::percept::HandPercept;
use nalgebra::{Point3, Vector3};

/// Direction a hand is given when no percept says where it points: from the human's
/// side towards the robot.
const DEFAULT_HAND_DIRECTION: [f64; 3] = [0.0, -1.0, 0.0];
/// Shorter vectors than this have no direction.
const MIN_DIRECTION_NORM: f64 = 1e-9;

#[derive(Clone, Debug)]
pub(super) struct ModelHand {
    pub(super) id: HandId,
    pub(super) kinematics: Kinematics,
    pub(super) direction: Vector3<f64>,
    /// Along the extended finger towards the tip, unit, smoothed as `direction` is: the
    /// ray pointing casts (`direction` runs to the palm's middle, the palm's axis, which
    /// contact and occlusion use).
    pub(super) finger_direction: Vector3<f64>,
    pub(super) inclination: f64,
    /// Half the palm's width, metres, smoothed as the direction is; `None` until a
    /// percept measured it.
    pub(super) palm_half_width: Option<f64>,
    pub(super) life: TrackLife,
    pub(super) first_seen: SessionTime,
    pub(super) last_seen: SessionTime,
}

impl ModelHand {
    /// What of it can touch an object (`situation::contact`).
    pub(super) fn surface(&self) -> HandSurface {
        HandSurface {
            tip: self.kinematics.position,
            direction: self.direction,
            palm_half_width: self.palm_half_width,
        }
    }
}

/// A hand percept in table coordinates.
pub(super) struct HandMeasurement {
    pub(super) tip: Point3<f64>,
    /// Unit vector towards the tip.
    pub(super) direction: Vector3<f64>,
    /// Unit vector along the finger towards the tip: the percept's finger direction,
    /// else `direction`.
    pub(super) finger_direction: Vector3<f64>,
    /// Pitch below the horizontal, when the hand's axis was ranged.
    pub(super) inclination: Option<f64>,
    /// Half the palm's width, metres, when the percept measured it.
    pub(super) palm_half_width: Option<f64>,
    pub(super) mean_colour: Rgb8,
    pub(super) first_seen: SessionTime,
}

impl SituationModel {
    pub(super) fn measure_hand(
        &self,
        index: usize,
        p: &HandPercept,
    ) -> Result<HandMeasurement, SituationError> {
        let bad = |problem| SituationError::BadPercept {
            kind: "hand",
            index,
            problem,
        };
        if !finite_head(p.tip) {
            return Err(bad("tip is not a finite point"));
        }
        if !p.direction.iter().all(|v| v.is_finite()) {
            return Err(bad("direction is not a finite vector"));
        }
        let tip = self.rig.head_to_table(p.tip).to_na();
        let axis = match p.axis_point {
            Some(a) if !finite_head(a) => return Err(bad("axis point is not a finite point")),
            Some(a) => Some(self.rig.head_to_table(a).to_na()),
            None => None,
        };
        // With a ranged axis point the direction is a true 3-D one and gives the pitch;
        // without, the percept's direction is only known in the image, so it is laid
        // flat on the table and the pitch is left as it was.
        let ranged = axis.and_then(|a| unit(tip - a));
        let (direction, inclination) = match ranged {
            Some(d) => (d, Some((-d.z).clamp(-1.0, 1.0).asin())),
            None => {
                let d = self.rig.head_dir_to_table(Vector3::from(p.direction));
                let flat = unit(Vector3::new(d.x, d.y, 0.0))
                    .unwrap_or(Vector3::from(DEFAULT_HAND_DIRECTION));
                (flat, None)
            }
        };
        let finger_direction = match p.finger_direction {
            Some(f) if !f.iter().all(|v| v.is_finite()) => {
                return Err(bad("finger direction is not a finite vector"));
            }
            Some(f) => unit(self.rig.head_dir_to_table(Vector3::from(f))).unwrap_or(direction),
            None => direction,
        };
        let palm_half_width = match p.palm_half_width {
            Some(w) if !(w.0.is_finite() && w.0 >= 0.0) => {
                return Err(bad("palm half-width is not a finite length"));
            }
            w => w.map(|w| w.0),
        };
        Ok(HandMeasurement {
            tip,
            direction,
            finger_direction,
            inclination,
            palm_half_width,
            mean_colour: p.mean_colour,
            first_seen: p.first_seen,
        })
    }

    pub(super) fn confirmed_hands(&self) -> impl Iterator<Item = &ModelHand> {
        self.hands.iter().filter(|h| h.life.is_confirmed())
    }

    /// Whether a hand unseen in the pair at `now` was last seen at the edge of an eye's
    /// view: it has left the view. The model still holds it (a carried object that left
    /// with it is found again through it), but the moment no longer reports it, as held
    /// it would stay frozen at the border while the real one goes on moving away.
    pub(super) fn left_the_view(&self, hand: &ModelHand, now: SessionTime) -> bool {
        hand.last_seen < now && at_view_border(&self.rig, hand.kinematics.position)
    }

    pub(super) fn update_hands(&mut self, t: SessionTime, measured: &[HandMeasurement]) {
        let rules = self.config.hand_hysteresis();
        let gate = self.config.hand_gate_m;
        let assignment = assign(
            measured.len(),
            self.hands.len(),
            |r, c| {
                let predicted = self.hands[c].kinematics.predicted(t);
                Some((measured[r].tip - predicted).norm() / gate)
            },
            &TRACKING_GATE,
        );
        for &(r, c, _) in &assignment.pairs {
            let m = &measured[r];
            let hand = &mut self.hands[c];
            hand.kinematics.correct(m.tip, t, &self.config);
            let blended =
                hand.direction + (m.direction - hand.direction) * self.config.smoothing_alpha;
            hand.direction = unit(blended).unwrap_or(m.direction);
            let blended = hand.finger_direction
                + (m.finger_direction - hand.finger_direction) * self.config.smoothing_alpha;
            hand.finger_direction = unit(blended).unwrap_or(m.finger_direction);
            if let Some(pitch) = m.inclination {
                hand.inclination += (pitch - hand.inclination) * self.config.smoothing_alpha;
            }
            if let Some(width) = m.palm_half_width {
                let last = hand.palm_half_width.unwrap_or(width);
                hand.palm_half_width = Some(last + (width - last) * self.config.smoothing_alpha);
            }
            hand.life.hit(rules);
            hand.last_seen = t;
        }
        for &c in &assignment.unpaired_columns {
            self.hands[c].life.miss();
        }
        self.hands.retain(|h| !h.life.is_expired(rules));
        for m in assignment.unpaired_rows.iter().map(|&r| &measured[r]) {
            let id = HandId(self.next_hand_id);
            self.next_hand_id = self.next_hand_id.wrapping_add(1).max(1);
            self.hands.push(ModelHand {
                id,
                kinematics: Kinematics::new(m.tip, t),
                direction: m.direction,
                finger_direction: m.finger_direction,
                inclination: m.inclination.unwrap_or(0.0),
                palm_half_width: m.palm_half_width,
                life: TrackLife::born(rules),
                first_seen: seen_since(m.first_seen, t),
                last_seen: t,
            });
        }
    }

    /// Whether a hand's body, or its tip, passes within the occlusion radius of the
    /// object or of the middle eye's line of sight to it.
    pub(super) fn hand_hides(
        &self,
        hand: &ModelHand,
        centre: Point3<f64>,
        radius: f64,
        eye: Point3<f64>,
    ) -> bool {
        let tip = hand.kinematics.position;
        let wrist = tip - hand.direction * self.config.hand_length_m;
        segment_distance(tip, wrist, eye, centre) <= self.config.occlusion_radius_m + radius
    }
}

/// How near the image border a hand's tip must have been last seen to have left the
/// view when it is no longer seen, pixels: about what a hand moving at 0.3 m/s crosses
/// in two frames at the table's distance.
const VIEW_EXIT_BORDER_PX: f64 = 40.0;

/// Whether `p` (table frame) is outside either eye's image or within
/// [`VIEW_EXIT_BORDER_PX`] of its border.
pub(super) fn at_view_border(rig: &Rig, p: Point3<f64>) -> bool {
    !rig.both_eyes_see_inset(
        TablePoint::from_na(p),
        VIEW_EXIT_BORDER_PX,
        VIEW_EXIT_BORDER_PX,
    )
}

fn unit(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let norm = v.norm();
    (norm.is_finite() && norm > MIN_DIRECTION_NORM).then(|| v / norm)
}

/// Shortest distance between segments `p1–q1` and `p2–q2` (Ericson, Real-Time
/// Collision Detection, 5.1.9).
pub(super) fn segment_distance(
    p1: Point3<f64>,
    q1: Point3<f64>,
    p2: Point3<f64>,
    q2: Point3<f64>,
) -> f64 {
    const EPSILON: f64 = 1e-12;
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let (s, t) = if a <= EPSILON && e <= EPSILON {
        (0.0, 0.0)
    } else if a <= EPSILON {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPSILON {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPSILON {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_cases() {
        let cases = [
            // Crossing at right angles 1 apart.
            (
                [-1.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, -1.0, 1.0],
                [0.0, 1.0, 1.0],
                1.0,
            ),
            // Parallel, offset.
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 2.0, 0.0],
                [1.0, 2.0, 0.0],
                2.0,
            ),
            // End to end.
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [3.0, 0.0, 0.0],
                [4.0, 0.0, 0.0],
                2.0,
            ),
            // A degenerate segment (a point).
            (
                [0.5, 1.0, 0.0],
                [0.5, 1.0, 0.0],
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                1.0,
            ),
        ];
        let p = |[x, y, z]: [f64; 3]| Point3::new(x, y, z);
        for (p1, q1, p2, q2, expected) in cases {
            let d = segment_distance(p(p1), p(q1), p(p2), p(q2));
            assert!(
                (d - expected).abs() < 1e-12,
                "{p1:?}-{q1:?} to {p2:?}-{q2:?}: {d}"
            );
        }
    }
}

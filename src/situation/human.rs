//! The human across the table (seed 2, `stereobjecter (faces)`): whether someone is
//! there, where their head is in the table frame, and the side of the table they are on.
//!
//! The face stage hands over one [`FaceSighting`] per stereo pair it looked at (a few a
//! second); a sighting with a ranged head is evidence of the human, one without is
//! evidence against only where the head should have been visible. The human appears
//! after `appear_sightings` ranged sightings in a row and leaves after `leave_after_s`
//! of sightings that should have seen the head and did not. While the head is out of
//! both eyes' view (the robot looks down at the table) nothing speaks against them: the
//! model keeps them, at the last position, for `out_of_view_hold_s`.

use crate::frame::SessionTime;
use crate::geometry::Rig;
use crate::units::{Meters, TablePoint};
use crate::vision::face::FaceBox;
use serde::{Deserialize, Serialize};

/// `[human]`: how sightings of faces make the human.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HumanConfig {
    /// Ranged faces in a row before the human appears.
    pub appear_sightings: u32,
    /// Capture-time seconds of sightings that should have seen the head and did not,
    /// before the human leaves.
    pub leave_after_s: f64,
    /// Capture-time seconds the human is kept while their head is out of view.
    pub out_of_view_hold_s: f64,
    /// A hand (or object) percept within this distance of the face's head position is
    /// the human's head (face, neck, hair), not a hand or a thing on the table, metres.
    pub face_exclusion_radius_m: f64,
    /// Weight of a new head position against the smoothed one (1 = no smoothing).
    pub smoothing: f64,
}

impl Default for HumanConfig {
    fn default() -> Self {
        Self {
            appear_sightings: 2,
            leave_after_s: 1.5,
            out_of_view_hold_s: 60.0,
            face_exclusion_radius_m: 0.25,
            smoothing: 0.5,
        }
    }
}

/// A bad `[human]` setting.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("human.{key} = {value}: {why}")]
pub struct HumanConfigError {
    /// The key.
    pub key: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

impl HumanConfig {
    /// Refuses settings that make no sense.
    pub fn validate(&self) -> Result<(), HumanConfigError> {
        let bad = |key, value: f64, why| Err(HumanConfigError { key, value, why });
        if self.appear_sightings == 0 {
            return bad("appear_sightings", 0.0, "must be at least 1");
        }
        for (key, value) in [
            ("leave_after_s", self.leave_after_s),
            ("out_of_view_hold_s", self.out_of_view_hold_s),
            ("face_exclusion_radius_m", self.face_exclusion_radius_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(key, value, "must be a finite number ≥ 0");
            }
        }
        if !(self.smoothing > 0.0 && self.smoothing <= 1.0) {
            return bad("smoothing", self.smoothing, "must be in (0, 1]");
        }
        Ok(())
    }
}

/// What the face stage saw in one stereo pair.
#[derive(Clone, Debug)]
pub struct FaceSighting {
    /// The pair's capture time.
    pub t: SessionTime,
    /// Faces in the left eye, best first.
    pub left: Vec<FaceBox>,
    /// Faces in the right eye, best first.
    pub right: Vec<FaceBox>,
    /// The head of the best face paired across the eyes, table frame.
    pub head: Option<TablePoint>,
    /// The rig at the pair's head pose (what says whether a head was in view).
    pub rig: Rig,
}

/// Which side of the table the human is on, seen from the robot (table frame: x to the
/// robot's right, y away from it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TableSide {
    /// Across the table, facing the robot (y > 0, |y| ≥ |x|).
    Far,
    /// The robot's left (x < 0, |x| > |y|).
    RobotLeft,
    /// The robot's right (x > 0, |x| > |y|).
    RobotRight,
    /// On the robot's side (y < 0, |y| ≥ |x|): beside or behind it.
    Near,
}

impl TableSide {
    /// The side a head at `p` is on.
    pub fn of(p: TablePoint) -> Self {
        if p.y.abs() >= p.x.abs() {
            if p.y >= 0.0 {
                TableSide::Far
            } else {
                TableSide::Near
            }
        } else if p.x < 0.0 {
            TableSide::RobotLeft
        } else {
            TableSide::RobotRight
        }
    }
}

/// The human in the situation model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct HumanState {
    /// Someone is there now.
    pub present: bool,
    /// Their head (between the eyes), table frame, smoothed; when not present, where it
    /// was last.
    pub head: TablePoint,
    /// The side of the table the head is on.
    pub side: TableSide,
    /// Whether the last face sighting could see the head (false: the robot looks
    /// elsewhere and the human is held where they were).
    pub in_view: bool,
    /// When the current state began: the first sighting of this presence, or the first
    /// sighting that missed the head for the absence.
    pub since: SessionTime,
    /// The last sighting that saw the face.
    pub last_seen: SessionTime,
}

impl HumanState {
    /// The same state with its times moved by `dt` seconds (a stored moment put on the
    /// clock of the current session).
    pub fn shifted(mut self, dt: f64) -> Self {
        self.since.0 += dt;
        self.last_seen.0 += dt;
        self
    }
}

/// Sightings of faces made into the human.
#[derive(Clone, Debug)]
pub struct HumanTracker {
    config: HumanConfig,
    state: Option<HumanState>,
    /// Ranged sightings in a row, and the time of the first of them.
    run: u32,
    run_start: SessionTime,
    /// The head of the latest ranged sighting not yet confirmed, for the face rule.
    candidate: Option<(TablePoint, SessionTime)>,
    /// The first sighting that missed a head in view, since the last that saw it.
    missing_since: Option<SessionTime>,
}

impl HumanTracker {
    /// A tracker; the config should have passed [`HumanConfig::validate`].
    pub fn new(config: HumanConfig) -> Self {
        Self {
            config,
            state: None,
            run: 0,
            run_start: SessionTime(0.0),
            candidate: None,
            missing_since: None,
        }
    }

    /// The human as the model has them (`None`: nobody seen yet this session).
    pub fn state(&self) -> Option<&HumanState> {
        self.state.as_ref()
    }

    /// Where a face is now, for telling faces from hands: the present human's head, or
    /// a ranged face not yet confirmed, seen within `leave_after_s` of `now`.
    pub fn face_at(&self, now: SessionTime) -> Option<TablePoint> {
        let fresh = |t: SessionTime| now.0 - t.0 <= self.config.leave_after_s;
        match (&self.state, self.candidate) {
            (Some(s), _) if s.present && (fresh(s.last_seen) || !s.in_view) => Some(s.head),
            (_, Some((head, t))) if fresh(t) => Some(head),
            _ => None,
        }
    }

    /// Whether a hand at `p` is really the face's skin (within the exclusion radius of
    /// a face the model knows at `now`).
    pub fn is_face(&self, p: TablePoint, now: SessionTime) -> bool {
        self.face_at(now)
            .is_some_and(|head| head.distance(p) <= Meters(self.config.face_exclusion_radius_m))
    }

    /// Takes one sighting (sightings in capture order; an older one is ignored).
    pub fn observe(&mut self, sighting: &FaceSighting) {
        let t = sighting.t;
        if self
            .state
            .as_ref()
            .is_some_and(|s| t.0 < s.last_seen.0.max(s.since.0))
        {
            return;
        }
        match sighting.head {
            Some(head) => self.saw(head, t),
            None => self.missed(sighting),
        }
    }

    fn saw(&mut self, head: TablePoint, t: SessionTime) {
        self.missing_since = None;
        if self.run == 0 {
            self.run_start = t;
        }
        self.run += 1;
        self.candidate = Some((head, t));
        let a = self.config.smoothing;
        match &mut self.state {
            Some(s) if s.present => {
                s.head = TablePoint::new(
                    s.head.x + a * (head.x - s.head.x),
                    s.head.y + a * (head.y - s.head.y),
                    s.head.z + a * (head.z - s.head.z),
                );
                s.side = TableSide::of(s.head);
                s.in_view = true;
                s.last_seen = t;
            }
            _ if self.run >= self.config.appear_sightings => {
                self.state = Some(HumanState {
                    present: true,
                    head,
                    side: TableSide::of(head),
                    in_view: true,
                    since: self.run_start,
                    last_seen: t,
                });
            }
            _ => {}
        }
    }

    fn missed(&mut self, sighting: &FaceSighting) {
        self.run = 0;
        let t = sighting.t;
        let Some(state) = self.state.as_mut().filter(|s| s.present) else {
            return;
        };
        let in_view = head_in_view(&sighting.rig, state.head);
        state.in_view = in_view;
        let limit = if in_view {
            let since = *self.missing_since.get_or_insert(t);
            (t.0 - since.0 >= self.config.leave_after_s).then_some(since)
        } else {
            (t.0 - state.last_seen.0 >= self.config.out_of_view_hold_s).then_some(t)
        };
        if let Some(left_at) = limit {
            state.present = false;
            state.since = left_at;
            self.missing_since = None;
            self.candidate = None;
        }
    }
}

/// Margin inside the image border a head's centre must have to count as in view: a
/// face cut by the border is not found, fraction of the image size.
const IN_VIEW_MARGIN: f64 = 0.1;

/// Whether both eyes of `rig` see a head at `p` well inside their images.
pub fn head_in_view(rig: &Rig, p: TablePoint) -> bool {
    let k = &rig.intrinsics;
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    rig.both_eyes_see_inset(p, w * IN_VIEW_MARGIN, h * IN_VIEW_MARGIN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RigConfig;
    use crate::head::mount::HeadMount;

    fn rig() -> Rig {
        Rig::from_config(&RigConfig::default()).expect("rig")
    }

    fn sighting(t: f64, head: Option<TablePoint>, rig: &Rig) -> FaceSighting {
        FaceSighting {
            t: SessionTime(t),
            left: Vec::new(),
            right: Vec::new(),
            head,
            rig: rig.clone(),
        }
    }

    /// The rig looking up at a head at the far side (tilted up about the middle eye).
    fn looking_up(at: TablePoint) -> Rig {
        let mount = HeadMount::new(rig(), None);
        let pose = mount.pose_towards(at).expect("a pose looks at it");
        mount.rig_at(pose)
    }

    #[test]
    fn sides_follow_the_table_frame() {
        assert_eq!(
            TableSide::of(TablePoint::new(0.0, 0.6, 0.3)),
            TableSide::Far
        );
        assert_eq!(
            TableSide::of(TablePoint::new(-0.7, 0.1, 0.3)),
            TableSide::RobotLeft
        );
        assert_eq!(
            TableSide::of(TablePoint::new(0.7, 0.1, 0.3)),
            TableSide::RobotRight
        );
        assert_eq!(
            TableSide::of(TablePoint::new(0.1, -0.6, 0.3)),
            TableSide::Near
        );
    }

    #[test]
    fn appears_after_two_ranged_sightings_and_leaves_when_missed_in_view() {
        let head = TablePoint::new(0.0, 0.55, 0.35);
        let up = looking_up(head);
        assert!(head_in_view(&up, head));
        let mut tracker = HumanTracker::new(HumanConfig::default());
        tracker.observe(&sighting(1.0, Some(head), &up));
        assert!(tracker.state().is_none(), "one sighting is not enough");
        tracker.observe(&sighting(1.33, Some(head), &up));
        let s = tracker.state().expect("appeared");
        assert!(s.present);
        assert_eq!(s.since, SessionTime(1.0));
        assert_eq!(s.side, TableSide::Far);
        for k in 0..4 {
            tracker.observe(&sighting(2.0 + k as f64 * 0.33, None, &up));
        }
        assert!(
            tracker.state().is_some_and(|s| s.present),
            "missed for 1 s: still there"
        );
        for k in 4..6 {
            tracker.observe(&sighting(2.0 + k as f64 * 0.33, None, &up));
        }
        let s = tracker.state().expect("known");
        assert!(!s.present, "missed for 1.5 s in view: gone");
        assert_eq!(s.since, SessionTime(2.0));
    }

    #[test]
    fn a_head_out_of_view_is_held_not_lost() {
        let head = TablePoint::new(0.0, 0.55, 0.35);
        let up = looking_up(head);
        let down = rig();
        assert!(
            !head_in_view(&down, head),
            "the rest rig looks at the table"
        );
        let mut tracker = HumanTracker::new(HumanConfig::default());
        for t in [1.0, 1.3] {
            tracker.observe(&sighting(t, Some(head), &up));
        }
        for k in 0..30 {
            tracker.observe(&sighting(2.0 + k as f64 * 0.33, None, &down));
        }
        let s = tracker.state().expect("known");
        assert!(s.present && !s.in_view);
        assert!(tracker.is_face(TablePoint::new(0.05, 0.55, 0.3), SessionTime(12.0)));
        assert!(!tracker.is_face(TablePoint::new(0.0, 0.1, 0.05), SessionTime(12.0)));
    }
}

//! Scripted moment sequences, built by hand, for every event kind.

use super::*;
use crate::frame::CameraId;
use crate::situation::moment::{ColourName, Shape, SizeClass};
use crate::units::{Meters, Rgb8, TablePoint};
use std::collections::BTreeMap;

const FPS: f64 = 15.0;
const DT: f64 = 1.0 / FPS;
const BALL_RADIUS: f64 = 0.03;

fn frame_t(frame: u32) -> f64 {
    f64::from(frame) * DT
}

fn ball(id: u32, at: [f64; 3]) -> ObjectState {
    ObjectState {
        id: ObjectId(id),
        position: TablePoint::new(at[0], at[1], at[2]),
        velocity: [0.0; 3],
        radius: Meters(BALL_RADIUS),
        mean_colour: Rgb8::new(0x2e, 0x9e, 0x4a),
        colour: ColourName::Green,
        colour_confidence: 0.9,
        size: SizeClass::Medium,
        shape: Shape::Ball,
        solid: Default::default(),
        presence: Presence::Seen,
        moving: false,
        first_seen: SessionTime(0.0),
        last_seen: SessionTime(0.0),
    }
}

fn hand(id: u32, tip: [f64; 3], direction: [f64; 3]) -> HandState {
    HandState {
        id: HandId(id),
        tip: TablePoint::new(tip[0], tip[1], tip[2]),
        direction,
        finger_direction: None,
        inclination: 0.0,
        palm_half_width: None,
        velocity: [0.0; 3],
        moving: false,
        touching: Vec::new(),
        pointing_at: None,
        first_seen: SessionTime(0.0),
        last_seen: SessionTime(0.0),
    }
}

/// Feeds moments at 15 fps, filling velocities by finite differences and `last_seen`
/// as a situation model would.
struct Script {
    detector: EventDetector,
    frame: u32,
    last_positions: BTreeMap<ThingKey, [f64; 3]>,
    first_seen: BTreeMap<ThingKey, SessionTime>,
    drafts: Vec<EventDraft>,
    last_moment: Moment,
}

impl Script {
    /// With the thresholds the scripted geometries below were laid out for (their
    /// comments work the numbers through): a 2.5 cm touch margin and a 3-frame mean
    /// over velocities starting above 0.05 m/s. They test the mechanisms; the tests of
    /// the shipped defaults use [`Script::shipped`].
    fn new() -> Self {
        Self::with(EventsConfig {
            touch_margin: 0.025,
            moving_speed: 0.05,
            speed_window_frames: 3,
            ..EventsConfig::default()
        })
    }

    /// With the shipped defaults.
    fn shipped() -> Self {
        Self::with(EventsConfig::default())
    }

    fn with(config: EventsConfig) -> Self {
        Self {
            detector: EventDetector::new(config).unwrap(),
            frame: 0,
            last_positions: BTreeMap::new(),
            first_seen: BTreeMap::new(),
            drafts: Vec::new(),
            last_moment: Moment::default(),
        }
    }

    fn velocity(&mut self, key: ThingKey, p: [f64; 3]) -> [f64; 3] {
        let v = match self.last_positions.get(&key) {
            Some(prev) => [0, 1, 2].map(|i| (p[i] - prev[i]) / DT),
            None => [0.0; 3],
        };
        self.last_positions.insert(key, p);
        v
    }

    fn step_with(
        &mut self,
        mut objects: Vec<ObjectState>,
        mut hands: Vec<HandState>,
        mono: &[MonoObservation],
    ) -> Vec<EventDraft> {
        let t = SessionTime(frame_t(self.frame));
        for o in &mut objects {
            let p = [o.position.x, o.position.y, o.position.z];
            if o.presence == Presence::Seen {
                o.velocity = self.velocity(ThingKey::Object(o.id), p);
                o.last_seen = t;
            }
            o.first_seen = *self.first_seen.entry(ThingKey::Object(o.id)).or_insert(t);
        }
        for h in &mut hands {
            h.velocity = self.velocity(ThingKey::Hand(h.id), [h.tip.x, h.tip.y, h.tip.z]);
            h.last_seen = t;
            h.first_seen = *self.first_seen.entry(ThingKey::Hand(h.id)).or_insert(t);
        }
        let mut moment = Moment {
            t,
            objects,
            hands,
            human: None,
        };
        let out = self.detector.observe(&mut moment, mono);
        self.drafts.extend(out.iter().cloned());
        self.last_moment = moment;
        self.frame += 1;
        out
    }

    fn step(&mut self, objects: Vec<ObjectState>, hands: Vec<HandState>) -> Vec<EventDraft> {
        self.step_with(objects, hands, &[])
    }

    fn of(&self, kind: EventKind) -> Vec<&EventDraft> {
        self.drafts.iter().filter(|d| d.kind == kind).collect()
    }

    fn only(&self, kind: EventKind) -> &EventDraft {
        let found = self.of(kind);
        assert_eq!(found.len(), 1, "expected one {kind}, got {found:#?}");
        found[0]
    }
}

fn assert_time(draft: &EventDraft, frame: u32, detected_frame: u32) {
    assert!(
        (draft.t.0 - frame_t(frame)).abs() < 1e-9,
        "{} at {} s, expected frame {frame} ({} s)",
        draft.kind,
        draft.t.0,
        frame_t(frame)
    );
    assert!(
        (draft.detected.0 - frame_t(detected_frame)).abs() < 1e-9,
        "{} detected at {} s, expected frame {detected_frame}",
        draft.kind,
        draft.detected.0
    );
}

const REST: [f64; 3] = [0.0, 0.0, BALL_RADIUS];
const AWAY: [f64; 3] = [0.0, 0.3, 0.15];
const DOWNWARDS: [f64; 3] = [0.0, -1.0, 0.0];

#[test]
fn appears_after_two_frames_dated_to_the_first() {
    let mut s = Script::new();
    s.step(vec![], vec![]);
    s.step(vec![ball(1, REST)], vec![]);
    assert!(s.drafts.is_empty(), "one frame is not enough");
    s.step(vec![ball(1, REST)], vec![hand(1, AWAY, DOWNWARDS)]);
    s.step(vec![ball(1, REST)], vec![hand(1, AWAY, DOWNWARDS)]);
    let appeared = s.of(EventKind::Appeared);
    assert_eq!(appeared.len(), 2);
    assert_eq!(appeared[0].subject.id, "obj-1");
    assert_eq!(appeared[0].subject.color.as_deref(), Some("green"));
    assert_time(appeared[0], 1, 2);
    assert_eq!(appeared[1].subject.id, "hand-1");
    assert_time(appeared[1], 2, 3);
}

#[test]
fn one_frame_flicker_makes_no_appearance() {
    let mut s = Script::new();
    for frame in 0..20 {
        let objects = if frame % 2 == 0 {
            vec![ball(1, REST)]
        } else {
            vec![]
        };
        s.step(objects, vec![]);
    }
    assert!(s.of(EventKind::Appeared).is_empty());
    assert!(s.of(EventKind::Disappeared).is_empty());
}

#[test]
fn disappears_after_half_a_second_unseen_dated_to_the_first_missing_frame() {
    let mut s = Script::new();
    for _ in 0..5 {
        s.step(vec![ball(1, REST)], vec![]);
    }
    // Frame 5 is the first without it; 0.5 s later is frame 12.5, so frame 13 confirms.
    for _ in 0..7 {
        s.step(vec![], vec![]);
    }
    assert!(s.of(EventKind::Disappeared).is_empty());
    for _ in 0..5 {
        s.step(vec![], vec![]);
    }
    let gone = s.only(EventKind::Disappeared);
    assert_eq!(gone.subject.id, "obj-1");
    assert_eq!(gone.subject.position, REST);
    assert_time(gone, 5, 13);
}

#[test]
fn a_stale_sighting_counts_as_unseen() {
    let mut s = Script::new();
    for _ in 0..3 {
        s.step(vec![ball(1, REST)], vec![]);
    }
    // The model still lists it as seen, but last saw it at frame 2.
    for _ in 0..10 {
        let mut stale = ball(1, REST);
        stale.last_seen = SessionTime(frame_t(2));
        stale.presence = Presence::Seen;
        let mut moment = Moment {
            t: SessionTime(frame_t(s.frame)),
            objects: vec![stale],
            hands: vec![],
            human: None,
        };
        s.drafts.extend(s.detector.observe(&mut moment, &[]));
        s.frame += 1;
    }
    assert_time(s.only(EventKind::Disappeared), 3, 11);
}

#[test]
fn occluded_object_does_not_disappear() {
    let mut s = Script::new();
    for _ in 0..3 {
        s.step(vec![ball(1, REST)], vec![]);
    }
    for _ in 0..30 {
        let mut hidden = ball(1, REST);
        hidden.presence = Presence::Occluded;
        s.step(vec![hidden], vec![hand(1, [0.0, 0.0, 0.08], DOWNWARDS)]);
    }
    assert!(
        s.of(EventKind::Disappeared)
            .iter()
            .all(|d| d.subject.id != "obj-1")
    );
}

#[test]
fn object_dropped_from_the_model_with_a_hand_over_it_does_not_disappear() {
    let mut s = Script::new();
    for _ in 0..3 {
        s.step(vec![ball(1, REST)], vec![]);
    }
    for _ in 0..30 {
        s.step(vec![], vec![hand(1, [0.01, 0.01, 0.12], DOWNWARDS)]);
    }
    assert!(s.of(EventKind::Disappeared).is_empty());
    // The hand leaves: now it is gone.
    for _ in 0..10 {
        s.step(vec![], vec![hand(1, AWAY, DOWNWARDS)]);
    }
    assert_time(s.only(EventKind::Disappeared), 33, 41);
}

#[test]
fn imagined_objects_make_no_sensed_events() {
    let mut s = Script::new();
    for frame in 0..30 {
        let mut dream = ball(1, [0.0, 0.0, BALL_RADIUS + 0.005 * f64::from(frame)]);
        dream.presence = Presence::Imagined;
        s.step(vec![dream], vec![hand(1, [0.0, 0.0, 0.04], DOWNWARDS)]);
    }
    assert!(
        s.drafts
            .iter()
            .all(|d| d.subject.id == "hand-1" && d.object.is_none())
    );
    assert!(s.last_moment.hands[0].touching.is_empty());
}

/// Moves a ball along x at 0.1 m/s for frames 10..30 of 45.
fn glide(s: &mut Script) {
    for frame in 0..45u32 {
        let x = f64::from(frame.clamp(9, 29) - 9) * 0.1 * DT;
        s.step(vec![ball(1, [x, 0.0, BALL_RADIUS])], vec![]);
    }
}

#[test]
fn started_and_stopped_moving_on_the_smoothed_speed() {
    let mut s = Script::new();
    glide(&mut s);
    // Velocity 0.1 from frame 10; the 3-frame mean is 0.033 there (out of the still
    // band, 0.03) and first exceeds 0.05 at frame 11 (0.067), confirmed at 12: dated to
    // frame 10, where the rise began.
    let started = s.only(EventKind::StartedMoving);
    assert_time(started, 10, 12);
    assert!(started.evidence.speed_m_s.is_some_and(|v| v > 0.05));
    // Still from frame 30: the mean is 0.067, 0.033 at 31 (no longer above 0.05), then
    // 0 at frame 32 (below 0.03), confirmed at 33: dated to 31, where the fall began.
    assert_time(s.only(EventKind::StoppedMoving), 31, 33);
    assert!(s.of(EventKind::MovingUp).is_empty() && s.of(EventKind::MovingDown).is_empty());
}

#[test]
fn jitter_below_the_moving_speed_makes_no_movement() {
    let mut s = Script::new();
    for frame in 0..60 {
        // ±2 mm a frame: 0.03 m/s back and forth, a mean near zero.
        let x = if frame % 2 == 0 { 0.0 } else { 0.002 };
        s.step(vec![ball(1, [x, 0.0, BALL_RADIUS])], vec![]);
    }
    assert!(s.of(EventKind::StartedMoving).is_empty());
}

#[test]
fn moving_up_then_down() {
    let mut s = Script::new();
    let mut z = 0.2;
    for frame in 0..60u32 {
        let vz = match frame {
            10..20 => 0.15,
            30..40 => -0.15,
            _ => 0.0,
        };
        z += vz * DT;
        s.step(vec![], vec![hand(1, [0.0, 0.2, z], DOWNWARDS)]);
    }
    // Frame 10 is the first one risen (0.15 m/s); the mean of 3 frames is then 0.05,
    // past 0.04 at once: dated frame 10, confirmed at 11.
    let up = s.only(EventKind::MovingUp);
    assert_time(up, 10, 11);
    assert!(up.evidence.vz_m_s.is_some_and(|v| v > 0.04));
    assert_time(s.only(EventKind::MovingDown), 30, 31);
}

/// A hand whose tip comes along x towards a ball at the origin, stopping `gap` beyond
/// the touch threshold (negative = inside), then going back.
fn approach(s: &mut Script, closest: f64) {
    for frame in 0..60u32 {
        let d = match frame {
            0..10 => 0.2 - 0.01 * f64::from(frame),
            10..30 => (0.2 - 0.01 * f64::from(frame)).max(closest),
            _ => closest + 0.01 * f64::from(frame - 29),
        };
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [d, 0.0, BALL_RADIUS], [-1.0, 0.0, 0.0])],
        );
    }
}

#[test]
fn touch_start_and_end_with_thresholds_as_evidence() {
    let mut s = Script::new();
    approach(&mut s, 0.02);
    // The finger lies along the approach, so the gap is the tip's to the ball's surface,
    // d − 0.03; below the margin 0.025 first at frame 15 (d = 0.05, gap 0.02).
    let start = s.only(EventKind::TouchStart);
    assert_time(start, 15, 16);
    assert_eq!(start.subject.id, "hand-1");
    assert_eq!(start.object.as_ref().map(|o| o.id.as_str()), Some("obj-1"));
    assert!((start.evidence.distance_m.unwrap() - 0.02).abs() < 1e-9);
    assert!((start.evidence.threshold_m.unwrap() - 0.025).abs() < 1e-12);
    // Back out: gap 0.02 + 0.01·(f − 29) − 0.03 > 0.035 first at frame 34 (0.04).
    let end = s.only(EventKind::TouchEnd);
    assert_time(end, 34, 35);
    assert!((end.evidence.threshold_m.unwrap() - 0.035).abs() < 1e-12);
}

#[test]
fn a_near_miss_three_centimetres_beyond_makes_no_touch() {
    let mut s = Script::new();
    approach(&mut s, 0.055 + 0.03);
    assert!(s.of(EventKind::TouchStart).is_empty());
    assert!(s.of(EventKind::TouchEnd).is_empty());
}

fn box_at(id: u32, at: [f64; 3], radius: f64) -> ObjectState {
    ObjectState {
        radius: Meters(radius),
        shape: Shape::Box,
        ..ball(id, at)
    }
}

#[test]
fn the_gap_is_measured_to_the_shapes_solid() {
    // A tip 3 cm beside a 5 cm box's centre and 1 cm above its top (z 0.06): 0.5 cm
    // beyond its side, so 1.12 cm from its top edge; the sphere of its radius is
    // sqrt(0.03² + 0.035²) − 0.025 = 2.11 cm away. Pointing straight down, the finger
    // adds nothing nearer (it rises from the tip).
    let cube = box_at(1, [0.0, 0.0, 0.025], 0.025);
    let sphere = ObjectState {
        shape: Shape::Ball,
        ..cube.clone()
    };
    let tip = hand(1, [0.03, 0.0, 0.06], [0.0, 0.0, -1.0]);
    let to_box = touch::object_gap(&tip, &cube).0 + touch::FINGER_RADIUS_M;
    let to_ball = touch::object_gap(&tip, &sphere).0 + touch::FINGER_RADIUS_M;
    // The finger's capsule is measured from its axis, which ends a finger's radius
    // inside the tip: the gap plus that radius is the distance from that end.
    let end = [0.03, 0.0, 0.06 + touch::FINGER_RADIUS_M];
    let expect_box = (0.005f64).hypot(end[2] - 0.05);
    let expect_ball = (0.03f64).hypot(end[2] - 0.025) - 0.025;
    assert!(
        (to_box - expect_box).abs() < 1e-9,
        "{to_box} vs {expect_box}"
    );
    assert!(
        (to_ball - expect_ball).abs() < 1e-9,
        "{to_ball} vs {expect_ball}"
    );
}

#[test]
fn a_finger_laid_over_a_box_touches_it_though_its_tip_hangs_past_the_edge() {
    // A 5 cm box on the table (top at 5 cm). The finger lies level along −y over it,
    // its underside 3 mm above the top (axis at 0.05 + 0.003 + the finger's radius),
    // its tip 1.5 cm past the box's near edge (y = −0.04). By the physical definition
    // (surfaces within 1 cm) that is a touch; the tip alone is 2.9 cm from the sphere of
    // the box's radius, so a tip-to-centre rule missed it.
    let mut s = Script::shipped();
    let z = 0.05 + 0.003 + touch::FINGER_RADIUS_M;
    for _ in 0..5 {
        s.step(
            vec![box_at(1, [0.0, 0.0, 0.025], 0.025)],
            vec![hand(1, [0.0, -0.04, z], [0.0, -1.0, 0.0])],
        );
    }
    let start = s.only(EventKind::TouchStart);
    assert!(
        (start.evidence.distance_m.unwrap() - 0.003).abs() < 1e-9,
        "{start:#?}"
    );
}

#[test]
fn a_fingertip_stopping_two_centimetres_short_is_no_touch_with_the_shipped_margin() {
    // The episodes' near misses stop the fingertip 2–4 cm from the surface; the
    // physical definition of a touch is a 1 cm gap. Coming along −x at a ball at the
    // origin, the finger along the approach: the gap is the tip's, d − 0.03.
    for (closest, touches) in [(0.03 + 0.02, false), (0.03 + 0.005, true)] {
        let mut s = Script::shipped();
        approach(&mut s, closest);
        assert_eq!(
            !s.of(EventKind::TouchStart).is_empty(),
            touches,
            "stopping {} cm from the surface: {:#?}",
            (closest - 0.03) * 100.0,
            s.drafts
        );
    }
}

/// A level hand pointing along −y whose palm (half-width `palm`) hangs over a ball
/// 3 cm in radius: the palm's sphere lies 7 cm + its radius behind the tip, over the
/// ball's centre, its underside `clearance` above the ball's top; the finger reaches
/// forward, away from the ball.
fn palm_over_ball(palm: Option<f64>, clearance: f64) -> (HandState, ObjectState) {
    let radius = 0.03;
    let behind = touch::FINGER_LENGTH_M + palm.unwrap_or(0.04);
    let palm_centre_z = 2.0 * radius + clearance + palm.unwrap_or(0.04);
    let mut h = hand(1, [0.0, -behind, palm_centre_z], [0.0, -1.0, 0.0]);
    h.palm_half_width = palm.map(Meters);
    let object = ObjectState {
        radius: Meters(radius),
        ..ball(1, [0.0, 0.0, radius])
    };
    (h, object)
}

#[test]
fn the_palm_is_a_sphere_behind_the_finger_of_the_measured_half_width() {
    // The palm 0.5 cm over the ball's top: the gap is the palm's, 0.5 cm. The finger's
    // nearest point, its knuckle end 4 cm short of over the centre and 7.5 cm above
    // it, is sqrt(0.04² + 0.075²) − 0.03 − 0.009 = 4.6 cm from the ball's surface.
    let (with_palm, object) = palm_over_ball(Some(0.04), 0.005);
    let gap = touch::object_gap(&with_palm, &object).0;
    assert!((gap - 0.005).abs() < 1e-9, "{gap}");
    let finger_only = HandState {
        palm_half_width: None,
        ..with_palm.clone()
    };
    let finger_gap = touch::object_gap(&finger_only, &object).0;
    let expect = 0.04f64.hypot(0.075) - 0.03 - touch::FINGER_RADIUS_M;
    assert!(
        (finger_gap - expect).abs() < 1e-9,
        "{finger_gap} vs {expect}"
    );
    // A measured width beyond a hand's (merged with what it holds) is held to the
    // widest palm: the sphere shrinks, its front stays at the knuckle.
    let mut too_wide = with_palm;
    too_wide.palm_half_width = Some(Meters(0.2));
    let shrunk = touch::object_gap(&too_wide, &object).0;
    let r = touch::MAX_PALM_HALF_WIDTH_M;
    let centre_y = -(touch::FINGER_LENGTH_M + 0.04) + touch::FINGER_LENGTH_M + r;
    let centre_z = 0.06 + 0.005 + 0.04;
    let expect = centre_y.hypot(centre_z - 0.03) - 0.03 - r;
    assert!((shrunk - expect).abs() < 1e-9, "{shrunk} vs {expect}");
}

#[test]
fn a_hand_closing_palm_first_over_a_ball_touches_it() {
    // The hand comes down over the ball, palm first, 1 mm a frame from 4.05 cm above
    // its top to 0.4 cm; the finger stays 4.6 cm away or more. By the physical
    // definition (the hand's surface within 1 cm) it touches once the palm is within
    // 1 cm: at frame 31 (0.95 cm; 1.05 cm at frame 30), confirmed at 32.
    let mut s = Script::shipped();
    for frame in 0..45u32 {
        let clearance = (0.0405 - 0.001 * f64::from(frame)).max(0.004);
        let (h, object) = palm_over_ball(Some(0.04), clearance);
        s.step(vec![object], vec![h]);
    }
    let start = s.only(EventKind::TouchStart);
    assert_time(start, 31, 32);
    assert!(start.evidence.distance_m.is_some_and(|d| d < 0.01));
    // The same hand with no palm measured is its finger alone, which never gets there.
    let mut finger_only = Script::shipped();
    for frame in 0..45u32 {
        let clearance = (0.0405 - 0.001 * f64::from(frame)).max(0.004);
        let (h, object) = palm_over_ball(None, clearance);
        finger_only.step(vec![object], vec![h]);
    }
    assert!(finger_only.of(EventKind::TouchStart).is_empty());
}

#[test]
fn a_palm_passing_two_to_four_centimetres_over_an_object_is_no_touch() {
    // The episodes' near misses keep the hand 2–4 cm from the surface: the palm held
    // that far over the ball touches nothing.
    for clearance in [0.02, 0.03, 0.04] {
        let mut s = Script::shipped();
        for _ in 0..10 {
            let (h, object) = palm_over_ball(Some(0.04), clearance);
            s.step(vec![object], vec![h]);
        }
        assert!(
            s.of(EventKind::TouchStart).is_empty(),
            "palm {} cm over the ball: {:#?}",
            clearance * 100.0,
            s.drafts
        );
    }
}

#[test]
fn touching_fills_the_moments_relations() {
    let mut s = Script::new();
    for _ in 0..5 {
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [0.04, 0.0, BALL_RADIUS], [-1.0, 0.0, 0.0])],
        );
    }
    assert_eq!(s.last_moment.hands[0].touching, vec![ObjectId(1)]);
    assert_eq!(
        s.last_moment.hands[0].pointing_at, None,
        "a touched object is not pointed at"
    );
}

#[test]
fn flicker_around_the_threshold_makes_no_extra_touch_events() {
    let mut s = Script::new();
    for frame in 0..40u32 {
        // Touching at 5 cm, then alternating 5.0 / 6.0 cm (threshold 5.5, end at 6.5)
        // with one wild frame at 9 cm (a bad range) that one frame alone cannot confirm.
        let d = match frame {
            0..10 => 0.05,
            25 => 0.09,
            f if f % 2 == 0 => 0.05,
            _ => 0.06,
        };
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [d, 0.0, BALL_RADIUS], [-1.0, 0.0, 0.0])],
        );
    }
    assert_eq!(s.of(EventKind::TouchStart).len(), 1);
    assert!(s.of(EventKind::TouchEnd).is_empty());
}

#[test]
fn objects_touch_objects() {
    let mut s = Script::new();
    for frame in 0..30u32 {
        // obj-2 rolls towards obj-1 and stops against it: centres 0.06 apart (radii 0.03 each).
        let x = (0.2 - 0.01 * f64::from(frame)).max(0.06);
        s.step(vec![ball(2, [x, 0.0, BALL_RADIUS]), ball(1, REST)], vec![]);
    }
    // Threshold 0.03 + 0.03 + 0.025 = 0.085: x < 0.085 first at frame 12 (0.08).
    let touch = s.only(EventKind::TouchStart);
    assert_time(touch, 12, 13);
    assert_eq!(touch.subject.id, "obj-1", "thing 1 is the lower id");
    assert_eq!(touch.object.as_ref().map(|o| o.id.as_str()), Some("obj-2"));
}

#[test]
fn touch_ends_when_its_object_disappears() {
    let mut s = Script::new();
    let tip = [0.04, 0.0, BALL_RADIUS];
    for _ in 0..5 {
        s.step(vec![ball(1, REST)], vec![hand(1, tip, [-1.0, 0.0, 0.0])]);
    }
    for _ in 0..12 {
        // The object is gone from the model; the hand stays but is not over its centre.
        s.step(vec![], vec![hand(1, [0.2, 0.2, 0.1], [-1.0, 0.0, 0.0])]);
    }
    let end = s.only(EventKind::TouchEnd);
    assert_time(
        end,
        5,
        s.only(EventKind::Disappeared).detected.0.mul_add(FPS, 0.5) as u32,
    );
    assert!(s.last_moment.hands[0].touching.is_empty());
}

/// A hand touching the ball from the side (frames 0–9); then, from frame 10, both out
/// of the model for `gone` frames, and back (the ball under its id, the hand as hand 2)
/// touching for 10 frames, then the hand away. Touch events (kind, frame).
fn touch_carried_out(gone: u32, ball_stays: bool) -> Vec<(EventKind, u32)> {
    let mut s = Script::new();
    let touching = |id| hand(id, [0.04, 0.0, BALL_RADIUS], [-1.0, 0.0, 0.0]);
    for _ in 0..10 {
        s.step(vec![ball(1, REST)], vec![touching(1)]);
    }
    for _ in 0..gone {
        let objects = if ball_stays {
            vec![ball(1, REST)]
        } else {
            vec![]
        };
        s.step(objects, vec![]);
    }
    for _ in 0..10 {
        s.step(vec![ball(1, REST)], vec![touching(2)]);
    }
    for _ in 0..5 {
        s.step(vec![ball(1, REST)], vec![hand(2, AWAY, DOWNWARDS)]);
    }
    s.drafts
        .iter()
        .filter(|d| matches!(d.kind, EventKind::TouchStart | EventKind::TouchEnd))
        .map(|d| (d.kind, (d.t.0 / DT).round() as u32))
        .collect()
}

#[test]
fn a_touch_carried_out_of_view_and_back_is_one_touch() {
    use EventKind::{TouchEnd, TouchStart};
    // Out for 2 s: the ball comes back under its id, touched: the same touch goes on,
    // and ends when the hand leaves it (frame 50, confirmed a frame later).
    assert_eq!(
        touch_carried_out(30, false),
        vec![(TouchStart, 0), (TouchEnd, 50)]
    );
    // The hand leaves alone, the ball in view: the touch ended when the hand went
    // missing, and the hand that comes back touches it anew.
    assert_eq!(
        touch_carried_out(30, true),
        vec![
            (TouchStart, 0),
            (TouchEnd, 10),
            (TouchStart, 40),
            (TouchEnd, 50)
        ]
    );
}

#[test]
fn a_touch_carried_out_for_good_ends_when_the_hand_went_missing() {
    // Out for longer than the hold: the touch ended where the hand went missing (frame
    // 10), told once the hold ran out; the hand that comes back touches anew.
    let gone = (touch::CARRIED_OUT_HOLD_S * FPS) as u32 + 20;
    let events = touch_carried_out(gone, false);
    use EventKind::{TouchEnd, TouchStart};
    assert_eq!(
        events,
        vec![
            (TouchStart, 0),
            (TouchEnd, 10),
            (TouchStart, 10 + gone),
            (TouchEnd, 20 + gone)
        ]
    );
}

#[test]
fn pointing_at_the_nearest_object_along_the_ray() {
    let mut s = Script::new();
    let tip = [0.0, 0.3, 0.1];
    let to_near = {
        let v = [0.0f64, -0.2, 0.03 - 0.1];
        let n = (v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    let objects = || {
        vec![
            ball(1, [0.0, 0.1, BALL_RADIUS]),
            ball(2, [0.0, -0.1, BALL_RADIUS]),
        ]
    };
    for _ in 0..10 {
        s.step(objects(), vec![hand(1, tip, to_near)]);
    }
    let start = s.only(EventKind::PointingStart);
    // Dated to the first frame; confirmed once the 0.3 s dwell has passed (frame 5).
    assert_time(start, 0, 5);
    assert_eq!(start.object.as_ref().map(|o| o.id.as_str()), Some("obj-1"));
    assert!(start.evidence.distance_m.is_some_and(|d| d < 1e-9));
    assert_eq!(s.last_moment.hands[0].pointing_at, Some(ObjectId(1)));
    // The hand turns to the side, pointing at nothing.
    for _ in 0..5 {
        s.step(objects(), vec![hand(1, tip, [1.0, 0.0, 0.0])]);
    }
    let end = s.only(EventKind::PointingEnd);
    assert_time(end, 10, 11);
    assert_eq!(s.last_moment.hands[0].pointing_at, None);
}

#[test]
fn a_hand_resting_on_an_object_points_at_nothing() {
    // The tip rests on ball 1; the hand is still and its ray runs on to ball 2, 14 cm
    // along the table.
    let mut s = Script::new();
    let tip = [0.0, 0.1, 2.0 * BALL_RADIUS];
    let to_far = {
        let v = [0.0f64, -0.14, BALL_RADIUS - tip[2]];
        let n = (v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    for _ in 0..15 {
        s.step(
            vec![
                ball(1, [0.0, 0.1, BALL_RADIUS]),
                ball(2, [0.0, -0.04, BALL_RADIUS]),
            ],
            vec![hand(1, tip, to_far)],
        );
    }
    assert_eq!(s.of(EventKind::TouchStart).len(), 1);
    assert!(s.of(EventKind::PointingStart).is_empty(), "{:#?}", s.drafts);
    assert_eq!(s.last_moment.hands[0].pointing_at, None);
}

#[test]
fn a_moving_hand_does_not_point() {
    let mut s = Script::new();
    for frame in 0..20u32 {
        let tip = [0.1 * f64::from(frame) * DT, 0.3, 0.1];
        s.step(
            vec![ball(1, [tip[0], 0.1, BALL_RADIUS])],
            vec![hand(1, tip, [0.0, -1.0, -0.35])],
        );
    }
    assert!(s.of(EventKind::PointingStart).is_empty());
}

#[test]
fn a_hand_still_for_less_than_the_dwell_does_not_point() {
    // Aimed and still for 4 frames (0.27 s < pointing_dwell_s), then it turns away, as a
    // hand pausing on its way to a touch does.
    let mut s = Script::new();
    let tip = [0.0, 0.3, 0.1];
    let to_ball = {
        let v = [0.0f64, -0.3, BALL_RADIUS - 0.1];
        let n = (v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    for _ in 0..4 {
        s.step(vec![ball(1, REST)], vec![hand(1, tip, to_ball)]);
    }
    for _ in 0..5 {
        s.step(vec![ball(1, REST)], vec![hand(1, tip, [1.0, 0.0, 0.0])]);
    }
    assert!(s.of(EventKind::PointingStart).is_empty(), "{:#?}", s.drafts);
}

#[test]
fn pointing_ray_just_beyond_the_margin_misses() {
    let mut s = Script::new();
    // Ray along −y at height 0.03 + 0.03 + 0.03 + 0.005: 5 mm beyond radius + margin.
    let height = BALL_RADIUS + BALL_RADIUS + 0.03 + 0.005;
    for _ in 0..10 {
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [0.0, 0.3, height], DOWNWARDS)],
        );
    }
    assert!(s.of(EventKind::PointingStart).is_empty());
}

/// The hand comes down on the ball, lifts it 10 cm, carries it, puts it down, leaves.
fn pick_and_place(s: &mut Script) {
    let mut z = BALL_RADIUS;
    for frame in 0..90u32 {
        let vz = match frame {
            20..30 => 0.15,
            50..60 => -0.15,
            _ => 0.0,
        };
        z += vz * DT;
        let object = ball(1, [0.0, 0.0, z]);
        let tip = if !(10..75).contains(&frame) {
            AWAY
        } else {
            [0.03, 0.0, z + 0.02]
        };
        s.step(vec![object], vec![hand(1, tip, [-1.0, 0.0, -0.5])]);
    }
}

#[test]
fn pick_up_and_put_down_are_built_from_their_primaries() {
    let mut s = Script::new();
    pick_and_place(&mut s);
    let touch = s.of(EventKind::TouchStart)[0].clone();
    assert_time(&touch, 10, 11);
    // The lift (frames 20..30); the hand rises again when it leaves at frame 75.
    let lift_end = frame_t(30);
    let ups: Vec<&EventDraft> = s
        .of(EventKind::MovingUp)
        .into_iter()
        .filter(|d| d.t.0 < lift_end)
        .collect();
    assert_eq!(ups.len(), 2, "hand and object: {ups:#?}");
    let pick = s.only(EventKind::PickUp);
    assert_eq!(pick.subject.id, "hand-1");
    assert_eq!(pick.object.as_ref().map(|o| o.id.as_str()), Some("obj-1"));
    let mut expected: Vec<DraftId> = vec![touch.draft, ups[0].draft, ups[1].draft];
    let mut from = pick.from.clone();
    expected.sort();
    from.sort();
    assert_eq!(from, expected);
    // All parts held from the later moving_up on.
    let latest_up = ups.iter().map(|d| d.t.0).fold(f64::MIN, f64::max);
    assert!((pick.t.0 - latest_up).abs() < 1e-12);
    assert!(pick.detected.0 >= pick.t.0);

    // The hand came down onto the ball at frame 10 as well: the lowering is frames 50..60.
    let downs: Vec<&EventDraft> = s
        .of(EventKind::MovingDown)
        .into_iter()
        .filter(|d| d.t.0 >= frame_t(50))
        .collect();
    assert_eq!(downs.len(), 2);
    let put = s.only(EventKind::PutDown);
    assert!(
        put.from.contains(&pick.draft),
        "a put-down names its pick-up"
    );
    assert!(put.from.contains(&touch.draft));
    // Not when the lowering starts (frame 50) but when the ball rests on the table:
    // lowered 1 cm a frame, it is within `rest_height_m` (1.5 cm) of its resting height
    // from frame 58 and on it at 59; confirmed a frame later.
    assert_time(put, 58, 59);
    assert!(downs.iter().all(|d| d.t.0 < put.t.0));
    // The composite comes after its parts in the draft order.
    let position = |id: DraftId| s.drafts.iter().position(|d| d.draft == id);
    assert!(
        put.from
            .iter()
            .all(|&id| position(id) < position(put.draft))
    );
}

#[test]
fn lowering_a_carried_object_in_mid_air_is_no_put_down() {
    // Lifted 20 cm, lowered 10 cm, held still there: it never rests on the table.
    let mut s = Script::new();
    let mut z = BALL_RADIUS;
    for frame in 0..80u32 {
        z += match frame {
            20..40 => 0.15,
            50..60 => -0.15,
            _ => 0.0,
        } * DT;
        s.step(
            vec![ball(1, [0.0, 0.0, z])],
            vec![hand(1, [0.03, 0.0, z + 0.02], [-1.0, 0.0, -0.5])],
        );
    }
    assert_eq!(s.of(EventKind::PickUp).len(), 1);
    assert!(!s.of(EventKind::MovingDown).is_empty());
    assert!(s.of(EventKind::PutDown).is_empty(), "{:#?}", s.drafts);
}

/// Pick-ups and put-downs of a hand touching a ball from above, fed with velocities as
/// given, not measured from the positions: `frames` gives the ball's centre height
/// (`None`: hidden under the hand), the hand's height over it and the hand's vertical
/// velocity, frame by frame. (kind, frame) each, in order.
fn carries(frames: &[(Option<f64>, f64, f64)]) -> Vec<(EventKind, u32)> {
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let mut out = Vec::new();
    let mut last_z = BALL_RADIUS;
    for (frame, &(ball_z, hand_z, hand_vz)) in (0u32..).zip(frames) {
        let t = SessionTime(frame_t(frame));
        let mut b = ball(1, [0.0, 0.0, ball_z.unwrap_or(last_z)]);
        match ball_z {
            Some(z) => {
                last_z = z;
                b.last_seen = t;
            }
            None => b.presence = Presence::Occluded,
        }
        let mut h = hand(1, [0.0, 0.0, hand_z], DOWNWARDS);
        h.velocity = [0.0, 0.0, hand_vz];
        h.last_seen = t;
        for d in observe_at(&mut detector, frame, vec![b], vec![h]) {
            if matches!(d.kind, EventKind::PickUp | EventKind::PutDown) {
                out.push((d.kind, (d.t.0 / DT).round() as u32));
            }
        }
    }
    out
}

#[test]
fn a_ball_back_from_under_the_hand_off_the_table_was_picked_up() {
    // The ball lies alone for 20 frames; the hand closes on it (frames 20–29) and lifts
    // it 6 cm in frames 30–32. Its fingers hide the ball at frame 30, and the model finds
    // it again at its new height at frame 31 with no velocity (a jump says nothing of
    // one): no moving_up of the ball, yet it left the table with the rising hand.
    // Lowered the same way in frames 50–52, it rests again, its centre read 2 cm low
    // under the releasing hand; as the hand rises off it (frames 56–59), it reads
    // right again: 2 cm up, no lift.
    let over = |z: f64| z + BALL_RADIUS + 0.005;
    let lifted = BALL_RADIUS + 0.06;
    let low = BALL_RADIUS - 0.02;
    let frames: Vec<_> = (0..65u32)
        .map(|frame| match frame {
            0..20 => (Some(BALL_RADIUS), over(BALL_RADIUS) + 0.2, 0.0),
            20..30 => (Some(BALL_RADIUS), over(BALL_RADIUS), 0.0),
            30 => (None, over(BALL_RADIUS + 0.03), 0.3),
            31..33 => (Some(lifted), over(lifted), 0.3),
            33..50 => (Some(lifted), over(lifted), 0.0),
            50 => (None, over(BALL_RADIUS + 0.03), -0.3),
            51..53 => (Some(low), over(BALL_RADIUS), -0.3),
            53..56 => (Some(low), over(BALL_RADIUS), 0.0),
            56..60 => (
                Some(BALL_RADIUS),
                over(BALL_RADIUS) + 0.005 * f64::from(frame - 55),
                0.08,
            ),
            _ => (Some(BALL_RADIUS), over(BALL_RADIUS) + 0.02, 0.0),
        })
        .collect();
    use EventKind::{PickUp, PutDown};
    // Picked up where it was first seen off the table, put down where it first rests.
    assert_eq!(carries(&frames), vec![(PickUp, 31), (PutDown, 51)]);
}

#[test]
fn a_hand_rising_off_a_ball_measured_high_does_not_pick_it_up() {
    // The ball's centre is measured 2.5 cm above its radius (its outline cut by the
    // hand): above the rest band by its radius, but it never moves. The hand rises off it.
    let high = BALL_RADIUS + 0.025;
    let frames: Vec<_> = (0..40u32)
        .map(|frame| {
            let rising = (15..25).contains(&frame);
            let hand_z = high + BALL_RADIUS + 0.005 + 0.01 * f64::from(frame.clamp(15, 25) - 15);
            (Some(high), hand_z, if rising { 0.15 } else { 0.0 })
        })
        .collect();
    assert_eq!(carries(&frames), vec![]);
}

#[test]
fn lifting_the_hand_alone_is_no_pick_up() {
    let mut s = Script::new();
    let mut z = 0.06;
    for frame in 0..40u32 {
        if (15..25).contains(&frame) {
            z += 0.15 * DT;
        }
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [0.03, 0.0, z], [-1.0, 0.0, -0.5])],
        );
    }
    assert_eq!(s.of(EventKind::MovingUp).len(), 1);
    assert!(s.of(EventKind::PickUp).is_empty());
}

/// A one-eye sighting of `track` whose region that eye first saw at `first_seen_frame`.
fn mono(track: u32, first_seen_frame: u32) -> MonoObservation {
    MonoObservation {
        camera: CameraId::Left,
        track,
        colour: Some(ColourName::Red),
        position: TablePoint::new(0.3, 0.1, 0.0),
        first_seen: SessionTime(frame_t(first_seen_frame)),
        turn_head_to: None,
    }
}

#[test]
fn seen_by_one_eye_notices_once_per_sighting() {
    let mut s = Script::new();
    s.step_with(vec![], vec![], &[]);
    for frame in 0..20u32 {
        // Seen from frame 1 on; one lost frame (11) does not make a second notice.
        let seen: Vec<MonoObservation> = if frame == 10 {
            vec![]
        } else {
            vec![mono(4, 1)]
        };
        s.step_with(vec![], vec![], &seen);
    }
    let notice = s.only(EventKind::SeenByOneEye);
    assert_time(notice, 1, 2);
    assert!(s.drafts.len() == 1, "only the notice: {:#?}", s.drafts);
    assert_eq!(notice.subject.id, "mono-left-4");
    assert_eq!(notice.subject.color.as_deref(), Some("red"));
    assert_eq!(notice.evidence.camera.as_deref(), Some("left"));
    // Gone for good, then back: a new notice.
    for _ in 0..3 {
        s.step_with(vec![], vec![], &[]);
    }
    for _ in 0..3 {
        s.step_with(vec![], vec![], &[mono(4, 24)]);
    }
    let notices = s.of(EventKind::SeenByOneEye);
    assert_eq!(notices.len(), 2);
    assert_time(notices[1], 24, 25);
}

#[test]
fn seen_by_one_eye_is_dated_to_the_regions_first_frame() {
    // The objecter confirmed the region over frames 0–2 and reported it from frame 3.
    let mut s = Script::new();
    for _ in 0..3 {
        s.step_with(vec![], vec![], &[]);
    }
    for _ in 0..3 {
        s.step_with(vec![], vec![], &[mono(7, 0)]);
    }
    assert_time(s.only(EventKind::SeenByOneEye), 0, 4);
}

#[test]
fn mono_observation_meets_the_table_along_the_eye_ray() {
    use crate::geometry::{Rig, RigConfig};
    use crate::vision::percept::MonoSighting;
    let rig = Rig::from_config(&RigConfig::default()).unwrap();
    let on_table = TablePoint::new(0.2, 0.1, 0.0);
    let centre = rig.project(CameraId::Right, on_table).unwrap();
    let sighting = MonoSighting {
        camera: CameraId::Right,
        track: 9,
        centre,
        mean_colour: Rgb8::new(200, 30, 30),
        area_px: 400,
        is_hand: false,
        first_seen: SessionTime(0.0),
    };
    let obs = MonoObservation::from_sighting(&sighting, &rig, None).unwrap();
    assert!(obs.position.distance(on_table).0 < 1e-9);
    let hand_sighting = MonoSighting {
        is_hand: true,
        ..sighting
    };
    assert!(MonoObservation::from_sighting(&hand_sighting, &rig, None).is_none());
}

#[test]
fn config_errors_name_the_key() {
    let c = EventsConfig {
        touch_margin: f64::NAN,
        ..EventsConfig::default()
    };
    let e = EventDetector::new(c).err().map(|e| e.to_string());
    assert_eq!(
        e.as_deref(),
        Some("events.touch_margin: must be a finite number ≥ 0, got NaN")
    );
    let c = EventsConfig {
        still_speed: 0.1,
        ..EventsConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .starts_with("events.still_speed")
    );
    let c: Result<EventsConfig, _> = toml::from_str("touch_margn = 0.02");
    assert!(c.is_err(), "unknown keys are refused");
    let c: EventsConfig = toml::from_str("touch_margin = 0.02").unwrap();
    assert_eq!(c.touch_margin, 0.02);
    assert_eq!(c.appear_frames, 2);
}

#[test]
fn stored_composites_name_their_parts_by_event_id() {
    use crate::memory::store::{Store, StoreConfig};
    let mut s = Script::new();
    pick_and_place(&mut s);
    let dir = tempfile::tempdir().unwrap();
    let config = StoreConfig {
        data_dir: dir.path().to_path_buf(),
        ..StoreConfig::default()
    };
    let mut store = Store::open(config, chrono::Utc::now()).unwrap();
    // Frame by frame, as the actor will append them.
    let mut events = Vec::new();
    let mut frame_drafts: BTreeMap<u64, Vec<EventDraft>> = BTreeMap::new();
    for d in &s.drafts {
        frame_drafts
            .entry((d.detected.0 * FPS).round() as u64)
            .or_default()
            .push(d.clone());
    }
    for drafts in frame_drafts.values() {
        events.extend(store.append_events(drafts).unwrap());
    }
    store.flush().unwrap();
    for kind in [EventKind::PickUp, EventKind::PutDown] {
        let composite = events.iter().find(|e| e.kind == kind).unwrap();
        let mut parts: Vec<EventKind> = composite
            .evidence
            .from_events
            .iter()
            .map(|id| store.read().event(*id).unwrap().unwrap().kind)
            .collect();
        parts.sort();
        let expected = match kind {
            EventKind::PickUp => vec![
                EventKind::MovingUp,
                EventKind::MovingUp,
                EventKind::TouchStart,
            ],
            // Put down on landing: the touch and the pick-up it ends.
            _ => vec![EventKind::TouchStart, EventKind::PickUp],
        };
        assert_eq!(parts, expected, "{kind}");
        assert!(
            composite
                .evidence
                .from_events
                .iter()
                .all(|id| *id < composite.id)
        );
    }
}

/// Feeds one hand-built moment at `frame` straight to `detector`.
fn observe_at(
    detector: &mut EventDetector,
    frame: u32,
    objects: Vec<ObjectState>,
    hands: Vec<HandState>,
) -> Vec<EventDraft> {
    let mut moment = Moment {
        t: SessionTime(frame_t(frame)),
        objects,
        hands,
        human: None,
    };
    detector.observe(&mut moment, &[])
}

#[test]
fn appeared_is_dated_to_the_first_sighting_before_upstream_confirmation() {
    // The objecters and the model confirmed the ball over frames 0–2; it enters the
    // model at frame 3 with first_seen = frame 0, and appeared must say frame 0.
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let mut drafts = Vec::new();
    for frame in 3..6 {
        let mut b = ball(1, REST);
        b.first_seen = SessionTime(frame_t(0));
        b.last_seen = SessionTime(frame_t(frame));
        drafts.extend(observe_at(&mut detector, frame, vec![b], vec![]));
    }
    let appeared: Vec<_> = drafts
        .iter()
        .filter(|d| d.kind == EventKind::Appeared)
        .collect();
    assert_eq!(appeared.len(), 1);
    assert_time(appeared[0], 0, 4);
}

#[test]
fn a_hand_the_model_holds_unseen_disappears_from_its_last_sighting() {
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let mut drafts = Vec::new();
    for frame in 0..20 {
        let mut h = hand(1, AWAY, DOWNWARDS);
        // Seen in frames 0–4, then held by the model (stale last_seen) until frame 9.
        h.last_seen = SessionTime(frame_t(frame.min(4)));
        let hands = if frame < 10 { vec![h] } else { vec![] };
        drafts.extend(observe_at(&mut detector, frame, vec![], hands));
    }
    let gone: Vec<_> = drafts
        .iter()
        .filter(|d| d.kind == EventKind::Disappeared)
        .collect();
    assert_eq!(gone.len(), 1, "{drafts:#?}");
    // First frame unseen is 5; disappear_s = 0.5 s is met at frame 13 (5 + 7.5 frames).
    assert_time(gone[0], 5, 13);
}

#[test]
fn a_hand_already_moving_when_it_enters_started_moving_when_first_seen() {
    // The hand reaches in at 0.3 m/s; the objecter and the model confirmed it over
    // frames 0–2, so it enters the model at frame 3 with first_seen = frame 0, already
    // moving. Its started_moving is dated to frame 0, as its appeared is.
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let mut drafts = Vec::new();
    for frame in 3..12 {
        let mut h = hand(1, [0.3 - 0.02 * f64::from(frame), 0.2, 0.1], DOWNWARDS);
        h.velocity = [-0.3, 0.0, 0.0];
        h.first_seen = SessionTime(frame_t(0));
        h.last_seen = SessionTime(frame_t(frame));
        drafts.extend(observe_at(&mut detector, frame, vec![], vec![h]));
    }
    let started: Vec<_> = drafts
        .iter()
        .filter(|d| d.kind == EventKind::StartedMoving)
        .collect();
    assert_eq!(started.len(), 1, "{drafts:#?}");
    assert_time(started[0], 0, 4);
}

#[test]
fn a_hand_still_when_it_enters_starts_moving_when_it_moves() {
    // Seen still first: its later start is its own, not its first sighting.
    let mut s = Script::shipped();
    for frame in 0..20u32 {
        let x = 0.3 - 0.02 * f64::from(frame.max(10) - 10);
        s.step(vec![], vec![hand(1, [x, 0.2, 0.1], DOWNWARDS)]);
    }
    assert_time(s.only(EventKind::StartedMoving), 11, 12);
}

#[test]
fn a_model_velocity_is_not_averaged_again_by_default() {
    // The situation model's velocities are already filtered over frames: a hand that
    // stops is read as still in the first frame its velocity says so, not after a
    // further mean over `speed_window_frames`.
    let mut s = Script::shipped();
    for frame in 0..30u32 {
        let x = 0.3 - 0.02 * f64::from(frame.clamp(5, 15) - 5);
        s.step(vec![], vec![hand(1, [x, 0.2, 0.1], DOWNWARDS)]);
    }
    // Moving frames 6–15 (0.3 m/s), still from frame 16.
    assert_time(s.only(EventKind::StoppedMoving), 16, 17);
}

#[test]
fn a_stop_read_through_a_lagging_velocity_is_dated_to_where_its_fall_began() {
    // The hand halts at frame 10 after moving at 0.3 m/s; the model's filtered velocity
    // lags the halt and decays by 0.7 a frame: 0.21, 0.147, 0.103, 0.072 (frame 13, no
    // longer above moving_speed = 0.08), 0.050, 0.035, 0.025 (frame 16, under
    // still_speed = 0.03), confirmed at 17. The stop is dated to frame 13, not 16:
    // 3 frames after the halt instead of 6.
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let mut drafts = Vec::new();
    let mut speed: f64 = 0.3;
    for frame in 0..30u32 {
        if frame >= 10 {
            speed *= 0.7;
        }
        let mut h = hand(1, [0.0, 0.2, 0.1], DOWNWARDS);
        h.velocity = [-speed, 0.0, 0.0];
        h.last_seen = SessionTime(frame_t(frame));
        drafts.extend(observe_at(&mut detector, frame, vec![], vec![h]));
    }
    let stopped: Vec<_> = drafts
        .iter()
        .filter(|d| d.kind == EventKind::StoppedMoving)
        .collect();
    assert_eq!(stopped.len(), 1, "{drafts:#?}");
    assert_time(stopped[0], 13, 17);
}

/// The movement events of a hand, and of a ball, whose model velocities are `speeds`
/// (m/s, one a frame), with the shipped thresholds: (kind, frame) each, in order.
fn movements_at(speeds: &[f64]) -> [Vec<(EventKind, u32)>; 2] {
    let mut detector = EventDetector::new(EventsConfig::default()).unwrap();
    let (mut hand_moves, mut ball_moves) = (Vec::new(), Vec::new());
    for (frame, &speed) in (0u32..).zip(speeds) {
        let mut h = hand(1, [0.0, 0.2, 0.15], DOWNWARDS);
        h.velocity = [-speed, 0.0, 0.0];
        h.last_seen = SessionTime(frame_t(frame));
        let mut b = ball(2, [0.2, 0.0, BALL_RADIUS]);
        b.velocity = [speed, 0.0, 0.0];
        b.last_seen = SessionTime(frame_t(frame));
        for d in observe_at(&mut detector, frame, vec![b], vec![h]) {
            if matches!(d.kind, EventKind::StartedMoving | EventKind::StoppedMoving) {
                let at = (d.kind, (d.t.0 / DT).round() as u32);
                match d.subject.kind {
                    crate::memory::event::ThingKind::Hand => hand_moves.push(at),
                    _ => ball_moves.push(at),
                }
            }
        }
    }
    [hand_moves, ball_moves]
}

#[test]
fn a_hand_halting_for_a_frame_at_a_tap_stops_and_starts_again() {
    use EventKind::{StartedMoving, StoppedMoving};
    // Reaching at 0.4 m/s, halted on the object at frame 6 for a frame, and away again:
    // the filtered speed never falls under still_speed (0.03), but dips to 0.04, under
    // halt_speed (0.1) and under halt_ratio (0.3) of the 0.4 before it.
    let tap = [
        0.0, 0.0, 0.4, 0.4, 0.4, 0.25, 0.04, 0.22, 0.4, 0.4, 0.4, 0.4,
    ];
    let [hand_moves, ball_moves] = movements_at(&tap);
    assert_eq!(
        hand_moves,
        vec![(StartedMoving, 2), (StoppedMoving, 6), (StartedMoving, 7)]
    );
    // An object's velocity is not read so: the model's dips where a hand cuts its
    // silhouette, halt or no halt.
    assert_eq!(ball_moves, vec![(StartedMoving, 2)]);

    // Slowing to 0.15 m/s and going on is no halt (over halt_speed); nor is falling
    // to 0.04 from 0.1 (over halt_ratio of the peak).
    let [slowing, _] = movements_at(&[0.0, 0.4, 0.4, 0.4, 0.2, 0.15, 0.15, 0.2, 0.4]);
    assert_eq!(slowing, vec![(StartedMoving, 1)]);
    let [ambling, _] = movements_at(&[0.0, 0.1, 0.1, 0.1, 0.1, 0.06, 0.04, 0.06, 0.1]);
    assert_eq!(ambling, vec![(StartedMoving, 1)]);
}

#[test]
fn a_start_is_dated_to_where_the_speed_left_the_still_band() {
    // A ball pushed from rest speeds up 0.025 m/s a frame from frame 5: 0.025, 0.05
    // (frame 6, at or above still_speed = 0.03), 0.075, 0.1 (frame 8, above
    // moving_speed = 0.08), confirmed at 9. Started at frame 6, where it left the
    // still band, not at 8.
    let mut s = Script::shipped();
    let mut x = 0.0;
    for frame in 0..20u32 {
        if frame >= 5 {
            x += 0.025 * f64::from(frame - 4) * DT;
        }
        s.step(vec![ball(1, [x, 0.0, BALL_RADIUS])], vec![]);
    }
    assert_time(s.only(EventKind::StartedMoving), 6, 9);
}

#[test]
fn a_hand_resting_on_the_table_points_at_nothing() {
    // Still, touching nothing, its finger aimed along the table at the ball 15 cm away:
    // but its tip lies on the table (a finger's thickness up), so it is resting, not
    // pointing. Raised 10 cm and aimed at the ball the same hand points at it.
    let mut s = Script::shipped();
    for _ in 0..20 {
        s.step(
            vec![ball(1, REST)],
            vec![hand(1, [0.15, 0.0, 0.01], [-1.0, 0.0, 0.0])],
        );
    }
    assert!(s.of(EventKind::PointingStart).is_empty(), "{:#?}", s.drafts);
    let mut s = Script::shipped();
    let aimed = [-0.15, 0.0, BALL_RADIUS - 0.1];
    for _ in 0..20 {
        s.step(vec![ball(1, REST)], vec![hand(1, [0.15, 0.0, 0.1], aimed)]);
    }
    assert_eq!(s.of(EventKind::PointingStart).len(), 1, "{:#?}", s.drafts);
}

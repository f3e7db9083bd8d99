use super::*;
use crate::geometry::RigConfig;
use crate::situation::moment::{HandId, Presence};
use crate::vision::percept::{HandPercept, ObjectPercept};
use crate::vision::region::Ellipse;
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_4;

const FRAME_S: f64 = 1.0 / 15.0;
const RED: Rgb8 = Rgb8::new(0xc8, 0x22, 0x1e);
const GREEN: Rgb8 = Rgb8::new(0x2e, 0x9e, 0x4a);
const BLUE: Rgb8 = Rgb8::new(0x2e, 0x52, 0xd4);

fn rig() -> Rig {
    Rig::from_config(&RigConfig::default()).unwrap()
}

fn model() -> SituationModel {
    SituationModel::new(rig(), SituationConfig::default())
}

fn at(frame: u32) -> SessionTime {
    SessionTime(frame as f64 * FRAME_S)
}

/// What the stereo matcher reports for a ball of `radius` centred at `centre`: the
/// triangulated silhouette centre, that is its centre, displaced along the viewing ray by
/// `depth_error` (stereo noise is mostly in depth).
fn ball(centre: TablePoint, radius: f64, colour: Rgb8, depth_error: f64) -> ObjectPercept {
    let r = rig();
    let eye = r.head_to_table(HeadPoint::new(0.0, 0.0, 0.0)).to_na();
    let ray = (centre.to_na() - eye).normalize();
    let ranged = centre.to_na() + ray * depth_error;
    ObjectPercept {
        left_track: 1,
        right_track: 1,
        position: r.table_to_head(TablePoint::from_na(ranged)),
        radius: Meters(radius),
        middle: Ellipse {
            centre: PixelPoint::new(360.0, 240.0),
            major: 40.0,
            minor: 40.0,
            angle: 0.0,
        },
        mean_colour: colour,
        area_px: 1250.0,
        bbox_fill: FRAC_PI_4,
        match_cost: 0.1,
        first_seen: SessionTime(0.0),
        silhouettes: None,
    }
}

/// A hand whose tip is at `tip`, pointing along `direction` (table frame).
fn hand(tip: TablePoint, direction: Vector3<f64>) -> HandPercept {
    let r = rig();
    let d = direction.normalize();
    let axis = TablePoint::from_na(tip.to_na() - d * 0.08);
    let (tip_h, axis_h) = (r.table_to_head(tip), r.table_to_head(axis));
    let dir_h = (tip_h.to_na() - axis_h.to_na()).normalize();
    HandPercept {
        left_track: 1,
        right_track: 1,
        tip: tip_h,
        tip_left: r.project_head(CameraId::Left, tip_h).unwrap(),
        tip_right: r.project_head(CameraId::Right, tip_h).unwrap(),
        axis_point: Some(axis_h),
        direction: dir_h.into(),
        finger_direction: None,
        inclination: None,
        palm_half_width: None,
        mean_colour: Rgb8::new(0xd0, 0xa0, 0x80),
        match_cost: 0.1,
        first_seen: SessionTime(0.0),
    }
}

fn pair(frame: u32, objects: Vec<ObjectPercept>, hands: Vec<HandPercept>) -> StereoPercepts {
    StereoPercepts {
        t: at(frame),
        objects,
        hands,
        mono: Vec::new(),
        ..StereoPercepts::default()
    }
}

/// Feeds the same percepts for every frame of `frames`; returns the last moment.
fn feed(
    m: &mut SituationModel,
    frames: std::ops::Range<u32>,
    objects: &[ObjectPercept],
    hands: &[HandPercept],
) -> Moment {
    let mut last = Moment::default();
    for frame in frames {
        last = m
            .update(&pair(frame, objects.to_vec(), hands.to_vec()))
            .unwrap()
            .moment;
    }
    last
}

/// A deterministic jitter in [-1, 1] (no RNG needed for a handful of values).
fn wobble(frame: u32, phase: f64) -> f64 {
    (frame as f64 * 2.39 + phase).sin()
}

#[test]
fn centre_is_the_triangulated_point_and_rests_on_the_table() {
    let mut m = model();
    let truth = TablePoint::new(0.1, 0.05, 0.03);
    let mut last = Moment::default();
    for frame in 0..6 {
        let noise = 0.008 * wobble(frame, 0.0);
        last = m
            .update(&pair(frame, vec![ball(truth, 0.03, RED, noise)], vec![]))
            .unwrap()
            .moment;
    }
    let o = &last.objects[0];
    assert!(
        (o.position.z - 0.03).abs() < 1e-9,
        "rests on the table: {:?}",
        o.position
    );
    let horizontal = ((o.position.x - truth.x).powi(2) + (o.position.y - truth.y).powi(2)).sqrt();
    assert!(
        horizontal < 0.006,
        "centre off by {horizontal} m: {:?}",
        o.position
    );
    assert_eq!(o.colour, ColourName::Red);
    assert_eq!(o.shape, Shape::Ball);
    assert_eq!(o.size, SizeClass::Medium);
}

#[test]
fn an_object_ranged_too_near_with_no_hand_to_hold_it_rests_where_its_ray_meets_the_table() {
    let eye = rig().head_to_table(HeadPoint::new(0.0, 0.0, 0.0)).to_na();
    for (centre, radius, too_near) in [
        (TablePoint::new(-0.025, 0.095, 0.045), 0.045, 0.06),
        (TablePoint::new(0.15, -0.08, 0.03), 0.03, 0.12),
    ] {
        let distance = (centre.to_na() - eye).norm();
        // The outline's angular size is right: at the wrong depth it gives a radius
        // wrong in proportion.
        let mut percept = ball(centre, radius, GREEN, -too_near);
        percept.radius = Meters(radius * (distance - too_near) / distance);
        let moment = feed(&mut model(), 0..4, &[percept], &[]);
        let object = &moment.objects[0];
        assert!(
            object.position.distance(centre).0 < 0.002,
            "{centre:?} ranged {too_near} m too near: {:?}",
            object.position
        );
        assert!(
            (object.radius.0 - radius).abs() < 0.001,
            "{:?}",
            object.radius
        );
    }
}

#[test]
fn ids_are_stable_under_jitter_and_still_objects_do_not_move() {
    let mut m = model();
    let (a, b) = (
        TablePoint::new(-0.1, 0.0, 0.03),
        TablePoint::new(0.05, 0.1, 0.02),
    );
    let mut ids = None;
    for frame in 0..40 {
        let jitter = |p: TablePoint, phase: f64| {
            TablePoint::new(
                p.x + 0.006 * wobble(frame, phase),
                p.y + 0.006 * wobble(frame, phase + 1.0),
                p.z,
            )
        };
        let percepts = vec![
            ball(jitter(a, 0.0), 0.03, RED, 0.01 * wobble(frame, 2.0)),
            ball(jitter(b, 3.0), 0.02, GREEN, 0.01 * wobble(frame, 4.0)),
        ];
        let moment = m.update(&pair(frame, percepts, vec![])).unwrap().moment;
        if frame == 0 {
            assert!(
                moment.objects.is_empty(),
                "not confirmed on its first frame"
            );
            continue;
        }
        assert_eq!(moment.objects.len(), 2, "frame {frame}");
        let by_colour = |c| moment.objects.iter().find(|o| o.mean_colour == c).unwrap();
        let now = (by_colour(RED).id, by_colour(GREEN).id);
        assert_eq!(*ids.get_or_insert(now), now, "frame {frame}");
        assert!(
            moment.objects.iter().all(|o| !o.moving),
            "frame {frame}: {moment:?}"
        );
        // Sizes by centimetres: 6 cm is medium, 4 cm small.
        assert_eq!(by_colour(RED).size, SizeClass::Medium);
        assert_eq!(by_colour(GREEN).size, SizeClass::Small);
    }
}

#[test]
fn a_one_frame_percept_never_enters_and_a_short_gap_keeps_the_object() {
    let mut m = model();
    let p = TablePoint::new(0.0, 0.05, 0.03);
    let ghost = TablePoint::new(0.2, -0.1, 0.03);
    for frame in 0..4 {
        let mut objects = vec![ball(p, 0.03, BLUE, 0.0)];
        if frame == 2 {
            objects.push(ball(ghost, 0.03, GREEN, 0.0));
        }
        let moment = m.update(&pair(frame, objects, vec![])).unwrap().moment;
        assert!(moment.objects.len() <= 1, "frame {frame}");
    }
    let id = m.moment().objects[0].id;
    let hold = SituationConfig::default().object_hold_frames;
    for frame in 4..4 + hold {
        let moment = m.update(&pair(frame, vec![], vec![])).unwrap().moment;
        assert_eq!(moment.objects.len(), 1, "held at frame {frame}");
        assert_eq!(moment.objects[0].presence, Presence::Seen);
    }
    let back = m
        .update(&pair(4 + hold, vec![ball(p, 0.03, BLUE, 0.0)], vec![]))
        .unwrap();
    assert_eq!(back.moment.objects[0].id, id);
    // No hand near: longer than the hold, and it is gone.
    for frame in 5 + hold..6 + 2 * hold {
        m.update(&pair(frame, vec![], vec![])).unwrap();
    }
    assert!(m.moment().objects.is_empty());
}

#[test]
fn an_object_moved_while_unseen_keeps_its_id_and_another_colour_does_not_take_it() {
    let mut m = model();
    let (here, there) = (
        TablePoint::new(-0.1, 0.0, 0.03),
        TablePoint::new(0.15, 0.1, 0.03),
    );
    let red = TablePoint::new(0.0, 0.15, 0.03);
    for frame in 0..5 {
        m.update(&pair(frame, vec![ball(here, 0.03, GREEN, 0.0)], vec![]))
            .unwrap();
    }
    let green = m.moment().objects[0].id;
    // The ball is gone from `here` and shows up `there` (beyond the frame-to-frame
    // gate), while a red ball enters too.
    for frame in 5..12 {
        let objects = vec![ball(there, 0.03, GREEN, 0.0), ball(red, 0.03, RED, 0.0)];
        m.update(&pair(frame, objects, vec![])).unwrap();
    }
    let moment = m.moment();
    assert_eq!(moment.objects.len(), 2, "{:?}", moment.objects);
    let moved = moment
        .objects
        .iter()
        .find(|o| o.id == green)
        .expect("the green ball keeps its id");
    assert!(
        (moved.position.x - there.x).abs() < 0.01,
        "{:?}",
        moved.position
    );
    assert!(moment.objects.iter().any(|o| o.id != green));
}

#[test]
fn an_object_back_after_leaving_the_model_takes_its_id_unless_a_rival_could_be_it() {
    let (left_at, back_at) = (
        TablePoint::new(-0.15, 0.2, 0.03),
        TablePoint::new(0.12, -0.05, 0.03),
    );
    let blue = TablePoint::new(0.0, 0.1, 0.03);
    // `rival`: a second green ball of its size stands on the table all along.
    for rival in [false, true] {
        let mut m = model();
        let still = |p: TablePoint, colour| ball(p, 0.03, colour, 0.0);
        let mut standing = vec![still(blue, BLUE)];
        if rival {
            standing.push(still(TablePoint::new(0.18, 0.15, 0.03), GREEN));
        }
        let with_green = |p: TablePoint| {
            let mut v = standing.clone();
            v.push(still(p, GREEN));
            v
        };
        let first = feed(&mut m, 0..10, &with_green(left_at), &[]);
        let green = first
            .objects
            .iter()
            .find(|o| (o.position.x - left_at.x).abs() < 0.01)
            .expect("the green ball is in the model")
            .id;
        // Out of view for three seconds: it leaves the model.
        let away = feed(&mut m, 10..55, &standing, &[]);
        assert!(away.objects.iter().all(|o| o.id != green), "rival {rival}");
        let back = feed(&mut m, 55..60, &with_green(back_at), &[]);
        let returned = back
            .objects
            .iter()
            .find(|o| (o.position.x - back_at.x).abs() < 0.01)
            .expect("the green ball is back in the model");
        assert_eq!(returned.id == green, !rival, "rival {rival}: {back:?}");
        assert_eq!(back.objects.len(), standing.len() + 1);
    }
}

#[test]
fn an_object_under_the_hand_is_occluded_not_gone_and_seen_again_with_its_id() {
    let mut m = model();
    let p = TablePoint::new(0.05, 0.05, 0.03);
    let far_hand = hand(
        TablePoint::new(0.2, 0.3, 0.12),
        Vector3::new(0.0, -1.0, -0.3),
    );
    let over = hand(
        TablePoint::new(0.05, 0.03, 0.09),
        Vector3::new(0.0, -1.0, -0.4),
    );
    feed(
        &mut m,
        0..5,
        &[ball(p, 0.03, RED, 0.0)],
        std::slice::from_ref(&far_hand),
    );
    let id = m.moment().objects[0].id;
    // The hand comes over the object and stays there far longer than the hold.
    for frame in 5..40 {
        let moment = m
            .update(&pair(frame, vec![], vec![over.clone()]))
            .unwrap()
            .moment;
        assert_eq!(moment.objects.len(), 1, "frame {frame}");
        let o = &moment.objects[0];
        assert_eq!(o.id, id, "frame {frame}");
        // The hand jumped in from afar: it is a new hand, confirmed on its second frame.
        if frame > 5 {
            assert_eq!(o.presence, Presence::Occluded, "frame {frame}");
        }
        assert!(!o.moving);
    }
    let seen = m
        .update(&pair(
            40,
            vec![ball(p, 0.03, RED, 0.0)],
            vec![far_hand.clone()],
        ))
        .unwrap()
        .moment;
    assert_eq!(
        (seen.objects[0].id, seen.objects[0].presence),
        (id, Presence::Seen)
    );
    // An object that vanishes while the only hand is elsewhere is not occluded.
    for frame in 41..60 {
        m.update(&pair(frame, vec![], vec![far_hand.clone()]))
            .unwrap();
    }
    assert!(m.moment().objects.is_empty());
}

#[test]
fn a_carried_object_keeps_its_id_moves_and_is_lifted() {
    let mut m = model();
    let start = TablePoint::new(-0.05, 0.05, 0.03);
    let down = Vector3::new(0.0, -1.0, -0.5);
    for frame in 0..5 {
        let tip = TablePoint::new(start.x, start.y + 0.02, start.z + 0.03);
        m.update(&pair(
            frame,
            vec![ball(start, 0.03, GREEN, 0.0)],
            vec![hand(tip, down)],
        ))
        .unwrap();
    }
    let id = m.moment().objects[0].id;
    // Lifted and carried at 0.15 m/s up and 0.3 m/s to the right.
    let mut last = Moment::default();
    for step in 1..=15 {
        let frame = 4 + step;
        let s = step as f64 * FRAME_S;
        let centre = TablePoint::new(start.x + 0.3 * s, start.y, start.z + 0.15 * s);
        let tip = TablePoint::new(centre.x, centre.y + 0.02, centre.z + 0.03);
        last = m
            .update(&pair(
                frame,
                vec![ball(centre, 0.03, GREEN, 0.0)],
                vec![hand(tip, down)],
            ))
            .unwrap()
            .moment;
        assert_eq!(last.objects.len(), 1);
        assert_eq!(last.objects[0].id, id, "step {step}");
    }
    let o = &last.objects[0];
    assert!(o.moving);
    assert!(o.position.z > 0.1, "lifted: {:?}", o.position);
    assert!((o.velocity[0] - 0.3).abs() < 0.05, "{:?}", o.velocity);
    assert!((o.velocity[2] - 0.15).abs() < 0.05, "{:?}", o.velocity);
    let h = &last.hands[0];
    assert!(h.moving);
    assert!((h.velocity[0] - 0.3).abs() < 0.05, "{:?}", h.velocity);
}

#[test]
fn hands_get_their_own_ids_direction_and_inclination() {
    let mut m = model();
    // Pointing 30° down towards the robot; the other one level, to the left.
    let pitch = 30.0_f64.to_radians();
    let down = Vector3::new(0.0, -pitch.cos(), -pitch.sin());
    let level = Vector3::new(-1.0, 0.0, 0.0);
    let mut last = Moment::default();
    for frame in 0..4 {
        last = m
            .update(&pair(
                frame,
                vec![],
                vec![
                    hand(TablePoint::new(0.1, 0.2, 0.1), down),
                    hand(TablePoint::new(-0.15, 0.15, 0.08), level),
                ],
            ))
            .unwrap()
            .moment;
    }
    assert_eq!(last.hands.len(), 2);
    assert_ne!(last.hands[0].id, last.hands[1].id);
    let pointing = last.hands.iter().find(|h| h.tip.x > 0.0).unwrap();
    let flat = last.hands.iter().find(|h| h.tip.x < 0.0).unwrap();
    assert!(
        (pointing.inclination - pitch).abs() < 1e-6,
        "{}",
        pointing.inclination
    );
    assert!(flat.inclination.abs() < 1e-6);
    assert!((Vector3::from(pointing.direction) - down).norm() < 1e-6);
    assert!((pointing.tip.y - 0.2).abs() < 1e-9);
    assert!(pointing.touching.is_empty() && pointing.pointing_at.is_none());
}

#[test]
fn one_eye_sightings_stay_out_of_the_model_and_are_reported_once_as_new() {
    let mut m = model();
    let sighting = MonoSighting {
        camera: CameraId::Left,
        track: 4,
        centre: PixelPoint::new(20.0, 200.0),
        mean_colour: BLUE,
        area_px: 900,
        is_hand: false,
        first_seen: SessionTime(0.0),
    };
    for frame in 0..5 {
        let mut percepts = pair(frame, vec![], vec![]);
        percepts.mono.push(sighting.clone());
        let update = m.update(&percepts).unwrap();
        assert!(update.moment.objects.is_empty());
        assert_eq!(update.mono.len(), 1);
        assert_eq!(update.mono[0].new, frame == 0, "frame {frame}");
        assert_eq!(update.mono[0].colour, ColourName::Blue);
        assert_eq!(update.mono[0].sighting(), sighting);
    }
    assert!(m.update(&pair(5, vec![], vec![])).unwrap().mono.is_empty());
}

#[test]
fn a_flickering_one_eye_region_is_dated_to_its_latest_run_not_its_birth() {
    let mut m = model();
    let sighting = MonoSighting {
        camera: CameraId::Right,
        track: 7,
        centre: PixelPoint::new(700.0, 120.0),
        mean_colour: BLUE,
        area_px: 400,
        is_hand: false,
        first_seen: at(0),
    };
    // Seen by one eye in frames 0–1, out of the percepts in 2–3 (flicker), back in
    // 4–5.
    let mut since = Vec::new();
    for frame in 0..6 {
        let mut percepts = pair(frame, vec![], vec![]);
        if !(2..4).contains(&frame) {
            percepts.mono.push(sighting.clone());
        }
        let update = m.update(&percepts).unwrap();
        since.extend(update.mono.iter().map(|n| (frame, n.first_seen, n.new)));
    }
    assert_eq!(
        since,
        vec![
            (0, at(0), true),
            (1, at(0), false),
            (4, at(4), true),
            (5, at(4), false)
        ],
        "the run from frame 4 began at frame 4, not at the region's birth"
    );
    // A track first reported now was one-eyed since its birth.
    let mut late = sighting.clone();
    late.track = 8;
    late.first_seen = at(3);
    let mut percepts = pair(6, vec![], vec![]);
    percepts.mono.push(late);
    let update = m.update(&percepts).unwrap();
    assert_eq!(update.mono[0].first_seen, at(3));
}

#[test]
fn an_imagined_object_is_replaced_by_a_matching_sensed_one() {
    let mut m = model();
    let red_ball = ImaginedObject {
        colour: ColourName::Red,
        size: SizeClass::Medium,
        shape: Shape::Ball,
        at: [0.1, 0.0],
    };
    let id = m.imagine(&red_ball).unwrap();
    let moment = m.moment();
    assert_eq!(moment.objects.len(), 1);
    assert_eq!(moment.objects[0].presence, Presence::Imagined);
    assert_eq!(moment.objects[0].colour, ColourName::Red);
    // A green object near it does not replace it; a red one does, taking its id.
    let green = ball(TablePoint::new(0.11, 0.01, 0.03), 0.03, GREEN, 0.0);
    let red = ball(TablePoint::new(0.0, 0.1, 0.03), 0.03, RED, 0.0);
    for frame in 0..2 {
        m.update(&pair(frame, vec![green.clone()], vec![])).unwrap();
    }
    assert!(
        m.moment()
            .objects
            .iter()
            .any(|o| o.id == id && o.presence == Presence::Imagined)
    );
    let near_red = ball(TablePoint::new(0.13, 0.03, 0.03), 0.03, RED, 0.0);
    let mut last = Moment::default();
    for frame in 2..5 {
        last = m
            .update(&pair(frame, vec![green.clone(), near_red.clone()], vec![]))
            .unwrap()
            .moment;
    }
    assert_eq!(last.objects.len(), 2, "{last:?}");
    let sensed = last.object(id).unwrap();
    assert_eq!(sensed.presence, Presence::Seen);
    assert!((sensed.position.x - 0.13).abs() < 0.01);
    // A red object far from the described place is another object.
    let other = m
        .imagine(&ImaginedObject {
            at: [-0.2, 0.2],
            ..red_ball
        })
        .unwrap();
    for frame in 5..8 {
        m.update(&pair(
            frame,
            vec![green.clone(), near_red.clone(), red.clone()],
            vec![],
        ))
        .unwrap();
    }
    let moment = m.moment();
    assert_eq!(moment.object(other).unwrap().presence, Presence::Imagined);
    assert_eq!(moment.objects.len(), 4);
}

#[test]
fn after_a_restart_remembered_objects_keep_their_ids_and_new_ids_are_fresh() {
    // The previous run: a red and a green ball, ids up to 7 used, hands up to 3.
    let mut before = model();
    let red_at = TablePoint::new(0.1, 0.0, 0.03);
    let green_at = TablePoint::new(-0.1, 0.05, 0.03);
    let mut last = Moment::default();
    for frame in 0..4 {
        last = before
            .update(&pair(
                frame,
                vec![
                    ball(red_at, 0.03, RED, 0.0),
                    ball(green_at, 0.03, GREEN, 0.0),
                ],
                vec![],
            ))
            .unwrap()
            .moment;
    }
    assert_eq!(last.objects.len(), 2);
    let mut m = model();
    m.resume(&PastSession {
        last_moment: Some(last.clone()),
        next_object_id: 8,
        next_hand_id: 4,
    });
    // This run: the red ball was nudged 4 cm, the green one is gone, a new red
    // ball lies far away, and a hand comes in.
    let nudged = ball(TablePoint::new(0.14, 0.0, 0.03), 0.03, RED, 0.0);
    let far_red = ball(TablePoint::new(-0.2, 0.2, 0.03), 0.03, RED, 0.0);
    let tip = TablePoint::new(0.0, 0.2, 0.1);
    let mut now = Moment::default();
    for frame in 0..4 {
        now = m
            .update(&pair(
                frame,
                vec![nudged.clone(), far_red.clone()],
                vec![hand(tip, Vector3::new(0.0, -1.0, -0.3))],
            ))
            .unwrap()
            .moment;
    }
    let red_before = last.objects.iter().find(|o| o.colour == ColourName::Red);
    let red_now = now
        .objects
        .iter()
        .find(|o| (o.position.x - 0.14).abs() < 0.01)
        .unwrap();
    assert_eq!(Some(red_now.id), red_before.map(|o| o.id), "{now:?}");
    let far = now.objects.iter().find(|o| o.position.x < -0.15).unwrap();
    assert!(far.id.0 >= 8, "a new object gets a fresh id: {:?}", far.id);
    assert_eq!(now.hands[0].id, HandId(4), "a new hand gets a fresh id");
}

#[test]
fn bad_input_is_refused_with_a_clear_error() {
    let mut m = model();
    m.update(&pair(5, vec![], vec![])).unwrap();
    let err = m.update(&pair(4, vec![], vec![])).unwrap_err();
    assert!(err.to_string().contains("older than the previous"), "{err}");
    let mut broken = ball(TablePoint::new(0.0, 0.0, 0.03), 0.03, RED, 0.0);
    broken.position.z = f64::NAN;
    let err = m.update(&pair(6, vec![broken], vec![])).unwrap_err();
    assert_eq!(
        err.to_string(),
        "object percept 0: position is not a finite point"
    );
    let mut broken = ball(TablePoint::new(0.0, 0.0, 0.03), 0.03, RED, 0.0);
    broken.radius = Meters(-0.01);
    assert!(m.update(&pair(6, vec![broken], vec![])).is_err());
    let mut bad_hand = hand(TablePoint::new(0.0, 0.2, 0.1), Vector3::new(0.0, -1.0, 0.0));
    bad_hand.direction = [f64::INFINITY, 0.0, 0.0];
    assert!(m.update(&pair(6, vec![], vec![bad_hand])).is_err());
    assert!(
        m.imagine(&ImaginedObject {
            colour: ColourName::Red,
            size: SizeClass::Small,
            shape: Shape::Unknown,
            at: [f64::NAN, 0.0],
        })
        .is_err()
    );
}

#[test]
fn a_clock_jump_or_a_restarted_source_does_not_leave_the_model_refusing_everything() {
    let mut m = model();
    let red = || ball(TablePoint::new(0.05, 0.05, 0.03), 0.03, RED, 0.0);
    for frame in 0..20 {
        m.update(&pair(frame, vec![red()], vec![])).unwrap();
    }
    let before = m.moment().objects[0].id;
    // A corrupt timestamp far in the future, then the source restarts at t = 0.
    let mut future = pair(20, vec![red()], vec![]);
    future.t = SessionTime(1e300);
    m.update(&future).unwrap();
    let mut accepted = 0;
    for frame in 0..40 {
        if m.update(&pair(frame, vec![red()], vec![])).is_ok() {
            accepted += 1;
        }
    }
    assert_eq!(accepted, 40, "pairs after the restart were refused");
    let after = m.moment();
    assert_eq!(after.objects.len(), 1, "{after:?}");
    assert_eq!(after.objects[0].id, before, "the ball kept its id");
}

#[test]
fn a_hand_passing_in_front_of_a_resting_object_neither_moves_it_nor_makes_another() {
    let mut m = model();
    let p = TablePoint::new(-0.06, 0.16, 0.03);
    // A hand 17 cm above it, between it and the eyes.
    let between = hand(
        TablePoint::new(-0.04, 0.02, 0.2),
        Vector3::new(0.0, -1.0, -0.3),
    );
    feed(
        &mut m,
        0..5,
        &[ball(p, 0.03, BLUE, 0.0)],
        std::slice::from_ref(&between),
    );
    let before = m.moment().objects[0].clone();
    // The hand cuts each eye's silhouette differently: the triangulated point slides
    // towards the eyes by up to 10 cm, and the silhouette looks smaller.
    for frame in 5..30 {
        let slide = -0.05 - 0.05 * wobble(frame, 0.5).abs();
        let moment = m
            .update(&pair(
                frame,
                vec![ball(p, 0.028, BLUE, slide)],
                vec![between.clone()],
            ))
            .unwrap()
            .moment;
        assert_eq!(moment.objects.len(), 1, "frame {frame}: {moment:?}");
        let o = &moment.objects[0];
        assert_eq!(o.id, before.id, "frame {frame}");
        assert_eq!(o.position, before.position, "frame {frame}");
        assert!(!o.moving && o.velocity == [0.0; 3], "frame {frame}");
        assert_eq!(o.radius, before.radius, "frame {frame}");
    }
}

/// Also when it comes out of the fingers' shadow a colour name off (a reddish ball,
/// named red in the hand, comes out orange, a few ΔE from what it was), and when its
/// first sight through the fingers pairs differently cut silhouettes and measures it
/// 1.6 times its size: it keeps the size measured before the hand closed on it.
#[test]
fn an_object_carried_out_from_under_the_hand_keeps_its_id() {
    let reddish = Rgb8::new(157, 86, 59);
    let out_of_shadow = Rgb8::new(191, 92, 43);
    assert_eq!(name_colour(reddish).name, ColourName::Red);
    assert_eq!(name_colour(out_of_shadow).name, ColourName::Orange);
    for (held, seen_again, radius_again) in [
        (GREEN, GREEN, 0.03),
        (reddish, out_of_shadow, 0.03),
        (GREEN, GREEN, 0.048),
    ] {
        carried_out_from_under_the_hand(held, seen_again, radius_again);
    }
}

fn carried_out_from_under_the_hand(held: Rgb8, seen_again: Rgb8, radius_again: f64) {
    let mut m = model();
    let start = TablePoint::new(0.0, 0.02, 0.03);
    let down = Vector3::new(0.0, -1.0, -0.35);
    let tip_over = |c: TablePoint| TablePoint::new(c.x, c.y + 0.005, c.z + 0.035);
    feed(
        &mut m,
        0..5,
        &[ball(start, 0.03, held, 0.0)],
        &[hand(tip_over(start), down)],
    );
    let id = m.moment().objects[0].id;
    // Lifted 10 cm at 0.15 m/s, then the fingers hide it for a few frames; seen again,
    // its centre is measured 9 cm from where the model last had it, beyond the gate.
    let mut high = start;
    for frame in 5..15 {
        high = TablePoint::new(start.x, start.y, start.z + 0.01 * f64::from(frame - 4));
        m.update(&pair(
            frame,
            vec![ball(high, 0.03, held, 0.0)],
            vec![hand(tip_over(high), down)],
        ))
        .unwrap();
    }
    for frame in 15..19 {
        let moment = m
            .update(&pair(frame, vec![], vec![hand(tip_over(high), down)]))
            .unwrap()
            .moment;
        assert_eq!(moment.objects[0].presence, Presence::Occluded);
    }
    let moved = TablePoint::new(high.x - 0.07, high.y - 0.05, high.z + 0.03);
    let last = feed(
        &mut m,
        19..24,
        &[ball(moved, radius_again, seen_again, 0.0)],
        &[hand(tip_over(moved), down)],
    );
    assert_eq!(last.objects.len(), 1, "{seen_again:?}: {last:?}");
    assert_eq!(last.objects[0].id, id);
    assert_eq!(last.objects[0].presence, Presence::Seen);
    assert!(
        (last.objects[0].radius.0 - 0.03).abs() < 0.005,
        "{radius_again}: {last:?}"
    );
}

/// Brought back into view, an object shows itself over the image border before the hand
/// that carries it: it is in the air with no hand beside it, then the hand hides it, and
/// it comes out from under the fingers where the carry took it.
#[test]
fn an_object_back_in_view_before_its_hand_keeps_its_id_out_from_under_the_hand() {
    let mut m = model();
    let high = TablePoint::new(0.0, 0.10, 0.20);
    let down = Vector3::new(0.0, -1.0, -0.35);
    let tip_over = |c: TablePoint| TablePoint::new(c.x, c.y + 0.005, c.z + 0.035);
    let mut at_border = ball(high, 0.03, GREEN, 0.0);
    at_border.middle.centre = PixelPoint::new(360.0, 5.0);
    feed(&mut m, 0..5, &[at_border], &[]);
    let entered = m.moment();
    assert_eq!(entered.objects.len(), 1, "{entered:?}");
    let id = entered.objects[0].id;
    assert!(entered.objects[0].position.z > 0.15, "{entered:?}");
    let hidden = feed(&mut m, 5..9, &[], &[hand(tip_over(high), down)]);
    assert_eq!(hidden.objects[0].presence, Presence::Occluded);
    // Out from under the fingers 9 cm from where the model last had it, beyond the gate.
    let moved = TablePoint::new(high.x - 0.07, high.y - 0.05, high.z + 0.03);
    let last = feed(
        &mut m,
        9..14,
        &[ball(moved, 0.03, GREEN, 0.0)],
        &[hand(tip_over(moved), down)],
    );
    assert_eq!(last.objects.len(), 1, "{last:?}");
    assert_eq!(last.objects[0].id, id);
    assert_eq!(last.objects[0].presence, Presence::Seen);
}

#[test]
fn after_a_restart_an_object_alone_of_its_kind_keeps_its_id_anywhere() {
    let mut before = model();
    let mut last = Moment::default();
    for frame in 0..4 {
        last = before
            .update(&pair(
                frame,
                vec![
                    ball(TablePoint::new(0.1, 0.0, 0.03), 0.03, GREEN, 0.0),
                    ball(TablePoint::new(-0.1, 0.1, 0.02), 0.02, RED, 0.0),
                ],
                vec![],
            ))
            .unwrap()
            .moment;
    }
    let green_id = last
        .objects
        .iter()
        .find(|o| o.colour == ColourName::Green)
        .unwrap()
        .id;
    let resumed = |last: &Moment| {
        let mut m = model();
        m.resume(&PastSession {
            last_moment: Some(last.clone()),
            next_object_id: 10,
            next_hand_id: 1,
        });
        m
    };
    // The green ball is 30 cm from where the last run saw it: alone of its colour,
    // shape and size, it keeps its id.
    let elsewhere = TablePoint::new(-0.15, -0.1, 0.03);
    let alone = [ball(elsewhere, 0.03, GREEN, 0.0)];
    let now = feed(&mut resumed(&last), 0..4, &alone, &[]);
    assert_eq!(now.objects.len(), 1);
    assert_eq!(now.objects[0].id, green_id);
    // A much bigger green ball is another object.
    let bigger = [ball(elsewhere, 0.05, GREEN, 0.0)];
    let now = feed(&mut resumed(&last), 0..4, &bigger, &[]);
    assert!(now.objects[0].id.0 >= 10, "{now:?}");
    // Two green balls of that size, both far away: either could be it, neither takes it.
    let two = [
        ball(elsewhere, 0.03, GREEN, 0.0),
        ball(TablePoint::new(0.15, 0.2, 0.03), 0.03, GREEN, 0.0),
    ];
    let now = feed(&mut resumed(&last), 0..4, &two, &[]);
    assert_eq!(now.objects.len(), 2);
    assert!(now.objects.iter().all(|o| o.id.0 >= 10), "{now:?}");
}

/// An orange box's mean colour lies near the boundary between orange and brown: half
/// out of view, its last frames are named brown, and it comes back orange. Its colour
/// is the same (a few ΔE apart), so it takes its id back; an orange ball of another
/// size standing on the table all along is no rival.
#[test]
fn an_object_whose_colour_name_flipped_as_it_left_takes_its_id_back() {
    const ORANGE: Rgb8 = Rgb8::new(174, 90, 22);
    const BROWNISH: Rgb8 = Rgb8::new(162, 85, 25);
    assert_eq!(name_colour(ORANGE).name, ColourName::Orange);
    assert_eq!(name_colour(BROWNISH).name, ColourName::Brown);
    let (left_at, back_at) = (
        TablePoint::new(0.06, 0.3, 0.035),
        TablePoint::new(-0.1, 0.0, 0.035),
    );
    let other = ball(TablePoint::new(-0.2, 0.0, 0.02), 0.02, ORANGE, 0.0);
    let with = |p: TablePoint, colour| vec![other.clone(), ball(p, 0.035, colour, 0.0)];
    let mut m = model();
    feed(&mut m, 0..8, &with(left_at, ORANGE), &[]);
    let leaving = feed(&mut m, 8..10, &with(left_at, BROWNISH), &[]);
    let carried = leaving
        .objects
        .iter()
        .find(|o| o.colour == ColourName::Brown)
        .expect("the box is in the model, named brown")
        .id;
    let away = feed(&mut m, 10..55, std::slice::from_ref(&other), &[]);
    assert!(away.objects.iter().all(|o| o.id != carried), "{away:?}");
    let back = feed(&mut m, 55..60, &with(back_at, ORANGE), &[]);
    let returned = back
        .objects
        .iter()
        .find(|o| (o.position.x - back_at.x).abs() < 0.01)
        .expect("the box is back in the model");
    assert_eq!(returned.id, carried, "{back:?}");
    assert_eq!(back.objects.len(), 2);
}

/// A face sighting of a head at `head` (the rig's projections as its boxes).
fn face_sighting(t: SessionTime, head: TablePoint) -> crate::situation::human::FaceSighting {
    let r = rig();
    let face = |eye| {
        let c = r.project(eye, head).unwrap();
        crate::vision::face::FaceBox {
            x: c.x - 30.0,
            y: c.y - 30.0,
            width: 60.0,
            height: 60.0,
            score: 5.0,
        }
    };
    crate::situation::human::FaceSighting {
        t,
        left: vec![face(CameraId::Left)],
        right: vec![face(CameraId::Right)],
        head: Some(head),
        rig: r,
    }
}

#[test]
fn a_skin_region_at_a_detected_face_is_not_a_hand() {
    let mut m = model();
    // A face low enough for the rest rig to see, as a seated human leaning in would be.
    let head = TablePoint::new(0.05, 0.22, 0.28);
    m.observe_faces(&face_sighting(at(0), head));
    m.observe_faces(&face_sighting(at(5), head));
    let chin = TablePoint::new(0.05, 0.21, 0.2);
    let last = feed(
        &mut m,
        6..20,
        &[],
        &[hand(chin, Vector3::new(0.0, -1.0, -0.3))],
    );
    assert!(
        last.hands.is_empty(),
        "the face became a hand: {:?}",
        last.hands
    );
    let human = last.human.expect("the human is in the model");
    assert!(human.present);
    assert!(human.head.distance(head).0 < 1e-9);
    // A hand on the table, away from the face, is still a hand.
    let on_table = TablePoint::new(0.0, 0.0, 0.03);
    let last = feed(
        &mut m,
        20..30,
        &[],
        &[hand(on_table, Vector3::new(0.0, -1.0, 0.0))],
    );
    assert_eq!(last.hands.len(), 1);
}

#[test]
fn without_a_face_the_same_skin_region_is_a_hand() {
    let mut m = model();
    let chin = TablePoint::new(0.05, 0.21, 0.2);
    let last = feed(
        &mut m,
        0..10,
        &[],
        &[hand(chin, Vector3::new(0.0, -1.0, -0.3))],
    );
    assert_eq!(last.hands.len(), 1, "the rule needs a detected face");
    assert!(last.human.is_none());
}

#[test]
fn skin_the_object_colours_claim_inside_the_palm_is_no_object_but_what_the_fingers_hold_is() {
    // A warm light moves skin into an orange object's colours: the object segmenter then
    // finds the back of the hand, ranged where the palm is, off the table.
    let skin = Rgb8::new(0xc6, 0x80, 0x57);
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    let tip = TablePoint::new(-0.07, 0.37, 0.21);
    let palm = TablePoint::from_na(tip.to_na() - towards_tip * 0.07);
    let mut m = model();
    let last = feed(
        &mut m,
        0..15,
        &[ball(palm, 0.034, skin, 0.0)],
        &[hand(tip, towards_tip)],
    );
    assert!(last.objects.is_empty(), "{:#?}", last.objects);
    assert_eq!(last.hands.len(), 1);

    // The same hand bringing a ball into view under its fingers: that one is an object.
    let held = TablePoint::new(tip.x, tip.y, tip.z - 0.035);
    let mut m = model();
    let last = feed(
        &mut m,
        0..15,
        &[ball(held, 0.03, GREEN, 0.0)],
        &[hand(tip, towards_tip)],
    );
    assert_eq!(last.objects.len(), 1, "{:#?}", last.objects);
    assert!(
        last.objects[0].position.z > 0.1,
        "{:?}",
        last.objects[0].position
    );
}

#[test]
fn a_new_thing_of_the_hand_s_own_colour_waits_until_no_such_hand_is_in_view() {
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    let tip = TablePoint::new(-0.07, 0.30, 0.15);
    let hand_now = hand(tip, towards_tip);
    let skin = hand_now.mean_colour;
    let orange = Rgb8::new(0xe0, 0x7a, 0x1f);
    // The hand's forearm or a second patch of its skin, ranged anywhere (skin blobs
    // pair badly across the eyes), and an orange ball set down beside it.
    let patch = ball(TablePoint::new(0.1, 0.2, 0.03), 0.03, skin, 0.0);
    let set_down = ball(TablePoint::new(-0.1, 0.05, 0.03), 0.03, orange, 0.0);
    let mut m = model();
    let last = feed(
        &mut m,
        0..15,
        &[patch.clone(), set_down.clone()],
        &[hand_now],
    );
    assert_eq!(last.objects.len(), 1, "{:#?}", last.objects);
    assert_eq!(last.objects[0].colour, ColourName::Orange);
    // A thing of that colour that stays once the hand has gone is an object after all.
    let last = feed(&mut m, 15..30, &[patch, set_down], &[]);
    assert_eq!(last.objects.len(), 2, "{:#?}", last.objects);
}

/// Where a point `z` above the table, moving from the middle of the table towards the
/// human's side, first reaches an eye's view border (`hands::at_view_border`).
fn far_view_border(z: f64) -> TablePoint {
    (0..200)
        .map(|k| TablePoint::new(0.0, 0.1 + 0.005 * f64::from(k), z))
        .find(|p| super::hands::at_view_border(&rig(), p.to_na()))
        .expect("the far border is within a metre")
}

#[test]
fn a_hand_gone_at_the_edge_of_the_view_has_left_but_one_gone_mid_view_is_held() {
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    let mid = TablePoint::new(0.0, 0.1, 0.15);
    assert!(!super::hands::at_view_border(&rig(), mid.to_na()));
    // Towards the human's side of the table until the far border of an eye's view.
    let edge = far_view_border(0.15);
    for (tip, held) in [(mid, true), (edge, false)] {
        let mut m = model();
        let seen = feed(&mut m, 0..10, &[], &[hand(tip, towards_tip)]);
        assert_eq!(seen.hands.len(), 1);
        let next = feed(&mut m, 10..11, &[], &[]);
        assert_eq!(
            next.hands.len(),
            usize::from(held),
            "{tip:?}: {:#?}",
            next.hands
        );
    }
}

/// A box of half-width `radius`: a ball's percept whose region fills its bounding box.
fn cube(centre: TablePoint, radius: f64, colour: Rgb8, depth_error: f64) -> ObjectPercept {
    ObjectPercept {
        bbox_fill: 1.0,
        ..ball(centre, radius, colour, depth_error)
    }
}

/// Rests `object` at `centre` for 10 frames, then feeds it measured `nearer` metres
/// nearer the eyes along the line of sight, with a hand at `tip` pointing along
/// `towards_tip`, for 15 more; returns the object as the model ends.
fn with_a_hand_over(
    config: SituationConfig,
    object: fn(TablePoint, f64, Rgb8, f64) -> ObjectPercept,
    centre: TablePoint,
    nearer: f64,
    tip: TablePoint,
    towards_tip: Vector3<f64>,
) -> ObjectState {
    let mut m = SituationModel::new(rig(), config);
    let rested = feed(&mut m, 0..10, &[object(centre, 0.04, BLUE, 0.0)], &[]);
    let id = rested.objects[0].id;
    let last = feed(
        &mut m,
        10..25,
        &[object(centre, 0.04, BLUE, -nearer)],
        &[hand(tip, towards_tip)],
    );
    let o = last.objects[0].clone();
    assert_eq!(o.id, id);
    o
}

#[test]
fn a_finger_pointing_over_a_resting_object_does_not_lift_it() {
    let centre = TablePoint::new(0.0, 0.05, 0.04);
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    // The finger's underside 1.9 cm from the ball: within carrying distance of its
    // tip, not in contact.
    let tip = TablePoint::new(0.0, 0.07, 0.105);
    // The finger cuts the silhouettes differently in each eye: the point triangulated
    // from them comes 4 cm nearer the eyes, up along the line of sight.
    let o = with_a_hand_over(
        SituationConfig::default(),
        ball,
        centre,
        0.04,
        tip,
        towards_tip,
    );
    assert!(!o.moving, "{o:?}");
    assert!((o.position.z - 0.04).abs() < 0.005, "{:?}", o.position);
}

#[test]
fn a_hand_grasping_a_box_from_above_lifts_it_though_its_tip_is_off_the_boxs_sphere() {
    let centre = TablePoint::new(0.0, 0.05, 0.04);
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    // Over the box's far edge, 1.1 cm above its top: the finger's underside is on the
    // box, the tip 2.1 cm from the sphere of the box's radius.
    let tip = TablePoint::new(0.0, 0.0835, 0.091);
    let lifted = |config| with_a_hand_over(config, cube, centre, 0.04, tip, towards_tip);
    let o = lifted(SituationConfig::default());
    assert!(o.position.z > 0.05, "{:?}", o.position);
    // The same grasp with contact required closer than the finger is: the hand hides
    // the box, and the box stays where it rested.
    let unmoved = lifted(SituationConfig {
        anchor_release_m: 0.0,
        ..SituationConfig::default()
    });
    assert!(
        (unmoved.position.z - 0.04).abs() < 0.005,
        "{:?}",
        unmoved.position
    );
}

#[test]
fn an_object_carried_out_of_view_is_missing_from_the_moment_not_occluded() {
    let towards_tip = Vector3::new(0.0, -1.0, -0.5).normalize();
    let mid = TablePoint::new(0.0, 0.1, 0.15);
    for (tip, gone_with_the_hand) in [(mid, false), (far_view_border(0.15), true)] {
        let mut m = model();
        // A ball in the fingers, just below the tip.
        let held = TablePoint::new(tip.x, tip.y, tip.z - 0.04);
        let seen = feed(
            &mut m,
            0..10,
            &[ball(held, 0.03, BLUE, 0.0)],
            &[hand(tip, towards_tip)],
        );
        let id = seen.objects[0].id;
        // Both unseen: mid view the hand hides the ball still; at the border it took the
        // ball out of the view with it.
        let next = feed(&mut m, 10..12, &[], &[]);
        let o = next
            .objects
            .iter()
            .find(|o| o.id == id)
            .expect("still in the model");
        let expected = if gone_with_the_hand {
            Presence::Seen
        } else {
            Presence::Occluded
        };
        assert_eq!(o.presence, expected, "{tip:?}: {o:?}");
        assert!(o.last_seen.0 < next.t.0, "{o:?}");
    }
}

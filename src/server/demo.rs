//! A generated table-top session in events and moments: three objects on the table and
//! a hand that goes to them in turn, touches, picks up, puts down and points. It fills
//! the store of the API's benches and tests with data that has every event kind's
//! shape, without running the pipeline.

use crate::frame::SessionTime;
use crate::memory::detectors::{DraftId, EventDraft};
use crate::memory::event::{EventKind, Evidence, ThingKind, ThingRef};
use crate::memory::store::{Store, StoreError};
use crate::situation::moment::{
    ColourName, HandId, HandState, Moment, ObjectId, ObjectState, Presence, Shape, SizeClass,
};
use crate::units::{Meters, Rgb8, TablePoint};

/// Session seconds between two generated events.
pub const EVENT_SPACING_S: f64 = 0.5;
/// Detection delay of generated events, seconds.
const DETECTION_DELAY_S: f64 = 0.1;
/// Distance recorded for generated touches, metres.
const TOUCH_DISTANCE_M: f64 = 0.03;
/// Touch threshold recorded with them, metres.
const TOUCH_THRESHOLD_M: f64 = 0.045;
/// Lift speed recorded for generated pick-ups, metres a second.
const LIFT_SPEED_M_S: f64 = 0.12;

/// One object of the generated table.
#[derive(Clone, Copy, Debug)]
struct DemoObject {
    id: u32,
    colour: ColourName,
    rgb: Rgb8,
    size: SizeClass,
    shape: Shape,
    at: [f64; 2],
    radius_m: f64,
}

const OBJECTS: [DemoObject; 3] = [
    DemoObject {
        id: 1,
        colour: ColourName::Green,
        rgb: Rgb8::new(0x2e, 0x9e, 0x4a),
        size: SizeClass::Small,
        shape: Shape::Ball,
        at: [0.10, 0.05],
        radius_m: 0.03,
    },
    DemoObject {
        id: 2,
        colour: ColourName::Blue,
        rgb: Rgb8::new(0x2a, 0x4c, 0xc8),
        size: SizeClass::Medium,
        shape: Shape::Box,
        at: [-0.10, 0.05],
        radius_m: 0.04,
    },
    DemoObject {
        id: 3,
        colour: ColourName::Red,
        rgb: Rgb8::new(0xc8, 0x2a, 0x2a),
        size: SizeClass::Large,
        shape: Shape::Cylinder,
        at: [0.0, 0.15],
        radius_m: 0.05,
    },
];

/// The hand's steps at one object, in order.
const STEPS: [EventKind; 8] = [
    EventKind::PointingStart,
    EventKind::PointingEnd,
    EventKind::TouchStart,
    EventKind::PickUp,
    EventKind::MovingUp,
    EventKind::PutDown,
    EventKind::MovingDown,
    EventKind::TouchEnd,
];

fn object_ref(o: &DemoObject) -> ThingRef {
    ThingRef {
        id: ObjectId(o.id).to_string(),
        kind: ThingKind::Object,
        color: Some(o.colour.as_str().to_string()),
        size: Some(o.size.as_str().to_string()),
        shape: Some(o.shape.as_str().to_string()),
        position: [o.at[0], o.at[1], o.radius_m],
    }
}

fn hand_ref(tip: [f64; 3]) -> ThingRef {
    ThingRef {
        id: HandId(1).to_string(),
        kind: ThingKind::Hand,
        color: None,
        size: None,
        shape: None,
        position: tip,
    }
}

/// The `n`-th generated event (0-based): a draft ready for `Store::append_events`.
/// Draft ids start at `first_draft`, so several generators in one process stay apart.
pub fn draft(n: u64, first_draft: u64) -> EventDraft {
    let step = STEPS[(n % STEPS.len() as u64) as usize];
    let object = &OBJECTS[((n / STEPS.len() as u64) % OBJECTS.len() as u64) as usize];
    let t = n as f64 * EVENT_SPACING_S;
    let tip = [
        object.at[0],
        object.at[1] + object.radius_m,
        object.radius_m,
    ];
    let touching = matches!(step, EventKind::TouchStart | EventKind::TouchEnd);
    let lifting = matches!(
        step,
        EventKind::PickUp | EventKind::PutDown | EventKind::MovingUp | EventKind::MovingDown
    );
    EventDraft {
        draft: DraftId(first_draft + n),
        kind: step,
        t: SessionTime(t),
        detected: SessionTime(t + DETECTION_DELAY_S),
        subject: if matches!(step, EventKind::MovingUp | EventKind::MovingDown) {
            object_ref(object)
        } else {
            hand_ref(tip)
        },
        object: (!matches!(step, EventKind::MovingUp | EventKind::MovingDown))
            .then(|| object_ref(object)),
        evidence: Evidence {
            distance_m: touching.then_some(TOUCH_DISTANCE_M),
            threshold_m: touching.then_some(TOUCH_THRESHOLD_M),
            vz_m_s: lifting.then_some(if step == EventKind::MovingDown {
                -LIFT_SPEED_M_S
            } else {
                LIFT_SPEED_M_S
            }),
            ..Evidence::default()
        },
        from: Vec::new(),
    }
}

/// Events appended per transaction by [`fill`].
const FILL_BATCH: u64 = 10_000;

/// Appends generated events `0..count` (draft ids from `first_draft`) to `store`, with
/// a moment for each of those in the last `history_retention_s` (older ones the
/// retention would drop anyway), committed. Returns the last event's session time.
pub fn fill(store: &mut Store, count: u64, first_draft: u64) -> Result<f64, StoreError> {
    let last_t = count.saturating_sub(1) as f64 * EVENT_SPACING_S;
    let history_from = last_t - store.config().history_retention_s;
    let mut done = 0;
    while done < count {
        let n = FILL_BATCH.min(count - done);
        let drafts: Vec<_> = (done..done + n).map(|i| draft(i, first_draft)).collect();
        store.append_events(&drafts)?;
        for d in drafts.iter().filter(|d| d.t.0 >= history_from) {
            store.append_moment(&moment(d.t.0))?;
        }
        store.flush()?;
        done += n;
    }
    Ok(last_t)
}

/// The scene at session time `t`: the three objects, the hand over the object of the
/// step in progress, touching it during a touch.
pub fn moment(t: f64) -> Moment {
    let n = (t / EVENT_SPACING_S).floor().max(0.0) as u64;
    let step = STEPS[(n % STEPS.len() as u64) as usize];
    let current = &OBJECTS[((n / STEPS.len() as u64) % OBJECTS.len() as u64) as usize];
    let touching = !matches!(
        step,
        EventKind::PointingStart | EventKind::PointingEnd | EventKind::TouchEnd
    );
    let objects = OBJECTS
        .iter()
        .map(|o| ObjectState {
            id: ObjectId(o.id),
            position: TablePoint::new(o.at[0], o.at[1], o.radius_m),
            velocity: [0.0; 3],
            radius: Meters(o.radius_m),
            mean_colour: o.rgb,
            colour: o.colour,
            colour_confidence: 0.9,
            size: o.size,
            shape: o.shape,
            solid: Default::default(),
            presence: Presence::Seen,
            moving: false,
            first_seen: SessionTime(0.0),
            last_seen: SessionTime(t),
        })
        .collect();
    let hand = HandState {
        id: HandId(1),
        tip: TablePoint::new(
            current.at[0],
            current.at[1] + current.radius_m,
            current.radius_m,
        ),
        direction: [0.0, -1.0, 0.0],
        finger_direction: None,
        inclination: 0.3,
        palm_half_width: None,
        velocity: [0.0; 3],
        moving: false,
        touching: if touching {
            vec![ObjectId(current.id)]
        } else {
            Vec::new()
        },
        pointing_at: (step == EventKind::PointingStart).then_some(ObjectId(current.id)),
        first_seen: SessionTime(0.0),
        last_seen: SessionTime(t),
    };
    Moment {
        t: SessionTime(t),
        objects,
        hands: vec![hand],
        human: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_session_cycles_through_objects_and_steps() {
        let first = draft(0, 1);
        assert_eq!(first.kind, EventKind::PointingStart);
        assert_eq!(first.object.as_ref().unwrap().id, "obj-1");
        let touch_blue = draft(STEPS.len() as u64 + 2, 1);
        assert_eq!(touch_blue.kind, EventKind::TouchStart);
        assert_eq!(
            touch_blue.object.as_ref().unwrap().color.as_deref(),
            Some("blue")
        );
        assert!((touch_blue.t.0 - 10.0 * EVENT_SPACING_S).abs() < 1e-9);
        let m = moment(2.0 * EVENT_SPACING_S + 0.1);
        assert_eq!(m.hands[0].touching, vec![ObjectId(1)]);
        assert_eq!(m.objects.len(), 3);
    }
}

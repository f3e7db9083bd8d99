//! The human's face through the whole pipeline (issue 13, point 2): the synthetic world
//! draws a real portrait at the far side of the table (`[human]`), the scenario looks
//! up at it and back down (`[[head]]`), and the person leaves while the head looks.
//! The truth comes from the scenario's geometry: when the scripted head pose puts the
//! person's head well inside both eyes' images, when the person leaves, where the
//! head is. The face is the only skin in view: it must make no hand.

mod common;

use common::simulate_with_shipped_config;
use ripley::camera::synthetic::Scenario;
use ripley::frame::CameraId;
use ripley::geometry::{Rig, RigConfig};
use ripley::head::HeadMount;
use ripley::memory::event::{EventKind, ThingKind};
use ripley::situation::human::TableSide;
use ripley::units::{Seconds, TablePoint};
use std::path::Path;

const SCENARIO: &str = "config/scenarios/human.toml";
/// The face stage looks twice a second and the human needs two looks in a row,
/// dated to the first: the first look that sees the face is at most one period after
/// the face is fully in view, plus the frame it needs to settle into the image.
const APPEAR_TOLERANCE_S: f64 = 0.6;
/// human_left is dated to the first look that missed the face: at most one period
/// after the person left.
const LEFT_TOLERANCE_S: f64 = 0.6;
/// The head ranged from the face boxes' centres, against the scripted head: the face
/// is about 1 cm off the portrait's centre, and a pixel of disparity is 2 cm of depth
/// at the far side of the table.
const HEAD_TOLERANCE_M: f64 = 0.06;
/// What "well inside the image" means for the truth: a face cut by the border is not a
/// face to find (fraction of the image size on every side).
const IN_VIEW_MARGIN: f64 = 0.15;

/// The first frame time at which the scripted head pose shows the person's head well
/// inside both images (by the rig's projection).
fn truth_in_view(scenario: &Scenario, head: TablePoint) -> f64 {
    let rest = Rig::from_config(&RigConfig::default()).expect("rig");
    let mount = HeadMount::new(rest, None);
    (0..scenario.frame_count())
        .map(|k| scenario.frame_time(k))
        .find(|&t| {
            let rig = mount.rig_at(scenario.head_at(t).unwrap_or_default());
            let (w, h) = (
                f64::from(rig.intrinsics.width),
                f64::from(rig.intrinsics.height),
            );
            CameraId::BOTH.into_iter().all(|eye| {
                rig.project(eye, head).is_some_and(|p| {
                    (w * IN_VIEW_MARGIN..=w * (1.0 - IN_VIEW_MARGIN)).contains(&p.x)
                        && (h * IN_VIEW_MARGIN..=h * (1.0 - IN_VIEW_MARGIN)).contains(&p.y)
                })
            })
        })
        .map(|t: Seconds| t.0)
        .expect("the scenario looks at the person")
}

#[test]
fn looking_up_finds_the_human_where_they_sit_and_notices_when_they_leave() {
    let path = Path::new(SCENARIO);
    let scenario = Scenario::load(path).expect("scenario");
    let human = scenario.human.expect("the scenario has a human");
    let dir = tempfile::tempdir().expect("temp dir");
    let run = simulate_with_shipped_config(path, &dir.path().join("human.db"));
    let report: Vec<String> = run
        .events
        .iter()
        .map(|e| {
            format!(
                "{} {:.2} {} {:?}",
                e.kind, e.t_s, e.subject.id, e.subject.position
            )
        })
        .collect();
    let of = |kind| {
        run.events
            .iter()
            .filter(move |e| e.kind == kind)
            .collect::<Vec<_>>()
    };

    let appeared = of(EventKind::HumanAppeared);
    assert_eq!(appeared.len(), 1, "one human_appeared: {report:#?}");
    let in_view = truth_in_view(&scenario, human.head);
    let dt = appeared[0].t_s - in_view;
    assert!(
        (-0.1..=APPEAR_TOLERANCE_S).contains(&dt),
        "human_appeared at {:.2} s, the face fully in view at {in_view:.2} s: {report:#?}",
        appeared[0].t_s
    );
    assert_eq!(appeared[0].subject.kind, ThingKind::Human);
    let [x, y, z] = appeared[0].subject.position;
    let error = TablePoint::new(x, y, z).distance(human.head).0;
    assert!(
        error <= HEAD_TOLERANCE_M,
        "head ranged at {:?}, scripted {:?}: {error:.3} m off",
        appeared[0].subject.position,
        human.head
    );

    let left = of(EventKind::HumanLeft);
    assert_eq!(left.len(), 1, "one human_left: {report:#?}");
    let dt = left[0].t_s - human.until.0;
    assert!(
        (0.0..=LEFT_TOLERANCE_S).contains(&dt),
        "human_left at {:.2} s, the person left at {:.2} s",
        left[0].t_s,
        human.until.0
    );

    // While present, the model's smoothed head stays where the person sits, at the far side.
    let present: Vec<_> = run
        .moments
        .iter()
        .filter_map(|m| m.human.as_ref().filter(|h| h.present))
        .collect();
    assert!(!present.is_empty(), "stored moments show the human");
    for h in &present {
        assert_eq!(h.side, TableSide::Far);
        let error = h.head.distance(human.head).0;
        assert!(
            error <= HEAD_TOLERANCE_M,
            "head {:?}: {error:.3} m off",
            h.head
        );
    }

    // The face is skin, and the only skin in view: no hand, so no hand event at all.
    let hand_events: Vec<_> = run
        .events
        .iter()
        .filter(|e| e.subject.kind == ThingKind::Hand)
        .map(|e| format!("{} {:.2}", e.kind, e.t_s))
        .collect();
    assert!(
        hand_events.is_empty(),
        "the face became a hand: {hand_events:?}"
    );
    assert!(of(EventKind::TouchStart).is_empty(), "{report:#?}");
}

//! "my left", "in front of me", "closest to me" from where the human actually is
//! (issue 13, point 2): the situation model's present human sets the speaker's frame;
//! with none (or one who left) the fixed assumption holds: across the table at +y,
//! facing the robot. Asked through `ask`, as `/v1/ask` does.

mod common;

use common::object;
use ripley::ask::InMemory;
use ripley::frame::SessionTime;
use ripley::situation::human::{HumanState, TableSide};
use ripley::situation::moment::{ColourName, Moment, Shape, SizeClass};
use ripley::units::TablePoint;

/// Green at the far right (robot's view) towards the human's side, red at the robot's
/// left, blue near the robot.
fn scene(human: Option<HumanState>) -> InMemory {
    InMemory::new(Moment {
        t: SessionTime(10.0),
        objects: vec![
            object(
                1,
                ColourName::Green,
                SizeClass::Small,
                Shape::Ball,
                0.12,
                0.15,
            ),
            object(2, ColourName::Red, SizeClass::Large, Shape::Box, -0.10, 0.0),
            object(
                3,
                ColourName::Blue,
                SizeClass::Medium,
                Shape::Cylinder,
                0.0,
                -0.10,
            ),
        ],
        hands: Vec::new(),
        human,
    })
}

fn human_at(x: f64, y: f64, present: bool) -> HumanState {
    let head = TablePoint::new(x, y, 0.35);
    HumanState {
        present,
        head,
        side: ripley::situation::human::TableSide::of(head),
        in_view: true,
        since: SessionTime(2.0),
        last_seen: SessionTime(9.5),
    }
}

fn objects(memory: &InMemory, question: &str) -> Vec<u32> {
    let mut ids = common::objects(&common::ask_ok(memory, question).value);
    ids.sort();
    ids
}

#[test]
fn with_no_human_the_fixed_frame_holds() {
    for memory in [scene(None), scene(Some(human_at(-0.7, 0.0, false)))] {
        assert_eq!(objects(&memory, "what is on my left"), [1]);
        assert_eq!(objects(&memory, "which one is closest to me"), [1]);
        assert_eq!(objects(&memory, "what is in front of the red box"), [1]);
    }
}

#[test]
fn a_human_at_the_far_side_is_the_fixed_frame_too() {
    let memory = scene(Some(human_at(0.0, 0.6, true)));
    assert_eq!(
        TableSide::of(TablePoint::new(0.0, 0.6, 0.35)),
        TableSide::Far
    );
    assert_eq!(objects(&memory, "what is on my left"), [1]);
    assert_eq!(objects(&memory, "which one is closest to me"), [1]);
}

#[test]
fn a_human_at_the_robots_right_has_their_left_towards_the_robot() {
    // Standing at +x facing −x: their left is −y (the robot's side), their front +x.
    let memory = scene(Some(human_at(0.7, 0.0, true)));
    assert_eq!(objects(&memory, "what is on my left"), [3]);
    assert_eq!(objects(&memory, "what is on my right"), [1]);
    assert_eq!(objects(&memory, "what is in front of the red box"), [1, 3]);
    // Green (0.12, 0.15) is 0.60 m from their head, blue 0.71, red 0.80.
    assert_eq!(objects(&memory, "which one is closest to me"), [1]);
    assert_eq!(objects(&memory, "which one is farthest from me"), [2]);
}

#[test]
fn a_human_at_the_robots_left_is_closest_to_the_red_box() {
    // At −x facing +x: red (−0.10, 0) is 0.60 m away, blue 0.71, green 0.83.
    let memory = scene(Some(human_at(-0.7, 0.0, true)));
    assert_eq!(objects(&memory, "which one is closest to me"), [2]);
    assert_eq!(objects(&memory, "what is on my left"), [1]);
    // The robot's own frame does not move with the human.
    assert_eq!(objects(&memory, "what is on your left"), [2]);
}

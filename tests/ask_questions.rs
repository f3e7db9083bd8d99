//! The dialogue's questions, asked of a small remembered scene: a green ball was
//! touched, picked up and put down, the red box touched, the blue cylinder pointed at.

mod common;

use common::{ask_ok, event, hand, hand_thing, object, objects, thing};
use ripley::ask::question::Asked;
use ripley::ask::{AskError, InMemory, Match, Outcome, Reply, Utterance, ask, parse_imagined};
use ripley::frame::SessionTime;
use ripley::memory::detectors::{DraftId, EventDraft};
use ripley::memory::event::{EventId, EventKind};
use ripley::memory::store::{EventQuery, Store, StoreConfig};
use ripley::server::memory::StoreMemory;
use ripley::situation::moment::{ColourName, Moment, Presence, Shape, SizeClass};

/// Session seconds at which the questions are asked.
const NOW_S: f64 = 40.0;

fn scene() -> InMemory {
    let green = object(
        1,
        ColourName::Green,
        SizeClass::Small,
        Shape::Ball,
        0.12,
        0.15,
    );
    let red = object(2, ColourName::Red, SizeClass::Large, Shape::Box, -0.10, 0.0);
    let blue = object(
        3,
        ColourName::Blue,
        SizeClass::Medium,
        Shape::Cylinder,
        0.0,
        -0.10,
    );
    let h = hand_thing();
    let events = vec![
        event(1, 1.0, EventKind::Appeared, thing(&green), None),
        event(2, 1.0, EventKind::Appeared, thing(&red), None),
        event(3, 3.0, EventKind::Appeared, thing(&blue), None),
        event(4, 5.0, EventKind::Appeared, h.clone(), None),
        event(5, 6.0, EventKind::StartedMoving, h.clone(), None),
        event(
            6,
            10.0,
            EventKind::TouchStart,
            h.clone(),
            Some(thing(&green)),
        ),
        event(7, 12.0, EventKind::PickUp, h.clone(), Some(thing(&green))),
        event(8, 15.0, EventKind::PutDown, h.clone(), Some(thing(&green))),
        event(9, 16.0, EventKind::TouchEnd, h.clone(), Some(thing(&green))),
        event(
            10,
            20.0,
            EventKind::TouchStart,
            h.clone(),
            Some(thing(&red)),
        ),
        event(11, 22.0, EventKind::TouchEnd, h.clone(), Some(thing(&red))),
        event(
            12,
            25.0,
            EventKind::PointingStart,
            h.clone(),
            Some(thing(&blue)),
        ),
        event(
            13,
            28.0,
            EventKind::PointingEnd,
            h.clone(),
            Some(thing(&blue)),
        ),
        event(
            14,
            30.0,
            EventKind::TouchStart,
            h.clone(),
            Some(thing(&red)),
        ),
        event(15, 33.0, EventKind::StartedMoving, h, None),
    ];
    let mut touching_hand = hand(-0.10, 0.02, 0.05);
    touching_hand.touching = vec![red.id];
    touching_hand.moving = true;
    InMemory::new(Moment {
        t: SessionTime(NOW_S),
        objects: vec![green, red, blue],
        hands: vec![touching_hand],
        human: None,
    })
    .with_events(events)
}

fn asked(reply: &Reply) -> Asked {
    reply.understood.query.as_ref().map(|q| q.ask).unwrap()
}

fn event_ids(reply: &Reply) -> Vec<EventId> {
    reply
        .matches
        .iter()
        .filter_map(|m| match m {
            Match::Event(e) => Some(e.id),
            _ => None,
        })
        .collect()
}

#[test]
fn when_did_my_hand_touch_the_green_one() {
    let memory = scene();
    for question in [
        "when did my hand touch the green one",
        "When did I touch the green ball?",
        "when did I touched green",
        "when was my hand touching the small green sphere",
    ] {
        let reply = ask_ok(&memory, question);
        assert_eq!(reply.outcome, Outcome::Answered, "{question}");
        assert_eq!(event_ids(&reply), [EventId(6)], "{question}");
        assert_eq!(
            reply.answer,
            "You touched the small green ball 30 seconds ago."
        );
        assert_eq!(asked(&reply), Asked::When);
    }
    // Touched twice: both, the latest spoken.
    let reply = ask_ok(&memory, "when did I touch the red one");
    assert_eq!(event_ids(&reply), [EventId(10), EventId(14)]);
    assert!(
        reply
            .answer
            .contains("two times; the last time was 10 seconds ago"),
        "{}",
        reply.answer
    );
}

#[test]
fn what_did_i_pick_up_and_put_down() {
    let memory = scene();
    let reply = ask_ok(&memory, "what did I pick up");
    assert_eq!(event_ids(&reply), [EventId(7)]);
    assert_eq!(
        reply.answer,
        "You picked up the small green ball 28 seconds ago."
    );
    let reply = ask_ok(&memory, "what did I put down?");
    assert_eq!(event_ids(&reply), [EventId(8)]);
    let reply = ask_ok(&memory, "what did I point at");
    assert_eq!(event_ids(&reply), [EventId(12)]);
}

#[test]
fn where_is_the_red_one() {
    let memory = scene();
    let reply = ask_ok(&memory, "where is the red one");
    assert_eq!(reply.answer, "The big red box is on your right.");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 2));
    let reply = ask_ok(&memory, "where's the green one?");
    assert_eq!(
        reply.answer,
        "The small green ball is on your left, near you."
    );
    let reply = ask_ok(&memory, "where is the purple one");
    assert_eq!(reply.outcome, Outcome::NotFound);
    assert_eq!(reply.answer, "I don't see the purple one.");
}

#[test]
fn present_state_of_the_hand() {
    let memory = scene();
    let reply = ask_ok(&memory, "what is my hand touching");
    assert_eq!(reply.answer, "You are touching the big red box.");
    assert_eq!(ask_ok(&memory, "what am I touching").answer, reply.answer);
    let reply = ask_ok(&memory, "what am I pointing at");
    assert_eq!(reply.outcome, Outcome::NotFound);
    assert_eq!(reply.answer, "You aren't pointing at anything.");
    let reply = ask_ok(&memory, "is my hand moving");
    assert_eq!(reply.answer, "Yes, your hand is moving.");
    assert!(matches!(reply.matches.as_slice(), [Match::Hand(_)]));
    assert_eq!(
        ask_ok(&memory, "is the blue one moving").answer,
        "No, the medium-sized blue cylinder is still."
    );
    let reply = ask_ok(&memory, "how many objects are there");
    assert_eq!(reply.answer, "I see three objects.");
    assert_eq!(reply.matches.len(), 3);
}

#[test]
fn when_did_things_appear_and_start_moving() {
    let memory = scene();
    let reply = ask_ok(&memory, "when did the blue one appear");
    assert_eq!(event_ids(&reply), [EventId(3)]);
    assert_eq!(
        reply.answer,
        "The medium-sized blue cylinder appeared 37 seconds ago."
    );
    let reply = ask_ok(&memory, "when did my hand start moving");
    assert_eq!(event_ids(&reply), [EventId(5), EventId(15)]);
    assert!(
        reply.answer.ends_with("the last time was 7 seconds ago."),
        "{}",
        reply.answer
    );
}

#[test]
fn touches_before_and_after_another() {
    let memory = scene();
    let reply = ask_ok(&memory, "what did I touch after the green one");
    assert_eq!(event_ids(&reply), [EventId(10)]);
    assert_eq!(
        reply.answer,
        "After you touched the small green ball, you touched the big red box, 20 seconds ago."
    );
    let reply = ask_ok(&memory, "what did I touch before the red one");
    // The red box's latest touch (event 14) came after the green ball's (event 6) and
    // its own earlier touch, which is the same object and so skipped.
    assert_eq!(event_ids(&reply), [EventId(6)]);
    let reply = ask_ok(&memory, "what did I touch before the green one");
    assert_eq!(reply.outcome, Outcome::NotFound);
    assert_eq!(
        reply.answer,
        "I don't remember you touching anything before you touched the green one."
    );
}

#[test]
fn what_did_i_do_is_a_procedure() {
    let memory = scene();
    let reply = ask_ok(&memory, "what did I do?");
    assert_eq!(
        reply.answer,
        "First you touched the small green ball, then you picked it up, then you put it down, \
         then you touched the big red box, then you pointed at the medium-sized blue cylinder, \
         and then you touched the big red box."
    );
    assert_eq!(
        event_ids(&reply),
        [
            EventId(6),
            EventId(7),
            EventId(8),
            EventId(10),
            EventId(12),
            EventId(14)
        ]
    );
    assert_eq!(asked(&reply), Asked::WhatHappened);
}

#[test]
fn history_and_relation_referents() {
    let memory = scene();
    let reply = ask_ok(&memory, "where is the one I picked up");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 1));
    let reply = ask_ok(&memory, "where is the one I pointed at");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 3));
    let reply = ask_ok(&memory, "where is the one nearest to me");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 1));
    let reply = ask_ok(&memory, "where is the one closest to you");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 3));
    let reply = ask_ok(&memory, "where is the one nearest my hand");
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 2));
    assert!(reply.understood.left_right.contains("your left"));
}

#[test]
fn uncertainty_is_said_in_words() {
    let mut memory = scene();
    let mut now = Moment {
        t: SessionTime(NOW_S),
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
                4,
                ColourName::Yellow,
                SizeClass::Small,
                Shape::Ball,
                0.0,
                0.2,
            ),
        ],
        hands: Vec::new(),
        human: None,
    };
    now.objects[0].colour_confidence = 0.6; // a borderline green
    now.objects[1].presence = Presence::Occluded;
    now.objects[1].colour_confidence = 1.0;
    now.objects[2].presence = Presence::Imagined;
    memory.set_now(now);

    let sure_green = ask_ok(&memory, "where is the green one");
    assert!(
        sure_green
            .answer
            .starts_with("Probably the small green ball"),
        "{}",
        sure_green.answer
    );
    assert!((sure_green.confidence - 0.6).abs() < 1e-9);

    let occluded = ask_ok(&memory, "where is the red box");
    assert!((occluded.confidence - 0.7).abs() < 1e-9);
    assert!(
        occluded.answer.contains("I can't see it right now"),
        "{}",
        occluded.answer
    );

    let imagined = ask_ok(&memory, "where is the yellow ball");
    assert_eq!(
        imagined.answer,
        "You told me there is a small yellow ball in the middle, near you."
    );

    let when = ask_ok(&memory, "when did I touch the green one");
    assert!(
        when.answer.starts_with("Probably you touched"),
        "{}",
        when.answer
    );
    let count = ask_ok(&memory, "how many objects do you see");
    assert!(
        count.answer.contains("hidden under your hand") && count.answer.contains("told me"),
        "{}",
        count.answer
    );
    // Much less sure than its rival: a low-confidence match is not ambiguous.
    let mut memory = scene();
    let mut now = memory_now(&memory);
    now.objects.push(object(
        5,
        ColourName::Green,
        SizeClass::Large,
        Shape::Box,
        -0.2,
        0.2,
    ));
    now.objects[3].colour_confidence = 0.3;
    memory.set_now(now);
    let reply = ask_ok(&memory, "where is the green one");
    assert!(
        matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 1),
        "{}",
        reply.answer
    );
}

fn memory_now(memory: &InMemory) -> Moment {
    use ripley::ask::Memory;
    memory.now().unwrap()
}

#[test]
fn ambiguity_lists_the_candidates() {
    let mut memory = scene();
    let mut now = memory_now(&memory);
    now.objects.push(object(
        5,
        ColourName::Red,
        SizeClass::Small,
        Shape::Ball,
        0.2,
        -0.1,
    ));
    memory.set_now(now);
    let reply = ask_ok(&memory, "where is the red one");
    assert_eq!(reply.outcome, Outcome::Clarify);
    assert_eq!(
        reply.answer,
        "Which red one do you mean: the big red box or the small red ball?"
    );
    assert_eq!(reply.matches.len(), 2);
    assert_eq!(
        ask_ok(&memory, "where is the small red one").outcome,
        Outcome::Answered
    );
}

#[test]
fn unparsable_questions_say_what_was_not_understood() {
    let memory = scene();
    let err = ask("when did I juggle the green one", &memory).unwrap_err();
    assert!(err.is_bad_question());
    let text = err.to_string();
    assert!(
        text.contains("'juggle'") && text.contains("expected a verb"),
        "{text}"
    );
    let err = ask("where is the green one dancing", &memory).unwrap_err();
    assert!(
        err.to_string()
            .contains("expected the end of the question at word 6 ('dancing')"),
        "{err}"
    );
    assert!(matches!(ask("  ?? ", &memory), Err(AskError::Empty)));
    let err = ask("why is the sky blue", &memory).unwrap_err();
    assert!(err.to_string().contains("'why'"), "{err}");
    let err = ask("where is the red green one", &memory).unwrap_err();
    assert!(err.to_string().contains("one colour"), "{err}");
}

#[test]
fn reply_serialises_to_the_contract() {
    let memory = scene();
    let reply = ask_ok(&memory, "when did my hand touch the green one");
    let json = serde_json::to_value(&reply).unwrap();
    assert!(json["answer"].is_string());
    assert_eq!(json["matches"][0]["event"]["id"], "ev-6");
    assert_eq!(json["matches"][0]["event"]["kind"], "touch_start");
    assert_eq!(json["understood"]["query"]["ask"], "when");
    assert_eq!(
        json["understood"]["query"]["event"]["target"]["colour"],
        "green"
    );
    assert_eq!(json["value"]["kind"], "time");
    assert_eq!(json["value"]["t_s"], 10.0);
    assert!(json["confidence"].as_f64().is_some());
    let back: Reply = serde_json::from_value(json).unwrap();
    assert_eq!(back, reply);
}

#[test]
fn imagined_descriptions_become_objects() {
    let memory = scene();
    let ball = parse_imagined("a small red ball at the left", &memory).unwrap();
    assert_eq!(ball.colour, Some(ColourName::Red));
    assert_eq!(ball.size, SizeClass::Small);
    assert_eq!(ball.shape, Shape::Ball);
    assert!(
        ball.position.x > 0.1,
        "the human's left is +x: {:?}",
        ball.position
    );
    assert!((ball.position.z - ball.radius.0).abs() < 1e-12);
    assert_eq!(ball.words, "a small red ball on your left");

    let boxed = parse_imagined("imagine a big blue square near me", &memory).unwrap();
    assert_eq!(boxed.shape, Shape::Box);
    assert!(boxed.position.y > 0.12);

    let beside =
        parse_imagined("there is a yellow can to the left of the red one", &memory).unwrap();
    assert!(
        (beside.position.x - 0.0).abs() < 1e-9,
        "{:?}",
        beside.position
    );
    assert_eq!(beside.shape, Shape::Cylinder);

    assert!(parse_imagined("a red ball next to the purple one", &memory).is_err());
    let err = parse_imagined("a wobbly thing", &memory).unwrap_err();
    assert!(err.to_string().contains("'wobbly'"), "{err}");
}

/// The scene's events stored in a real store in the order a detector might confirm
/// them (not the order they happened), and the same stored events in the in-memory
/// reader: every question, "last" ones above all, gets the same reply from both.
#[test]
fn questions_get_the_same_reply_from_the_store_and_from_memory() {
    use ripley::ask::Memory;
    let scene_memory = scene();
    let now = memory_now(&scene_memory);
    let mut originals = scene_memory.events(&EventQuery::earliest(100)).unwrap();
    // Confirmation order: a fixed shuffle of the scene's events.
    originals.sort_by_key(|e| (e.id.0 * 7) % 15);
    let drafts: Vec<EventDraft> = originals
        .iter()
        .enumerate()
        .map(|(n, e)| EventDraft {
            draft: DraftId(n as u64),
            kind: e.kind,
            t: e.at(),
            detected: SessionTime(e.detected_s),
            subject: e.subject.clone(),
            object: e.object.clone(),
            evidence: e.evidence.clone(),
            from: Vec::new(),
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let config = StoreConfig {
        data_dir: dir.path().to_path_buf(),
        ..StoreConfig::default()
    };
    let session_start = chrono::DateTime::parse_from_rfc3339("2024-05-01T10:00:00Z")
        .unwrap()
        .to_utc();
    let mut store = Store::open(config, session_start).unwrap();
    let stored = store.append_events(&drafts).unwrap();
    assert!(
        stored.windows(2).any(|w| w[0].t_s > w[1].t_s),
        "ids must disagree with times somewhere, or the comparison proves nothing"
    );
    let in_memory = InMemory::new(now.clone()).with_events(stored.clone());
    let from_store = StoreMemory {
        reader: store.read(),
        now: std::sync::Arc::new(now),
    };
    let questions = [
        "when did I touch the red one",
        "when did my hand touch the green one",
        "what did I touch",
        "what did I pick up",
        "what did I do",
        "where is the one I touched last",
        "where is the one I touched first",
        "what did I touch after the green one",
        "what did I touch before the red one",
        "when did my hand start moving",
        "when did the blue one appear",
        "where is the one I pointed at",
    ];
    for question in questions {
        let a = ask(question, &from_store).unwrap_or_else(|e| panic!("{question}: {e}"));
        let b = ask(question, &in_memory).unwrap_or_else(|e| panic!("{question}: {e}"));
        assert_eq!(a, b, "{question}");
    }
    // And "last" means the latest in time, not the latest stored.
    let reply = ask("when did I touch the red one", &from_store).unwrap();
    let last = reply.matches.last().and_then(|m| match m {
        Match::Event(e) => Some(e.t_s),
        _ => None,
    });
    assert_eq!(last, Some(30.0), "{}", reply.answer);
    let reply = ask("where is the one I touched last", &from_store).unwrap();
    assert!(matches!(reply.matches.as_slice(), [Match::Object(o)] if o.id.0 == 2));
}

// ---- the kinds of question of the dialogue, over the same remembered scene ----

use ripley::ask::conversation::FollowUpError;
use ripley::ask::trigger::TriggerBook;
use ripley::ask::{Heard, Recall, Value, arm_trigger, evaluate, hear, parse};
use ripley::situation::moment::ObjectId;

/// The scene, and a stored moment from before the green ball was carried: it sat in
/// the middle of the table then.
fn scene_with_history() -> InMemory {
    let memory = scene();
    let mut before = memory_now(&memory);
    before.t = SessionTime(5.0);
    before.hands.clear();
    before.objects[0].position.x = 0.02;
    before.objects[0].position.y = 0.06;
    memory.with_history([before])
}

/// Each question's answer is the attribute value it is paired with.
fn assert_attributes(memory: &InMemory, cases: &[(&str, &str)]) {
    for (question, want) in cases {
        match value(memory, question) {
            Value::Attribute { value, .. } => assert_eq!(value, *want, "{question}"),
            other => panic!("{question}: {other:?}"),
        }
    }
}

fn value(memory: &InMemory, question: &str) -> Value {
    ask_ok(memory, question).value
}

fn yes(memory: &InMemory, question: &str) -> bool {
    match value(memory, question) {
        Value::YesNo { yes } => yes,
        other => panic!("{question}: not a yes/no: {other:?}"),
    }
}

#[test]
fn yes_no_about_the_past_and_the_present() {
    let memory = scene_with_history();
    for (question, want) in [
        ("Did I touch the green one?", true),
        ("Have I touched the blue cylinder at all?", false),
        ("did I point at the blue one", true),
        ("has the green ball been moved", true),
        ("Has the red box been moved?", false),
        ("did you see me pick up the green ball", true),
        ("did I grab the red box", false),
        ("did I set down the green one", true),
        ("did I tap the big box", true),
        ("am I touching the red box", true),
        ("am I holding anything", false),
        ("is there a purple one", false),
        ("is there a green ball", true),
        ("is the red box on your left", true),
        ("is the red box on my left", false),
        ("is the ball green", true),
        ("is the cylinder the biggest", false),
        ("did I touch the red one in the last 15 seconds", true),
        ("did I touch the green one in the last 15 seconds", false),
        (
            "did I touch the red one before I pointed at the blue one",
            true,
        ),
        ("did I pick up anything after I touched the red box", false),
    ] {
        assert_eq!(yes(&memory, question), want, "{question}");
    }
    let no = ask_ok(&memory, "have I touched the blue cylinder");
    assert_eq!(
        no.answer,
        "No, I haven't seen you touch the medium-sized blue cylinder."
    );
    assert!(
        no.matches.iter().all(|m| matches!(m, Match::Object(_))),
        "a denial rests on no event"
    );
    assert_eq!(no.focus(), [ObjectId(3)], "it names what it is about");
    let yes = ask_ok(&memory, "did I touch the green one");
    assert_eq!(
        yes.answer,
        "Yes, you touched the small green ball 30 seconds ago."
    );
    assert_eq!(event_ids(&yes), [EventId(6)]);
}

#[test]
fn which_one_by_superlative_ordinal_and_identity() {
    let memory = scene_with_history();
    for (question, want) in [
        ("which one is the biggest", 2),
        ("what is the smallest object", 1),
        ("the smallest object", 1),
        ("which one is closest to me", 1),
        ("which is nearest to you", 3),
        ("which one is the leftmost", 1),
        ("which is the rightmost one", 2),
        ("which one is the red one", 2),
        ("which did I touch first", 1),
        ("which did I touch last", 2),
        ("which one did I touch second", 2),
    ] {
        assert_eq!(objects(&value(&memory, question)), [want], "{question}");
    }
    assert_eq!(objects(&value(&memory, "which object did I move")), [1]);
    assert_eq!(objects(&value(&memory, "what did I point at")), [3]);
    assert_eq!(
        objects(&value(&memory, "what did I touch 20 seconds ago")),
        [2]
    );
    let reply = ask_ok(&memory, "which one is the biggest");
    assert_eq!(reply.answer, "It is the big red box, on your right.");
}

#[test]
fn attributes_of_objects_now_and_remembered() {
    let memory = scene_with_history();
    assert_attributes(
        &memory,
        &[
            ("what colour is the cylinder", "blue"),
            ("what color is the box", "red"),
            ("what shape is the red one", "box"),
            ("what colour was the thing I put down", "green"),
            ("what size is the green ball", "small"),
            ("what is the colour of the one I pointed at", "blue"),
        ],
    );
    assert_eq!(
        ask_ok(&memory, "what colour is the cylinder").answer,
        "The cylinder is blue."
    );
}

#[test]
fn durations_and_places() {
    let memory = scene_with_history();
    for (question, seconds, ongoing) in [
        ("how long did I point at the blue one", 3.0, false),
        ("how long did I hold the green ball", 3.0, false),
        ("how long did I touch the green one", 6.0, false),
        ("how long have I been touching the red box", 10.0, true),
    ] {
        match value(&memory, question) {
            Value::Duration {
                seconds: got,
                ongoing: still,
            } => {
                assert!((got - seconds).abs() < 1e-9, "{question}: {got}");
                assert_eq!(still, ongoing, "{question}");
            }
            other => panic!("{question}: {other:?}"),
        }
    }
    let put = ask_ok(&memory, "where did I put the green ball");
    assert_eq!(objects(&put.value), [1]);
    assert!(
        put.answer.contains("on your left, near you"),
        "{}",
        put.answer
    );
    let start = ask_ok(&memory, "where was the green one at the start");
    assert!(start.answer.contains("in the middle"), "{}", start.answer);
    let reply = hear(
        "where was it before I moved it",
        &memory,
        &recall_of(&[ObjectId(1)]),
    )
    .unwrap();
    let Heard::Answer(before) = reply else {
        panic!("not a question")
    };
    assert!(before.answer.contains("in the middle"), "{}", before.answer);
}

#[test]
fn what_is_happening_now() {
    let memory = scene_with_history();
    assert_eq!(
        ask_ok(&memory, "what is my hand doing").answer,
        "Your hand is touching the big red box and moving."
    );
    let holding = ask_ok(&memory, "what am I holding");
    assert_eq!(holding.outcome, Outcome::NotFound);
    assert_eq!(holding.answer, "You aren't holding anything.");
    assert_eq!(objects(&value(&memory, "what do you see")), [1, 2, 3]);
    assert_eq!(objects(&value(&memory, "what is on my left")), [1]);
    assert_eq!(objects(&value(&memory, "what is on your left")), [2]);
    assert_eq!(objects(&value(&memory, "what is near the red one")), [3]);
}

#[test]
fn counts_with_attributes_and_histories() {
    let memory = scene_with_history();
    for (question, want) in [
        ("how many red things are there", 1),
        ("how many balls do you see", 1),
        ("how many objects are there", 3),
        ("how many did I touch", 2),
        ("how many times did I touch the red box", 2),
        ("how often did I touch the green one", 1),
        ("how many things are on my left", 1),
    ] {
        match value(&memory, question) {
            Value::Count { count } => assert_eq!(count, want, "{question}"),
            other => panic!("{question}: {other:?}"),
        }
    }
}

/// A conversation that spoke of `focus` last, and asked nothing before.
fn recall_of(focus: &[ObjectId]) -> Recall {
    Recall {
        focus: focus.to_vec(),
        ..Recall::default()
    }
}

fn heard(memory: &InMemory, text: &str, focus: &[ObjectId]) -> Reply {
    match hear(text, memory, &recall_of(focus)) {
        Ok(Heard::Answer(reply)) => *reply,
        other => panic!("{text}: {other:?}"),
    }
}

#[test]
fn follow_ups_carry_the_referent() {
    let memory = scene_with_history();
    let first = heard(&memory, "where is the red box", &[]);
    let focus = first.focus();
    assert_eq!(focus, [ObjectId(2)]);
    let again = heard(&memory, "where is it now", &focus);
    assert_eq!(objects(&again.value), [2]);
    let colour = heard(&memory, "what colour is it", &focus);
    assert!(matches!(colour.value, Value::Attribute { ref value, .. } if value == "red"));
    let other = heard(&memory, "did I touch anything else", &focus);
    assert_eq!(other.value, Value::YesNo { yes: true });
    assert_eq!(event_ids(&other), [EventId(6)], "the green ball's touch");
    // Without a conversation "it" is asked about, never guessed.
    let unknown = heard(&memory, "where is it", &[]);
    assert_eq!(unknown.outcome, Outcome::Clarify);
    assert_eq!(unknown.matches.len(), 3);
}

#[test]
fn words_not_understood_are_named_with_a_nearer_form() {
    let memory = scene();
    // Two slips in one word are not corrected, only suggested.
    let Err(AskError::NotUnderstood(problem)) = ask("did I tuoch the green one", &memory) else {
        panic!("understood a double slip")
    };
    assert_eq!(problem.word.as_deref(), Some("tuoch"));
    assert_eq!(problem.position, Some(3));
    assert_eq!(problem.suggestion.as_deref(), Some("touch"));
    assert!(!problem.example.is_empty());
    let Err(AskError::NotUnderstood(problem)) = ask("why is the sky blue", &memory) else {
        panic!("understood an out-of-domain question")
    };
    assert_eq!(problem.word.as_deref(), Some("why"));
    assert_eq!(problem.suggestion, None);
}

#[test]
fn a_conditional_command_waits_for_its_event() {
    let memory = scene();
    let Ok(Utterance::Trigger(request)) = parse("When I touch the blue one, give me the red one")
    else {
        panic!("not a trigger")
    };
    assert!(!request.repeat);
    let armed = arm_trigger(&request, &memory, &[]).unwrap().unwrap();
    let mut book = TriggerBook::default();
    let trigger = book.add(armed).unwrap();
    assert_eq!(trigger.objects, [ObjectId(2)]);
    assert_eq!(trigger.targets, [ObjectId(3)]);
    let blue = memory_now(&memory).objects[2].clone();
    let red = memory_now(&memory).objects[1].clone();
    let touch = |id, object| {
        event(
            id,
            41.0,
            EventKind::TouchStart,
            hand_thing(),
            Some(thing(object)),
        )
    };
    assert!(
        book.on_event(&touch(20, &red)).is_empty(),
        "the red one is not the blue one"
    );
    let fired = book.on_event(&touch(21, &blue));
    assert_eq!(fired.len(), 1);
    assert_eq!(fired[0].command, "give me the red one");
    assert_eq!(fired[0].objects, [ObjectId(2)]);
    assert!(book.list().is_empty(), "it fires once");

    let Ok(Utterance::Trigger(every)) = parse("whenever I point at the green ball, say hello")
    else {
        panic!("not a trigger")
    };
    assert!(every.repeat);
    let green = memory_now(&memory).objects[0].clone();
    book.add(arm_trigger(&every, &memory, &[]).unwrap().unwrap());
    let point = |id| {
        event(
            id,
            42.0,
            EventKind::PointingStart,
            hand_thing(),
            Some(thing(&green)),
        )
    };
    assert_eq!(book.on_event(&point(22)).len(), 1);
    assert_eq!(book.on_event(&point(23)).len(), 1, "every time");
    assert_eq!(book.list()[0].fired, 2);
}

#[test]
fn politeness_fillers_contractions_and_slips_change_nothing() {
    let memory = scene_with_history();
    for (question, want) in [
        (
            "Hey Ripley, could you tell me whether I touched the green one?",
            true,
        ),
        ("um, so did I touch the red box at some point", true),
        ("do you know if I picked up the blue cylinder", false),
        ("DID I PICK UP THE GREEN BALL!", true),
        ("did i tuch the red box", true),
        ("did I graab the green one", true),
        ("Didn't I touch the green sphere?", true),
        ("haven't I pointed at the blue can", true),
        ("did I happen to poke the cube earlier", true),
        ("who touched the red block", true),
        ("who has picked up the red cube", false),
    ] {
        assert_eq!(yes(&memory, question), want, "{question}");
    }
    let place = |q: &str| match value(&memory, q) {
        Value::Place { object, .. } => object.map(|o| o.0),
        other => panic!("{q}: not a place: {other:?}"),
    };
    assert_eq!(place("can you tell me where the red box is"), Some(2));
    assert_eq!(place("where's the cube right now"), Some(2));
    assert_eq!(objects(&value(&memory, "tell me what I pointed at")), [3]);
}

#[test]
fn a_slip_is_corrected_only_when_one_known_word_is_that_close() {
    let lexicon = ripley::ask::lexicon::lexicon().unwrap();
    let read = |text: &str| -> Vec<String> {
        lexicon
            .read(text)
            .into_iter()
            .map(|t| format!("{:?}", t.word))
            .collect()
    };
    assert_eq!(read("tuch"), read("touch"));
    assert_eq!(read("grren"), read("green"));
    // Three letters are read only as a content word; two are left as said ("on" is
    // one slip from "in").
    assert_eq!(read("bal"), read("ball"));
    assert_eq!(read("bo"), ["Plain(\"bo\")"]);
    // The speaker's own word stays the token's source.
    assert_eq!(lexicon.read("did I tuch it")[2].source, "tuch");
}

#[test]
fn negated_questions_ask_for_the_objects_left_out() {
    let memory = scene_with_history();
    // Touched: the green ball and the red box; the blue cylinder was only pointed at.
    assert_eq!(
        objects(&value(&memory, "which ones haven't I touched")),
        [3]
    );
    assert_eq!(objects(&value(&memory, "what did I not touch")), [3]);
    let mut never_picked = objects(&value(&memory, "which objects did I never pick up"));
    never_picked.sort();
    assert_eq!(never_picked, [2, 3]);
    assert_eq!(
        value(&memory, "how many objects haven't I touched"),
        Value::Count { count: 1 }
    );
    let reply = ask_ok(&memory, "what haven't I touched");
    assert_eq!(
        reply.understood.query.as_ref().map(|q| q.negated),
        Some(true)
    );
    assert!(reply.answer.contains("haven't touched"), "{}", reply.answer);
    // The only red one was touched: nothing is left out.
    assert_eq!(
        value(&memory, "which red ones haven't I touched"),
        Value::None
    );
}

#[test]
fn comparisons_between_two_objects() {
    let memory = scene_with_history();
    for (question, want) in [
        ("is the red box bigger than the green ball", true),
        ("is the green ball bigger than the red box", false),
        ("is the green one smaller than the blue one", true),
        ("is the blue cylinder larger than the red cube", false),
        ("is the green one closer to me than the blue one", true),
        ("is the blue one nearer to me than the green one", false),
    ] {
        assert_eq!(yes(&memory, question), want, "{question}");
    }
    let reply = ask_ok(&memory, "is the red box bigger than the green ball");
    assert_eq!(
        reply.answer,
        "Yes, the big red box is bigger than the small green ball."
    );
    assert_eq!(reply.matches.len(), 2, "both objects are what it rests on");
}

#[test]
fn superlatives_with_their_landmark_after_the_noun() {
    let memory = scene_with_history();
    for (question, want) in [
        ("what is the farthest object from me", 3),
        ("which one is furthest from me", 3),
        ("which thing is furthest to my left", 1),
        ("what's the tallest thing", 2),
        ("find the tiniest one", 1),
    ] {
        assert_eq!(objects(&value(&memory, question)), [want], "{question}");
    }
}

#[test]
fn in_front_of_and_behind_are_as_the_human_sees_the_table() {
    // The human sits at +y: "in front of" an object is towards them, "behind" away.
    let memory = scene_with_history();
    assert_eq!(
        objects(&value(&memory, "which one is behind the red box")),
        [3]
    );
    assert_eq!(
        objects(&value(&memory, "which one is in front of the red box")),
        [1]
    );
    let mut behind_green = objects(&value(&memory, "what is behind the green ball"));
    behind_green.sort();
    assert_eq!(behind_green, [2, 3]);
    assert!(!yes(&memory, "is the green ball behind the blue cylinder"));
    assert!(yes(&memory, "is the blue cylinder behind the green ball"));
}

#[test]
fn tags_embedded_attributes_and_unmarked_contractions() {
    let memory = scene_with_history();
    assert!(yes(&memory, "I touched the red box, didn't I?"));
    assert!(!yes(&memory, "i picked up the red one didnt i"));
    assert_eq!(
        value(&memory, "could you tell me what colour the ball is"),
        Value::Attribute {
            attribute: ripley::ask::question::Attribute::Colour,
            value: "green".to_owned()
        }
    );
    assert_eq!(objects(&value(&memory, "whats behind the red box")), [3]);
    assert!(matches!(
        ask_ok(&memory, "what objects can you see right now").understood.query,
        Some(ref q) if q.ask == Asked::Scene
    ));
    assert!(yes(&memory, "isnt there a green ball"));
    // "else" with nothing spoken of before: else than what? Asked back, not guessed.
    assert_eq!(
        ask_ok(&memory, "did I touch anything else").outcome,
        Outcome::Clarify
    );
}

#[test]
fn greetings_open_a_question_and_change_nothing() {
    let memory = scene();
    for (greeted, plain) in [
        ("Hi there! where is the red box", "where is the red box"),
        (
            "Hello Ripley, how many balls are there",
            "how many balls are there",
        ),
        (
            "Good morning. Did I point at the blue cylinder?",
            "did I point at the blue cylinder",
        ),
        ("hiya, what colour is the ball", "what colour is the ball"),
        (
            "Pardon me, did I touch the red box or not?",
            "did I touch the red box",
        ),
    ] {
        let greeted_reply = ask_ok(&memory, greeted);
        let plain_reply = ask_ok(&memory, plain);
        assert_eq!(greeted_reply.value, plain_reply.value, "{greeted}");
        assert_eq!(
            event_ids(&greeted_reply),
            event_ids(&plain_reply),
            "{greeted}"
        );
    }
}

#[test]
fn spoken_forms_of_the_actions() {
    let memory = scene();
    assert!(yes(&memory, "did I show you the blue cylinder"));
    assert_eq!(
        event_ids(&ask_ok(&memory, "when did I show you the blue one")),
        [EventId(12)]
    );
    assert!(!yes(&memory, "have I shown you the red box"));
    assert!(yes(&memory, "did I put my finger on the red box"));
    assert!(!yes(&memory, "did I have my finger on the blue cylinder"));
    assert_eq!(
        event_ids(&ask_ok(&memory, "when did I bump into the green ball")),
        [EventId(6)]
    );
    assert!(yes(&memory, "did I keep hold of the green ball"));
    assert!(!yes(&memory, "did I keep hold of the red box"));
    assert!(yes(&memory, "have I put the green ball down yet"));
}

#[test]
fn nearest_an_object_never_names_the_object_itself() {
    let memory = scene();
    // Green (0.12, 0.15), red (-0.10, 0), blue (0, -0.10): from each, the nearest other.
    for (question, nearest) in [
        ("which object is nearest the red box", 3),
        ("which one is nearest the green ball", 2),
        ("what is nearest the blue cylinder", 2),
        ("which object is nearest to the red box", 3),
    ] {
        assert_eq!(objects(&value(&memory, question)), [nearest], "{question}");
    }
}

#[test]
fn the_hand_coming_and_leaving_is_remembered() {
    let left = scene().with_events([event(16, 34.0, EventKind::Disappeared, hand_thing(), None)]);
    for question in [
        "when did my hand disappear",
        "when did my hand leave",
        "when did the hand go away",
    ] {
        let reply = ask_ok(&left, question);
        assert_eq!(reply.outcome, Outcome::Answered, "{question}");
        assert_eq!(event_ids(&reply), [EventId(16)], "{question}");
    }
    assert!(yes(&left, "did my hand leave"));
    for question in ["when did my hand come in", "when did my hand appear"] {
        assert_eq!(
            event_ids(&ask_ok(&left, question)),
            [EventId(4)],
            "{question}"
        );
    }
    // Without the event the answer is a denial, never an invented time.
    let stayed = ask_ok(&scene(), "when did my hand leave");
    assert_eq!(stayed.outcome, Outcome::NotFound);
    assert!(event_ids(&stayed).is_empty());
}

#[test]
fn a_slip_between_forms_of_one_word_is_corrected() {
    let memory = scene();
    // "bals" is one slip from both "ball" and "balls": one meaning, so no doubt.
    assert_eq!(
        value(&memory, "how many bals are there"),
        value(&memory, "how many balls are there")
    );
    assert_eq!(objects(&value(&memory, "where is the green bal")), [1]);
    assert_eq!(objects(&value(&memory, "where's the blu cylinder")), [3]);
    // "gren" is one slip from "green" and from "grey": refused, with a suggestion.
    let Err(AskError::NotUnderstood(problem)) = ask("is the gren ball on the left", &memory) else {
        panic!("chose between two equally near colours")
    };
    assert_eq!(problem.word.as_deref(), Some("gren"));
    assert!(problem.suggestion.is_some());
}

#[test]
fn starting_and_stopping_name_the_two_ends_of_a_happening() {
    let memory = scene();
    for (question, expected) in [
        ("when did I start touching the green ball", EventId(6)),
        ("when did I begin to touch the green one", EventId(6)),
        ("when did I stop touching the green ball", EventId(9)),
        (
            "when did I finish pointing at the blue cylinder",
            EventId(13),
        ),
        ("when did I stop holding the ball", EventId(8)),
        ("when did I stop touching the red box", EventId(11)),
    ] {
        let reply = ask_ok(&memory, question);
        assert_eq!(event_ids(&reply).first(), Some(&expected), "{question}");
    }
    assert!(yes(&memory, "did I stop pointing at the blue cylinder"));
    // The red box is being touched now: its last touch has not ended.
    assert!(!yes(&memory, "did I stop touching the blue cylinder"));
    // "stop" alone is still the verb of stopping.
    assert_eq!(asked(&ask_ok(&memory, "when did I stop")), Asked::When);
}

/// The replies to `turns` asked one after another in one conversation, as a dialogue
/// system asks them: each reply is what the next turn follows up.
fn conversation(memory: &InMemory, turns: &[&str]) -> Vec<Result<Reply, AskError>> {
    let mut recall = Recall::default();
    turns
        .iter()
        .map(|turn| match hear(turn, memory, &recall) {
            Ok(Heard::Answer(reply)) => {
                recall.after(&reply);
                Ok(*reply)
            }
            Ok(Heard::Trigger(_)) => panic!("{turn}: heard as a command"),
            Err(e) => Err(e),
        })
        .collect()
}

/// The last reply of a conversation, which must be answered.
fn last_reply(memory: &InMemory, turns: &[&str]) -> Reply {
    match conversation(memory, turns).pop() {
        Some(Ok(reply)) => reply,
        other => panic!("{turns:?}: {other:?}"),
    }
}

fn time_of(reply: &Reply) -> f64 {
    match reply.value {
        Value::Time { t_s, .. } => t_s,
        ref other => panic!("{}: not a time: {other:?}", reply.understood.words),
    }
}

#[test]
fn the_first_last_and_nth_occurrence_of_a_happening() {
    let memory = scene();
    // The red box was touched at 20 s (ev-10) and at 30 s (ev-14).
    for (question, t, event) in [
        ("when did I first touch the red box", 20.0, 10),
        ("When did I last tap the red one?", 30.0, 14),
        ("when was the first time I touched the big box", 20.0, 10),
        (
            "so when did i touch the red box for the second time",
            30.0,
            14,
        ),
        ("when did I tuch the red one the last time", 30.0, 14),
        ("when did I touch the box first?", 20.0, 10),
        (
            "at what time did I touch the red thing the 2nd time",
            30.0,
            14,
        ),
    ] {
        let reply = ask_ok(&memory, question);
        assert_eq!(time_of(&reply), t, "{question}: {}", reply.answer);
        assert_eq!(event_ids(&reply), [EventId(event)], "{question}");
        assert!(reply.answer.contains("of two times"), "{}", reply.answer);
    }
    let third = ask_ok(&memory, "when did I touch the red box a third time");
    assert_eq!(third.outcome, Outcome::NotFound, "{}", third.answer);
    assert!(third.answer.contains("twice"), "{}", third.answer);
    let only = ask_ok(&memory, "when did I first pick up the green ball");
    assert_eq!(time_of(&only), 12.0);
    assert!(only.answer.contains("the only time"), "{}", only.answer);
    // The occurrence is part of the typed query, and the typed query says the same.
    let query = only.understood.query.clone().unwrap();
    assert_eq!(
        serde_json::to_value(&query).unwrap()["event"]["occurrence"],
        "first"
    );
    assert_eq!(evaluate(&query, &memory, &[]).unwrap().value, only.value);
    for (question, want) in [
        ("how many times did I touch the red box", 2),
        ("How many times have I tapped the big red one?", 2),
        ("how often did I pick up the green ball", 1),
    ] {
        assert_eq!(
            value(&memory, question),
            Value::Count { count: want },
            "{question}"
        );
    }
    // "which one did I first touch" asks for the object of that occurrence.
    for question in ["which one did I first touch", "what did I touch first"] {
        assert_eq!(objects(&value(&memory, question)), [1], "{question}");
    }
    assert_eq!(objects(&value(&memory, "which did I last touch")), [2]);
}

#[test]
fn a_follow_up_asks_the_previous_question_again_about_another_object() {
    let memory = scene();
    for (turns, want) in [
        (
            &["did I touch the green ball", "and the blue one?"][..],
            false,
        ),
        (
            &["Did I touch the blue cylinder?", "what about the red box"],
            true,
        ),
        (
            &["did I pick up the green one", "how about the red one then"],
            false,
        ),
        (
            &[
                "did you see me point at the blue one",
                "same for the cylinder",
            ],
            true,
        ),
        (
            &[
                "did I touch the green ball",
                "and the red one?",
                "And the blue one?",
            ],
            false,
        ),
        (
            &[
                "was the green ball moved",
                "OK, what about the red box then?",
            ],
            false,
        ),
    ] {
        let reply = last_reply(&memory, turns);
        assert_eq!(
            reply.value,
            Value::YesNo { yes: want },
            "{turns:?}: {}",
            reply.answer
        );
        assert_eq!(
            reply.understood.query.as_ref().unwrap().ask,
            Asked::YesNo,
            "{turns:?}: the same question"
        );
    }
    let colour = last_reply(&memory, &["what colour is the ball", "and the box?"]);
    assert!(
        matches!(colour.value, Value::Attribute { ref value, .. } if value == "red"),
        "{colour:?}"
    );
    let side = last_reply(&memory, &["is the ball on my left", "what about the box"]);
    assert_eq!(side.value, Value::YesNo { yes: false }, "{}", side.answer);
    let where_is = last_reply(&memory, &["where is the red box", "and the green one"]);
    assert_eq!(objects(&where_is.value), [1]);
    // Without "and" or "what about" a bare description is which one it is.
    let bare = last_reply(
        &memory,
        &["did I touch the green ball", "the smallest one?"],
    );
    assert_eq!(objects(&bare.value), [1]);
    assert_eq!(asked(&bare), Asked::Which);
}

#[test]
fn a_bare_question_word_asks_the_previous_happening_anew() {
    let memory = scene();
    let turns = [
        "did I pick up the green ball",
        "when?",
        "how long?",
        "where?",
    ];
    let replies: Vec<Reply> = conversation(&memory, &turns)
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(time_of(&replies[1]), 12.0, "{}", replies[1].answer);
    assert!(
        matches!(replies[2].value, Value::Duration { seconds, .. } if (seconds - 3.0).abs() < 1e-9),
        "{:?}",
        replies[2].value
    );
    assert!(
        matches!(
            replies[3].value,
            Value::Place {
                object: Some(ObjectId(1)),
                ..
            }
        ),
        "{:?}",
        replies[3].value
    );
    let pointed = last_reply(&memory, &["did I point at the blue one", "how long for?"]);
    assert!(
        matches!(pointed.value, Value::Duration { seconds, .. } if (seconds - 3.0).abs() < 1e-9),
        "{:?}",
        pointed.value
    );
    let which = last_reply(&memory, &["did I touch something", "which one?"]);
    assert_eq!(objects(&which.value), [1, 2], "{}", which.answer);
    let since = last_reply(&memory, &["am I touching the red box", "since when?"]);
    assert_eq!(time_of(&since), 30.0, "{}", since.answer);
    let often = last_reply(&memory, &["did I touch the red one", "how often?"]);
    assert_eq!(often.value, Value::Count { count: 2 });
    let Err(AskError::FollowUp(FollowUpError::NoPreviousQuestion { said })) =
        conversation(&memory, &["when?"]).remove(0)
    else {
        panic!("a follow-up with nothing before it was answered")
    };
    assert_eq!(said, "when?");
    assert!(matches!(
        conversation(&memory, &["and the yellow one?"]).remove(0),
        Err(AskError::FollowUp(FollowUpError::NoPreviousQuestion { .. }))
    ));
    assert!(matches!(
        conversation(&memory, &["where is the red box", "when?"]).remove(1),
        Err(AskError::FollowUp(FollowUpError::NoHappening { .. }))
    ));
}

#[test]
fn the_answer_to_a_clarifying_question_narrows_the_previous_one() {
    let memory = scene();
    let replies = conversation(&memory, &["where is it", "the red one"]);
    assert_eq!(replies[0].as_ref().unwrap().outcome, Outcome::Clarify);
    let narrowed = replies[1].as_ref().unwrap();
    assert_eq!(asked(narrowed), Asked::Where);
    assert_eq!(objects(&narrowed.value), [2], "{}", narrowed.answer);
}

#[test]
fn it_in_a_time_clause_is_the_object_the_question_names() {
    let memory = scene_with_history();
    let before = heard(&memory, "where was the green ball before I moved it", &[]);
    assert!(before.answer.contains("in the middle"), "{}", before.answer);
    assert_eq!(objects(&before.value), [1]);
    for (question, want) in [
        ("did I put it down after I picked up the green ball", true),
        (
            "has the green ball been put down since I picked it up",
            true,
        ),
        (
            "did I touch that one after I pointed at the blue one",
            false,
        ),
        (
            "did I put the green ball down after I touched the same one",
            true,
        ),
    ] {
        let reply = heard(&memory, question, &[]);
        assert_eq!(
            reply.value,
            Value::YesNo { yes: want },
            "{question}: {}",
            reply.answer
        );
        assert_eq!(
            reply.outcome,
            Outcome::Answered,
            "{question}: never asked back"
        );
    }
    // With no object named in the question, "it" is still the conversation's.
    let reply = heard(
        &memory,
        "did I put it down after I picked it up",
        &[ObjectId(1)],
    );
    assert_eq!(reply.value, Value::YesNo { yes: true }, "{}", reply.answer);
}

#[test]
fn words_around_a_question_that_carry_no_meaning() {
    let memory = scene();
    for (question, want) in [
        ("did I touch the green ball, or what?", true),
        ("Did I pick up the red box, yes or no?", false),
        ("is there a purple one? just curious", false),
        ("did I point at the blue one please", true),
        ("did I touch the red one, if you know", true),
        ("did I touch the blue cylinder? thanks!", false),
        ("Mister Robot, did I touch the green ball?", true),
        ("Hey robot did I grab the green one", true),
        ("Ripley, buddy, did I touch the red box?", true),
        ("OK so did I pick up the blue one", false),
        ("um, so like, did I touch the green ball?", true),
        ("did I touch the green one, just asking, thank you", true),
    ] {
        assert_eq!(yes(&memory, question), want, "{question}");
    }
    let place = ask_ok(&memory, "Mr Robot, where is the red box, if you can tell?");
    assert_eq!(objects(&place.value), [2]);
}

#[test]
fn a_statement_with_a_question_tag_is_a_yes_no_question() {
    let memory = scene();
    for (question, focus, want) in [
        ("I placed it somewhere, didn't I?", &[ObjectId(1)][..], true),
        ("you saw me grab the green one, right?", &[], true),
        ("I picked the green ball up, correct?", &[], true),
        ("I pointed at the red box, didn't I", &[], false),
        ("you saw me touch the big box, didn't you?", &[], true),
        ("i touched the blue one yeah?", &[], false),
    ] {
        let reply = heard(&memory, question, focus);
        assert_eq!(
            reply.value,
            Value::YesNo { yes: want },
            "{question}: {}",
            reply.answer
        );
    }
    // A negative statement is answered as what happened, not as agreement with it.
    let never = heard(&memory, "I never touched the blue one, did I?", &[]);
    assert_eq!(never.value, Value::YesNo { yes: false });
    assert!(never.answer.starts_with("No"), "{}", never.answer);
    let did = heard(&memory, "I never touched the red one, did I?", &[]);
    assert_eq!(did.value, Value::YesNo { yes: true });
    assert!(did.answer.starts_with("Yes"), "{}", did.answer);
    assert_eq!(
        event_ids(&did).first(),
        Some(&EventId(14)),
        "the latest touch of the red box"
    );
}

#[test]
fn the_present_progressive_and_still() {
    let memory = scene();
    for (question, want) in [
        ("am I still touching the red box", true),
        ("is my hand still on the red one?", true),
        ("is my finger on the green ball", false),
        ("am I still holding the ball", false),
        ("are you still seeing the green one", true),
        ("are you seeing a purple one", false),
        ("Do you still see the blue cylinder?", true),
    ] {
        assert_eq!(yes(&memory, question), want, "{question}");
    }
    for question in ["what am I doing right now", "what am i doing now?"] {
        let reply = ask_ok(&memory, question);
        assert_eq!(asked(&reply), Asked::Doing, "{question}");
        assert!(
            reply.answer.contains("touching the big red box"),
            "{}",
            reply.answer
        );
    }
}

/// The one-eye scene: the model holds only a red cylinder in the middle; the left eye
/// alone saw something yellow on the robot's left (the human's right, −x), the right
/// eye alone something green on the human's left.
fn one_eye_scene() -> InMemory {
    let red = object(
        1,
        ColourName::Red,
        SizeClass::Small,
        Shape::Cylinder,
        0.0,
        0.05,
    );
    let notice = |id: u64, eye: &str, colour: &str, x: f64| {
        let mut thing = thing(&red);
        thing.id = format!("mono-{eye}-{id}");
        thing.color = Some(colour.to_owned());
        thing.size = None;
        thing.shape = None;
        thing.position = [x, 0.05, 0.0];
        let mut e = event(id, 0.0, EventKind::SeenByOneEye, thing, None);
        e.evidence.camera = Some(eye.to_owned());
        e
    };
    InMemory::new(Moment {
        t: SessionTime(7.0),
        objects: vec![red.clone()],
        hands: Vec::new(),
        human: None,
    })
    .with_events(vec![
        notice(1, "left", "yellow", -0.62),
        event(2, 0.0, EventKind::Appeared, thing(&red), None),
        notice(3, "right", "green", 0.62),
    ])
}

#[test]
fn what_one_eye_alone_sees_is_said_honestly() {
    let memory = one_eye_scene();
    let yellow = ask_ok(&memory, "is there a yellow one?");
    assert_eq!(
        yellow.value,
        Value::YesNo { yes: true },
        "{}",
        yellow.answer
    );
    assert_eq!(event_ids(&yellow), [EventId(1)], "the left eye's notice");
    assert!(yellow.confidence < 0.9, "{}", yellow.confidence);
    assert!(
        yellow.answer.contains("yellow with my left eye only")
            && yellow.answer.contains("can't tell where"),
        "{}",
        yellow.answer
    );
    let ball = ask_ok(&memory, "do you see a yellow ball");
    assert_eq!(ball.value, Value::YesNo { yes: true });
    assert!(
        ball.confidence < yellow.confidence,
        "one eye cannot tell a shape"
    );
    assert_eq!(
        value(&memory, "is there a blue one"),
        Value::YesNo { yes: false }
    );
    for question in ["how many things do you see?", "how many objects are there"] {
        let count = ask_ok(&memory, question);
        assert_eq!(
            count.value,
            Value::Count { count: 3 },
            "{question}: {}",
            count.answer
        );
        assert_eq!(event_ids(&count), [EventId(1), EventId(3)]);
    }
    assert_eq!(
        value(&memory, "how many red things are there"),
        Value::Count { count: 1 }
    );
    let left = ask_ok(&memory, "what do you see on the left?");
    assert!(
        left.answer.contains("green with my right eye") && !left.answer.contains("yellow"),
        "{}",
        left.answer
    );
    assert_eq!(event_ids(&left), [EventId(3)]);
    let scene = ask_ok(&memory, "what do you see");
    assert_eq!(
        objects(&scene.value),
        [1],
        "only the model's object is an object"
    );
    assert_eq!(event_ids(&scene), [EventId(1), EventId(3)]);
    let place = ask_ok(&memory, "where is the yellow ball");
    assert_eq!(place.value, Value::None);
    assert!(
        place.answer.contains("can't tell where"),
        "{}",
        place.answer
    );
    assert_eq!(event_ids(&place), [EventId(1)]);
    // The object both eyes see is answered as before.
    assert_eq!(objects(&value(&memory, "where is the red one")), [1]);
}

/// Phrasings the grammar once refused, each read as a plainer one it always took: a
/// hyphenated colour, a verb with its preposition or particle, a second noun, an
/// adverb before the verb, a cleft "who was it that", "has" for "is", a possessive,
/// "for how many seconds", "farthest away from".
#[test]
fn harder_phrasings_mean_what_their_plain_forms_mean() {
    for (phrasing, plain) in [
        (
            "did I touch the blue-coloured cylinder",
            "did I touch the blue cylinder",
        ),
        ("did I press on the red box", "did I touch the red box"),
        (
            "when did I tap on the green ball",
            "when did I touch the green ball",
        ),
        (
            "has the red box been shoved away",
            "has the red box been moved",
        ),
        (
            "when did I scoop up the green ball",
            "when did I pick up the green ball",
        ),
        (
            "did I hold on to the green ball",
            "did I hold the green ball",
        ),
        (
            "where did I place back the green sphere",
            "where did I put down the green sphere",
        ),
        (
            "did I touch the red square block",
            "did I touch the red box",
        ),
        ("where is the green ball thing", "where is the green ball"),
        (
            "am I currently touching the red box",
            "am I touching the red box",
        ),
        (
            "who was it that touched the red box",
            "who touched the red box",
        ),
        ("what shape has the blue one", "what shape is the blue one"),
        (
            "what colour has the cylinder",
            "what colour is the cylinder",
        ),
        (
            "what is the cylinder's colour",
            "what is the colour of the cylinder",
        ),
        (
            "tell me the big red one's shape",
            "tell me the shape of the big red one",
        ),
        (
            "for how many seconds did I touch the red box",
            "how long did I touch the red box",
        ),
        (
            "which one is furthest away from me",
            "which one is farthest from me",
        ),
    ] {
        let read = ripley::ask::parse_question(phrasing)
            .unwrap_or_else(|e| panic!("{phrasing:?} refused: {e}"));
        let want =
            ripley::ask::parse_question(plain).unwrap_or_else(|e| panic!("{plain:?} refused: {e}"));
        assert_eq!(read, want, "{phrasing:?} read otherwise than {plain:?}");
    }
}

#[test]
fn possessives_and_has_are_answered_and_a_contracted_is_stays_is() {
    let memory = scene_with_history();
    assert_attributes(
        &memory,
        &[
            ("what is the cylinder's colour", "blue"),
            ("what's the green ball's size", "small"),
            ("what shape has the red one", "box"),
        ],
    );
    // "one's" before no attribute is "one is".
    assert_eq!(
        ripley::ask::parse_question("which one's the biggest").ok(),
        ripley::ask::parse_question("which one is the biggest").ok(),
    );
    assert!(ripley::ask::parse_question("which one is the biggest").is_ok());
    assert!(yes(&memory, "did I scoop up the green-coloured ball"));
    assert!(!yes(&memory, "did I scoop up the red square block"));
}

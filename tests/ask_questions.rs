//! The dialogue's questions, asked of a small remembered scene: a green ball was
//! touched, picked up and put down, the red box touched, the blue cylinder pointed at.

mod common;

use common::{event, hand, hand_thing, object, thing};
use ripley::ask::answer::Intent;
use ripley::ask::{AskError, InMemory, Match, Outcome, Reply, ask, parse_imagined};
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
    })
    .with_events(events)
}

fn ask_ok(memory: &InMemory, question: &str) -> Reply {
    ask(question, memory).unwrap_or_else(|e| panic!("{question:?}: {e}"))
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
        assert_eq!(reply.understood.intent, Intent::When);
        assert_eq!(reply.understood.event_kind, Some(EventKind::TouchStart));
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
    assert_eq!(reply.answer, "Your hand is touching the big red box.");
    assert_eq!(ask_ok(&memory, "what am I touching").answer, reply.answer);
    let reply = ask_ok(&memory, "what am I pointing at");
    assert_eq!(reply.outcome, Outcome::NotFound);
    assert_eq!(reply.answer, "Your hand isn't pointing at anything.");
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
        "I don't remember you touching anything before the small green ball."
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
    assert_eq!(reply.understood.intent, Intent::Procedure);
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
        "Do you mean the big red box or the small red ball?"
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
        err.to_string().contains("did not understand 'dancing'"),
        "{err}"
    );
    assert!(matches!(ask("  ?? ", &memory), Err(AskError::Empty)));
    let err = ask("why is the sky blue", &memory).unwrap_err();
    assert!(err.to_string().contains("'why'"), "{err}");
    let err = ask("where is the red green one", &memory).unwrap_err();
    assert!(err.to_string().contains("two different colours"), "{err}");
}

#[test]
fn reply_serialises_to_the_contract() {
    let memory = scene();
    let reply = ask_ok(&memory, "when did my hand touch the green one");
    let json = serde_json::to_value(&reply).unwrap();
    assert!(json["answer"].is_string());
    assert_eq!(json["matches"][0]["event"]["id"], "ev-6");
    assert_eq!(json["matches"][0]["event"]["kind"], "touch_start");
    assert_eq!(json["understood"]["intent"], "when");
    assert_eq!(json["understood"]["referent"]["colour"], "green");
    assert_eq!(json["understood"]["time"]["relation"], "latest");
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

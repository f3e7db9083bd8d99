//! A Token-Test-style acceptance suite: a generated table of every colour × size ×
//! shape, and a generated history of touches over it; every referent form the
//! resolver claims is asked for every object, and must name the right one.

mod common;

use common::{event, hand, hand_thing, object, thing};
use ripley::ask::{InMemory, Match, Outcome, Reply, ask};
use ripley::frame::SessionTime;
use ripley::memory::event::{Event, EventKind};
use ripley::situation::moment::{ColourName, Moment, ObjectState, Shape, SizeClass};

const COLOURS: [ColourName; 5] = [
    ColourName::Red,
    ColourName::Yellow,
    ColourName::Green,
    ColourName::Blue,
    ColourName::White,
];
const SIZES: [(SizeClass, &[&str]); 2] = [
    (SizeClass::Small, &["small", "little"]),
    (SizeClass::Large, &["big", "large"]),
];
const SHAPES: [(Shape, &[&str]); 3] = [
    (Shape::Ball, &["ball", "sphere"]),
    (Shape::Box, &["box", "square", "cube"]),
    (Shape::Cylinder, &["cylinder", "can"]),
];
/// Column spacing (table x) and row spacing (table y), metres: rows are farther apart
/// than columns so an object's nearest neighbour on a side is in its own row.
const COLUMN_STEP: f64 = 0.08;
const ROW_STEP: f64 = 0.09;
const COLUMNS: usize = SIZES.len() * SHAPES.len();

/// One object of the generated table and where it sits.
struct Cell {
    object: ObjectState,
    row: usize,
    column: usize,
}

/// A row per colour, a column per size × shape; column 0 is at the human's right
/// (table −x), so a higher column is further to the human's left.
fn table() -> Vec<Cell> {
    let mut cells = Vec::new();
    for (row, colour) in COLOURS.into_iter().enumerate() {
        for (s, (size, _)) in SIZES.into_iter().enumerate() {
            for (h, (shape, _)) in SHAPES.into_iter().enumerate() {
                let column = s * SHAPES.len() + h;
                let id = (row * COLUMNS + column + 1) as u32;
                let x = -0.20 + COLUMN_STEP * column as f64;
                let y = -0.12 + ROW_STEP * row as f64;
                cells.push(Cell {
                    object: object(id, colour, size, shape, x, y),
                    row,
                    column,
                });
            }
        }
    }
    cells
}

/// "small red ball" in canonical words.
fn words(o: &ObjectState) -> String {
    let size = SIZES
        .iter()
        .find(|(s, _)| *s == o.size)
        .map_or("", |(_, w)| w[0]);
    let shape = SHAPES
        .iter()
        .find(|(s, _)| *s == o.shape)
        .map_or("", |(_, w)| w[0]);
    format!("{size} {} {shape}", o.colour.as_str())
}

/// A fixed permutation of the cells (a multiplicative step coprime with 30).
fn touch_order(count: usize) -> Vec<usize> {
    const STEP: usize = 7;
    (0..count).map(|i| (i * STEP + 3) % count).collect()
}

/// The hand touches every object once in `touch_order`, one a second, letting go in
/// between, and the model's present is the table.
fn world() -> (Vec<Cell>, InMemory, Vec<Event>) {
    let cells = table();
    let mut events = Vec::new();
    let mut id = 0;
    for (step, &index) in touch_order(cells.len()).iter().enumerate() {
        let target = thing(&cells[index].object);
        let t = 10.0 + step as f64;
        id += 1;
        events.push(event(
            id,
            t,
            EventKind::TouchStart,
            hand_thing(),
            Some(target.clone()),
        ));
        id += 1;
        events.push(event(
            id,
            t + 0.5,
            EventKind::TouchEnd,
            hand_thing(),
            Some(target),
        ));
    }
    let now = Moment {
        t: SessionTime(60.0),
        objects: cells.iter().map(|c| c.object.clone()).collect(),
        hands: vec![hand(0.0, 0.35, 0.1)],
        human: None,
    };
    let touches: Vec<Event> = events
        .iter()
        .filter(|e| e.kind == EventKind::TouchStart)
        .cloned()
        .collect();
    (cells, InMemory::new(now).with_events(events), touches)
}

fn ask_ok(memory: &InMemory, question: &str) -> Reply {
    match ask(question, memory) {
        Ok(reply) => reply,
        Err(e) => panic!("{question:?} was not answered: {e}"),
    }
}

fn object_ids(reply: &Reply) -> Vec<String> {
    reply
        .matches
        .iter()
        .filter_map(|m| match m {
            Match::Object(o) => Some(o.id.to_string()),
            _ => None,
        })
        .collect()
}

fn assert_names(memory: &InMemory, question: &str, expected: &ObjectState) {
    let reply = ask_ok(memory, question);
    assert_eq!(
        reply.outcome,
        Outcome::Answered,
        "{question:?}: {}",
        reply.answer
    );
    assert_eq!(
        object_ids(&reply),
        [expected.id.to_string()],
        "{question:?} answered {:?}",
        reply.answer
    );
}

#[test]
fn every_size_colour_shape_phrase_names_its_object() {
    let (cells, memory, _) = world();
    let mut asked = 0;
    for cell in &cells {
        let o = &cell.object;
        let (_, size_words) = SIZES.iter().find(|(s, _)| *s == o.size).copied().unwrap();
        let (_, shape_words) = SHAPES.iter().find(|(s, _)| *s == o.shape).copied().unwrap();
        for size in size_words {
            for shape in shape_words {
                let colour = o.colour.as_str();
                assert_names(&memory, &format!("where is the {size} {colour} {shape}"), o);
                assert_names(&memory, &format!("Where's the {colour} {size} {shape}?"), o);
                asked += 2;
            }
        }
    }
    assert!(asked >= cells.len() * 2 * 2 * 2, "asked only {asked}");
}

#[test]
fn partial_descriptions_ask_which_object_was_meant() {
    let (cells, memory, _) = world();
    for colour in COLOURS {
        for (shape, shape_words) in SHAPES {
            let question = format!("where is the {} {}", colour.as_str(), shape_words[0]);
            let reply = ask_ok(&memory, &question);
            assert_eq!(reply.outcome, Outcome::Clarify, "{question}");
            let mut expected: Vec<String> = cells
                .iter()
                .filter(|c| c.object.colour == colour && c.object.shape == shape)
                .map(|c| c.object.id.to_string())
                .collect();
            let mut got = object_ids(&reply);
            expected.sort();
            got.sort();
            assert_eq!(got, expected, "{question}");
            assert!(
                reply
                    .answer
                    .starts_with(&format!("Which {} ", colour.as_str())),
                "{}",
                reply.answer
            );
            assert!(reply.answer.contains(" or "), "{}", reply.answer);
        }
        for (size, size_words) in SIZES {
            let question = format!("where is the {} {} one", size_words[0], colour.as_str());
            let reply = ask_ok(&memory, &question);
            assert_eq!(reply.outcome, Outcome::Clarify, "{question}");
            assert_eq!(object_ids(&reply).len(), SHAPES.len(), "{question}");
            assert!(reply.matches.iter().all(|m| matches!(m,
                Match::Object(o) if o.size == size && o.colour == colour)));
        }
        let counted = ask_ok(
            &memory,
            &format!("how many {} ones are there", colour.as_str()),
        );
        assert_eq!(object_ids(&counted).len(), COLUMNS);
        assert!(
            counted.answer.starts_with("I see six "),
            "{}",
            counted.answer
        );
    }
}

#[test]
fn left_and_right_of_every_object_are_its_row_neighbours() {
    let (cells, memory, _) = world();
    let at = |row: usize, column: usize| {
        cells
            .iter()
            .find(|c| c.row == row && c.column == column)
            .map(|c| &c.object)
    };
    for cell in &cells {
        let anchor = words(&cell.object);
        // The human's left is table +x: the next column up.
        let human_left = at(cell.row, cell.column + 1);
        let human_right = cell.column.checked_sub(1).and_then(|c| at(cell.row, c));
        let forms: [(String, Option<&ObjectState>); 4] = [
            (format!("where is the one left of the {anchor}"), human_left),
            (
                format!("where is the one to the right of the {anchor}"),
                human_right,
            ),
            (
                format!("where is the one on my left of the {anchor}"),
                human_left,
            ),
            // "your left" is the robot's: the human's right.
            (
                format!("where is the one to your left of the {anchor}"),
                human_right,
            ),
        ];
        for (question, expected) in forms {
            match expected {
                Some(expected) => assert_names(&memory, &question, expected),
                None => {
                    let reply = ask_ok(&memory, &question);
                    assert_eq!(
                        reply.outcome,
                        Outcome::NotFound,
                        "{question}: {}",
                        reply.answer
                    );
                }
            }
        }
    }
}

#[test]
fn history_referents_follow_the_order_of_touches() {
    let (cells, memory, touches) = world();
    let touched: Vec<&ObjectState> = touches
        .iter()
        .map(|e| {
            let id = e.object.as_ref().map(|o| o.id.clone()).unwrap_or_default();
            cells
                .iter()
                .map(|c| &c.object)
                .find(|o| o.id.to_string() == id)
                .unwrap()
        })
        .collect();
    assert_eq!(touched.len(), cells.len());
    for (k, current) in touched.iter().enumerate() {
        let name = words(current);
        if k > 0 {
            let before = touched[k - 1];
            assert_names(
                &memory,
                &format!("where is the one I touched before the {name}"),
                before,
            );
            let reply = ask_ok(&memory, &format!("what did I touch before the {name}"));
            match reply.matches.as_slice() {
                [Match::Event(e)] => assert_eq!(e.id, touches[k - 1].id, "{}", reply.answer),
                other => panic!("before the {name}: {other:?}"),
            }
        }
        if let Some(after) = touched.get(k + 1) {
            assert_names(
                &memory,
                &format!("where is the one that I touched after the {name}"),
                after,
            );
        }
        let reply = ask_ok(&memory, &format!("when did my hand touch the {name}"));
        match reply.matches.as_slice() {
            [Match::Event(e)] => assert_eq!(e.id, touches[k].id),
            other => panic!("when touch the {name}: {other:?}"),
        }
        assert_eq!(reply.confidence, 0.95);
    }
    assert_names(
        &memory,
        "where is the one I touched last",
        touched[touched.len() - 1],
    );
    assert_names(&memory, "where is the one I touched first", touched[0]);
    assert_names(&memory, "where is the first one I touched", touched[0]);
    // Attributes narrow a history referent: the latest touched red one.
    let last_red = touched
        .iter()
        .rev()
        .find(|o| o.colour == ColourName::Red)
        .unwrap();
    assert_names(&memory, "where is the red one I touched last", last_red);
}

#[test]
fn single_colour_words_name_the_only_object_of_that_colour() {
    let objects: Vec<ObjectState> = COLOURS
        .iter()
        .enumerate()
        .map(|(i, &colour)| {
            object(
                i as u32 + 1,
                colour,
                SizeClass::Small,
                Shape::Ball,
                -0.2 + 0.1 * i as f64,
                0.0,
            )
        })
        .collect();
    let memory = InMemory::new(Moment {
        t: SessionTime(5.0),
        objects: objects.clone(),
        hands: Vec::new(),
        human: None,
    });
    for o in &objects {
        let c = o.colour.as_str();
        for form in [
            format!("where is the {c} one"),
            format!("where is {c}"),
            format!("where is the {c} ball"),
            format!("where is the small {c} sphere"),
            format!("where is the {c} object"),
        ] {
            assert_names(&memory, &form, o);
        }
        let wrong_shape = ask_ok(&memory, &format!("where is the {c} box"));
        assert_eq!(wrong_shape.outcome, Outcome::NotFound);
        assert!(
            wrong_shape.answer.starts_with("I don't see the"),
            "{}",
            wrong_shape.answer
        );
    }
}

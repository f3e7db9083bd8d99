//! The dialogue corpus: questions a person asks the table-top robot, generated from
//! templates × synonyms × referents (`templates.toml`) over every shipped scenario
//! (`scenes.toml`), and written by hand in free phrasing (`handwritten.toml`, and
//! `unseen.toml`, `unseen_2.toml` and `unseen_3.toml`, each written without reading the
//! grammar, so they measure what a new user would get).
//!
//! Each scenario runs through the real pipeline (`simulation::simulate`, the code
//! path of `ripley simulate`) into a store; the questions are then asked of that
//! store, at the end of the run or at a moment of it, through `ask::hear` with a
//! conversation's focus, as `POST /v1/ask` does. Every expected answer comes from the
//! scenario's script (truth.rs), never from the service's events. An answer is
//! fabricated when it names an event the store does not hold or an object the model
//! never had; there must be none.
//!
//! `cargo test --test dialogue -- --nocapture` prints accuracy per kind and split,
//! and what was not understood (docs/DIALOGUE.md keeps the figures).

mod truth;

use chrono::{DateTime, Utc};
use ripley::ask::{Heard, Memory, MemoryError, Recall, Reply, Value, hear};
use ripley::config::Config;
use ripley::frame::SessionTime;
use ripley::memory::event::{Event, EventKind, ThingKind};
use ripley::memory::store::{EventQuery, Reader};
use ripley::simulation::{NAME_RADIUS_M, simulate};
use ripley::situation::moment::{Moment, ObjectId};
use ripley::units::TablePoint;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;
use truth::Truth;

/// The floors of the issue.
const MIN_GENERATED: f64 = 0.95;
const MIN_HANDWRITTEN: f64 = 0.90;
/// How close an answered time or duration must be to the script's, seconds.
const TIME_TOLERANCE_S: f64 = 0.5;
/// How close an answered place must be to the script's, metres (on the table).
const PLACE_TOLERANCE_M: f64 = 0.06;
/// Positions this close to the edge of "on my left" (|x| = 0.06 m) are not asked
/// about: a person would not be sure either.
const SIDE_DOUBT_M: f64 = 0.03;
/// Superlatives are asked only when the winner leads by this much (metres).
const SUPERLATIVE_MARGIN_M: f64 = 0.02;
/// The split of `unseen.toml`: its accuracy is reported, not held to a floor.
const UNSEEN: &str = "unseen";
/// The split of `unseen_2.toml`, a second set written without reading the grammar or
/// `unseen.toml`: reported, not held to a floor.
const UNSEEN_2: &str = "unseen_2";
/// The split of `unseen_3.toml`, a third set written without reading the grammar or the
/// earlier sets: reported, not held to a floor.
const UNSEEN_3: &str = "unseen_3";
/// Splits whose failures are not printed (see where they are reported).
const SEALED: &[&str] = &[UNSEEN_3];
/// A fixed session start, so runs are comparable.
const SESSION_START: &str = "2026-01-01T12:00:00Z";

#[derive(Deserialize)]
struct Scenes {
    scene: Vec<SceneEntry>,
}

#[derive(Deserialize)]
struct SceneEntry {
    scenario: String,
    now_at: Vec<f64>,
    colours: BTreeMap<String, String>,
}

#[derive(Deserialize)]
struct Templates {
    synonyms: BTreeMap<String, BTreeMap<String, Vec<String>>>,
    referents: BTreeMap<String, Vec<String>>,
    template: Vec<Template>,
}

#[derive(Deserialize)]
struct Template {
    kind: String,
    split: String,
    texts: Vec<String>,
    action: Option<String>,
    measure: Option<String>,
    which: Option<String>,
    side: Option<String>,
}

#[derive(Deserialize)]
struct Handwritten {
    q: Vec<HandQuestion>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandQuestion {
    scenario: String,
    /// Turns of one conversation; the last is scored.
    turns: Vec<String>,
    at: Option<f64>,
    kind: String,
    yes: Option<bool>,
    objects: Option<Vec<String>>,
    nothing: Option<bool>,
    count: Option<usize>,
    attribute: Option<String>,
    time: Option<f64>,
    duration: Option<f64>,
    place_of: Option<String>,
    place_at: Option<f64>,
    clarify: Option<bool>,
}

/// What the script says the answer is.
#[derive(Clone, Debug)]
enum Expect {
    Yes(bool),
    Objects(Vec<usize>),
    Nothing,
    Count(usize),
    Attribute(String),
    Time(f64),
    Duration(f64),
    Place(TablePoint),
    Clarify,
}

/// One question of the corpus.
struct Item {
    scenario: String,
    at: Option<f64>,
    split: String,
    kind: String,
    turns: Vec<String>,
    expect: Expect,
}

/// The memory of a run as it was at `t`: the moment then, the events detected by then.
struct AsOf<'a> {
    reader: &'a Reader,
    now: Moment,
}

impl Memory for AsOf<'_> {
    fn now(&self) -> Result<Moment, MemoryError> {
        Ok(self.now.clone())
    }

    fn events(&self, query: &EventQuery) -> Result<Vec<Event>, MemoryError> {
        let mut bounded = query.clone();
        let t = self.now.t;
        bounded.until = Some(bounded.until.map_or(t, |u| SessionTime(u.0.min(t.0))));
        let page = self
            .reader
            .events(&bounded)
            .map_err(|e| MemoryError::new("reading the run's store", e))?;
        Ok(page
            .events
            .into_iter()
            .filter(|e| e.detected_s <= t.0 + 1e-9)
            .collect())
    }

    fn moment_at(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        let t = SessionTime(t.0.min(self.now.t.0));
        self.reader
            .moment_at(t)
            .map_err(|e| MemoryError::new("reading the run's store", e))
    }

    fn moment_after(&self, t: SessionTime) -> Result<Option<Moment>, MemoryError> {
        Ok(self
            .reader
            .moment_after(t)
            .map_err(|e| MemoryError::new("reading the run's store", e))?
            .filter(|m| m.t.0 <= self.now.t.0))
    }
}

fn kind_of(action: &str) -> Vec<EventKind> {
    match action {
        "touch" => vec![EventKind::TouchStart],
        "pick_up" | "hold" => vec![EventKind::PickUp],
        "put_down" => vec![EventKind::PutDown],
        "point_at" => vec![EventKind::PointingStart],
        "move" => vec![EventKind::PickUp, EventKind::StartedMoving],
        other => panic!("templates.toml: unknown action {other}"),
    }
}

/// Every expansion of `text`'s synonym slots.
fn expand(text: &str, synonyms: &BTreeMap<String, Vec<String>>) -> Vec<String> {
    let mut out = vec![text.to_owned()];
    for (slot, words) in synonyms {
        let key = format!("{{{slot}}}");
        if !text.contains(&key) {
            continue;
        }
        out = out
            .iter()
            .flat_map(|t| {
                let key = &key;
                words.iter().map(move |w| t.replace(key, w))
            })
            .collect();
    }
    out
}

/// The referent phrases for object `i`: every form of the split.
fn referents(
    truth: &Truth,
    i: usize,
    forms: &[String],
    synonyms: &BTreeMap<String, Vec<String>>,
) -> Vec<String> {
    let object = &truth.objects[i];
    let shapes = synonyms.get(object.shape).cloned().unwrap_or_default();
    forms
        .iter()
        .flat_map(|form| {
            let with_colour = form.replace("{colour_word}", &object.colour);
            if with_colour.contains("{shape}") {
                shapes
                    .iter()
                    .map(|s| with_colour.replace("{shape}", s))
                    .collect::<Vec<_>>()
            } else {
                vec![with_colour]
            }
        })
        .collect()
}

/// The unique extreme of `key` among `candidates` (largest key), if it leads by `margin`.
fn extreme(candidates: &[usize], key: impl Fn(usize) -> f64, margin: f64) -> Option<usize> {
    let mut ranked: Vec<(f64, usize)> = candidates.iter().map(|&i| (key(i), i)).collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    match ranked.as_slice() {
        [(_, only)] => Some(*only),
        [(a, best), (b, _), ..] if a - b >= margin => Some(*best),
        _ => None,
    }
}

/// Generates the templates' questions over one scene, each with the script's answer.
fn generate(truth: &Truth, entry: &SceneEntry, templates: &Templates, end: f64) -> Vec<Item> {
    let mut items = Vec::new();
    let present = truth.present(end);
    let one_eye: Vec<usize> = (0..truth.objects.len())
        .filter(|i| !present.contains(i))
        .filter(|&i| !truth.times(EventKind::SeenByOneEye, i, end).is_empty())
        .collect();
    let colours_present: BTreeSet<&str> = present
        .iter()
        .map(|&i| truth.objects[i].colour.as_str())
        .collect();
    // Colours no scripted object has (an object seen by one eye only is still there).
    let scripted: BTreeSet<&str> = truth.objects.iter().map(|o| o.colour.as_str()).collect();
    let absent_colours: Vec<&str> = ["purple", "orange", "pink", "white", "yellow", "blue"]
        .into_iter()
        .filter(|c| !scripted.contains(c))
        .collect();
    for template in &templates.template {
        let synonyms = &templates.synonyms[&template.split];
        let forms = &templates.referents[&template.split];
        let mut push = |text: &str, at: Option<f64>, expect: Expect| {
            for turns in expand(text, synonyms) {
                items.push(Item {
                    scenario: entry.scenario.clone(),
                    at,
                    split: template.split.clone(),
                    kind: template.kind.clone(),
                    turns: turns.split('|').map(str::to_owned).collect(),
                    expect: expect.clone(),
                });
            }
        };
        let per_object = |text: &str, i: usize| -> Vec<String> {
            referents(truth, i, forms, synonyms)
                .into_iter()
                .map(|r| text.replace("{ref}", &r))
                .collect()
        };
        let action = template.action.as_deref().unwrap_or("touch");
        let acted: Vec<usize> = {
            let mut all = Vec::new();
            for kind in kind_of(action) {
                for o in truth.acted_on(kind, end) {
                    if !all.contains(&o) {
                        all.push(o);
                    }
                }
            }
            all
        };
        for text in &template.texts {
            match template.kind.as_str() {
                "did" => {
                    for &i in &present {
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Yes(acted.contains(&i)));
                        }
                    }
                }
                "exists" => {
                    for colour in colours_present
                        .iter()
                        .copied()
                        .chain(absent_colours.iter().copied())
                    {
                        let q = text.replace("{colour_word}", colour);
                        push(&q, None, Expect::Yes(colours_present.contains(colour)));
                    }
                }
                "superlative" => {
                    let measure = template.measure.as_deref().unwrap_or("");
                    let at = |i: usize| truth.centre(i, end);
                    // Bigger only when the script's size and volume agree (a 6 cm
                    // ball holds less than a 5 cm cube).
                    let size = |i: usize| truth.objects[i].size_m;
                    let volume = |i: usize| truth.volume(i);
                    let agreed = |a: Option<usize>, b: Option<usize>| a.filter(|w| b == Some(*w));
                    let winner = match measure {
                        "biggest" => agreed(
                            extreme(&present, size, 0.005),
                            extreme(&present, volume, 0.1 * volume(present[0])),
                        ),
                        "smallest" => agreed(
                            extreme(&present, |i| -size(i), 0.005),
                            extreme(&present, |i| -volume(i), 0.1 * volume(present[0])),
                        ),
                        "nearest_me" => extreme(&present, |i| at(i).y, SUPERLATIVE_MARGIN_M),
                        "nearest_you" | "farthest_me" => {
                            extreme(&present, |i| -at(i).y, SUPERLATIVE_MARGIN_M)
                        }
                        "leftmost" => extreme(&present, |i| at(i).x, SUPERLATIVE_MARGIN_M),
                        "rightmost" => extreme(&present, |i| -at(i).x, SUPERLATIVE_MARGIN_M),
                        other => panic!("templates.toml: unknown measure {other}"),
                    };
                    if let (Some(w), true) = (winner, present.len() > 1) {
                        push(text, None, Expect::Objects(vec![w]));
                    }
                }
                "compare_size" => {
                    // Asked only where the script's size and volume agree by a margin.
                    let bigger = |a: usize, b: usize| {
                        let (sa, sb) = (truth.objects[a].size_m, truth.objects[b].size_m);
                        let (va, vb) = (truth.volume(a), truth.volume(b));
                        if sa - sb >= 0.005 && va >= 1.1 * vb {
                            Some(true)
                        } else if sb - sa >= 0.005 && vb >= 1.1 * va {
                            Some(false)
                        } else {
                            None
                        }
                    };
                    let asks_smaller = template.measure.as_deref() == Some("smaller");
                    for &i in &present {
                        for &j in present.iter().filter(|&&j| j != i) {
                            let Some(i_bigger) = bigger(i, j) else {
                                continue;
                            };
                            for q in per_object(text, i) {
                                for q2 in referents(truth, j, forms, synonyms) {
                                    push(
                                        &q.replace("{ref2}", &q2),
                                        None,
                                        Expect::Yes(i_bigger != asks_smaller),
                                    );
                                }
                            }
                        }
                    }
                }
                "not_acted" => {
                    let untouched: Vec<usize> = present
                        .iter()
                        .copied()
                        .filter(|i| !acted.contains(i))
                        .collect();
                    let expect = if untouched.is_empty() {
                        Expect::Nothing
                    } else {
                        Expect::Objects(untouched)
                    };
                    push(text, None, expect);
                }
                "who" => {
                    for &i in &present {
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Yes(acted.contains(&i)));
                        }
                    }
                }
                "identify" => {
                    for &i in &present {
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Objects(vec![i]));
                        }
                    }
                }
                "ordinal" => {
                    let order = truth.acted_on(EventKind::TouchStart, end);
                    let pick = match template.which.as_deref() {
                        Some("first") => order.first(),
                        Some("last") => order.last(),
                        _ => order.get(1),
                    };
                    if let Some(&o) = pick {
                        push(text, None, Expect::Objects(vec![o]));
                    }
                }
                "which_action" => {
                    let expect = if acted.is_empty() {
                        Expect::Nothing
                    } else {
                        Expect::Objects(acted.clone())
                    };
                    push(text, None, expect);
                }
                "colour_of" => {
                    for &i in &present {
                        let shape = truth.objects[i].shape;
                        let unique = present
                            .iter()
                            .filter(|&&j| truth.objects[j].shape == shape)
                            .count()
                            == 1;
                        if !unique {
                            continue;
                        }
                        for s in synonyms.get(shape).into_iter().flatten() {
                            let q = text.replace("{shape}", s);
                            push(&q, None, Expect::Attribute(truth.objects[i].colour.clone()));
                        }
                    }
                }
                "shape_of" => {
                    for &i in &present {
                        let q = text.replace("{colour_word}", &truth.objects[i].colour);
                        push(
                            &q,
                            None,
                            Expect::Attribute(truth.objects[i].shape.to_owned()),
                        );
                    }
                }
                "colour_of_put_down" => {
                    let put = truth
                        .events
                        .iter()
                        .rev()
                        .find(|e| e.kind == EventKind::PutDown);
                    if let Some(o) = put.and_then(|e| e.object) {
                        push(
                            text,
                            None,
                            Expect::Attribute(truth.objects[o].colour.clone()),
                        );
                    }
                }
                "when" => {
                    let kind = kind_of(action)[0];
                    for &i in &acted {
                        if let Some(&t) = truth.times(kind, i, end).last() {
                            for q in per_object(text, i) {
                                push(&q, None, Expect::Time(t));
                            }
                        }
                    }
                }
                "how_long" => {
                    let (start, stop) = match action {
                        "touch" => (EventKind::TouchStart, EventKind::TouchEnd),
                        "point_at" => (EventKind::PointingStart, EventKind::PointingEnd),
                        _ => (EventKind::PickUp, EventKind::PutDown),
                    };
                    for &i in &present {
                        if let Some((begun, length)) = truth.latest_span(start, stop, i, end)
                            && begun + length < end
                        {
                            for q in per_object(text, i) {
                                push(&q, None, Expect::Duration(length));
                            }
                        }
                    }
                }
                "where_put" => {
                    for &i in &present {
                        if let Some(&t) = truth.times(EventKind::PutDown, i, end).last() {
                            for q in per_object(text, i) {
                                push(&q, None, Expect::Place(truth.centre(i, t + 0.5)));
                            }
                        }
                    }
                }
                "where_now" | "follow_up" => {
                    for &i in &present {
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Place(truth.centre(i, end)));
                        }
                    }
                }
                "where_start" => {
                    for &i in &present {
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Place(truth.centre(i, 0.5)));
                        }
                    }
                }
                // Every object on the table: the model's, and those one eye alone sees.
                "count_all" => push(text, None, Expect::Count(present.len() + one_eye.len())),
                "count_colour" => {
                    for colour in colours_present
                        .iter()
                        .copied()
                        .chain(absent_colours.iter().copied().take(2))
                    {
                        let n = present
                            .iter()
                            .filter(|&&i| truth.objects[i].colour == colour)
                            .count();
                        let q = text.replace("{colour_word}", colour);
                        push(&q, None, Expect::Count(n));
                    }
                }
                "count_touched" => {
                    let n = truth.acted_on(EventKind::TouchStart, end).len();
                    push(text, None, Expect::Count(n));
                }
                "holding_now" => {
                    for &t in &entry.now_at {
                        let held: Vec<usize> = truth
                            .present(t)
                            .into_iter()
                            .filter(|&i| truth.held(i, t))
                            .collect();
                        let steady = truth
                            .present(t)
                            .into_iter()
                            .all(|i| truth.held(i, t - 0.5) == truth.held(i, t));
                        if !steady {
                            continue;
                        }
                        let expect = if held.is_empty() {
                            Expect::Nothing
                        } else {
                            Expect::Objects(held)
                        };
                        push(text, Some(t), expect);
                    }
                }
                "touching_now" => {
                    for &t in &entry.now_at {
                        let touching = truth.touching(t);
                        if truth.touching(t - 0.5) != touching {
                            continue;
                        }
                        for i in truth.present(t) {
                            for q in per_object(text, i) {
                                push(&q, Some(t), Expect::Yes(touching.contains(&i)));
                            }
                        }
                    }
                }
                "side" => {
                    let sign = match template.side.as_deref() {
                        Some("my_left" | "your_right") => 1.0,
                        _ => -1.0,
                    };
                    let band = ripley::ask::speech::LATERAL_BAND_M;
                    let xs: Vec<(usize, f64)> = present
                        .iter()
                        .map(|&i| (i, truth.centre(i, end).x * sign))
                        .collect();
                    if xs.iter().any(|(_, x)| (x - band).abs() < SIDE_DOUBT_M) {
                        continue;
                    }
                    let there: Vec<usize> = xs
                        .iter()
                        .filter(|(_, x)| *x > band)
                        .map(|(i, _)| *i)
                        .collect();
                    let expect = if there.is_empty() {
                        Expect::Nothing
                    } else {
                        Expect::Objects(there)
                    };
                    push(text, None, expect);
                }
                "else" => {
                    let touched = truth.acted_on(EventKind::TouchStart, end);
                    for &i in &present {
                        let other = touched.iter().any(|&o| o != i);
                        for q in per_object(text, i) {
                            push(&q, None, Expect::Yes(other));
                        }
                    }
                }
                "before_pick" => {
                    let picked = truth.acted_on(EventKind::PickUp, end);
                    for &j in &picked {
                        let Some(&pick_t) = truth.times(EventKind::PickUp, j, end).last() else {
                            continue;
                        };
                        for &i in present.iter().filter(|&&i| i != j) {
                            let before = truth
                                .times(EventKind::TouchStart, i, end)
                                .iter()
                                .any(|t| *t < pick_t);
                            for q in per_object(text, i) {
                                for q2 in referents(truth, j, forms, synonyms) {
                                    push(&q.replace("{ref2}", &q2), None, Expect::Yes(before));
                                }
                            }
                        }
                    }
                }
                other => panic!("templates.toml: unknown kind {other}"),
            }
        }
    }
    items
}

/// The hand-written questions of one scene, from the file of `split`.
fn handwritten(truth: &Truth, scenario: &str, all: &Handwritten, split: &str) -> Vec<Item> {
    let index = |name: &str| {
        truth
            .objects
            .iter()
            .position(|o| o.name == name)
            .unwrap_or_else(|| panic!("{split}.toml: {scenario} has no object {name}"))
    };
    all.q
        .iter()
        .filter(|q| q.scenario == scenario)
        .map(|q| {
            let expect = if let Some(yes) = q.yes {
                Expect::Yes(yes)
            } else if let Some(objects) = &q.objects {
                Expect::Objects(objects.iter().map(|n| index(n)).collect())
            } else if q.nothing == Some(true) {
                Expect::Nothing
            } else if let Some(n) = q.count {
                Expect::Count(n)
            } else if let Some(a) = &q.attribute {
                Expect::Attribute(a.clone())
            } else if let Some(t) = q.time {
                Expect::Time(t)
            } else if let Some(d) = q.duration {
                Expect::Duration(d)
            } else if let Some(name) = &q.place_of {
                Expect::Place(truth.centre(index(name), q.place_at.unwrap_or(1e9)))
            } else if q.clarify == Some(true) {
                Expect::Clarify
            } else {
                panic!("{split}.toml: {:?} has no expected answer", q.turns)
            };
            Item {
                scenario: scenario.to_owned(),
                at: q.at,
                split: split.to_owned(),
                kind: q.kind.clone(),
                turns: q.turns.clone(),
                expect,
            }
        })
        .collect()
}

/// A run's objects by model id → scenario index: the script's object nearest to
/// where the model last had it.
fn name_objects(truth: &Truth, reader: &Reader, end: f64) -> HashMap<ObjectId, usize> {
    let mut names = HashMap::new();
    let mut seen: Vec<(ObjectId, TablePoint, f64)> = Vec::new();
    if let Ok(Some(last)) = reader.moment_at(SessionTime(end + 1.0)) {
        for o in &last.objects {
            seen.push((o.id, o.position, last.t.0));
        }
    }
    for (id, at, t) in seen {
        let nearest = (0..truth.objects.len())
            .map(|i| {
                let c = truth.centre(i, t);
                (i, ((c.x - at.x).powi(2) + (c.y - at.y).powi(2)).sqrt())
            })
            .filter(|(_, d)| *d <= NAME_RADIUS_M)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, _)) = nearest {
            names.insert(id, i);
        }
    }
    names
}

/// Whether the reply gives the script's answer.
fn correct(expect: &Expect, reply: &Reply, names: &HashMap<ObjectId, usize>) -> bool {
    let mapped = |ids: &[ObjectId]| -> BTreeSet<Option<usize>> {
        ids.iter().map(|id| names.get(id).copied()).collect()
    };
    match (expect, &reply.value) {
        (Expect::Yes(want), Value::YesNo { yes }) => want == yes,
        (Expect::Objects(want), Value::Objects { objects }) => {
            mapped(objects) == want.iter().map(|i| Some(*i)).collect()
        }
        (
            Expect::Objects(want),
            Value::Place {
                object: Some(o), ..
            },
        ) => mapped(&[*o]) == want.iter().map(|i| Some(*i)).collect(),
        (Expect::Nothing, Value::Objects { objects }) => objects.is_empty(),
        (Expect::Nothing, Value::None) => reply.outcome == ripley::ask::Outcome::NotFound,
        (Expect::Count(want), Value::Count { count }) => want == count,
        (Expect::Attribute(want), Value::Attribute { value, .. }) => want == value,
        (Expect::Time(want), Value::Time { t_s, .. }) => (t_s - want).abs() <= TIME_TOLERANCE_S,
        (Expect::Duration(want), Value::Duration { seconds, .. }) => {
            (seconds - want).abs() <= TIME_TOLERANCE_S
        }
        (Expect::Place(want), Value::Place { position, .. }) => {
            ((position.x - want.x).powi(2) + (position.y - want.y).powi(2)).sqrt()
                <= PLACE_TOLERANCE_M
        }
        (Expect::Clarify, _) => reply.outcome == ripley::ask::Outcome::Clarify,
        _ => false,
    }
}

/// The ids a reply rests on that the run never had: none, or the answer is made up.
fn fabricated(reply: &Reply, reader: &Reader, known_objects: &BTreeSet<ObjectId>) -> Vec<String> {
    let mut made_up = Vec::new();
    for m in &reply.matches {
        match m {
            ripley::ask::Match::Event(e) => match reader.event(e.id) {
                Ok(Some(stored)) if stored.kind == e.kind && stored.t_s == e.t_s => {}
                _ => made_up.push(e.id.to_string()),
            },
            ripley::ask::Match::Object(o) if !known_objects.contains(&o.id) => {
                made_up.push(o.id.to_string())
            }
            _ => {}
        }
    }
    if let Value::Objects { objects } = &reply.value {
        made_up.extend(
            objects
                .iter()
                .filter(|o| !known_objects.contains(o))
                .map(ToString::to_string),
        );
    }
    made_up
}

/// Every object id the run's store knows of: in its events and its last moment.
fn known_objects(reader: &Reader, end: f64) -> BTreeSet<ObjectId> {
    let mut ids = BTreeSet::new();
    let mut query = EventQuery::default();
    loop {
        let page = reader.events(&query).expect("the run's events");
        for e in &page.events {
            for t in std::iter::once(&e.subject).chain(e.object.as_ref()) {
                if t.kind == ThingKind::Object
                    && let Ok(id) = t.id.parse()
                {
                    ids.insert(id);
                }
            }
        }
        match page.next {
            Some(next) => query.cursor = Some(next),
            None => break,
        }
    }
    if let Ok(Some(last)) = reader.moment_at(SessionTime(end + 1.0)) {
        ids.extend(last.objects.iter().map(|o| o.id));
    }
    ids
}

#[derive(Default)]
struct Tally {
    asked: usize,
    right: usize,
    not_understood: usize,
}

#[test]
fn the_dialogue_corpus_is_answered_from_the_script() {
    let read = |name: &str| {
        std::fs::read_to_string(Path::new("tests/dialogue").join(name))
            .unwrap_or_else(|e| panic!("tests/dialogue/{name}: {e}"))
    };
    let scenes: Scenes = toml::from_str(&read("scenes.toml")).expect("scenes.toml");
    let templates: Templates = toml::from_str(&read("templates.toml")).expect("templates.toml");
    let written: Handwritten = toml::from_str(&read("handwritten.toml")).expect("handwritten.toml");
    let unseen: Handwritten = toml::from_str(&read("unseen.toml")).expect("unseen.toml");
    let unseen_2: Handwritten = toml::from_str(&read("unseen_2.toml")).expect("unseen_2.toml");
    let unseen_3: Handwritten = toml::from_str(&read("unseen_3.toml")).expect("unseen_3.toml");
    let config = Config::load(Path::new("config/default.toml")).expect("shipped config");
    let start: DateTime<Utc> = SESSION_START.parse().expect("RFC 3339");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let dir = tempfile::tempdir().expect("temp dir");

    let mut tallies: BTreeMap<(String, String), Tally> = BTreeMap::new();
    let mut failures: Vec<String> = Vec::new();
    let mut made_up: Vec<String> = Vec::new();
    let mut by_split: BTreeMap<String, Tally> = BTreeMap::new();
    for entry in &scenes.scene {
        let truth = Truth::load(&config, &entry.scenario, &entry.colours);
        let scenario_path = Path::new("config/scenarios").join(format!("{}.toml", entry.scenario));
        let db = dir.path().join(format!("{}.db", entry.scenario));
        runtime
            .block_on(simulate(&config, &scenario_path, &db, start))
            .unwrap_or_else(|e| panic!("simulating {}: {e}", entry.scenario));
        let reader = Reader::open(&db).expect("the run's store");
        let end = truth.scenario.duration.0;
        let names = name_objects(&truth, &reader, end);
        let known = known_objects(&reader, end);
        let mut items = generate(&truth, entry, &templates, end);
        items.extend(handwritten(
            &truth,
            &entry.scenario,
            &written,
            "handwritten",
        ));
        items.extend(handwritten(&truth, &entry.scenario, &unseen, UNSEEN));
        items.extend(handwritten(&truth, &entry.scenario, &unseen_2, UNSEEN_2));
        items.extend(handwritten(&truth, &entry.scenario, &unseen_3, UNSEEN_3));
        for item in items {
            let t = item.at.unwrap_or(end + 1.0);
            let now = reader
                .moment_at(SessionTime(t))
                .expect("the run's moments")
                .unwrap_or_default();
            let memory = AsOf {
                reader: &reader,
                now,
            };
            let mut recall = Recall::default();
            let mut last: Option<Result<Reply, String>> = None;
            for turn in &item.turns {
                let heard = hear(turn, &memory, &recall);
                last = Some(match heard {
                    Ok(Heard::Answer(reply)) => {
                        recall.after(&reply);
                        Ok(*reply)
                    }
                    Ok(Heard::Trigger(_)) => Err("heard as a command".to_owned()),
                    Err(e) => Err(e.to_string()),
                });
            }
            let tally = tallies
                .entry((item.split.clone(), item.kind.clone()))
                .or_default();
            let split_tally = by_split.entry(item.split.clone()).or_default();
            tally.asked += 1;
            split_tally.asked += 1;
            let question = item.turns.join(" / ");
            match last {
                Some(Ok(reply)) => {
                    let ungrounded = fabricated(&reply, &reader, &known);
                    if !ungrounded.is_empty() {
                        made_up.push(format!(
                            "[{}] {} {}: {question}: {ungrounded:?}",
                            item.split, item.scenario, item.kind
                        ));
                    }
                    if correct(&item.expect, &reply, &names) {
                        tally.right += 1;
                        split_tally.right += 1;
                    } else {
                        failures.push(format!(
                            "[{}] {} {}: {question} → {} ({:?}); expected {:?}",
                            item.split,
                            item.scenario,
                            item.kind,
                            reply.answer,
                            reply.value,
                            item.expect
                        ));
                    }
                }
                Some(Err(e)) => {
                    tally.not_understood += 1;
                    split_tally.not_understood += 1;
                    failures.push(format!(
                        "[{}] {} {}: {question} → NOT UNDERSTOOD: {e}",
                        item.split, item.scenario, item.kind
                    ));
                }
                None => {}
            }
        }
    }
    let pct = |t: &Tally| 100.0 * t.right as f64 / t.asked.max(1) as f64;
    println!("\n| split | kind | asked | right | accuracy | not understood |");
    println!("|---|---|---:|---:|---:|---:|");
    for ((split, kind), t) in &tallies {
        println!(
            "| {split} | {kind} | {} | {} | {:.1} % | {} |",
            t.asked,
            t.right,
            pct(t),
            t.not_understood
        );
    }
    println!("\n| split | asked | right | accuracy | not understood |");
    println!("|---|---:|---:|---:|---:|");
    for (split, t) in &by_split {
        println!(
            "| {split} | {} | {} | {:.1} % | {} |",
            t.asked,
            t.right,
            pct(t),
            t.not_understood
        );
    }
    println!("\nfabricated: {}", made_up.len());
    for f in &made_up {
        println!("  FABRICATED {f}");
    }
    // A sealed split measures the next round of grammar work: whoever works on the
    // grammar must not read its failures, so they are shown only when asked for.
    let show_sealed = std::env::var_os("RIPLEY_DIALOGUE_SHOW_SEALED").is_some();
    let is_sealed = |f: &String| SEALED.iter().any(|s| f.starts_with(&format!("[{s}]")));
    println!("\nwrong or not understood ({}):", failures.len());
    for f in failures.iter().filter(|f| show_sealed || !is_sealed(f)) {
        println!("  {f}");
    }
    if !show_sealed {
        let hidden = failures.iter().filter(|f| is_sealed(f)).count();
        println!(
            "  ({hidden} of sealed splits {SEALED:?} not shown: RIPLEY_DIALOGUE_SHOW_SEALED=1)"
        );
    }
    // Splits named "tune…" were developed on and are held to the floor; the
    // "held_out…" ones are reported (docs/DIALOGUE.md).
    let mut tuned = Tally::default();
    let mut held_out = Tally::default();
    for (split, t) in &by_split {
        let sum = if split.starts_with("tune") {
            &mut tuned
        } else if split.starts_with("held_out") {
            &mut held_out
        } else {
            continue;
        };
        sum.asked += t.asked;
        sum.right += t.right;
        sum.not_understood += t.not_understood;
    }
    let hand = by_split.get("handwritten").map_or(0.0, pct);
    let hand_count = by_split.get("handwritten").map_or(0, |t| t.asked);
    let unseen = by_split.get(UNSEEN).map_or(0.0, pct);
    let unseen_count = by_split.get(UNSEEN).map_or(0, |t| t.asked);
    let unseen_2 = by_split.get(UNSEEN_2).map_or(0.0, pct);
    let unseen_2_count = by_split.get(UNSEEN_2).map_or(0, |t| t.asked);
    let unseen_3 = by_split.get(UNSEEN_3).map_or(0.0, pct);
    let unseen_3_count = by_split.get(UNSEEN_3).map_or(0, |t| t.asked);
    println!(
        "\ngenerated (tune): {} questions, {:.1} %; generated (held out): {} questions, \
         {:.1} %; handwritten: {hand_count} questions, {hand:.1} %; unseen: {unseen_count} \
         questions, {unseen:.1} %; unseen_2: {unseen_2_count} questions, {unseen_2:.1} %; \
         unseen_3: {unseen_3_count} questions, {unseen_3:.1} %",
        tuned.asked,
        pct(&tuned),
        held_out.asked,
        pct(&held_out),
    );
    assert!(
        tuned.asked + held_out.asked >= 500,
        "only {} generated questions",
        tuned.asked + held_out.asked
    );
    assert!(hand_count >= 100, "fewer than 100 hand-written questions");
    // Honesty is held on every split, the unseen one too: a question not understood is
    // a 422, never a made-up answer.
    assert!(made_up.is_empty(), "fabricated answers: {made_up:#?}");
    assert!(
        pct(&tuned) / 100.0 >= MIN_GENERATED,
        "generated accuracy below target"
    );
    assert!(
        hand / 100.0 >= MIN_HANDWRITTEN,
        "hand-written accuracy below target"
    );
    // The held-out and unseen splits are reported, not held to the floor: they measure
    // how far the grammar reaches beyond what it was developed on (docs/DIALOGUE.md).
}

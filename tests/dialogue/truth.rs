//! A scenario's scripted truth: its objects as written (shape, size, the colour word
//! the corpus gives each), where they are at any time (the script's geometry), and
//! what happened (the ground-truth events computed from that geometry with the
//! documented definitions, `camera::synthetic::truth`). Nothing here reads the
//! service's own events.

use ripley::camera::synthetic::Scenario;
use ripley::camera::synthetic::scenario::SolidShape;
use ripley::camera::synthetic::truth::{TruthEvent, TruthSubject, scenario_truth};
use ripley::config::Config;
use ripley::geometry::Rig;
use ripley::memory::event::EventKind;
use ripley::units::{Seconds, TablePoint};
use std::collections::BTreeMap;

/// One object of the script.
pub struct TruthObject {
    /// Its name in the scenario file.
    pub name: String,
    /// The colour word a person would use for it (from the corpus file).
    pub colour: String,
    /// "ball", "box", "cylinder".
    pub shape: &'static str,
    /// Its size, metres.
    pub size_m: f64,
}

/// The truth of one scenario.
pub struct Truth {
    pub scenario: Scenario,
    pub objects: Vec<TruthObject>,
    pub events: Vec<TruthEvent>,
}

impl Truth {
    pub fn load(config: &Config, name: &str, colours: &BTreeMap<String, String>) -> Truth {
        let path = format!("config/scenarios/{name}.toml");
        let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let rig = Rig::from_config(&config.rig).expect("the shipped rig");
        let events = scenario_truth(&scenario, &rig);
        let objects = scenario
            .objects
            .iter()
            .map(|o| TruthObject {
                name: o.name.clone(),
                colour: colours
                    .get(&o.name)
                    .unwrap_or_else(|| panic!("{name}: no colour word for {}", o.name))
                    .clone(),
                shape: match o.shape {
                    SolidShape::Ball => "ball",
                    SolidShape::Box => "box",
                    SolidShape::Cylinder => "cylinder",
                },
                size_m: o.size.0,
            })
            .collect();
        Truth {
            scenario,
            objects,
            events,
        }
    }

    /// Object `i`'s volume, cubic metres (its size is a diameter or an edge).
    pub fn volume(&self, i: usize) -> f64 {
        let d = self.objects[i].size_m;
        match self.objects[i].shape {
            "ball" => std::f64::consts::PI / 6.0 * d.powi(3),
            "cylinder" => std::f64::consts::PI / 4.0 * d.powi(3),
            _ => d.powi(3),
        }
    }

    /// Where object `i`'s centre is at `t`.
    pub fn centre(&self, i: usize, t: f64) -> TablePoint {
        self.scenario.state_at(Seconds(t)).objects[i].centre
    }

    /// Whether the hand holds object `i` at `t` (the script's grip).
    pub fn held(&self, i: usize, t: f64) -> bool {
        self.scenario.state_at(Seconds(t)).objects[i]
            .held_by
            .is_some()
    }

    /// The objects in the 3-D model at `t`: appeared (seen by both eyes) by then.
    pub fn present(&self, t: f64) -> Vec<usize> {
        (0..self.objects.len())
            .filter(|&i| {
                let appeared = self.times(EventKind::Appeared, i, t);
                let gone = self.times(EventKind::Disappeared, i, t);
                appeared
                    .last()
                    .is_some_and(|a| gone.last().is_none_or(|g| g < a))
            })
            .collect()
    }

    /// When events of `kind` about object `i` happened, up to `until`, in order.
    pub fn times(&self, kind: EventKind, i: usize, until: f64) -> Vec<f64> {
        self.events
            .iter()
            .filter(|e| e.kind == kind && e.t.0 <= until)
            .filter(|e| e.object == Some(i) || e.subject == TruthSubject::Object(i))
            .map(|e| e.t.0)
            .collect()
    }

    /// The objects the hand did `kind` to up to `until`, in the order of the first time.
    pub fn acted_on(&self, kind: EventKind, until: f64) -> Vec<usize> {
        let mut order = Vec::new();
        for e in self
            .events
            .iter()
            .filter(|e| e.kind == kind && e.t.0 <= until)
        {
            let object = match (kind, e.object, e.subject) {
                (_, Some(o), TruthSubject::Hand) => Some(o),
                (EventKind::StartedMoving, None, TruthSubject::Object(o)) => Some(o),
                _ => None,
            };
            if let Some(o) = object
                && !order.contains(&o)
            {
                order.push(o);
            }
        }
        order
    }

    /// The latest occurrence of `start` on object `i` up to `until`, and how long it
    /// lasted (until its `end`, or `until`).
    pub fn latest_span(
        &self,
        start: EventKind,
        end: EventKind,
        i: usize,
        until: f64,
    ) -> Option<(f64, f64)> {
        let begun = *self.times(start, i, until).last()?;
        let ended = self
            .times(end, i, until)
            .into_iter()
            .find(|t| *t >= begun)
            .unwrap_or(until);
        Some((begun, ended - begun))
    }

    /// The objects the hand touches at `t` (between a touch's start and its end).
    pub fn touching(&self, t: f64) -> Vec<usize> {
        (0..self.objects.len())
            .filter(|&i| {
                self.latest_span(EventKind::TouchStart, EventKind::TouchEnd, i, t)
                    .is_some_and(|(start, length)| start + length >= t)
            })
            .collect()
    }
}

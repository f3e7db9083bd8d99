//! Generated episodes: every one parses, follows from its seed, and its ground truth
//! has what its action implies (a touch for a touch, a pick-up and put-down for a
//! carry, pointing for a point, no touch for a near miss).

use ripley::camera::synthetic::generator::{episode_seeds, generate_episode};
use ripley::camera::synthetic::truth::scenario_truth;
use ripley::geometry::{Rig, RigConfig};
use ripley::memory::event::EventKind;

const SEEDS: usize = 120;

#[test]
fn every_generated_episode_parses_and_its_truth_has_what_its_action_implies() {
    let rig = Rig::from_config(&RigConfig::default()).expect("default rig");
    let mut actions = std::collections::BTreeMap::<String, usize>::new();
    let mut problems = Vec::new();
    for seed in episode_seeds(1, SEEDS) {
        let episode = generate_episode(seed).unwrap_or_else(|e| panic!("{e}"));
        let s = &episode.scenario;
        assert!((1..=6).contains(&s.objects.len()), "seed {seed}");
        for o in &s.objects {
            assert!((0.03..=0.09).contains(&o.size.0), "seed {seed}: {}", o.name);
        }
        let action = s.labels.get("action").cloned().unwrap_or_default();
        *actions.entry(action.clone()).or_default() += 1;
        let events = scenario_truth(s, &rig);
        let has = |kind: EventKind| events.iter().any(|e| e.kind == kind);
        let hand_touched = events
            .iter()
            .any(|e| e.kind == EventKind::TouchStart && e.subject.is_hand());
        let wanted: &[(EventKind, bool)] = match action.as_str() {
            "touch" | "tap" | "push" => &[(EventKind::TouchStart, true)],
            "pick_place" | "out_of_view" => {
                &[(EventKind::PickUp, true), (EventKind::PutDown, true)]
            }
            "point" => &[(EventKind::PointingStart, true)],
            _ => &[],
        };
        for (kind, present) in wanted {
            if has(*kind) != *present {
                problems.push(format!(
                    "seed {seed} ({action}): {kind} present = {}",
                    has(*kind)
                ));
            }
        }
        if action == "near_miss" && hand_touched && s.second_hand.is_empty() {
            problems.push(format!("seed {seed}: the near miss touched"));
        }
        assert!(has(EventKind::Appeared), "seed {seed}: nothing appears");
        // The same seed gives the same text.
        assert_eq!(
            generate_episode(seed).map(|e| e.text).ok(),
            Some(episode.text.clone())
        );
    }
    assert!(actions.len() >= 9, "actions sampled: {actions:?}");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
